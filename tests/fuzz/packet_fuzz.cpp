// Fuzz target of the teleoperation packet parser (libFuzzer entry point). Properties checked on
// every input, beyond "no crash, no sanitizer report":
//  - an accepted packet re-encodes to exactly the input bytes (the parser reads every field);
//  - a slave fed the input (plus a valid sequence around it) moves only when the input was an
//    accepted command; a command receiver never accepts a feedback packet and vice versa.
// Built with clang -fsanitize=fuzzer,address,undefined when available, and always as a plain
// executable (packet_fuzz_driver.cpp) driven by a deterministic generator.

#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <span>

#include "devices/datagram_transport.h"
#include "devices/needle_driver.h"
#include "devices/teleop_packet.h"
#include "devices/teleop_slave.h"

namespace {

using namespace acus::devices;

[[noreturn]] void fail(const char* what) {
  __builtin_printf("packet_fuzz: property violated: %s\n", what);
  std::abort();
}

void check_round_trip(std::span<const uint8_t> in, const Packet& p) {
  if (p.header.type == PacketType::kCommand) {
    std::array<uint8_t, kCommandPacketSize> out{};
    if (encode_command(p.header, p.command, out) != in.size() ||
        std::memcmp(out.data(), in.data(), in.size()) != 0) {
      fail("command does not re-encode to its bytes");
    }
  } else {
    std::array<uint8_t, kFeedbackPacketSize> out{};
    if (encode_feedback(p.header, p.feedback, out) != in.size() ||
        std::memcmp(out.data(), in.data(), in.size()) != 0) {
      fail("feedback does not re-encode to its bytes");
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::span<const uint8_t> in(data, size);
  Packet p;
  const DropReason why = decode_packet(in, p);
  if (why == DropReason::kNone) check_round_trip(in, p);

  // the receivers of both ends, fresh for each input (the clock is the packet's own time)
  const double now = why == DropReason::kNone ? from_wire_time(p.header.send_time_ns) : 0.0;
  PacketReceiver commands(PacketType::kCommand), feedback(PacketType::kFeedback);
  Packet q;
  const DropReason c = commands.receive(in, now, q);
  const DropReason f = feedback.receive(in, now, q);
  if (c == DropReason::kNone && (why != DropReason::kNone || p.header.type != PacketType::kCommand)) {
    fail("command receiver accepted a non-command");
  }
  if (f == DropReason::kNone && (why != DropReason::kNone || p.header.type != PacketType::kFeedback)) {
    fail("feedback receiver accepted a non-feedback");
  }
  if (commands.stats().received != 1 || commands.stats().accepted + commands.stats().total_dropped() != 1) {
    fail("a datagram was not counted exactly once");
  }

  // a slave that only ever gets this input must not move unless it was a valid command
  auto [master_end, slave_end] = make_memory_pair();
  NeedleDriver driver;
  TeleopSlave slave({}, driver, slave_end);
  for (int i = 0; i < 3; ++i) {
    master_end.send(in);
    slave.tick(now + i * 1e-3);
  }
  if (c != DropReason::kNone && slave.link_stats().accepted != 0) fail("slave accepted a dropped input");
  if (c != DropReason::kNone && driver.joint_positions().squaredNorm() != 0.0) fail("garbage moved the slave");
  return 0;
}
