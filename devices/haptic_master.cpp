#include "devices/haptic_master.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <utility>

namespace acus::devices {

Eigen::Vector3d limit_force(const Eigen::Vector3d& force, double limit, bool* saturated) {
  bool changed = false;
  Eigen::Vector3d f = force;
  if (!f.allFinite()) {
    f.setZero();
    changed = true;
  } else {
    const double n = f.norm();
    if (n > limit) {
      f *= limit / n;
      changed = true;
    }
  }
  if (saturated) *saturated = changed;
  return f;
}

Pose clamp_to_workspace(const Pose& pose, const MasterParams& p, bool* clamped) {
  bool changed = false;
  Eigen::Vector3d t = pose.translation();
  const double r = std::hypot(t.x(), t.y());
  if (r > p.workspace_radius) {
    t.x() *= p.workspace_radius / r;
    t.y() *= p.workspace_radius / r;
    changed = true;
  }
  if (std::abs(t.z()) > p.workspace_half_height) {
    t.z() = std::copysign(p.workspace_half_height, t.z());
    changed = true;
  }
  Eigen::AngleAxisd aa(pose.linear());
  if (aa.angle() > p.max_tilt) {
    aa.angle() = p.max_tilt;
    changed = true;
  }
  if (clamped) *clamped = changed;
  Pose out = Pose::Identity();
  out.linear() = aa.toRotationMatrix();
  out.translation() = t;
  return out;
}

Eigen::Vector3d SimulatedMaster::apply_force(const Eigen::Vector3d& force) {
  bool saturated = false;
  force_ = limit_force(force, params_.force_limit, &saturated);
  saturated_ += saturated ? 1 : 0;
  return force_;
}

bool VirtualMaster::set_pose(const Pose& pose) {
  bool clamped = false;
  const Pose p = clamp_to_workspace(pose, params_, &clamped);
  std::lock_guard lock(mutex_);
  pending_.pose = p;
  return clamped;
}

void VirtualMaster::set_grasp(double grasp) {
  const double g = std::isfinite(grasp) ? std::clamp(grasp, 0.0, params_.max_grasp) : 0.0;
  std::lock_guard lock(mutex_);
  pending_.grasp = g;
}

void VirtualMaster::set_buttons(const MasterButtons& buttons) {
  std::lock_guard lock(mutex_);
  pending_.buttons = buttons;
}

Pose VirtualMaster::pose() const {
  std::lock_guard lock(mutex_);
  return pending_.pose;
}

MasterSample VirtualMaster::read(double now) {
  std::unique_lock lock(mutex_, std::try_to_lock);
  if (lock.owns_lock()) last_ = pending_;
  last_.time = now;
  return last_;
}

ScriptedOperator::ScriptedOperator(const ScriptedOperatorParams& op, const MasterParams& params)
    : SimulatedMaster(params), op_(op) {
  std::mt19937_64 rng(op_.seed);
  std::uniform_real_distribution<double> freq(op_.tremor_min_frequency, op_.tremor_max_frequency);
  std::uniform_real_distribution<double> phase(0.0, 2.0 * std::numbers::pi);
  tremor_frequency_ = freq(rng);
  for (int i = 0; i < 3; ++i) tremor_phase_[i] = phase(rng);
  if (!op_.path.empty()) {
    hand_ = op_.path.front().position;
    roll_ = op_.path.front().roll;
  }
}

Eigen::Vector3d ScriptedOperator::path_position(double t) const {
  const auto& p = op_.path;
  if (p.empty()) return Eigen::Vector3d::Zero();
  if (t <= p.front().time) return p.front().position;
  for (size_t i = 1; i < p.size(); ++i) {
    if (t < p[i].time) {
      const double s = (t - p[i - 1].time) / (p[i].time - p[i - 1].time);
      return p[i - 1].position + s * (p[i].position - p[i - 1].position);
    }
  }
  return p.back().position;
}

double ScriptedOperator::path_roll(double t) const {
  const auto& p = op_.path;
  if (p.empty()) return 0.0;
  if (t <= p.front().time) return p.front().roll;
  for (size_t i = 1; i < p.size(); ++i) {
    if (t < p[i].time) {
      const double s = (t - p[i - 1].time) / (p[i].time - p[i - 1].time);
      return p[i - 1].roll + s * (p[i].roll - p[i - 1].roll);
    }
  }
  return p.back().roll;
}

MasterButtons ScriptedOperator::path_buttons(double t) const {
  MasterButtons b;
  for (const auto& w : op_.path) {
    if (w.time <= t) b = w.buttons;
  }
  return b;
}

MasterSample ScriptedOperator::read(double now) {
  const double dt = started_ ? std::max(0.0, now - last_time_) : 0.0;
  started_ = true;
  last_time_ = now;
  // the hand moves towards the delayed path at no more than the voluntary speed
  const double t = now - op_.start_time;  // path time
  const Eigen::Vector3d goal = path_position(t - op_.reaction_delay);
  const Eigen::Vector3d step = goal - hand_;
  const double reach = op_.max_speed * dt;
  hand_ += step.norm() > reach ? Eigen::Vector3d(step.normalized() * reach) : step;
  const double roll_step = path_roll(t - op_.reaction_delay) - roll_;
  roll_ += std::clamp(roll_step, -op_.max_roll_rate * dt, op_.max_roll_rate * dt);

  Eigen::Vector3d tremor;
  for (int i = 0; i < 3; ++i) {
    tremor[i] = op_.tremor_amplitude *
                std::sin(2.0 * std::numbers::pi * tremor_frequency_ * now + tremor_phase_[i]);
  }
  Pose pose = Pose::Identity();
  pose.translation() = hand_ + tremor;
  pose.linear() = Eigen::AngleAxisd(roll_, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  MasterSample s;
  s.time = now;
  s.pose = clamp_to_workspace(pose, params_);
  s.buttons = path_buttons(t);
  return s;
}

RecordedMaster::RecordedMaster(std::vector<MasterSample> samples, const MasterParams& params)
    : SimulatedMaster(params), samples_(std::move(samples)) {}

MasterSample RecordedMaster::read(double now) {
  if (samples_.empty()) {
    MasterSample s;
    s.time = now;
    return s;
  }
  // advance to the newest sample at or before `now` (1 ns of slack for times computed as
  // tick · period in both the session and the replay: they are equal, the slack is for safety)
  while (next_ < samples_.size() && samples_[next_].time <= now + 1e-9) ++next_;
  if (next_ == samples_.size() && now > samples_.back().time + 1e-9) ++held_after_end_;
  MasterSample s = samples_[next_ == 0 ? 0 : next_ - 1];
  s.time = now;
  return s;
}

}  // namespace acus::devices
