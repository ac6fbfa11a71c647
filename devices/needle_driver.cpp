#include "devices/needle_driver.h"
#include "devices/servo_group.h"

#include <cmath>
#include <numbers>

namespace acus::devices {

NeedleDriver::NeedleDriver(const NeedleDriverParams& p)
    : joints_{JointServo(p.insertion), JointServo(p.rotation), JointServo(p.guide)} {}

Pose needle_driver_forward(const Eigen::Vector3d& q) {
  Pose p = Pose::Identity();
  p.translation() = Eigen::Vector3d(q[2], 0.0, q[0]);
  p.linear() = Eigen::AngleAxisd(q[1], Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return p;
}

std::string NeedleDriver::joint_name(int i) const {
  return joints_[static_cast<size_t>(i)].params().name;
}

bool NeedleDriver::command(const Pose& tool_target) {
  if (status_.faulted || status_.estopped) return false;
  const Eigen::Quaterniond q(tool_target.linear());
  // twist about z of the swing-twist decomposition, unwrapped next to the last target
  const double twist = 2.0 * std::atan2(q.z(), q.w());
  const double last = joints_[1].target();
  const double d = std::remainder(twist - last, 2.0 * std::numbers::pi);
  const bool c0 = joints_[0].set_target(tool_target.translation().z());
  const bool c1 = joints_[1].set_target(last + d);
  const bool c2 = joints_[2].set_target(tool_target.translation().x());
  status_.clamped = c0 || c1 || c2;
  return status_.clamped;
}

void NeedleDriver::hold() { hold_all(joints_); }

void NeedleDriver::emergency_stop() { emergency_stop_all(joints_, status_); }

void NeedleDriver::reset() { reset_all(joints_, status_); }

void NeedleDriver::step(double dt) { step_all(joints_, status_, dt); }

Pose NeedleDriver::tool_pose() const {
  return needle_driver_forward(
      Eigen::Vector3d(joints_[0].position(), joints_[1].position(), joints_[2].position()));
}

Eigen::VectorXd NeedleDriver::joint_positions() const {
  return Eigen::Vector3d(joints_[0].position(), joints_[1].position(), joints_[2].position());
}

void NeedleDriver::place(const Eigen::Vector3d& q) {
  for (size_t i = 0; i < joints_.size(); ++i) {
    joints_[i] = JointServo(joints_[i].params(), q[static_cast<Eigen::Index>(i)]);
  }
  status_ = {};
}

}  // namespace acus::devices
