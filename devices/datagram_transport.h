#pragma once
// Datagram transports for the teleoperation link: the interface the link ends use, an
// in-memory pair for deterministic tests, and a decorator that injects latency, jitter, loss
// and duplication with a fixed seed. The UDP implementation is in udp_transport.h.

#include <cstddef>
#include <cstdint>
#include <deque>
#include <memory>
#include <optional>
#include <random>
#include <span>
#include <utility>
#include <vector>

namespace acus::devices {

/// An unreliable, unordered datagram channel to one peer.
class DatagramTransport {
 public:
  virtual ~DatagramTransport() = default;
  /// Sends one datagram; returns false when it could not be handed over.
  virtual bool send(std::span<const uint8_t> bytes) = 0;
  /// Receives one pending datagram into `buffer` without waiting; returns its full size (may be
  /// larger than the buffer: it was truncated) or nullopt when none is pending.
  virtual std::optional<size_t> receive(std::span<uint8_t> buffer) = 0;
  /// Tells the transport that the last received datagram was valid, so replies go to its
  /// sender (a listening UDP end learns its peer this way; garbage never redirects it).
  virtual void accept_peer() {}
  /// Advances the transport's clock to `now` [s] (delayed datagrams are released). The link
  /// ends call it once per cycle before sending or receiving.
  virtual void advance(double /*now*/) {}
};

/// One end of an in-memory pair (same thread only).
class MemoryTransport : public DatagramTransport {
 public:
  using Queue = std::deque<std::vector<uint8_t>>;
  MemoryTransport(std::shared_ptr<Queue> in, std::shared_ptr<Queue> out)
      : in_(std::move(in)), out_(std::move(out)) {}
  bool send(std::span<const uint8_t> bytes) override;
  std::optional<size_t> receive(std::span<uint8_t> buffer) override;
  /// Puts raw bytes into this end's inbox, as if the peer had sent them (tests).
  void inject(std::span<const uint8_t> bytes) { in_->emplace_back(bytes.begin(), bytes.end()); }

 private:
  std::shared_ptr<Queue> in_, out_;  // shared with the other end: a pair is one object in two
};

/// Returns two connected in-memory ends.
std::pair<MemoryTransport, MemoryTransport> make_memory_pair();

/// Link impairments (all deterministic for a given seed).
struct LinkImpairment {
  double latency = 0.0;       // constant one-way delay [s]
  double jitter = 0.0;        // extra delay drawn uniformly in [0, jitter] [s] (may reorder)
  double loss = 0.0;          // probability that a datagram is lost
  double duplicate = 0.0;     // probability that a datagram is delivered twice
  uint64_t seed = 1;
};

/// Wraps a transport and delays, drops or duplicates what is sent through it.
class ImpairedTransport : public DatagramTransport {
 public:
  ImpairedTransport(DatagramTransport& inner, const LinkImpairment& impairment);
  bool send(std::span<const uint8_t> bytes) override;
  std::optional<size_t> receive(std::span<uint8_t> buffer) override { return inner_.receive(buffer); }
  void accept_peer() override { inner_.accept_peer(); }
  void advance(double now) override;
  /// Datagrams lost on purpose so far.
  uint64_t dropped() const { return dropped_; }

 private:
  struct Delayed {
    double release = 0.0;
    std::vector<uint8_t> bytes;
  };
  DatagramTransport& inner_;
  LinkImpairment imp_;
  std::mt19937_64 rng_;
  std::uniform_real_distribution<double> unit_{0.0, 1.0};
  double now_ = 0.0;
  std::vector<Delayed> queue_;
  uint64_t dropped_ = 0;
};

}  // namespace acus::devices
