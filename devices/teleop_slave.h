#pragma once
// The slave end of the teleoperation link: every cycle it receives and checks command packets,
// runs the safety machine (teleop_safety.h), maps the master's motion onto the robot (motion
// scaling, clutching by re-indexing), steps the robot's position controller and sends the
// feedback packet (state, flags, the tool force from a force source). Stepped with an explicit
// clock: tick(now) is all the 1 kHz thread calls, and tests call it with a simulated time.
//
// Motion mapping while Engaged (R = master_to_slave, s = motion_scale, k = rotation_scale):
//   p_tool = p_tool,0 + s · R (p_master − p_master,0)
//   R_tool = Exp(k · Log(R ΔR_master Rᵀ)) · R_tool,0,   ΔR_master = R_master R_master,0ᵀ
// where the ",0" poses are recorded when the pedal engages (indexing): the tool does not jump
// when teleoperation engages, and the operator re-centres the master with the pedal up.

#include <array>
#include <cstdint>
#include <functional>

#include "devices/datagram_transport.h"
#include "devices/slave_robot.h"
#include "devices/teleop_packet.h"
#include "devices/teleop_safety.h"

namespace acus::devices {

/// Environment force on the slave tool at its measured pose, slave base frame [N]. The needle
/// simulation provides it at the haptic rate; empty means no contact.
using ForceSource = std::function<Eigen::Vector3d(const Pose& tool)>;

/// Slave end settings.
struct TeleopSlaveParams {
  double period = 1e-3;              // controller cycle [s]
  double watchdog = 0.030;           // link silent longer than this disengages [s]
  double max_master_jump = 0.020;    // larger master motion in one packet is rejected [m]
  double motion_scale = 0.5;         // tool translation per master translation
  double rotation_scale = 1.0;       // tool rotation angle per master rotation angle
  Eigen::Matrix3d master_to_slave = Eigen::Matrix3d::Identity();  // rotation master → slave base
  PacketGateParams gate{};           // sequence and age checks (max_age = watchdog by default)
};

/// What the slave end did (for displays, reports and tests).
struct TeleopSlaveStatus {
  SafetyState state = SafetyState::kInit;
  SafetyEvent last_event = SafetyEvent::kNone;
  double last_event_time = 0.0;                                // [s]
  double last_command_time = -1.0;                             // last accepted command [s]
  Eigen::Vector3d master_position = Eigen::Vector3d::Zero();   // latest accepted [m]
  Eigen::Vector3d master_index = Eigen::Vector3d::Zero();      // master position at engage [m]
  Pose tool_index = Pose::Identity();                          // tool pose at engage
  Pose target = Pose::Identity();                              // last tool target commanded
  uint64_t commands_applied = 0;    // commands sent to the robot while Engaged
  uint64_t clamped_commands = 0;    // of which clamped to the joint limits
  uint64_t jump_rejections = 0;     // commands rejected as master jumps
  uint64_t watchdog_trips = 0;      // disengagements by the watchdog
  uint64_t invalid_forces = 0;      // non-finite forces from the force source (sent as zero)
  uint16_t flags = 0;               // FeedbackFlags of the last feedback packet
  std::string fault;                // the robot's fault message, naming the joint
};

/// The slave end (see the file comment).
class TeleopSlave {
 public:
  TeleopSlave(const TeleopSlaveParams& params, SlaveRobot& robot, DatagramTransport& link,
              ForceSource force = {});
  /// One cycle at time `now` [s]: receive, safety, command, robot step, feedback.
  void tick(double now);
  /// Local E-stop (e.g. a button on the slave side); taken at the next tick, before the robot moves.
  void request_estop() { local_estop_ = true; }
  /// Local re-initialisation request (leaves EStop or Fault when the E-stop is released).
  void request_reinit() { local_reinit_ = true; }
  /// Replaces the force source.
  void set_force_source(ForceSource force) { force_ = std::move(force); }

  SafetyState state() const { return safety_.state(); }
  const TeleopSlaveStatus& status() const { return status_; }
  const LinkStats& link_stats() const { return rx_.stats(); }
  const SlaveRobot& robot() const { return robot_; }
  /// The tool target a master pose (position [m], orientation) maps to with the current
  /// engagement's indices: what the slave will command when that reading arrives (a preview of
  /// the master's motion ahead of the link's latency; meaningful while Engaged).
  Pose map_master(const Eigen::Vector3d& position, const Eigen::Quaterniond& q) const;

 private:
  void receive(double now);
  void apply_event(SafetyEvent e, double now);
  Pose mapped_target() const;
  void send_feedback(double now);

  TeleopSlaveParams p_;
  SlaveRobot& robot_;
  DatagramTransport& link_;
  ForceSource force_;
  PacketReceiver rx_;
  SafetyMachine safety_;
  TeleopSlaveStatus status_;
  std::array<uint8_t, 2048> buffer_{};
  std::array<uint8_t, kFeedbackPacketSize> out_{};
  bool have_master_ = false;
  bool new_command_ = false;
  Eigen::Quaterniond master_q_ = Eigen::Quaterniond::Identity();
  Eigen::Quaterniond master_index_q_ = Eigen::Quaterniond::Identity();
  uint8_t buttons_ = 0;
  bool packet_reinit_ = false;
  bool local_estop_ = false, local_reinit_ = false;
  uint32_t sequence_ = 0;
  uint64_t echo_ns_ = 0;
  uint16_t pending_flags_ = 0;
  bool watchdog_flag_ = false;
};

}  // namespace acus::devices
