// Fuzz target of the OpenIGTLink receive path (app/igtl_receiver.h; issue 8, "Bad input").
// Properties checked on every input, beyond "no crash, no sanitizer report":
//  - the result does not depend on how the stream is cut into reads: the input fed at once
//    and fed in pieces (cut where its first bytes say) gives the same messages and the same
//    error;
//  - every accepted TRANSFORM is finite and within the translation bound, every accepted
//    device name is printable ASCII of at most 20 characters;
//  - after an error, feed() accepts nothing more.
// Built with clang -fsanitize=fuzzer,address,undefined when available, and always as a plain
// executable (igtl_fuzz_driver.cpp) driven by a deterministic generator.

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <vector>

#include "app/igtl_receiver.h"

namespace {

using acus::app::IgtlIncoming;
using acus::app::IgtlReceiver;

[[noreturn]] void fail(const char* what) {
  __builtin_printf("igtl_fuzz: property violated: %s\n", what);
  std::abort();
}

struct Result {
  std::vector<IgtlIncoming> messages;
  bool ok = true;
  std::string error;
};

Result run(const uint8_t* data, size_t size, size_t step) {
  Result r;
  IgtlReceiver rx;
  for (size_t at = 0; at < size; at += step) {
    const size_t n = std::min(step, size - at);
    if (!rx.feed(data + at, n, &r.messages)) {
      r.ok = false;
      r.error = rx.error();
      const uint8_t more[1] = {0};
      const size_t before = r.messages.size();
      if (rx.feed(more, 1, &r.messages) || r.messages.size() != before) fail("feed() went on after an error");
      break;
    }
  }
  return r;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const Result whole = run(data, size, size == 0 ? 1 : size);
  const size_t step = size == 0 ? 1 : 1 + data[0] % 61;
  const Result pieces = run(data, size, step);
  if (whole.ok != pieces.ok || whole.error != pieces.error) fail("the error depends on the cuts");
  if (whole.messages.size() != pieces.messages.size()) fail("the messages depend on the cuts");
  for (size_t i = 0; i < whole.messages.size(); ++i) {
    const IgtlIncoming& a = whole.messages[i];
    const IgtlIncoming& b = pieces.messages[i];
    if (a.kind != b.kind || a.device != b.device || a.text != b.text || a.matrix != b.matrix) {
      fail("a message depends on the cuts");
    }
    if (a.device.size() > 20) fail("device name longer than 20");
    for (char c : a.device) {
      if (c < 0x20 || c > 0x7e) fail("non-printable device name accepted");
    }
    if (a.kind == IgtlIncoming::Kind::Transform) {
      if (!a.matrix.allFinite()) fail("non-finite TRANSFORM accepted");
      if (a.matrix.block<3, 1>(0, 3).norm() > IgtlReceiver::kMaxTranslationMm) {
        fail("TRANSFORM beyond the translation bound accepted");
      }
    }
  }
  return 0;
}
