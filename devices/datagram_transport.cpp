#include "devices/datagram_transport.h"

#include <algorithm>

namespace acus::devices {

bool MemoryTransport::send(std::span<const uint8_t> bytes) {
  out_->emplace_back(bytes.begin(), bytes.end());
  return true;
}

std::optional<size_t> MemoryTransport::receive(std::span<uint8_t> buffer) {
  if (in_->empty()) return std::nullopt;
  const std::vector<uint8_t>& d = in_->front();
  const size_t n = std::min(buffer.size(), d.size());
  std::copy_n(d.begin(), n, buffer.begin());
  const size_t full = d.size();
  in_->pop_front();
  return full;
}

std::pair<MemoryTransport, MemoryTransport> make_memory_pair() {
  auto a_to_b = std::make_shared<MemoryTransport::Queue>();
  auto b_to_a = std::make_shared<MemoryTransport::Queue>();
  return {MemoryTransport(b_to_a, a_to_b), MemoryTransport(a_to_b, b_to_a)};
}

ImpairedTransport::ImpairedTransport(DatagramTransport& inner, const LinkImpairment& impairment)
    : inner_(inner), imp_(impairment), rng_(impairment.seed) {}

bool ImpairedTransport::send(std::span<const uint8_t> bytes) {
  if (unit_(rng_) < imp_.loss) {
    ++dropped_;
    return true;  // lost on the wire: the sender cannot tell
  }
  const int copies = unit_(rng_) < imp_.duplicate ? 2 : 1;
  for (int c = 0; c < copies; ++c) {
    const double delay = imp_.latency + imp_.jitter * unit_(rng_);
    queue_.push_back({now_ + delay, std::vector<uint8_t>(bytes.begin(), bytes.end())});
  }
  advance(now_);  // zero delay goes out at once
  return true;
}

void ImpairedTransport::advance(double now) {
  now_ = now;
  // release due datagrams in the order of their release times (jitter reorders)
  std::stable_sort(queue_.begin(), queue_.end(),
                   [](const Delayed& a, const Delayed& b) { return a.release < b.release; });
  size_t n = 0;
  while (n < queue_.size() && queue_[n].release <= now_) {
    inner_.send(queue_[n].bytes);
    ++n;
  }
  queue_.erase(queue_.begin(), queue_.begin() + static_cast<std::ptrdiff_t>(n));
}

}  // namespace acus::devices
