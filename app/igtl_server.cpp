#include "app/igtl_server.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <igtlImageMessage.h>
#include <igtlStatusMessage.h>
#include <igtlStringMessage.h>
#include <igtlTimeStamp.h>
#include <igtlTransformMessage.h>
#include <igtl_util.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <deque>
#include <iostream>

namespace acus::app {

namespace {

using Bytes = std::vector<uint8_t>;
using Clock = std::chrono::steady_clock;

constexpr size_t kMaxInbox = 256;          // received TRANSFORMs kept for the simulation
constexpr size_t kMaxPendingOther = 4096;  // strings and images queued for one client
constexpr size_t kMaxStats = 64;           // clients remembered
constexpr size_t kMaxLog = 1000;
constexpr size_t kReadChunk = 65536;
constexpr size_t kMaxReadPerWake = 1 << 20;  // bytes read from one client per wake-up

std::string device_name(const std::string& name) { return name.substr(0, 20); }

void append(Bytes* out, igtl::MessageBase* msg, igtl::TimeStamp::Pointer& ts) {
  msg->SetTimeStamp(ts);
  msg->Pack();
  const auto* p = static_cast<const uint8_t*>(msg->GetPackPointer());
  out->insert(out->end(), p, p + msg->GetPackSize());
}

void append_transform(Bytes* out, const IgtlTransform& t, igtl::TimeStamp::Pointer& ts) {
  igtl::TransformMessage::Pointer msg = igtl::TransformMessage::New();
  msg->SetDeviceName(device_name(t.name).c_str());
  igtl::Matrix4x4 m;
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) m[r][c] = static_cast<float>(t.matrix(r, c));
  }
  msg->SetMatrix(m);
  append(out, msg.GetPointer(), ts);
}

void append_string(Bytes* out, const IgtlString& s, igtl::TimeStamp::Pointer& ts) {
  igtl::StringMessage::Pointer msg = igtl::StringMessage::New();
  msg->SetDeviceName(device_name(s.name).c_str());
  msg->SetString(s.text.substr(0, 65000).c_str());
  append(out, msg.GetPointer(), ts);
}

void append_status(Bytes* out, int code, const std::string& name, const std::string& text,
                   igtl::TimeStamp::Pointer& ts) {
  igtl::StatusMessage::Pointer msg = igtl::StatusMessage::New();
  msg->SetDeviceName("Acus");
  msg->SetCode(code);
  msg->SetSubCode(0);
  msg->SetErrorName(name.substr(0, 19).c_str());
  msg->SetStatusString(text.substr(0, 65000).c_str());
  append(out, msg.GetPointer(), ts);
}

// IMAGE: OpenIGTLink places the matrix's translation at the centre of the volume and gives
// unit normals; Slicer's IJK-to-RAS has the spacing in its columns and voxel (0,0,0) as origin.
void append_image(Bytes* out, const IgtlImage& im, igtl::TimeStamp::Pointer& ts) {
  igtl::ImageMessage::Pointer msg = igtl::ImageMessage::New();
  msg->SetDeviceName(device_name(im.name).c_str());
  msg->SetDimensions(im.dims.x(), im.dims.y(), im.dims.z());
  msg->SetSpacing(static_cast<float>(im.spacing_mm.x()), static_cast<float>(im.spacing_mm.y()),
                  static_cast<float>(im.spacing_mm.z()));
  const bool u8 = !im.gray.empty();
  msg->SetScalarType(u8 ? igtl::ImageMessage::TYPE_UINT8 : igtl::ImageMessage::TYPE_INT16);
  msg->SetEndian(igtl_is_little_endian() ? igtl::ImageMessage::ENDIAN_LITTLE
                                         : igtl::ImageMessage::ENDIAN_BIG);
  msg->SetCoordinateSystem(igtl::ImageMessage::COORDINATE_RAS);
  msg->SetSubVolume(im.dims.x(), im.dims.y(), im.dims.z(), 0, 0, 0);
  msg->AllocateScalars();
  const size_t n = static_cast<size_t>(im.dims.x()) * im.dims.y() * im.dims.z();
  const size_t have = u8 ? im.gray.size() : im.voxels.size();
  if (have != n) return;  // an inconsistent image is not sent (the makers size it)
  if (u8) {
    std::memcpy(msg->GetScalarPointer(), im.gray.data(), n);
  } else {
    std::memcpy(msg->GetScalarPointer(), im.voxels.data(), n * sizeof(int16_t));
  }
  Eigen::Vector3d centre = im.ijk_to_ras.block<3, 1>(0, 3);
  igtl::Matrix4x4 m;
  igtl::IdentityMatrix(m);
  for (int c = 0; c < 3; ++c) {
    const Eigen::Vector3d axis = im.ijk_to_ras.block<3, 1>(0, c);  // spacing long
    centre += 0.5 * (im.dims[c] - 1) * axis;
    const Eigen::Vector3d unit = axis.normalized();
    for (int r = 0; r < 3; ++r) m[r][c] = static_cast<float>(unit[r]);
  }
  for (int r = 0; r < 3; ++r) m[r][3] = static_cast<float>(centre[r]);
  msg->SetMatrix(m);
  append(out, msg.GetPointer(), ts);
}

std::string errno_text() { return std::strerror(errno); }

}  // namespace

struct IgtlServer::Client {
  int fd = -1;
  IgtlClientStats stats;
  IgtlReceiver receiver;
  struct Out {
    std::shared_ptr<const Bytes> bytes;
    size_t offset = 0;
    bool frame = false;  // a frame (droppable); else a string or an image
  };
  std::deque<Out> queue;
  size_t frames_queued = 0;
  size_t others_queued = 0;
};

std::unique_ptr<IgtlServer> IgtlServer::start(const IgtlServerOptions& options,
                                              std::string* error) {
  auto fail = [&](const std::string& what) -> std::unique_ptr<IgtlServer> {
    if (error) *error = what;
    return nullptr;
  };
  if (options.port < 0 || options.port > 65535) {
    return fail("--igtl port must be in 0..65535, got " + std::to_string(options.port));
  }
  in_addr addr{};
  if (inet_pton(AF_INET, options.bind.c_str(), &addr) != 1) {
    return fail("--igtl-bind: '" + options.bind + "' is not an IPv4 address");
  }
  std::unique_ptr<IgtlServer> s(new IgtlServer());
  s->options_ = options;
  s->listen_fd_ = ::socket(AF_INET, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (s->listen_fd_ < 0) return fail("igtl: socket: " + errno_text());
  const int one = 1;
  ::setsockopt(s->listen_fd_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  sockaddr_in sa{};
  sa.sin_family = AF_INET;
  sa.sin_addr = addr;
  sa.sin_port = htons(static_cast<uint16_t>(options.port));
  const std::string where = options.bind + ":" + std::to_string(options.port);
  if (::bind(s->listen_fd_, reinterpret_cast<sockaddr*>(&sa), sizeof sa) != 0) {
    return fail("igtl: cannot bind " + where + ": " + errno_text());
  }
  if (::listen(s->listen_fd_, 8) != 0) return fail("igtl: cannot listen on " + where + ": " + errno_text());
  socklen_t len = sizeof sa;
  ::getsockname(s->listen_fd_, reinterpret_cast<sockaddr*>(&sa), &len);
  s->port_ = ntohs(sa.sin_port);
  s->wake_fd_ = ::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
  if (s->wake_fd_ < 0) return fail("igtl: eventfd: " + errno_text());
  s->log("listening on " + options.bind + ":" + std::to_string(s->port_));
  IgtlServer* raw = s.get();
  s->thread_ = std::thread([raw] { raw->loop(); });
  return s;
}

IgtlServer::~IgtlServer() {
  stop_ = true;
  if (wake_fd_ >= 0) wake();
  if (thread_.joinable()) thread_.join();
  if (listen_fd_ >= 0) ::close(listen_fd_);
  if (wake_fd_ >= 0) ::close(wake_fd_);
}

void IgtlServer::wake() {
  const uint64_t one = 1;
  [[maybe_unused]] const ssize_t n = ::write(wake_fd_, &one, sizeof one);  // full: already woken
}

void IgtlServer::log(const std::string& line) {
  if (options_.log_to_stderr) std::cerr << "acus: igtl: " + line + "\n";
  std::lock_guard<std::mutex> lock(mutex_);
  if (log_.size() < kMaxLog) log_.push_back(line);
}

void IgtlServer::publish(const IgtlFrame& frame) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    latest_.time = frame.time;
    latest_.transforms = frame.transforms;
    latest_.status_code = frame.status_code;
    latest_.status_name = frame.status_name;
    latest_.status_text = frame.status_text;
    if (pending_strings_.size() < kMaxPendingOther) {
      pending_strings_.insert(pending_strings_.end(), frame.strings.begin(), frame.strings.end());
    }
    if (frame.image) {
      live_image_ = frame.image;
      ++live_image_seq_;
    }
    ++latest_seq_;
  }
  wake();
}

void IgtlServer::set_fixed_transform(const IgtlTransform& transform) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = std::find_if(fixed_.begin(), fixed_.end(),
                           [&](const IgtlTransform& t) { return t.name == transform.name; });
    if (it != fixed_.end()) {
      *it = transform;
    } else {
      fixed_.push_back(transform);
    }
    ++latest_seq_;  // sent with the next frame even when the simulation is paused
  }
  wake();
}

void IgtlServer::publish_image(std::shared_ptr<const IgtlImage> image) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    image_ = std::move(image);
    ++image_seq_;
  }
  wake();
}

std::vector<IgtlIncoming> IgtlServer::take_incoming() {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<IgtlIncoming> out;
  out.swap(inbox_);
  return out;
}

std::vector<IgtlClientStats> IgtlServer::clients() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stats_;
}

std::vector<std::string> IgtlServer::take_log() {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<std::string> out;
  out.swap(log_);
  return out;
}

void IgtlServer::loop() {
  std::vector<std::unique_ptr<Client>> clients;
  std::vector<IgtlClientStats> closed;  // clients gone, newest last
  std::shared_ptr<const Bytes> last_frame, image_bytes, live_image_bytes;
  int64_t packed_seq = 0, packed_image_seq = 0, packed_live_seq = 0;
  auto last_pack = Clock::now() - std::chrono::hours(1);
  const auto min_gap = std::chrono::duration<double>(
      options_.max_rate_hz > 0.0 ? 1.0 / options_.max_rate_hz : 0.0);
  igtl::TimeStamp::Pointer ts = igtl::TimeStamp::New();

  auto enqueue = [&](Client& c, std::shared_ptr<const Bytes> bytes, bool frame) {
    if (!bytes || bytes->empty()) return;
    if (frame) {
      if (c.frames_queued >= options_.queue_frames) {
        // drop the oldest frame not being written (the head may be half sent)
        for (auto it = c.queue.begin(); it != c.queue.end(); ++it) {
          if (it->frame && it->offset == 0) {
            c.queue.erase(it);
            --c.frames_queued;
            ++c.stats.frames_dropped;
            break;
          }
        }
      }
      ++c.frames_queued;
    } else {
      ++c.others_queued;
    }
    c.queue.push_back({std::move(bytes), 0, frame});
  };
  auto close_client = [&](Client& c, const std::string& reason, bool malformed) {
    if (c.fd < 0) return;
    ::close(c.fd);
    c.fd = -1;
    c.stats.open = false;
    if (malformed) c.stats.closed_because = reason;
    log("client " + c.stats.name + (malformed ? " closed: " : " left: ") + reason);
  };
  auto handle = [&](Client& c, const IgtlIncoming& in) {
    ++c.stats.messages_received;
    switch (in.kind) {
      case IgtlIncoming::Kind::Transform: {
        std::lock_guard<std::mutex> lock(mutex_);
        if (inbox_.size() >= kMaxInbox) inbox_.erase(inbox_.begin());
        inbox_.push_back(in);
        break;
      }
      case IgtlIncoming::Kind::GetTransform:
      case IgtlIncoming::Kind::GetStatus:
        enqueue(c, last_frame, false);
        break;
      case IgtlIncoming::Kind::GetImage:
        if (in.device == "Ultrasound" && live_image_bytes) {
          enqueue(c, live_image_bytes, false);
        } else if (image_bytes) {
          enqueue(c, image_bytes, false);
        } else {
          auto b = std::make_shared<Bytes>();
          append_status(b.get(), igtl::StatusMessage::STATUS_NOT_FOUND, "no image",
                        "no CT volume has been scanned", ts);
          enqueue(c, b, false);
        }
        break;
      default:
        break;  // STATUS and STRING from a client: accepted, not acted on
    }
  };

  while (!stop_) {
    // pollfds: wake-up, listener, clients
    std::vector<pollfd> fds;
    fds.push_back({wake_fd_, POLLIN, 0});
    fds.push_back({listen_fd_, POLLIN, 0});
    for (const auto& c : clients) {
      fds.push_back({c->fd, static_cast<short>(POLLIN | (c->queue.empty() ? 0 : POLLOUT)), 0});
    }
    int timeout_ms = 200;
    int64_t seq = 0, iseq = 0;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      seq = latest_seq_;
      iseq = image_seq_;
    }
    const auto now = Clock::now();
    bool frame_due = false;
    if (seq != packed_seq) {
      const auto wait = last_pack + min_gap - now;
      if (wait <= Clock::duration::zero()) {
        frame_due = true;
        timeout_ms = 0;
      } else {
        timeout_ms = std::max(1, static_cast<int>(
            std::chrono::duration_cast<std::chrono::milliseconds>(wait).count()));
      }
    }
    if (iseq != packed_image_seq) timeout_ms = 0;
    ::poll(fds.data(), fds.size(), timeout_ms);
    if (stop_) break;
    if (fds[0].revents & POLLIN) {
      uint64_t v;
      [[maybe_unused]] const ssize_t n = ::read(wake_fd_, &v, sizeof v);
    }

    // the image, once per publication
    if (iseq != packed_image_seq) {
      std::shared_ptr<const IgtlImage> image;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        image = image_;
        packed_image_seq = iseq = image_seq_;
      }
      image_bytes.reset();
      if (image) {
        auto b = std::make_shared<Bytes>();
        append_image(b.get(), *image, ts);
        image_bytes = b;
        for (auto& c : clients) enqueue(*c, image_bytes, false);
      }
    }
    // the newest frame, at most max_rate_hz times a second
    if (frame_due || (seq != packed_seq && Clock::now() - last_pack >= min_gap)) {
      IgtlFrame frame;
      std::vector<IgtlString> strings;
      std::shared_ptr<const IgtlImage> live;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        frame.time = latest_.time;
        frame.transforms = latest_.transforms;
        frame.transforms.insert(frame.transforms.end(), fixed_.begin(), fixed_.end());
        if (live_image_seq_ != packed_live_seq) {
          live = live_image_;
          packed_live_seq = live_image_seq_;
        }
        frame.status_code = latest_.status_code;
        frame.status_name = latest_.status_name;
        frame.status_text = latest_.status_text;
        strings.swap(pending_strings_);
        packed_seq = latest_seq_;
      }
      ts->GetTime();
      auto b = std::make_shared<Bytes>();
      for (const IgtlTransform& t : frame.transforms) append_transform(b.get(), t, ts);
      append_status(b.get(), frame.status_code, frame.status_name, frame.status_text, ts);
      last_frame = b;
      // a new live image goes out with this frame only (droppable with it)
      std::shared_ptr<const Bytes> with_image = last_frame;
      if (live) {
        auto ib = std::make_shared<Bytes>();
        append_image(ib.get(), *live, ts);
        live_image_bytes = ib;
        auto both = std::make_shared<Bytes>(*ib);
        both->insert(both->end(), b->begin(), b->end());
        with_image = both;
      }
      last_pack = Clock::now();
      ++frames_packed_;
      std::shared_ptr<Bytes> text;
      if (!strings.empty()) {
        text = std::make_shared<Bytes>();
        for (const IgtlString& s : strings) append_string(text.get(), s, ts);
      }
      for (auto& c : clients) {
        if (text) enqueue(*c, text, false);  // events are not dropped with frames
        enqueue(*c, with_image, true);
      }
    }

    // new clients
    if (fds[1].revents & POLLIN) {
      for (;;) {
        sockaddr_in peer{};
        socklen_t len = sizeof peer;
        const int fd = ::accept4(listen_fd_, reinterpret_cast<sockaddr*>(&peer), &len,
                                 SOCK_NONBLOCK | SOCK_CLOEXEC);
        if (fd < 0) break;
        char ip[INET_ADDRSTRLEN] = "?";
        ::inet_ntop(AF_INET, &peer.sin_addr, ip, sizeof ip);
        const std::string name = std::string(ip) + ":" + std::to_string(ntohs(peer.sin_port));
        if (static_cast<int>(clients.size()) >= options_.max_clients) {
          ::close(fd);
          log("client " + name + " refused: already " + std::to_string(clients.size()) + " clients");
          continue;
        }
        const int one = 1;
        ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
        if (options_.send_buffer_bytes > 0) {
          ::setsockopt(fd, SOL_SOCKET, SO_SNDBUF, &options_.send_buffer_bytes,
                       sizeof options_.send_buffer_bytes);
        }
        auto c = std::make_unique<Client>();
        c->fd = fd;
        c->stats.name = name;
        log("client " + name + " connected");
        enqueue(*c, image_bytes, false);
        enqueue(*c, last_frame, true);
        clients.push_back(std::move(c));
      }
    }

    // reads (checked by each client's receiver), then writes
    for (size_t i = 0; i < clients.size(); ++i) {
      Client& c = *clients[i];
      const short rev = 2 + i < fds.size() && fds[2 + i].fd == c.fd ? fds[2 + i].revents : 0;
      if (rev & (POLLIN | POLLHUP | POLLERR)) {
        uint8_t buf[kReadChunk];
        size_t total = 0;
        while (c.fd >= 0 && total < kMaxReadPerWake) {
          const ssize_t n = ::recv(c.fd, buf, sizeof buf, MSG_DONTWAIT);
          if (n > 0) {
            total += static_cast<size_t>(n);
            std::vector<IgtlIncoming> msgs;
            const bool ok = c.receiver.feed(buf, static_cast<size_t>(n), &msgs);
            for (const IgtlIncoming& in : msgs) handle(c, in);
            if (!ok) close_client(c, c.receiver.error(), true);
            continue;
          }
          if (n == 0) {
            if (c.receiver.mid_message()) {
              close_client(c, c.receiver.describe_partial(), true);
            } else {
              close_client(c, "disconnected", false);
            }
          } else if (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR) {
            close_client(c, "recv: " + errno_text(), false);
          }
          break;
        }
      }
      while (c.fd >= 0 && !c.queue.empty()) {
        Client::Out& o = c.queue.front();
        const ssize_t n = ::send(c.fd, o.bytes->data() + o.offset, o.bytes->size() - o.offset,
                                 MSG_DONTWAIT | MSG_NOSIGNAL);
        if (n < 0) {
          if (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR) {
            close_client(c, "send: " + errno_text(), false);
          }
          break;
        }
        o.offset += static_cast<size_t>(n);
        if (o.offset < o.bytes->size()) break;  // the socket is full
        if (o.frame) {
          ++c.stats.frames_sent;
          --c.frames_queued;
        } else {
          --c.others_queued;
        }
        c.queue.pop_front();
      }
      if (c.fd >= 0 && c.others_queued > kMaxPendingOther) {
        close_client(c, "not reading: " + std::to_string(c.others_queued) + " messages pending", true);
      }
    }
    for (size_t i = 0; i < clients.size();) {
      if (clients[i]->fd < 0) {
        closed.push_back(clients[i]->stats);
        clients.erase(clients.begin() + static_cast<std::ptrdiff_t>(i));
      } else {
        ++i;
      }
    }
    if (closed.size() > kMaxStats) closed.erase(closed.begin(), closed.end() - kMaxStats);
    std::vector<IgtlClientStats> stats = closed;
    for (const auto& c : clients) stats.push_back(c->stats);
    std::lock_guard<std::mutex> lock(mutex_);
    stats_.swap(stats);
  }
  for (auto& c : clients) {
    if (c->fd >= 0) ::close(c->fd);
  }
}

}  // namespace acus::app
