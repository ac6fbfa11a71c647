#include "guidance/inverse_fe_tracking.h"

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

#include "sim/needle_tissue.h"
#include "sim/simulation.h"

namespace acus::guidance {

// -------------------------------------------------------------------------------------------
// PolylinePath

PolylinePath::PolylinePath(std::vector<Eigen::Vector3d> points) : pts_(std::move(points)) {
  arc_.assign(pts_.size(), 0.0);
  for (size_t i = 1; i < pts_.size(); ++i) arc_[i] = arc_[i - 1] + (pts_[i] - pts_[i - 1]).norm();
  length_ = pts_.empty() ? 0.0 : arc_.back();
}

PolylinePath::PolylinePath(std::vector<Eigen::Vector3d> points, std::vector<double> times)
    : PolylinePath(std::move(points)) {
  times_ = std::move(times);
  times_ok_ = times_.size() == pts_.size() && std::is_sorted(times_.begin(), times_.end());
}

double PolylinePath::arc_at_time(double t) const {
  if (times_.empty() || !times_ok_) return 0.0;
  if (t <= times_.front()) return 0.0;
  if (t >= times_.back()) return length_;
  const size_t i = static_cast<size_t>(std::upper_bound(times_.begin(), times_.end(), t) - times_.begin());
  const double dt = times_[i] - times_[i - 1];
  const double u = dt > 0.0 ? (t - times_[i - 1]) / dt : 1.0;
  return arc_[i - 1] + u * (arc_[i] - arc_[i - 1]);
}

Eigen::Vector3d PolylinePath::point_at(double s) const {
  if (pts_.empty()) return Eigen::Vector3d::Zero();
  if (s <= 0.0 || pts_.size() == 1) return pts_.front();
  if (s >= length_) return pts_.back();
  const size_t i = static_cast<size_t>(std::upper_bound(arc_.begin(), arc_.end(), s) - arc_.begin());
  const double seg = arc_[i] - arc_[i - 1];
  const double u = seg > 0.0 ? (s - arc_[i - 1]) / seg : 0.0;
  return pts_[i - 1] + u * (pts_[i] - pts_[i - 1]);
}

Eigen::Vector3d PolylinePath::tangent_at(double s) const {
  if (pts_.size() < 2) return Eigen::Vector3d::UnitZ();
  size_t i = static_cast<size_t>(std::upper_bound(arc_.begin(), arc_.end(), s) - arc_.begin());
  i = std::clamp<size_t>(i, 1, pts_.size() - 1);
  const Eigen::Vector3d d = pts_[i] - pts_[i - 1];
  return d.norm() > 0.0 ? Eigen::Vector3d(d.normalized()) : Eigen::Vector3d::UnitZ();
}

double PolylinePath::closest(const Eigen::Vector3d& p, double* distance) const {
  double best = std::numeric_limits<double>::infinity(), best_s = 0.0;
  if (pts_.size() == 1) {
    best = (p - pts_[0]).norm();
  }
  for (size_t i = 1; i < pts_.size(); ++i) {
    const Eigen::Vector3d a = pts_[i - 1], d = pts_[i] - a;
    const double l2 = d.squaredNorm();
    const double u = l2 > 0.0 ? std::clamp((p - a).dot(d) / l2, 0.0, 1.0) : 0.0;
    const double dist = (a + u * d - p).norm();
    if (dist < best) {
      best = dist;
      best_s = arc_[i - 1] + u * std::sqrt(l2);
    }
  }
  if (distance) *distance = best;
  return best_s;
}

// -------------------------------------------------------------------------------------------
// the control law

Eigen::Matrix<double, 6, 1> damped_least_squares(const Eigen::Matrix<double, 6, 6>& J,
                                                 const Eigen::Matrix<double, 6, 1>& E,
                                                 double damping) {
  // dX = −(JᵀJ + μ²I)⁻¹ JᵀE: the seed's dX = J⁻¹E (its sign convention: E + J dX = 0),
  // regularised since J has no rank about the needle's own axis
  const Eigen::Matrix<double, 6, 6> a =
      J.transpose() * J + damping * damping * Eigen::Matrix<double, 6, 6>::Identity();
  return -a.ldlt().solve(J.transpose() * E);
}

Pose apply_twist(const Pose& base, const Eigen::Matrix<double, 6, 1>& twist) {
  Pose p = base;
  p.translation() += twist.head<3>();
  const Eigen::Vector3d w = twist.tail<3>();
  const double angle = w.norm();
  if (angle > 0.0) {
    p.linear() = Eigen::AngleAxisd(angle, w / angle).toRotationMatrix() * base.linear();
  }
  return p;
}

InverseFeTracker::InverseFeTracker(std::unique_ptr<sim::Simulation> model, PolylinePath path,
                                   const InverseFeSettings& settings, double start_time)
    : model_(std::move(model)), path_(std::move(path)), set_(settings), start_time_(start_time) {
  command_ = model_->state().needle_base;
}

InverseFeTracker::~InverseFeTracker() = default;

const sim::Simulation& InverseFeTracker::model() const { return *model_; }

Assistance InverseFeTracker::update(const Measurements& m) {
  using Clock = std::chrono::steady_clock;
  Assistance a;
  last_ = InverseFeStep{};
  // 1. the model follows the robot
  sim::StepInputs in;
  in.needle_base = m.base_pose;
  model_->step(in);
  command_ = m.base_pose;
  if (model_->paused()) {
    a.warnings.push_back("inverse-FE model stopped: " + model_->last_report().problem);
    return a;
  }
  const sim::NeedleTissue* nt = model_->interaction();
  if (!nt || !path_.valid()) {
    a.warnings.push_back("inverse-FE tracking needs the needle interaction and a path");
    return a;
  }
  const auto t0 = Clock::now();
  const sim::TipJacobian jac = nt->tip_jacobian(model_->state());
  if (!jac.ok) {
    a.warnings.push_back(jac.problem);
    return a;
  }
  // 2. the observation: offset of the measured tip from the model's, filtered per sample
  if (m.tip && m.tip_fresh && m.tip->time > last_sample_time_) {
    const Eigen::Vector3d off = m.tip->position - jac.tip;
    const Eigen::Vector3d doff = m.tip->direction.normalized() - jac.direction;
    if (!have_offset_) {
      offset_ = off;
      dir_offset_ = doff;
      have_offset_ = true;
    } else {
      offset_ += set_.observer_gain * (off - offset_);
      dir_offset_ += set_.observer_gain * (doff - dir_offset_);
    }
    last_sample_time_ = m.tip->time;
  }
  if (!have_offset_ || !m.tip) return a;  // nothing measured yet: no motion
  a.valid = true;
  const Eigen::Vector3d tip = jac.tip + offset_;
  const Eigen::Vector3d dir = (jac.direction + dir_offset_).normalized();
  a.tip_target_distance = (m.target - tip).norm();
  a.remaining_depth = (m.target - tip).dot(m.insertion_direction.normalized());
  a.planned_path = path_.points();
  if (m.tip_age > set_.stale_after) {
    a.stale = true;
    a.warnings.push_back("tip measurement is " + std::to_string(static_cast<int>(m.tip_age * 1e3)) +
                         " ms old: holding the needle");
    return a;
  }
  // 3. the error against the reference point and tangent
  // the reference: where the trajectory is due now (a timed plan), else a point advancing at
  // the set speed along the curve
  auto reference_arc = [&](double t) {
    return path_.timed() ? path_.arc_at_time(t - start_time_)
                         : std::clamp(set_.speed * (t - start_time_), 0.0, path_.length());
  };
  const double s_ref = reference_arc(m.time);
  const Eigen::Vector3d t = path_.point_at(s_ref);
  const Eigen::Vector3d tau = path_.tangent_at(s_ref);
  Eigen::Matrix<double, 6, 1> e;
  e.head<3>() = tip - t;
  e.tail<3>() = set_.eta * (dir - tau);
  // 4.–5. weighted Jacobian and the damped least-squares step
  Eigen::Matrix<double, 6, 6> j = jac.J;
  j.bottomRows<3>() *= set_.eta;
  // the gain on the error plus the reference's motion over the next step (feed-forward)
  const double h = model_->model().solver.time_step;
  const double s_next = reference_arc(m.time + h);
  Eigen::Matrix<double, 6, 1> drive = set_.gain * e;
  drive.head<3>() -= path_.point_at(s_next) - t;
  drive.tail<3>() -= set_.eta * (path_.tangent_at(s_next) - tau);
  Eigen::Matrix<double, 6, 1> dx = damped_least_squares(j, drive, set_.damping);
  // limits per step, each on its own: the advance along the needle axis, the sideways motion
  // and the rotation (a noisy lateral error or direction must not throttle the insertion)
  const Eigen::Vector3d axis = m.base_pose.linear().col(2);
  const double along = dx.head<3>().dot(axis);
  Eigen::Vector3d side = dx.head<3>() - along * axis;
  const double sa = std::abs(along) / set_.max_translation;
  const double ss = side.norm() / set_.max_translation;
  const double sr = dx.tail<3>().norm() / set_.max_rotation;
  if (ss > 1.0) side /= ss;
  dx.head<3>() = side + axis * (sa > 1.0 ? along / sa : along);
  if (sr > 1.0) dx.tail<3>() /= sr;
  command_ = apply_twist(m.base_pose, dx);
  last_.controller_seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  last_.free_rows = jac.free_rows;
  last_.rows = nt->haptic_problem().rows_count();
  last_.reference = t;
  last_.tip_estimate = tip;
  last_.error = e;
  last_.dx = dx;
  last_.moved = true;

  // the tracking error |n − t|: beyond the threshold the curve is probably out of reach here
  const double off_path = e.head<3>().norm();
  if (off_path > set_.unreachable_error && !warned_unreachable_) {
    warned_unreachable_ = true;
    char buf[160];
    std::snprintf(buf, sizeof(buf),
                  "the tip is %.1f mm from its reference on the plan: the plan may not be reachable; "
                  "continuing on a best-effort basis",
                  off_path * 1e3);
    a.warnings.push_back(buf);
  }
  // the remaining plan as the predicted path, the next motion as the suggestion
  a.predicted_path.push_back(tip);
  for (double s = s_ref; s < path_.length(); s += 0.002) a.predicted_path.push_back(path_.point_at(s));
  a.predicted_path.push_back(path_.point_at(path_.length()));
  a.suggestion.any = true;
  a.suggestion.base_translation = dx.head<3>();
  a.suggestion.rotation = dx.tail<3>().dot(m.base_pose.linear().col(2));
  a.suggestion.base_pose = command_;
  char buf[160];
  std::snprintf(buf, sizeof(buf), "move the base %.2f mm, turn it %.2f deg",
                dx.head<3>().norm() * 1e3, dx.tail<3>().norm() * 180.0 / 3.14159265358979);
  a.suggestion.text = buf;
  a.predicted_miss = (path_.point_at(path_.length()) - m.target).norm();
  return a;
}

}  // namespace acus::guidance
