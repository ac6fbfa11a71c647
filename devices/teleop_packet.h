#pragma once
// Teleoperation packets: explicit little-endian serialisation (no struct copies), a CRC-32
// trailer, and the checks that decide whether a received datagram may be applied. The byte
// layout is tabled in devices/README.md.
//
//   offset  size  field
//   0       4     magic "ACTL" (0x41 0x43 0x54 0x4C)
//   4       1     version (kPacketVersion)
//   5       1     type: 1 command (master → slave), 2 feedback (slave → master)
//   6       2     payload size [bytes] (68 command, 52 feedback)
//   8       4     sequence number (per sender, +1 per packet)
//   12      8     send time [ns] (sender's monotonic clock)
//   20      8     echo time [ns] (send time of the newest packet accepted from the peer, 0 none)
//   28      n     payload
//   28+n    4     CRC-32 of bytes [0, 28+n)

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>

#include "devices/teleop_safety.h"

namespace acus::devices {

inline constexpr uint8_t kPacketVersion = 1;
inline constexpr size_t kHeaderSize = 28;
inline constexpr size_t kCrcSize = 4;
inline constexpr size_t kCommandPayloadSize = 68;
inline constexpr size_t kFeedbackPayloadSize = 52;
inline constexpr size_t kCommandPacketSize = kHeaderSize + kCommandPayloadSize + kCrcSize;    // 100
inline constexpr size_t kFeedbackPacketSize = kHeaderSize + kFeedbackPayloadSize + kCrcSize;  // 84
inline constexpr size_t kMaxPacketSize = kCommandPacketSize;

/// Packet type (wire values).
enum class PacketType : uint8_t { kCommand = 1, kFeedback = 2 };

/// What a command's pose means (wire values).
enum class CommandMode : uint8_t {
  kAbsolute = 0,   // handle pose in the master base frame
  kIncrement = 1,  // change since the previous command: translation, and rotation q_new = dq q_old
};

/// Button bits of a command.
enum ButtonBits : uint8_t {
  kButtonPedal = 1u << 0,   // clutch / dead-man pedal pressed
  kButtonEStop = 1u << 1,   // E-stop pressed
  kButtonReinit = 1u << 2,  // re-initialisation requested
};
inline constexpr uint8_t kButtonMask = kButtonPedal | kButtonEStop | kButtonReinit;

/// Feedback flag bits (slave → master).
enum FeedbackFlags : uint16_t {
  kFlagClamped = 1u << 0,       // the last command was clamped to the joint limits
  kFlagSpeedLimited = 1u << 1,  // a joint ran at its speed or acceleration limit
  kFlagWatchdog = 1u << 2,      // the last disengagement came from the link watchdog
  kFlagJumpRejected = 1u << 3,  // a command was rejected as a master jump
  kFlagForceInvalid = 1u << 4,  // the force source gave a non-finite force (sent as zero)
};

/// Packet header fields.
struct PacketHeader {
  uint8_t version = kPacketVersion;
  PacketType type = PacketType::kCommand;
  uint32_t sequence = 0;
  uint64_t send_time_ns = 0;  // [ns]
  uint64_t echo_time_ns = 0;  // [ns]
};

/// Master → slave payload.
struct CommandPayload {
  CommandMode mode = CommandMode::kAbsolute;
  uint8_t buttons = 0;                                       // ButtonBits
  Eigen::Vector3d position = Eigen::Vector3d::Zero();        // [m] (absolute or increment)
  Eigen::Quaterniond orientation = Eigen::Quaterniond::Identity();  // unit (absolute or increment)
  double grasp = 0.0;                                        // gripper opening [m]
};

/// Slave → master payload.
struct FeedbackPayload {
  SafetyState state = SafetyState::kInit;
  uint8_t fault_joint = 0xFF;                                // joint index of a fault, 0xFF none
  uint16_t flags = 0;                                        // FeedbackFlags
  Eigen::Vector3d force = Eigen::Vector3d::Zero();           // tool force, master base frame [N]
  Eigen::Vector3d tool_position = Eigen::Vector3d::Zero();   // slave tool, slave base frame [m]
};

/// Why a datagram was not applied. Every reason has a counter in LinkStats.
enum class DropReason : uint8_t {
  kNone = 0,        // accepted
  kWrongSize,       // shorter than a header, or size not that of its type / payload size field
  kBadMagic,        // not an Acus teleoperation packet
  kWrongVersion,    // another protocol version
  kWrongType,       // unknown type, or the type this end does not receive
  kBadCrc,          // checksum mismatch
  kNonFinite,       // a NaN or infinite number
  kInvalidField,    // out-of-range enum, reserved bits, non-unit quaternion
  kStale,           // older than the maximum age
  kDuplicate,       // sequence number already accepted
  kReordered,       // sequence number older than the newest accepted
  kJump,            // master moved more than the jump limit in one packet (slave only)
  kCount
};

/// Returns the reason's name ("wrong size", "bad CRC", ...).
std::string_view to_string(DropReason r);

/// A decoded packet (only the payload of its type is meaningful).
struct Packet {
  PacketHeader header;
  CommandPayload command;
  FeedbackPayload feedback;
};

/// Writes a command packet into `out` (kCommandPacketSize bytes) and returns its size.
size_t encode_command(const PacketHeader& h, const CommandPayload& p,
                      std::span<uint8_t, kCommandPacketSize> out);
/// Writes a feedback packet into `out` (kFeedbackPacketSize bytes) and returns its size.
size_t encode_feedback(const PacketHeader& h, const FeedbackPayload& p,
                       std::span<uint8_t, kFeedbackPacketSize> out);

/// Decodes and checks one datagram (size, magic, version, type, CRC, finite and valid fields);
/// returns kNone and fills `out` when the packet is well formed. Sequence and age are the
/// gate's business. Never reads outside `bytes`.
DropReason decode_packet(std::span<const uint8_t> bytes, Packet& out);

/// Counters of one link end.
struct LinkStats {
  uint64_t sent = 0;           // datagrams handed to the transport
  uint64_t send_failed = 0;    // the transport refused them
  uint64_t received = 0;       // datagrams received
  uint64_t accepted = 0;       // packets applied
  uint64_t lost = 0;           // sequence gaps among accepted packets
  std::array<uint64_t, static_cast<size_t>(DropReason::kCount)> dropped{};  // by reason
  /// Returns the number of drops of one reason.
  uint64_t drops(DropReason r) const { return dropped[static_cast<size_t>(r)]; }
  /// Returns the number of drops of all reasons.
  uint64_t total_dropped() const;
};

/// Settings of the sequence and age checks.
struct PacketGateParams {
  double max_age = 0.030;            // older packets are stale [s]
  bool shared_clock = true;          // both ends read the same monotonic clock (one machine);
                                     // else age = excess delay over the fastest packet seen
};

/// Accepts only fresh packets with increasing sequence numbers (serial-number arithmetic, so
/// the 32-bit counter may wrap) and counts the rest.
class PacketGate {
 public:
  explicit PacketGate(const PacketGateParams& params = {}) : params_(params) {}
  /// Checks a decoded packet received at `now` [s]; returns kNone when it may be applied.
  DropReason check(const PacketHeader& h, double now);
  /// Forgets the sequence history (a new session).
  void reset();

 private:
  PacketGateParams params_;
  bool have_last_ = false;
  uint32_t last_sequence_ = 0;
  bool have_offset_ = false;
  double min_offset_ = 0.0;  // smallest (receive − send) seen [s]
  uint32_t gap_ = 0;         // packets skipped before the last accepted one
  friend class PacketReceiver;
};

/// Decoder plus gate plus counters: what each link end runs on every datagram.
class PacketReceiver {
 public:
  PacketReceiver(PacketType expected, const PacketGateParams& params = {})
      : expected_(expected), gate_(params) {}
  /// Decodes, checks and counts one datagram received at `now` [s]; returns kNone when `out`
  /// may be applied. A caller that rejects an accepted packet for its own reason calls reject().
  DropReason receive(std::span<const uint8_t> bytes, double now, Packet& out);
  /// Moves the last accepted packet to the drop counter of `why` (e.g. kJump).
  void reject(DropReason why);
  /// Counters; the sender side fills sent / send_failed.
  LinkStats& stats() { return stats_; }
  const LinkStats& stats() const { return stats_; }
  /// Forgets the sequence history.
  void reset_sequence() { gate_.reset(); }

 private:
  PacketType expected_;
  PacketGate gate_;
  LinkStats stats_;
};

/// Converts seconds to the wire's nanoseconds (negative or non-finite → 0).
uint64_t to_wire_time(double seconds);
/// Converts wire nanoseconds to seconds.
double from_wire_time(uint64_t ns);

}  // namespace acus::devices
