#include "devices/raven_arm.h"
#include "devices/servo_group.h"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace acus::devices {

Pose raven_forward(const Eigen::Vector4d& q) {
  const Eigen::Matrix3d pivot = (Eigen::AngleAxisd(q[0], Eigen::Vector3d::UnitX()) *
                                 Eigen::AngleAxisd(q[1], Eigen::Vector3d::UnitY()))
                                    .toRotationMatrix();
  Pose p = Pose::Identity();
  p.linear() = pivot * Eigen::AngleAxisd(q[3], Eigen::Vector3d::UnitZ()).toRotationMatrix();
  p.translation() = q[2] * pivot.col(2);
  return p;
}

Eigen::Vector4d raven_inverse(const Pose& tool, double roll_hint, bool* reachable) {
  const Eigen::Vector3d p = tool.translation();
  const double r = p.norm();
  // the axis through the RCM and the target, pointing into the patient (d_z >= 0)
  Eigen::Vector3d d = r > 0.0 ? Eigen::Vector3d(p / r) : tool.linear().col(2);
  double q2 = r;
  if (d.z() < 0.0) {
    d = -d;
    q2 = -r;
  }
  Eigen::Vector4d q;
  q[1] = std::asin(std::clamp(d.x(), -1.0, 1.0));
  q[0] = std::atan2(-d.y(), d.z());
  q[2] = q2;
  const Eigen::Matrix3d pivot = (Eigen::AngleAxisd(q[0], Eigen::Vector3d::UnitX()) *
                                 Eigen::AngleAxisd(q[1], Eigen::Vector3d::UnitY()))
                                    .toRotationMatrix();
  const Eigen::Matrix3d m = pivot.transpose() * tool.linear();  // Rot_z(q3) when reachable
  // twist about z of the swing-twist decomposition of m
  const Eigen::Quaterniond mq(m);
  const double twist = 2.0 * std::atan2(mq.z(), mq.w());
  q[3] = roll_hint + std::remainder(twist - roll_hint, 2.0 * std::numbers::pi);
  if (reachable) {
    // sine of the angle between the target's axis and the RCM line (acos would lose it to
    // rounding near 0)
    const Eigen::Vector3d z = tool.linear().col(2);
    *reachable = r > 0.0 && z.dot(d) > 0.0 && z.cross(d).norm() < 1e-9;
  }
  return q;
}

RavenArm::RavenArm(const RavenArmParams& p)
    : joints_{JointServo(p.shoulder, p.initial[0]), JointServo(p.elbow, p.initial[1]),
              JointServo(p.insertion, p.initial[2]), JointServo(p.roll, p.initial[3])} {}

std::string RavenArm::joint_name(int i) const {
  return joints_[static_cast<size_t>(i)].params().name;
}

bool RavenArm::command(const Pose& tool_target) {
  if (status_.faulted || status_.estopped) return false;
  const Eigen::Vector4d q = raven_inverse(tool_target, joints_[3].target());
  bool clamped = false;
  for (size_t i = 0; i < joints_.size(); ++i) {
    clamped = joints_[i].set_target(q[static_cast<int>(i)]) || clamped;
  }
  status_.clamped = clamped;
  return clamped;
}

void RavenArm::hold() { hold_all(joints_); }

void RavenArm::emergency_stop() { emergency_stop_all(joints_, status_); }

void RavenArm::reset() { reset_all(joints_, status_); }

void RavenArm::step(double dt) { step_all(joints_, status_, dt); }

Pose RavenArm::tool_pose() const {
  return raven_forward(Eigen::Vector4d(joints_[0].position(), joints_[1].position(),
                                       joints_[2].position(), joints_[3].position()));
}

Eigen::VectorXd RavenArm::joint_positions() const {
  return Eigen::Vector4d(joints_[0].position(), joints_[1].position(), joints_[2].position(),
                         joints_[3].position());
}

}  // namespace acus::devices
