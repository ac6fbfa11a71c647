#pragma once
// UDP datagram transport over real sockets (IPv4; loopback by default). A listening end
// binds HOST:PORT and replies to the sender of the last datagram its user accepted; a
// connecting end sends to HOST:PORT from an ephemeral port. Sockets are non-blocking: the
// 1 kHz loop never waits on the network.

#include <netinet/in.h>

#include <optional>
#include <string>

#include "devices/datagram_transport.h"

namespace acus::devices {

/// An IPv4 endpoint.
struct Endpoint {
  std::string host = "127.0.0.1";  // dotted quad (or "localhost")
  uint16_t port = 0;
  sockaddr_in address{};           // resolved address
  /// Returns "HOST:PORT".
  std::string str() const { return host + ":" + std::to_string(port); }
};

/// Parses "HOST:PORT" with HOST a dotted IPv4 address or "localhost" (no name lookup) and
/// PORT in 1–65535 (0 too when `allow_port_zero`, for an ephemeral listening port). On
/// failure returns nullopt and sets `error` to a message that says what was expected.
std::optional<Endpoint> parse_endpoint(const std::string& text, bool allow_port_zero,
                                       std::string* error);

/// A UDP socket as a DatagramTransport.
class UdpTransport : public DatagramTransport {
 public:
  /// Binds `local` and waits for a peer; nullopt and `error` set on failure.
  static std::optional<UdpTransport> listen(const Endpoint& local, std::string* error);
  /// Sends to `remote` from an ephemeral local port; nullopt and `error` set on failure.
  static std::optional<UdpTransport> connect(const Endpoint& remote, std::string* error);

  UdpTransport(UdpTransport&& other) noexcept;
  UdpTransport& operator=(UdpTransport&& other) noexcept;
  UdpTransport(const UdpTransport&) = delete;
  UdpTransport& operator=(const UdpTransport&) = delete;
  ~UdpTransport() override;

  /// Sends to the peer; false when there is none yet or the socket refused.
  bool send(std::span<const uint8_t> bytes) override;
  std::optional<size_t> receive(std::span<uint8_t> buffer) override;
  void accept_peer() override;
  /// The local port actually bound (useful with port 0).
  uint16_t local_port() const;
  /// True once a peer is known.
  bool has_peer() const { return has_peer_; }

 private:
  UdpTransport() = default;
  int fd_ = -1;
  bool listening_ = false;  // replies go to the last accepted sender
  bool has_peer_ = false;
  sockaddr_in peer_{};
  sockaddr_in last_source_{};  // sender of the last received datagram
};

}  // namespace acus::devices
