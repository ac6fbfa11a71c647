#include "devices/needle_force_source.h"

#include "sim/simulation.h"

namespace acus::devices {

void HapticMailbox::publish(const sim::HapticProblem& problem) {
  // copy-assignment reuses the slot's storage when the row count is unchanged
  buffer_.write_slot() = problem;
  buffer_.publish();
  published_.fetch_add(1, std::memory_order_relaxed);
}

void HapticMailbox::publish(const sim::Simulation& sim) {
  if (const sim::NeedleTissue* nt = sim.interaction()) {
    publish(nt->haptic_problem());
  } else {
    publish(sim::HapticProblem{});
  }
}

bool HapticMailbox::take(sim::HapticForce& force, bool* valid) {
  if (!buffer_.update()) return false;
  const bool ok = force.set(buffer_.read());
  if (valid) *valid = ok;
  return true;
}

NeedleForceSource::NeedleForceSource(HapticMailbox& mailbox, const NeedleForceSourceParams& p)
    : mailbox_(mailbox), p_(p) {}

void NeedleForceSource::refresh() {
  bool valid = true;
  if (mailbox_.take(haptic_, &valid)) {
    ++taken_;
    refused_ += !valid;
  }
}

Pose NeedleForceSource::needle_base(const Pose& tool) const {
  return p_.world_from_robot * tool * p_.tool_to_needle;
}

sim::Vec6d NeedleForceSource::wrench_at_needle_base(const Pose& base) {
  refresh();
  return haptic_.wrench(base, p_.sweeps);
}

Eigen::Vector3d NeedleForceSource::force(const Pose& tool) {
  const sim::Vec6d w = wrench_at_needle_base(needle_base(tool));
  return p_.world_from_robot.linear().transpose() * w.head<3>();
}

ForceSource NeedleForceSource::as_force_source() {
  return [this](const Pose& tool) { return force(tool); };
}

}  // namespace acus::devices
