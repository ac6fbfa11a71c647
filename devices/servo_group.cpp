#include "devices/servo_group.h"

namespace acus::devices {

void hold_all(std::span<JointServo> joints) {
  for (auto& j : joints) j.hold();
}

void emergency_stop_all(std::span<JointServo> joints, SlaveStatus& status) {
  for (auto& j : joints) j.brake();
  status.estopped = true;
}

void reset_all(std::span<JointServo> joints, SlaveStatus& status) {
  for (auto& j : joints) j.reset();
  status = {};
}

void step_all(std::span<JointServo> joints, SlaveStatus& status, double dt) {
  status.speed_limited = false;
  for (size_t i = 0; i < joints.size(); ++i) {
    JointServo& j = joints[i];
    j.step(dt);
    status.speed_limited = status.speed_limited || j.flags().speed_limited;
    if (j.flags().following_fault && !status.faulted) {
      status.faulted = true;
      status.fault_joint = static_cast<int>(i);
      status.fault = "following error beyond tolerance on joint '" + j.params().name + "'";
      for (auto& other : joints) other.brake();  // no motion on any joint after a fault
    }
  }
}

}  // namespace acus::devices
