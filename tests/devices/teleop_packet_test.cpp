#include "devices/teleop_packet.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <iterator>
#include <string>
#include <limits>
#include <vector>

#include "devices/crc32.h"

namespace acus::devices {
namespace {

std::vector<uint8_t> command_bytes(uint32_t seq = 1, double t = 0.001) {
  PacketHeader h;
  h.type = PacketType::kCommand;
  h.sequence = seq;
  h.send_time_ns = to_wire_time(t);
  CommandPayload c;
  c.buttons = kButtonPedal;
  c.position = {1.0, -0.02, 0.03};
  c.orientation = Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ()));
  c.grasp = 0.01;
  std::array<uint8_t, kCommandPacketSize> b{};
  encode_command(h, c, b);
  return {b.begin(), b.end()};
}

// rewrites the CRC trailer after a deliberate change, so the checks behind the CRC are reached
void fix_crc(std::vector<uint8_t>& b) {
  const uint32_t c = crc32(std::span<const uint8_t>(b.data(), b.size() - 4));
  for (int i = 0; i < 4; ++i) b[b.size() - 4 + static_cast<size_t>(i)] = static_cast<uint8_t>(c >> (8 * i));
}

void put_f64(std::vector<uint8_t>& b, size_t at, double v) {
  uint64_t u;
  std::memcpy(&u, &v, 8);
  for (int i = 0; i < 8; ++i) b[at + static_cast<size_t>(i)] = static_cast<uint8_t>(u >> (8 * i));
}

TEST(TeleopPacket, SizesOfTheLayoutTable) {
  EXPECT_EQ(kCommandPacketSize, 100u);
  EXPECT_EQ(kFeedbackPacketSize, 84u);
}

TEST(TeleopPacket, CommandBytesFollowTheLayoutLittleEndian) {
  PacketHeader h;
  h.type = PacketType::kCommand;
  h.sequence = 0x01020304u;
  h.send_time_ns = 0x1122334455667788ull;
  h.echo_time_ns = 5;
  CommandPayload c;
  c.mode = CommandMode::kIncrement;
  c.buttons = kButtonPedal | kButtonEStop;
  c.position = {1.0, 0.0, -2.0};
  std::array<uint8_t, kCommandPacketSize> b{};
  ASSERT_EQ(encode_command(h, c, b), 100u);
  const std::vector<uint8_t> head(b.begin(), b.begin() + 28);
  const std::vector<uint8_t> expect_head = {
      'A', 'C', 'T', 'L', 1, 1, 68, 0,               // magic, version, type, payload size
      0x04, 0x03, 0x02, 0x01,                        // sequence
      0x88, 0x77, 0x66, 0x55, 0x44, 0x33, 0x22, 0x11,  // send time
      5, 0, 0, 0, 0, 0, 0, 0};                       // echo time
  EXPECT_EQ(head, expect_head);
  EXPECT_EQ(b[28], 1);  // mode
  EXPECT_EQ(b[29], 3);  // buttons
  // 1.0 = 0x3FF0000000000000 and -2.0 = 0xC000000000000000, low byte first
  const std::vector<uint8_t> x(b.begin() + 32, b.begin() + 40), z(b.begin() + 48, b.begin() + 56);
  EXPECT_EQ(x, (std::vector<uint8_t>{0, 0, 0, 0, 0, 0, 0xF0, 0x3F}));
  EXPECT_EQ(z, (std::vector<uint8_t>{0, 0, 0, 0, 0, 0, 0, 0xC0}));
  const uint32_t crc = crc32(std::span<const uint8_t>(b.data(), 96));
  EXPECT_EQ(b[96] | (b[97] << 8) | (b[98] << 16) | (uint32_t(b[99]) << 24), crc);
}

TEST(TeleopPacket, RoundTripsBothTypes) {
  const auto b = command_bytes(42, 1.5);
  Packet p;
  ASSERT_EQ(decode_packet(b, p), DropReason::kNone);
  EXPECT_EQ(p.header.type, PacketType::kCommand);
  EXPECT_EQ(p.header.sequence, 42u);
  EXPECT_EQ(p.header.send_time_ns, 1500000000ull);
  EXPECT_EQ(p.command.buttons, kButtonPedal);
  EXPECT_EQ(p.command.position, Eigen::Vector3d(1.0, -0.02, 0.03));
  EXPECT_NEAR(p.command.orientation.angularDistance(
                  Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ()))),
              0.0, 1e-15);

  PacketHeader h;
  h.type = PacketType::kFeedback;
  h.sequence = 7;
  FeedbackPayload f;
  f.state = SafetyState::kFault;
  f.fault_joint = 1;
  f.flags = kFlagClamped | kFlagWatchdog;
  f.force = {0.5, -1.0, 2.0};
  f.tool_position = {0, 0, 0.05};
  std::array<uint8_t, kFeedbackPacketSize> fb{};
  encode_feedback(h, f, fb);
  ASSERT_EQ(decode_packet(fb, p), DropReason::kNone);
  EXPECT_EQ(p.feedback.state, SafetyState::kFault);
  EXPECT_EQ(p.feedback.fault_joint, 1);
  EXPECT_EQ(p.feedback.flags, kFlagClamped | kFlagWatchdog);
  EXPECT_EQ(p.feedback.force, f.force);
  EXPECT_EQ(p.feedback.tool_position, f.tool_position);
}

TEST(TeleopPacket, EachMalformationHasItsReason) {
  Packet p;
  const auto good = command_bytes();
  {
    auto b = good;
    b.pop_back();
    EXPECT_EQ(decode_packet(b, p), DropReason::kWrongSize);
    b = good;
    b.push_back(0);
    EXPECT_EQ(decode_packet(b, p), DropReason::kWrongSize);
    EXPECT_EQ(decode_packet(std::span<const uint8_t>(good.data(), 10), p), DropReason::kWrongSize);
    EXPECT_EQ(decode_packet(std::span<const uint8_t>(), p), DropReason::kWrongSize);
  }
  {
    auto b = good;
    b[0] = 'X';
    EXPECT_EQ(decode_packet(b, p), DropReason::kBadMagic);
  }
  {
    auto b = good;
    b[4] = 2;
    fix_crc(b);
    EXPECT_EQ(decode_packet(b, p), DropReason::kWrongVersion);
  }
  {
    auto b = good;
    b[5] = 9;
    fix_crc(b);
    EXPECT_EQ(decode_packet(b, p), DropReason::kWrongType);
  }
  {
    auto b = good;
    b[6] = 52;  // payload size of the other type
    fix_crc(b);
    EXPECT_EQ(decode_packet(b, p), DropReason::kWrongSize);
  }
  for (size_t i = 8; i < good.size(); ++i) {  // any flipped bit past the header's first fields
    auto b = good;
    b[i] ^= 0x10;
    EXPECT_EQ(decode_packet(b, p), DropReason::kBadCrc) << "byte " << i;
  }
  for (double bad : {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    for (size_t at : {32u, 40u, 48u, 56u, 88u}) {  // position x, y, z, quaternion w, grasp
      auto b = good;
      put_f64(b, at, bad);
      fix_crc(b);
      EXPECT_EQ(decode_packet(b, p), DropReason::kNonFinite) << "offset " << at;
    }
  }
  {
    auto b = good;
    b[28] = 2;  // mode
    fix_crc(b);
    EXPECT_EQ(decode_packet(b, p), DropReason::kInvalidField);
    b = good;
    b[29] = 0x80;  // reserved button bit
    fix_crc(b);
    EXPECT_EQ(decode_packet(b, p), DropReason::kInvalidField);
    b = good;
    put_f64(b, 56, 2.0);  // quaternion w: not unit
    fix_crc(b);
    EXPECT_EQ(decode_packet(b, p), DropReason::kInvalidField);
  }
}

TEST(TeleopPacket, GateDropsDuplicatesReorderedAndStale) {
  PacketReceiver rx(PacketType::kCommand, {.max_age = 0.030, .shared_clock = true});
  Packet p;
  EXPECT_EQ(rx.receive(command_bytes(10, 1.000), 1.001, p), DropReason::kNone);
  EXPECT_EQ(rx.receive(command_bytes(10, 1.000), 1.002, p), DropReason::kDuplicate);
  EXPECT_EQ(rx.receive(command_bytes(9, 0.999), 1.002, p), DropReason::kReordered);
  EXPECT_EQ(rx.receive(command_bytes(13, 1.003), 1.004, p), DropReason::kNone);  // 11, 12 lost
  EXPECT_EQ(rx.receive(command_bytes(14, 1.004), 1.040, p), DropReason::kStale);  // 36 ms old
  EXPECT_EQ(rx.stats().received, 5u);
  EXPECT_EQ(rx.stats().accepted, 2u);
  EXPECT_EQ(rx.stats().lost, 2u);
  EXPECT_EQ(rx.stats().drops(DropReason::kDuplicate), 1u);
  EXPECT_EQ(rx.stats().drops(DropReason::kReordered), 1u);
  EXPECT_EQ(rx.stats().drops(DropReason::kStale), 1u);
  EXPECT_EQ(rx.stats().total_dropped(), 3u);
  // a feedback packet at a command receiver is the wrong type
  std::array<uint8_t, kFeedbackPacketSize> fb{};
  encode_feedback({.type = PacketType::kFeedback, .sequence = 20}, {}, fb);
  EXPECT_EQ(rx.receive(fb, 1.004, p), DropReason::kWrongType);
}

TEST(TeleopPacket, SequenceNumbersMayWrap) {
  PacketReceiver rx(PacketType::kCommand);
  Packet p;
  EXPECT_EQ(rx.receive(command_bytes(0xFFFFFFFEu), 0.001, p), DropReason::kNone);
  EXPECT_EQ(rx.receive(command_bytes(0xFFFFFFFFu), 0.001, p), DropReason::kNone);
  EXPECT_EQ(rx.receive(command_bytes(0u), 0.001, p), DropReason::kNone);
  EXPECT_EQ(rx.receive(command_bytes(0xFFFFFFFFu), 0.001, p), DropReason::kReordered);
}

TEST(TeleopPacket, UnsynchronisedClocksJudgeAgeByExcessDelay) {
  // the sender's clock is 100 s ahead: with shared_clock = false only the extra delay counts
  PacketReceiver rx(PacketType::kCommand, {.max_age = 0.030, .shared_clock = false});
  Packet p;
  EXPECT_EQ(rx.receive(command_bytes(1, 101.000), 1.001, p), DropReason::kNone);
  EXPECT_EQ(rx.receive(command_bytes(2, 101.010), 1.020, p), DropReason::kNone);  // 9 ms extra
  EXPECT_EQ(rx.receive(command_bytes(3, 101.020), 1.060, p), DropReason::kStale);  // 39 ms extra
}

TEST(TeleopPacket, WireTimeConversion) {
  EXPECT_EQ(to_wire_time(1.25), 1250000000ull);
  EXPECT_EQ(to_wire_time(-1.0), 0ull);
  EXPECT_EQ(to_wire_time(std::numeric_limits<double>::quiet_NaN()), 0ull);
  EXPECT_DOUBLE_EQ(from_wire_time(2500000000ull), 2.5);
}

}  // namespace
}  // namespace acus::devices

namespace acus::devices {
namespace {

std::vector<uint8_t> read_file(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

TEST(TeleopPacket, DecodesPacketsBuiltIndependentlyFromTheLayoutTable) {
  // written by tests/fuzz/make_corpus.py with Python's struct and zlib.crc32
  Packet p;
  const auto c = read_file(std::string(ACUS_SOURCE_DIR) + "/tests/fuzz/corpus/command.bin");
  ASSERT_EQ(c.size(), kCommandPacketSize);
  ASSERT_EQ(decode_packet(c, p), DropReason::kNone);
  EXPECT_EQ(p.header.sequence, 1u);
  EXPECT_EQ(p.header.send_time_ns, 1000000u);
  EXPECT_EQ(p.command.mode, CommandMode::kAbsolute);
  EXPECT_EQ(p.command.buttons, kButtonPedal);
  EXPECT_EQ(p.command.position, Eigen::Vector3d(0, 0, 0.01));
  EXPECT_NEAR(Eigen::AngleAxisd(p.command.orientation).angle(), 0.2, 1e-12);
  EXPECT_EQ(p.command.grasp, 0.005);
  const auto f = read_file(std::string(ACUS_SOURCE_DIR) + "/tests/fuzz/corpus/feedback.bin");
  ASSERT_EQ(decode_packet(f, p), DropReason::kNone);
  EXPECT_EQ(p.header.echo_time_ns, 1000000u);
  EXPECT_EQ(p.feedback.state, SafetyState::kEngaged);
  EXPECT_EQ(p.feedback.fault_joint, 0xFF);
  EXPECT_EQ(p.feedback.flags, kFlagClamped);
  EXPECT_EQ(p.feedback.force, Eigen::Vector3d(0, 0, 1.5));
  EXPECT_EQ(p.feedback.tool_position, Eigen::Vector3d(0, 0, 0.02));
}

}  // namespace
}  // namespace acus::devices
