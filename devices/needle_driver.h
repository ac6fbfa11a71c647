#pragma once
// Simulated needle driver (seed 003: a 2-DOF driver, insertion and axial rotation, carried by a
// lateral guide): joint 0 translates the needle along the tool z axis, joint 1 rotates it about
// that axis. The tool frame is Translation(0, 0, insertion) · Rot_z(rotation) in the robot base
// frame; the lateral guide's placement is the caller's base pose (not moved here yet).

#include <array>

#include "devices/joint_servo.h"
#include "devices/slave_robot.h"

namespace acus::devices {

/// Needle driver settings.
struct NeedleDriverParams {
  JointParams insertion{"insertion", 0.0, 0.110, 0.050, 0.5, 0.005, 0.002};
  JointParams rotation{"rotation", -6.283185307179586, 6.283185307179586, 6.283, 60.0, 0.005,
                       0.05};
};

/// The needle driver (see the file comment).
class NeedleDriver : public SlaveRobot {
 public:
  explicit NeedleDriver(const NeedleDriverParams& p = {});
  int joint_count() const override { return 2; }
  std::string joint_name(int i) const override;
  /// Takes the target's z translation as the insertion and its twist about z as the rotation
  /// (unwrapped next to the previous rotation target); x, y and the other rotations are not
  /// reachable by this robot and are ignored.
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
  std::array<JointServo, 2> joints_;
  SlaveStatus status_;
};

}  // namespace acus::devices
