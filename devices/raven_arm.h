#pragma once
// A Raven-II-like arm (seed 001) reduced to its kinematic essence: a spherical remote centre of
// motion (RCM). Two revolute joints turn the tool axis about the RCM, a prismatic joint slides
// the tool along that axis, and a last joint rolls the tool about it:
//
//   tool = Rot_x(q0) · Rot_y(q1) · Translation(0, 0, q2) · Rot_z(q3)     (robot base frame)
//
// with the RCM at the robot base origin. Whatever the joints, the tool's z axis passes through
// the RCM (the port or entry point stays still while the tool pivots): the tool axis direction
// is d = Rot_x(q0) Rot_y(q1) e_z = (sin q1, −sin q0 cos q1, cos q0 cos q1) and the tool origin
// is q2 · d. The needle base sits at the tool origin with the needle along +z, so with the RCM
// on the entry point the insertion joint q2 is negative while the needle base is above it.
//
// Inverse kinematics of a tool target (position p, rotation R): the position fixes the axis
// and the insertion, d = ±p/|p| and q2 = ±|p| with the sign that keeps d_z > 0 (the tool points
// into the patient); q1 = asin(d_x), q0 = atan2(−d_y, d_z); the roll is the twist about z of
// (Rot_x(q0) Rot_y(q1))ᵀ R, unwrapped next to the last roll target. A target whose z axis does
// not pass through the RCM is not reachable: only its position and its roll are followed.
// Each joint is a JointServo (range, speed, acceleration, motor lag, following error).

#include <array>

#include "devices/joint_servo.h"
#include "devices/slave_robot.h"

namespace acus::devices {

/// Joints of the arm (Raven II class: about ±60° of pivot, 250 mm of insertion).
struct RavenArmParams {
  JointParams shoulder{"shoulder", -1.0472, 1.0472, 1.0, 10.0, 0.005, 0.02};      // q0 about x [rad]
  JointParams elbow{"elbow", -1.0472, 1.0472, 1.0, 10.0, 0.005, 0.02};            // q1 about y [rad]
  JointParams insertion{"insertion", -0.30, -0.05, 0.10, 1.0, 0.005, 0.002};      // q2 [m]
  JointParams roll{"roll", -6.283185307179586, 6.283185307179586, 6.283, 60.0, 0.005, 0.05};  // q3 [rad]
  std::array<double, 4> initial{0.0, 0.0, -0.20, 0.0};  // joint positions at start [rad, m]
};

/// The tool pose for joints q = (q0, q1, q2, q3) (forward kinematics).
Pose raven_forward(const Eigen::Vector4d& q);

/// Joints reaching `tool` (inverse kinematics, see the file comment), the roll unwrapped next
/// to `roll_hint` [rad]; `reachable` (optional) tells whether the target's axis passes through
/// the RCM (to 1e-9 rad) and its position is not at the RCM.
Eigen::Vector4d raven_inverse(const Pose& tool, double roll_hint = 0.0, bool* reachable = nullptr);

/// The arm (see the file comment).
class RavenArm : public SlaveRobot {
 public:
  explicit RavenArm(const RavenArmParams& p = {});
  int joint_count() const override { return 4; }
  std::string joint_name(int i) const override;
  bool command(const Pose& tool_target) override;
  void hold() override;
  void emergency_stop() override;
  void reset() override;
  void step(double dt) override;
  Pose tool_pose() const override;
  Eigen::VectorXd joint_positions() const override;
  const SlaveStatus& status() const override { return status_; }
  /// Direct joint access (tests, fault injection).
  JointServo& joint(int i) { return joints_[static_cast<size_t>(i)]; }
  const JointServo& joint(int i) const { return joints_[static_cast<size_t>(i)]; }

 private:
  std::array<JointServo, 4> joints_;
  SlaveStatus status_;
};

}  // namespace acus::devices
