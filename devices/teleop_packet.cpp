#include "devices/teleop_packet.h"

#include <bit>
#include <cmath>

#include "devices/crc32.h"

namespace acus::devices {
namespace {

constexpr std::array<uint8_t, 4> kMagic = {0x41, 0x43, 0x54, 0x4C};  // "ACTL"

// little-endian writer over a fixed buffer; the caller sized the buffer for the packet
class Writer {
 public:
  explicit Writer(std::span<uint8_t> out) : out_(out) {}
  void u8(uint8_t v) { out_[pos_++] = v; }
  void u16(uint16_t v) { for (int i = 0; i < 2; ++i) u8(static_cast<uint8_t>(v >> (8 * i))); }
  void u32(uint32_t v) { for (int i = 0; i < 4; ++i) u8(static_cast<uint8_t>(v >> (8 * i))); }
  void u64(uint64_t v) { for (int i = 0; i < 8; ++i) u8(static_cast<uint8_t>(v >> (8 * i))); }
  void f64(double v) { u64(std::bit_cast<uint64_t>(v)); }
  void vec3(const Eigen::Vector3d& v) { f64(v.x()); f64(v.y()); f64(v.z()); }
  size_t pos() const { return pos_; }
  std::span<uint8_t> written() const { return out_.first(pos_); }

 private:
  std::span<uint8_t> out_;
  size_t pos_ = 0;
};

// little-endian reader; the caller checked the size first
class Reader {
 public:
  explicit Reader(std::span<const uint8_t> in) : in_(in) {}
  uint8_t u8() { return in_[pos_++]; }
  uint16_t u16() { uint16_t v = 0; for (int i = 0; i < 2; ++i) v |= uint16_t(u8()) << (8 * i); return v; }
  uint32_t u32() { uint32_t v = 0; for (int i = 0; i < 4; ++i) v |= uint32_t(u8()) << (8 * i); return v; }
  uint64_t u64() { uint64_t v = 0; for (int i = 0; i < 8; ++i) v |= uint64_t(u8()) << (8 * i); return v; }
  double f64() { return std::bit_cast<double>(u64()); }
  Eigen::Vector3d vec3() { const double x = f64(), y = f64(); return {x, y, f64()}; }

 private:
  std::span<const uint8_t> in_;
  size_t pos_ = 0;
};

void write_header(Writer& w, const PacketHeader& h, PacketType type, size_t payload) {
  for (uint8_t b : kMagic) w.u8(b);
  w.u8(h.version);
  w.u8(static_cast<uint8_t>(type));
  w.u16(static_cast<uint16_t>(payload));
  w.u32(h.sequence);
  w.u64(h.send_time_ns);
  w.u64(h.echo_time_ns);
}

void write_crc(Writer& w) { w.u32(crc32(w.written())); }

bool finite(const Eigen::Vector3d& v) { return v.allFinite(); }

}  // namespace

std::string_view to_string(DropReason r) {
  switch (r) {
    case DropReason::kNone: return "accepted";
    case DropReason::kWrongSize: return "wrong size";
    case DropReason::kBadMagic: return "bad magic";
    case DropReason::kWrongVersion: return "wrong version";
    case DropReason::kWrongType: return "wrong type";
    case DropReason::kBadCrc: return "bad CRC";
    case DropReason::kNonFinite: return "NaN/inf field";
    case DropReason::kInvalidField: return "invalid field";
    case DropReason::kStale: return "stale";
    case DropReason::kDuplicate: return "duplicate";
    case DropReason::kReordered: return "reordered";
    case DropReason::kJump: return "master jump";
    case DropReason::kCount: break;
  }
  return "?";
}

size_t encode_command(const PacketHeader& h, const CommandPayload& p,
                      std::span<uint8_t, kCommandPacketSize> out) {
  Writer w(out);
  write_header(w, h, PacketType::kCommand, kCommandPayloadSize);
  w.u8(static_cast<uint8_t>(p.mode));
  w.u8(p.buttons);
  w.u16(0);  // reserved
  w.vec3(p.position);
  w.f64(p.orientation.w());
  w.f64(p.orientation.x());
  w.f64(p.orientation.y());
  w.f64(p.orientation.z());
  w.f64(p.grasp);
  write_crc(w);
  return w.pos();
}

size_t encode_feedback(const PacketHeader& h, const FeedbackPayload& p,
                       std::span<uint8_t, kFeedbackPacketSize> out) {
  Writer w(out);
  write_header(w, h, PacketType::kFeedback, kFeedbackPayloadSize);
  w.u8(static_cast<uint8_t>(p.state));
  w.u8(p.fault_joint);
  w.u16(p.flags);
  w.vec3(p.force);
  w.vec3(p.tool_position);
  write_crc(w);
  return w.pos();
}

DropReason decode_packet(std::span<const uint8_t> bytes, Packet& out) {
  if (bytes.size() < kHeaderSize + kCrcSize) return DropReason::kWrongSize;
  for (size_t i = 0; i < kMagic.size(); ++i) {
    if (bytes[i] != kMagic[i]) return DropReason::kBadMagic;
  }
  Reader r(bytes.subspan(kMagic.size()));
  PacketHeader h;
  h.version = r.u8();
  if (h.version != kPacketVersion) return DropReason::kWrongVersion;
  const uint8_t type = r.u8();
  const uint16_t payload = r.u16();
  size_t expected_payload = 0;
  if (type == static_cast<uint8_t>(PacketType::kCommand)) {
    expected_payload = kCommandPayloadSize;
  } else if (type == static_cast<uint8_t>(PacketType::kFeedback)) {
    expected_payload = kFeedbackPayloadSize;
  } else {
    return DropReason::kWrongType;
  }
  if (payload != expected_payload || bytes.size() != kHeaderSize + payload + kCrcSize) {
    return DropReason::kWrongSize;
  }
  const size_t body = kHeaderSize + payload;
  const uint32_t stored = Reader(bytes.subspan(body)).u32();
  if (crc32(bytes.first(body)) != stored) return DropReason::kBadCrc;

  h.type = static_cast<PacketType>(type);
  h.sequence = r.u32();
  h.send_time_ns = r.u64();
  h.echo_time_ns = r.u64();
  if (h.type == PacketType::kCommand) {
    CommandPayload c;
    const uint8_t mode = r.u8();
    c.buttons = r.u8();
    const uint16_t reserved = r.u16();
    c.position = r.vec3();
    const double qw = r.f64(), qx = r.f64(), qy = r.f64(), qz = r.f64();
    c.grasp = r.f64();
    if (!finite(c.position) || !std::isfinite(qw) || !std::isfinite(qx) || !std::isfinite(qy) ||
        !std::isfinite(qz) || !std::isfinite(c.grasp)) {
      return DropReason::kNonFinite;
    }
    if (mode > static_cast<uint8_t>(CommandMode::kIncrement) || (c.buttons & ~kButtonMask) != 0 ||
        reserved != 0) {
      return DropReason::kInvalidField;
    }
    c.mode = static_cast<CommandMode>(mode);
    c.orientation = Eigen::Quaterniond(qw, qx, qy, qz);
    if (std::abs(c.orientation.squaredNorm() - 1.0) > 1e-6) return DropReason::kInvalidField;
    out.command = c;
  } else {
    FeedbackPayload f;
    const uint8_t state = r.u8();
    f.fault_joint = r.u8();
    f.flags = r.u16();
    f.force = r.vec3();
    f.tool_position = r.vec3();
    if (!finite(f.force) || !finite(f.tool_position)) return DropReason::kNonFinite;
    if (state > static_cast<uint8_t>(SafetyState::kFault)) return DropReason::kInvalidField;
    f.state = static_cast<SafetyState>(state);
    out.feedback = f;
  }
  out.header = h;
  return DropReason::kNone;
}

uint64_t LinkStats::total_dropped() const {
  uint64_t n = 0;
  for (uint64_t d : dropped) n += d;
  return n;
}

DropReason PacketGate::check(const PacketHeader& h, double now) {
  const double sent = from_wire_time(h.send_time_ns);
  double age = now - sent;
  if (!params_.shared_clock) {
    // age as the excess delay over the fastest packet seen: clock offsets cancel
    if (!have_offset_ || age < min_offset_) {
      min_offset_ = age;
      have_offset_ = true;
    }
    age -= min_offset_;
  }
  if (age > params_.max_age) return DropReason::kStale;
  if (have_last_) {
    const int32_t ahead = static_cast<int32_t>(h.sequence - last_sequence_);
    if (ahead == 0) return DropReason::kDuplicate;
    if (ahead < 0) return DropReason::kReordered;
    gap_ = static_cast<uint32_t>(ahead - 1);
  } else {
    gap_ = 0;
  }
  have_last_ = true;
  last_sequence_ = h.sequence;
  return DropReason::kNone;
}

void PacketGate::reset() {
  have_last_ = false;
  have_offset_ = false;
  gap_ = 0;
}

DropReason PacketReceiver::receive(std::span<const uint8_t> bytes, double now, Packet& out) {
  ++stats_.received;
  DropReason why = decode_packet(bytes, out);
  if (why == DropReason::kNone && out.header.type != expected_) why = DropReason::kWrongType;
  if (why == DropReason::kNone) why = gate_.check(out.header, now);
  if (why != DropReason::kNone) {
    ++stats_.dropped[static_cast<size_t>(why)];
    return why;
  }
  ++stats_.accepted;
  stats_.lost += gate_.gap_;
  return DropReason::kNone;
}

void PacketReceiver::reject(DropReason why) {
  if (stats_.accepted > 0) --stats_.accepted;
  ++stats_.dropped[static_cast<size_t>(why)];
}

uint64_t to_wire_time(double seconds) {
  if (!std::isfinite(seconds) || seconds <= 0.0) return 0;
  if (seconds >= 1.8e10) return UINT64_MAX;  // beyond the 64-bit range of nanoseconds
  return static_cast<uint64_t>(std::llround(seconds * 1e9));
}

double from_wire_time(uint64_t ns) { return static_cast<double>(ns) * 1e-9; }

}  // namespace acus::devices
