#pragma once
// Safety states of the teleoperation slave and their transitions. The slave is the authority:
// it runs this machine every 1 kHz cycle and reports its state to the master in each feedback
// packet. The same table is in devices/README.md.
//
//   from                   condition (evaluated in this order)            to        action
//   ---------------------  ---------------------------------------------  --------  -------------------------------
//   any but EStop          E-stop pressed (packet bit or local request)   EStop     brake now: no motion this cycle
//   EStop, Fault           re-initialisation requested, E-stop released   Init      robot reset (faults cleared)
//   Init, PedalUp, Engaged robot fault (following error, names the joint) Fault     robot holds where it is
//   Init                   link alive and pedal up                        PedalUp   -
//   PedalUp                link alive, pedal pressed after being seen up  Engaged   index: master and slave references
//   Engaged                link silent > watchdog (30 ms)                 PedalUp   controlled stop; pedal must be
//                                                                                   released and pressed again
//   Engaged                pedal released (clutch out, indexing)          PedalUp   controlled stop
//
// "Link alive" means a command packet was accepted (valid, fresh, in sequence, no jump) within
// the watchdog. Only Engaged moves the robot from master commands.

#include <cstdint>
#include <string_view>

namespace acus::devices {

/// Safety state of the teleoperation (wire values are fixed: they travel in packets).
enum class SafetyState : uint8_t { kInit = 0, kPedalUp = 1, kEngaged = 2, kEStop = 3, kFault = 4 };

/// The transition taken by one update (kNone when the state did not change).
enum class SafetyEvent : uint8_t {
  kNone, kReady, kEngage, kDisengage, kWatchdog, kEStop, kFault, kReinit
};

/// Returns the state's name ("Init", "PedalUp", "Engaged", "EStop", "Fault").
std::string_view to_string(SafetyState s);
/// Returns the event's name ("none", "ready", "engage", ...).
std::string_view to_string(SafetyEvent e);

/// What the safety machine looks at in one cycle.
struct SafetyInputs {
  bool link_alive = false;   // a command was accepted within the watchdog
  bool pedal = false;        // pedal pressed in the latest accepted command
  bool estop = false;        // E-stop pressed (latest accepted command or a local request)
  bool reinit = false;       // re-initialisation requested this cycle
  bool robot_fault = false;  // the robot reports a fault
};

/// The state machine of the table above; pure logic, stepped once per cycle.
class SafetyMachine {
 public:
  /// Current state.
  SafetyState state() const { return state_; }
  /// Applies one cycle's inputs and returns the transition taken.
  SafetyEvent update(const SafetyInputs& in);

 private:
  SafetyState state_ = SafetyState::kInit;
  bool pedal_seen_up_ = false;  // the pedal was seen released since the last disengagement
};

}  // namespace acus::devices
