#pragma once
// Slave robots (DESIGN.md, devices/): the SlaveRobot interface a real driver would implement,
// commanded with a tool pose in the robot base frame at 1 kHz. Simulated implementations build
// on JointServo (limits, motor lag, following-error monitoring).

#include <Eigen/Core>
#include <string>

#include "sim/core/pose.h"

namespace acus::devices {

/// What the last command and cycle did.
struct SlaveStatus {
  bool clamped = false;        // the last command was beyond a joint range and was clamped
  bool speed_limited = false;  // a joint ran at its speed or acceleration limit
  bool estopped = false;       // braked by an emergency stop (until reset)
  bool faulted = false;        // a fault latched (until reset)
  int fault_joint = -1;        // index of the faulted joint, -1 none
  std::string fault;           // message naming the joint, empty when none
};

/// A position-controlled slave robot.
class SlaveRobot {
 public:
  virtual ~SlaveRobot() = default;
  /// Number of joints.
  virtual int joint_count() const = 0;
  /// Name of joint `i`.
  virtual std::string joint_name(int i) const = 0;
  /// Commands the tool pose in the robot base frame; the robot moves to the nearest reachable
  /// pose within its limits. Returns true when the command had to be clamped.
  virtual bool command(const Pose& tool_target) = 0;
  /// Controlled stop where the robot can stop within its acceleration limits.
  virtual void hold() = 0;
  /// Emergency stop: brakes at once; no motion until reset().
  virtual void emergency_stop() = 0;
  /// Clears a fault or an emergency stop; the robot holds where it is.
  virtual void reset() = 0;
  /// One controller cycle of `dt` [s] (1 kHz nominal).
  virtual void step(double dt) = 0;
  /// Measured tool pose in the robot base frame.
  virtual Pose tool_pose() const = 0;
  /// Measured joint positions [m or rad].
  virtual Eigen::VectorXd joint_positions() const = 0;
  /// Status of the last command and cycle.
  virtual const SlaveStatus& status() const = 0;
};

}  // namespace acus::devices
