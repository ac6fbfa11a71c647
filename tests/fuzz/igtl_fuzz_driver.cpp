// A plain executable around the OpenIGTLink fuzz target (igtl_fuzz.cpp) for builds without
// libFuzzer: a deterministic stream of inputs (random bytes; messages made with the
// OpenIGTLink library, alone or several in a row, with flipped bits, truncated or extended;
// with one header or body byte overwritten and the CRC-64 fixed so that the checks behind the
// CRC are reached; with a special float in a TRANSFORM) and any files given on the command line.
//   igtl_fuzz_driver [--iterations N] [--seed S] [FILE...]

#include <igtlMessageHeader.h>
#include <igtlStatusMessage.h>
#include <igtlStringMessage.h>
#include <igtlTransformMessage.h>
#include <igtl_util.h>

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

#include "app/igtl_receiver.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

namespace {

using Bytes = std::vector<uint8_t>;

Bytes bytes_of(igtl::MessageBase* m) {
  m->Pack();
  const auto* p = static_cast<const uint8_t*>(m->GetPackPointer());
  return {p, p + m->GetPackSize()};
}

void fix_crc(Bytes& b) {
  if (b.size() < 58) return;
  uint64_t c = crc64(b.data() + 58, b.size() - 58, 0);
  for (int i = 7; i >= 0; --i, c >>= 8) b[50 + static_cast<size_t>(i)] = static_cast<uint8_t>(c & 0xff);
}

Bytes valid_message(std::mt19937_64& rng) {
  std::uniform_real_distribution<float> u(-200.0f, 200.0f);
  const char* names[] = {"Target", "target", "Probe", "NeedleTip", ""};
  switch (rng() % 5) {
    case 0:
    case 1: {
      igtl::TransformMessage::Pointer m = igtl::TransformMessage::New();
      m->SetDeviceName(names[rng() % 5]);
      igtl::Matrix4x4 mat;
      igtl::IdentityMatrix(mat);
      for (int r = 0; r < 3; ++r) mat[r][3] = u(rng);
      m->SetMatrix(mat);
      return bytes_of(m.GetPointer());
    }
    case 2: {
      igtl::StringMessage::Pointer m = igtl::StringMessage::New();
      m->SetDeviceName("Note");
      m->SetString(std::string(rng() % 40, 'a').c_str());
      return bytes_of(m.GetPointer());
    }
    case 3: {
      igtl::StatusMessage::Pointer m = igtl::StatusMessage::New();
      m->SetDeviceName("Slicer");
      m->SetCode(1);
      m->SetErrorName("none");
      m->SetStatusString("ok");
      return bytes_of(m.GetPointer());
    }
    default: {
      igtl::GetTransformMessage::Pointer m = igtl::GetTransformMessage::New();
      m->SetDeviceName("All");
      return bytes_of(m.GetPointer());
    }
  }
}

Bytes next_input(std::mt19937_64& rng) {
  Bytes b;
  switch (rng() % 7) {
    case 0:  // random bytes
      b.resize(rng() % 200);
      for (auto& x : b) x = static_cast<uint8_t>(rng());
      return b;
    case 1:  // several valid messages in a row
      for (int k = 1 + static_cast<int>(rng() % 4); k > 0; --k) {
        const Bytes m = valid_message(rng);
        b.insert(b.end(), m.begin(), m.end());
      }
      return b;
    case 2:  // bit flips
      b = valid_message(rng);
      for (int k = 1 + static_cast<int>(rng() % 3); k > 0; --k) b[rng() % b.size()] ^= static_cast<uint8_t>(1u << (rng() % 8));
      return b;
    case 3:  // truncated or extended
      b = valid_message(rng);
      if (rng() % 2) b.resize(rng() % b.size());
      else b.resize(b.size() + 1 + rng() % 64, static_cast<uint8_t>(rng()));
      return b;
    case 4:  // one byte overwritten, CRC fixed: reaches the checks behind the CRC
      b = valid_message(rng);
      b[rng() % b.size()] = static_cast<uint8_t>(rng());
      fix_crc(b);
      return b;
    case 5: {  // the body size field overwritten (the library keeps it in an int)
      b = valid_message(rng);
      const uint64_t sizes[] = {0, 1, 47, 49, 0x7fffffffull, 0x80000000ull, 0xffffffffull,
                                0x100000030ull, ~0ull};
      uint64_t v = sizes[rng() % 9];
      for (int i = 7; i >= 0; --i, v >>= 8) b[42 + static_cast<size_t>(i)] = static_cast<uint8_t>(v & 0xff);
      return b;
    }
    default: {  // a special float in a TRANSFORM, CRC fixed
      igtl::TransformMessage::Pointer m = igtl::TransformMessage::New();
      m->SetDeviceName("Target");
      igtl::Matrix4x4 mat;
      igtl::IdentityMatrix(mat);
      const float specials[] = {std::numeric_limits<float>::quiet_NaN(),
                                std::numeric_limits<float>::infinity(), -0.0f, 3e38f,
                                std::numeric_limits<float>::denorm_min()};
      mat[rng() % 3][rng() % 4] = specials[rng() % 5];
      m->SetMatrix(mat);
      return bytes_of(m.GetPointer());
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
  long file_messages = 0;
  for (const auto& f : files) {
    std::ifstream in(f, std::ios::binary);
    const Bytes b((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    acus::app::IgtlReceiver rx;
    std::vector<acus::app::IgtlIncoming> out;
    if (!rx.feed(b.data(), b.size(), &out)) std::printf("igtl_fuzz_driver: %s: %s\n", f.c_str(), rx.error().c_str());
    file_messages += static_cast<long>(out.size());
    LLVMFuzzerTestOneInput(b.data(), b.size());
  }
  std::mt19937_64 rng(seed);
  long accepted = 0;
  for (long i = 0; i < iterations; ++i) {
    const Bytes b = next_input(rng);
    acus::app::IgtlReceiver rx;
    std::vector<acus::app::IgtlIncoming> out;
    accepted += rx.feed(b.data(), b.size(), &out) && !rx.mid_message();
    LLVMFuzzerTestOneInput(b.data(), b.size());
  }
  std::printf("igtl_fuzz_driver: %ld inputs (%zu files, %ld messages in them), %ld accepted "
              "whole, no property violated\n",
              iterations, files.size(), file_messages, accepted);
  return 0;
}
