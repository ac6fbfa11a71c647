#pragma once
// One robot joint under position control at a fixed rate: the target is clamped to the joint
// range, a reference generator moves towards it within the speed and acceleration limits, a
// first-order motor lag follows the reference, and the following error |reference − position|
// is monitored. Shared by every simulated slave robot.

#include <string>

namespace acus::devices {

/// Limits and dynamics of one joint (SI: metres or radians).
struct JointParams {
  std::string name = "joint";
  double min = -1.0, max = 1.0;          // range [m or rad]
  double max_speed = 0.05;               // [m/s or rad/s]
  double max_acceleration = 0.5;         // [m/s² or rad/s²]
  double motor_time_constant = 0.005;    // first-order lag τ of the motor [s]
  double following_tolerance = 0.002;    // largest |reference − position| before a fault
};

/// Per-cycle outcome flags of a joint.
struct JointFlags {
  bool clamped = false;        // the last target was outside the range and was clamped
  bool speed_limited = false;  // the reference ran at the speed or acceleration limit this cycle
  bool following_fault = false;  // the following error exceeded the tolerance (latched)
};

/// A position-controlled joint (see the file comment).
class JointServo {
 public:
  explicit JointServo(const JointParams& p, double initial = 0.0);
  /// Sets the target [m or rad]; returns true when it had to be clamped to the range.
  bool set_target(double target);
  /// Controlled stop: the target becomes where the reference can stop at full deceleration.
  void hold();
  /// Brakes at once: reference and target freeze at the current position; no motion until reset().
  void brake();
  /// Releases the brake and clears the fault; target and reference restart at the position.
  void reset();
  /// One control cycle of `dt` [s]: reference generator, motor lag, following-error check.
  void step(double dt);
  /// Simulates a blocked motor (fault injection): the position stops following.
  void set_stalled(bool stalled) { stalled_ = stalled; }

  double position() const { return position_; }    // measured joint position
  double reference() const { return reference_; }  // reference of the motor
  double velocity() const { return velocity_; }    // reference velocity
  double target() const { return target_; }
  double following_error() const { return reference_ - position_; }
  bool braked() const { return braked_; }
  const JointFlags& flags() const { return flags_; }
  const JointParams& params() const { return p_; }

 private:
  JointParams p_;
  double target_ = 0.0, reference_ = 0.0, velocity_ = 0.0, position_ = 0.0;
  bool braked_ = false, stalled_ = false;
  JointFlags flags_;
};

}  // namespace acus::devices
