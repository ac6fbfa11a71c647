#pragma once
// The master end of the teleoperation link: every cycle it reads the haptic master, sends a
// command packet (absolute pose or increment, buttons), receives the slave's feedback and
// renders the force: scaled by force_scale, saturated by the device's force limit, and faded
// by a gain that ramps linearly to zero within force_ramp_time whenever the feedback is stale
// (older than the watchdog) or the slave is not Engaged (and back up when it is again).
// Stepped with an explicit clock, like TeleopSlave.

#include <array>
#include <cstdint>

#include "devices/datagram_transport.h"
#include "devices/haptic_master.h"
#include "devices/teleop_packet.h"
#include "devices/timing_histogram.h"

namespace acus::devices {

/// Master end settings.
struct TeleopMasterParams {
  double watchdog = 0.030;          // feedback older than this is not rendered [s]
  double force_scale = 1.0;         // master force per slave force
  double force_ramp_time = 0.040;   // the force gain goes 1 → 0 (or 0 → 1) in this time [s]
  CommandMode mode = CommandMode::kAbsolute;
  PacketGateParams gate{};          // sequence and age checks of feedback packets
};

/// What the master end did.
struct TeleopMasterStatus {
  SafetyState slave_state = SafetyState::kInit;   // from the newest feedback
  uint16_t slave_flags = 0;                       // FeedbackFlags of the newest feedback
  int fault_joint = -1;                           // from the newest feedback, -1 none
  Eigen::Vector3d slave_tool_position = Eigen::Vector3d::Zero();  // [m]
  double last_feedback_time = -1.0;               // [s]
  bool feedback_fresh = false;                    // newest feedback within the watchdog
  double force_gain = 0.0;                        // fade gain in [0, 1]
  Eigen::Vector3d force = Eigen::Vector3d::Zero();  // force rendered [N]
  MasterSample last_sample;                       // the last master reading
};

/// The master end (see the file comment).
class TeleopMaster {
 public:
  TeleopMaster(const TeleopMasterParams& params, HapticMaster& master, DatagramTransport& link);
  /// One cycle at time `now` [s]: feedback in, master read, command out, force rendered.
  void tick(double now);

  const TeleopMasterStatus& status() const { return status_; }
  const LinkStats& link_stats() const { return rx_.stats(); }
  /// Round trip times [s]: command sent → feedback echoing it received (includes up to one
  /// slave cycle of waiting).
  TimingStats round_trip() const { return rtt_.stats(); }

 private:
  void receive(double now);
  void send_command(const MasterSample& s, double now);
  void render_force(double now);

  TeleopMasterParams p_;
  HapticMaster& master_;
  DatagramTransport& link_;
  PacketReceiver rx_;
  TeleopMasterStatus status_;
  TimingHistogram rtt_;
  std::array<uint8_t, 2048> buffer_{};
  std::array<uint8_t, kCommandPacketSize> out_{};
  Eigen::Vector3d feedback_force_ = Eigen::Vector3d::Zero();  // newest feedback, master frame [N]
  Eigen::Vector3d held_force_ = Eigen::Vector3d::Zero();      // last force while valid [N]
  Eigen::Vector3d sent_position_ = Eigen::Vector3d::Zero();   // for increments [m]
  Eigen::Quaterniond sent_orientation_ = Eigen::Quaterniond::Identity();
  uint32_t sequence_ = 0;
  uint64_t echo_ns_ = 0;
  double last_tick_ = -1.0;
};

}  // namespace acus::devices
