#include "devices/teleop_safety.h"

namespace acus::devices {

std::string_view to_string(SafetyState s) {
  switch (s) {
    case SafetyState::kInit: return "Init";
    case SafetyState::kPedalUp: return "PedalUp";
    case SafetyState::kEngaged: return "Engaged";
    case SafetyState::kEStop: return "EStop";
    case SafetyState::kFault: return "Fault";
  }
  return "?";
}

std::string_view to_string(SafetyEvent e) {
  switch (e) {
    case SafetyEvent::kNone: return "none";
    case SafetyEvent::kReady: return "ready";
    case SafetyEvent::kEngage: return "engage";
    case SafetyEvent::kDisengage: return "disengage";
    case SafetyEvent::kWatchdog: return "watchdog";
    case SafetyEvent::kEStop: return "estop";
    case SafetyEvent::kFault: return "fault";
    case SafetyEvent::kReinit: return "reinit";
  }
  return "?";
}

SafetyEvent SafetyMachine::update(const SafetyInputs& in) {
  // E-stop wins over everything
  if (in.estop && state_ != SafetyState::kEStop) {
    state_ = SafetyState::kEStop;
    pedal_seen_up_ = false;
    return SafetyEvent::kEStop;
  }
  // latched states leave only through re-initialisation
  if (state_ == SafetyState::kEStop || state_ == SafetyState::kFault) {
    if (in.reinit && !in.estop) {
      state_ = SafetyState::kInit;
      pedal_seen_up_ = false;
      return SafetyEvent::kReinit;
    }
    return SafetyEvent::kNone;
  }
  if (in.robot_fault) {
    state_ = SafetyState::kFault;
    pedal_seen_up_ = false;
    return SafetyEvent::kFault;
  }
  switch (state_) {
    case SafetyState::kInit:
      if (in.link_alive && !in.pedal) {
        state_ = SafetyState::kPedalUp;
        pedal_seen_up_ = true;
        return SafetyEvent::kReady;
      }
      return SafetyEvent::kNone;
    case SafetyState::kPedalUp:
      if (!in.link_alive) return SafetyEvent::kNone;
      if (!in.pedal) {
        pedal_seen_up_ = true;
      } else if (pedal_seen_up_) {
        state_ = SafetyState::kEngaged;
        return SafetyEvent::kEngage;
      }
      return SafetyEvent::kNone;
    case SafetyState::kEngaged:
      if (!in.link_alive) {
        state_ = SafetyState::kPedalUp;
        pedal_seen_up_ = false;  // re-engaging needs the clutch: release, then press
        return SafetyEvent::kWatchdog;
      }
      if (!in.pedal) {
        state_ = SafetyState::kPedalUp;
        pedal_seen_up_ = true;
        return SafetyEvent::kDisengage;
      }
      return SafetyEvent::kNone;
    default:
      return SafetyEvent::kNone;
  }
}

}  // namespace acus::devices
