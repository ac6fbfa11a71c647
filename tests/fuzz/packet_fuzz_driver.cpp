// A plain executable around LLVMFuzzerTestOneInput for builds without libFuzzer: it feeds a
// deterministic stream of inputs (random bytes; valid packets with flipped bits, truncation,
// extension; valid packets with one field overwritten and the CRC fixed so that the checks
// behind the CRC are reached) and any files given on the command line.
//   packet_fuzz_driver [--iterations N] [--seed S] [FILE...]

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iterator>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "devices/crc32.h"
#include "devices/teleop_packet.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

namespace {

using namespace acus::devices;

void fix_crc(std::vector<uint8_t>& b) {
  if (b.size() < 4) return;
  const uint32_t c = crc32(std::span<const uint8_t>(b.data(), b.size() - 4));
  for (int i = 0; i < 4; ++i) b[b.size() - 4 + static_cast<size_t>(i)] = static_cast<uint8_t>(c >> (8 * i));
}

std::vector<uint8_t> valid_packet(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-0.1, 0.1);
  PacketHeader h;
  h.sequence = static_cast<uint32_t>(rng());
  h.send_time_ns = rng() % 4000000000000ull;
  h.echo_time_ns = rng() % 4000000000000ull;
  if (rng() % 2) {
    h.type = PacketType::kCommand;
    CommandPayload c;
    c.mode = static_cast<CommandMode>(rng() % 2);
    c.buttons = static_cast<uint8_t>(rng() % 8);
    c.position = {u(rng), u(rng), u(rng)};
    c.orientation = Eigen::Quaterniond(u(rng), u(rng), u(rng), 1.0).normalized();
    c.grasp = u(rng);
    std::array<uint8_t, kCommandPacketSize> b{};
    encode_command(h, c, b);
    return {b.begin(), b.end()};
  }
  h.type = PacketType::kFeedback;
  FeedbackPayload f;
  f.state = static_cast<SafetyState>(rng() % 5);
  f.fault_joint = static_cast<uint8_t>(rng());
  f.flags = static_cast<uint16_t>(rng());
  f.force = {u(rng), u(rng), u(rng)};
  std::array<uint8_t, kFeedbackPacketSize> b{};
  encode_feedback(h, f, b);
  return {b.begin(), b.end()};
}

std::vector<uint8_t> next_input(std::mt19937_64& rng) {
  std::vector<uint8_t> b;
  switch (rng() % 6) {
    case 0:  // random bytes
      b.resize(rng() % 160);
      for (auto& x : b) x = static_cast<uint8_t>(rng());
      return b;
    case 1:  // valid
      return valid_packet(rng);
    case 2:  // bit flips
      b = valid_packet(rng);
      for (int k = 1 + static_cast<int>(rng() % 3); k > 0; --k) b[rng() % b.size()] ^= static_cast<uint8_t>(1u << (rng() % 8));
      return b;
    case 3:  // truncated or extended
      b = valid_packet(rng);
      if (rng() % 2) b.resize(rng() % b.size());
      else b.resize(b.size() + 1 + rng() % 8, static_cast<uint8_t>(rng()));
      return b;
    case 4: {  // one byte overwritten, CRC fixed: reaches the field checks
      b = valid_packet(rng);
      b[rng() % (b.size() - 4)] = static_cast<uint8_t>(rng());
      fix_crc(b);
      return b;
    }
    default: {  // a special double in a payload slot, CRC fixed
      b = valid_packet(rng);
      const double specials[] = {std::numeric_limits<double>::quiet_NaN(),
                                 std::numeric_limits<double>::infinity(), -0.0, 1e308,
                                 std::numeric_limits<double>::denorm_min()};
      const double v = specials[rng() % 5];
      uint64_t bits;
      std::memcpy(&bits, &v, 8);
      const size_t slots = (b.size() - 28 - 4 - 4) / 8;
      const size_t at = 32 + 8 * (rng() % slots);
      for (int i = 0; i < 8; ++i) b[at + static_cast<size_t>(i)] = static_cast<uint8_t>(bits >> (8 * i));
      fix_crc(b);
      return b;
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  long iterations = 20000;
  uint64_t seed = 1;
  std::vector<std::string> files;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--iterations" && i + 1 < argc) iterations = std::atol(argv[++i]);
    else if (a == "--seed" && i + 1 < argc) seed = std::strtoull(argv[++i], nullptr, 10);
    else files.push_back(a);
  }
  for (const auto& f : files) {
    std::ifstream in(f, std::ios::binary);
    const std::vector<uint8_t> b((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    LLVMFuzzerTestOneInput(b.data(), b.size());
  }
  std::mt19937_64 rng(seed);
  long accepted = 0;
  for (long i = 0; i < iterations; ++i) {
    const auto b = next_input(rng);
    Packet p;
    accepted += decode_packet(b, p) == DropReason::kNone;
    LLVMFuzzerTestOneInput(b.data(), b.size());
  }
  std::printf("packet_fuzz_driver: %ld inputs (%zu files), %ld well-formed, no property violated\n",
              iterations, files.size(), accepted);
  return 0;
}
