#include "devices/joint_servo.h"

#include <algorithm>
#include <cmath>

namespace acus::devices {

JointServo::JointServo(const JointParams& p, double initial) : p_(p) {
  const double q = std::clamp(initial, p_.min, p_.max);
  target_ = reference_ = position_ = q;
}

bool JointServo::set_target(double target) {
  if (braked_ || flags_.following_fault) return false;
  const double t = std::clamp(target, p_.min, p_.max);
  flags_.clamped = (t != target);
  target_ = t;
  return flags_.clamped;
}

void JointServo::hold() {
  if (braked_) return;
  const double stop = velocity_ * std::abs(velocity_) / (2.0 * p_.max_acceleration);
  target_ = std::clamp(reference_ + stop, p_.min, p_.max);
}

void JointServo::brake() {
  braked_ = true;
  target_ = reference_ = position_;
  velocity_ = 0.0;
}

void JointServo::reset() {
  braked_ = false;
  flags_ = {};
  target_ = reference_ = position_;
  velocity_ = 0.0;
}

void JointServo::step(double dt) {
  flags_.speed_limited = false;
  if (braked_ || dt <= 0.0) return;
  // reference generator: the fastest approach that can still stop at the target, limited in
  // speed, and in acceleration relative to the last cycle
  // (discrete: the largest v with v·dt + v²/(2a) ≤ |e|, so that slowing down by a·dt per cycle
  // always stops in time: the reference never overshoots the target)
  const double e = target_ - reference_;
  const double a = p_.max_acceleration;
  const double stop_speed = 2.0 * std::abs(e) / (std::sqrt(dt * dt + 2.0 * std::abs(e) / a) + dt);
  const double want = std::copysign(std::min({p_.max_speed, stop_speed, std::abs(e) / dt}), e);
  const double dv = a * dt;
  const double v = std::clamp(want, velocity_ - dv, velocity_ + dv);
  flags_.speed_limited = (std::abs(want) >= p_.max_speed) || (v != want);
  velocity_ = v;
  reference_ = std::clamp(reference_ + v * dt, p_.min, p_.max);
  // first-order motor lag, exact for a reference held over the cycle: τ ẋ = r − x
  if (!stalled_) position_ += (reference_ - position_) * (1.0 - std::exp(-dt / p_.motor_time_constant));
  if (std::abs(reference_ - position_) > p_.following_tolerance) {
    flags_.following_fault = true;
    // no motion after a fault: the motor holds where it is
    target_ = reference_ = position_;
    velocity_ = 0.0;
  }
}

}  // namespace acus::devices
