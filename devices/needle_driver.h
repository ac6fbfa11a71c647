#pragma once
// Simulated needle driver (seed 003: a 2-DOF driver, insertion and axial rotation, carried by a
// lateral guide): joint 0 translates the needle along the tool z axis, joint 1 rotates it about
// that axis, joint 2 (the lateral guide) translates the whole driver along the robot base's x
// axis, perpendicular to the insertion. Forward kinematics, robot base frame:
//
//   tool = Translation(guide, 0, insertion) · Rot_z(rotation)      (q = insertion, rotation, guide)
//
// The base frame's y axis and tilts of the needle axis are not reachable by this robot.

#include <array>

#include "devices/joint_servo.h"
#include "devices/slave_robot.h"

namespace acus::devices {

/// Needle driver settings.
struct NeedleDriverParams {
  JointParams insertion{"insertion", 0.0, 0.110, 0.050, 0.5, 0.005, 0.002};
  JointParams rotation{"rotation", -6.283185307179586, 6.283185307179586, 6.283, 60.0, 0.005,
                       0.05};
  // the lateral guide: ±40 mm across the insertion axis, 20 mm/s, 0.2 m/s² (a lead-screw stage)
  JointParams guide{"guide", -0.040, 0.040, 0.020, 0.2, 0.005, 0.002};
};

/// The tool pose for joints q = (insertion, rotation, guide) (forward kinematics).
Pose needle_driver_forward(const Eigen::Vector3d& q);

/// The needle driver (see the file comment).
class NeedleDriver : public SlaveRobot {
 public:
  explicit NeedleDriver(const NeedleDriverParams& p = {});
  int joint_count() const override { return 3; }
  std::string joint_name(int i) const override;
  /// Takes the target's z translation as the insertion, its x translation as the guide and its
  /// twist about z as the rotation (unwrapped next to the previous rotation target); y and the
  /// other rotations are not reachable by this robot and are ignored.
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
  /// Puts the simulated driver at rest at joint positions `q` (clamped to the ranges), faults
  /// and E-stop cleared: the simulated counterpart of homing (tests).
  void place(const Eigen::Vector3d& q);

 private:
  std::array<JointServo, 3> joints_;
  SlaveStatus status_;
};

}  // namespace acus::devices
