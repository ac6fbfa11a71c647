#include "devices/udp_transport.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <cstring>

namespace acus::devices {

std::optional<Endpoint> parse_endpoint(const std::string& text, bool allow_port_zero,
                                       std::string* error) {
  auto fail = [&](const std::string& why) -> std::optional<Endpoint> {
    if (error) {
      *error = "bad address '" + text + "': " + why +
               " (expected HOST:PORT, HOST a dotted IPv4 address or localhost, PORT " +
               (allow_port_zero ? "0-65535" : "1-65535") + ", e.g. 127.0.0.1:47000)";
    }
    return std::nullopt;
  };
  const size_t colon = text.rfind(':');
  if (colon == std::string::npos) return fail("no ':' before the port");
  Endpoint e;
  e.host = text.substr(0, colon);
  const std::string port = text.substr(colon + 1);
  if (e.host.empty()) return fail("no host");
  if (port.empty()) return fail("no port");
  unsigned value = 0;
  const auto [end, ec] = std::from_chars(port.data(), port.data() + port.size(), value);
  if (ec != std::errc() || end != port.data() + port.size()) return fail("port is not a number");
  if (value > 65535 || (value == 0 && !allow_port_zero)) return fail("port out of range");
  e.port = static_cast<uint16_t>(value);
  const std::string ip = (e.host == "localhost") ? "127.0.0.1" : e.host;
  e.address.sin_family = AF_INET;
  e.address.sin_port = htons(e.port);
  if (inet_pton(AF_INET, ip.c_str(), &e.address.sin_addr) != 1) {
    return fail("host is not a dotted IPv4 address");
  }
  return e;
}

namespace {

int open_socket(std::string* error) {
  const int fd = ::socket(AF_INET, SOCK_DGRAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (fd < 0 && error) *error = std::string("socket: ") + std::strerror(errno);
  return fd;
}

}  // namespace

std::optional<UdpTransport> UdpTransport::listen(const Endpoint& local, std::string* error) {
  UdpTransport t;
  t.fd_ = open_socket(error);
  if (t.fd_ < 0) return std::nullopt;
  if (::bind(t.fd_, reinterpret_cast<const sockaddr*>(&local.address), sizeof(local.address)) != 0) {
    if (error) *error = "cannot listen on " + local.str() + ": " + std::strerror(errno);
    return std::nullopt;
  }
  t.listening_ = true;
  return t;
}

std::optional<UdpTransport> UdpTransport::connect(const Endpoint& remote, std::string* error) {
  UdpTransport t;
  t.fd_ = open_socket(error);
  if (t.fd_ < 0) return std::nullopt;
  sockaddr_in any{};
  any.sin_family = AF_INET;
  any.sin_addr.s_addr = htonl(remote.address.sin_addr.s_addr == htonl(INADDR_LOOPBACK)
                                  ? INADDR_LOOPBACK
                                  : INADDR_ANY);
  if (::bind(t.fd_, reinterpret_cast<const sockaddr*>(&any), sizeof(any)) != 0) {
    if (error) *error = std::string("bind: ") + std::strerror(errno);
    return std::nullopt;
  }
  t.peer_ = remote.address;
  t.has_peer_ = true;
  return t;
}

UdpTransport::UdpTransport(UdpTransport&& o) noexcept
    : fd_(o.fd_), listening_(o.listening_), has_peer_(o.has_peer_), peer_(o.peer_), last_source_(o.last_source_) {
  o.fd_ = -1;
}

UdpTransport& UdpTransport::operator=(UdpTransport&& o) noexcept {
  if (this != &o) {
    if (fd_ >= 0) ::close(fd_);
    fd_ = o.fd_;
    listening_ = o.listening_;
    has_peer_ = o.has_peer_;
    peer_ = o.peer_;
    last_source_ = o.last_source_;
    o.fd_ = -1;
  }
  return *this;
}

UdpTransport::~UdpTransport() {
  if (fd_ >= 0) ::close(fd_);
}

bool UdpTransport::send(std::span<const uint8_t> bytes) {
  if (!has_peer_ || fd_ < 0) return false;
  const ssize_t n = ::sendto(fd_, bytes.data(), bytes.size(), MSG_DONTWAIT,
                             reinterpret_cast<const sockaddr*>(&peer_), sizeof(peer_));
  return n == static_cast<ssize_t>(bytes.size());
}

std::optional<size_t> UdpTransport::receive(std::span<uint8_t> buffer) {
  if (fd_ < 0) return std::nullopt;
  sockaddr_in from{};
  socklen_t len = sizeof(from);
  // MSG_TRUNC: the return value is the datagram's real size even when the buffer is smaller
  const ssize_t n = ::recvfrom(fd_, buffer.data(), buffer.size(), MSG_DONTWAIT | MSG_TRUNC,
                               reinterpret_cast<sockaddr*>(&from), &len);
  if (n < 0) return std::nullopt;
  last_source_ = from;
  return static_cast<size_t>(n);
}

void UdpTransport::accept_peer() {
  if (!listening_) return;  // a connecting end keeps the peer it was given
  peer_ = last_source_;
  has_peer_ = true;
}

uint16_t UdpTransport::local_port() const {
  sockaddr_in a{};
  socklen_t len = sizeof(a);
  if (fd_ < 0 || ::getsockname(fd_, reinterpret_cast<sockaddr*>(&a), &len) != 0) return 0;
  return ntohs(a.sin_port);
}

}  // namespace acus::devices
