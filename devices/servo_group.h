#pragma once
// The joint loop every servo-driven SlaveRobot shares (the needle driver, the Raven-like arm):
// hold, emergency stop, reset, and the step that latches the first following-error fault,
// names its joint and brakes every joint.

#include <span>

#include "devices/joint_servo.h"
#include "devices/slave_robot.h"

namespace acus::devices {

/// Every joint holds its current position.
void hold_all(std::span<JointServo> joints);
/// Every joint brakes now; the status is marked E-stopped.
void emergency_stop_all(std::span<JointServo> joints, SlaveStatus& status);
/// Every joint back to its initial state; the status cleared.
void reset_all(std::span<JointServo> joints, SlaveStatus& status);
/// Steps every joint by dt [s]; updates speed_limited and latches the first fault.
void step_all(std::span<JointServo> joints, SlaveStatus& status, double dt);

}  // namespace acus::devices
