#pragma once
// app::IgtlServer: an OpenIGTLink server (issue 8 item 6) so that 3D Slicer's OpenIGTLinkIF
// module (a client connector to localhost:PORT) shows the live needle.
//
// Threads: the server has its own thread, which accepts clients, reads and checks what they
// send (app/igtl_receiver.h) and writes to them with non-blocking sockets. The simulation only
// publishes a frame (publish(): a copy under a short lock, never held during a step); the
// server thread packs the newest frame into messages at most `max_rate_hz` times a second and
// puts one copy in each client's queue. A queue is bounded: when a client does not read, its
// oldest frames are dropped (counted per client), so a slow client never blocks the
// simulation, the device thread or the other clients. Received TRANSFORMs are kept in an inbox
// that the simulation drains between steps (take_incoming()).
//
// Packing, unpacking and the CRC-64 are the OpenIGTLink library's (Debian libopenigtlink-dev
// 1.11). The listening socket is made here rather than with igtl::ServerSocket, which in 1.11
// always binds every interface: this one binds 127.0.0.1 unless told otherwise.
//
// Units: everything here is already at the protocol's edge (Slicer RAS, mm); the mapping from
// the simulation's world frame is in app/igtl_session.h.

#include <Eigen/Core>
#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "app/igtl_receiver.h"

namespace acus::app {

/// A named pose sent as TRANSFORM (RAS, mm).
struct IgtlTransform {
  std::string name;                                    // device name, e.g. "NeedleTip"
  Eigen::Matrix4d matrix = Eigen::Matrix4d::Identity();
};

/// A STRING message (events, warnings).
struct IgtlString {
  std::string name;  // device name, e.g. "Event"
  std::string text;
};

struct IgtlImage;

/// What the simulation publishes after a step.
struct IgtlFrame {
  double time = 0.0;                    // simulated time [s]
  std::vector<IgtlTransform> transforms;
  int status_code = 1;                  // igtl::StatusMessage code (1 OK, 2 unknown error, ...)
  std::string status_name;              // error name (at most 20 characters)
  std::string status_text;              // e.g. "t=1.234 s depth 12.3 mm"
  std::vector<IgtlString> strings;      // new since the last publication, sent once each
  std::shared_ptr<const IgtlImage> image;  // a new live image (the ultrasound slice) or null:
                                           // sent once, with the next frame packed, and
                                           // dropped with it by a client that does not read
};

/// A volume sent as IMAGE (int16 scalars, or uint8 ones when `gray` is set; x fastest).
struct IgtlImage {
  std::string name = "CT";
  Eigen::Vector3i dims = Eigen::Vector3i::Zero();
  Eigen::Vector3d spacing_mm = Eigen::Vector3d::Ones();
  Eigen::Matrix4d ijk_to_ras = Eigen::Matrix4d::Identity();  // Slicer's: columns axis x spacing,
                                                             // translation the centre of voxel
                                                             // (0,0,0) [mm]
  std::vector<int16_t> voxels;
  std::vector<uint8_t> gray;  // uint8 scalars instead of `voxels` when not empty (B-mode)
};

/// How the server runs.
struct IgtlServerOptions {
  std::string bind = "127.0.0.1";  // address to listen on (IPv4)
  int port = 18944;                // 0: an ephemeral port (port() says which)
  size_t queue_frames = 32;        // per client; the oldest is dropped beyond it
  double max_rate_hz = 50.0;       // frames sent per second at most; 0: every publication
  int max_clients = 16;            // more are refused
  int send_buffer_bytes = 0;       // SO_SNDBUF of each client socket; 0: the system's
  bool log_to_stderr = true;       // also print log lines to stderr ("acus: igtl: ...")
};

/// One client as the server sees it.
struct IgtlClientStats {
  std::string name;             // "127.0.0.1:54321"
  bool open = true;
  int64_t frames_sent = 0;      // frames fully written
  int64_t frames_dropped = 0;   // frames dropped from its queue (it did not read)
  int64_t messages_received = 0;
  std::string closed_because;   // why the server closed it ("" while open or when it left)
};

/// The server; start() it, publish() frames, destroy it to stop (joins its thread).
class IgtlServer {
 public:
  /// Listens and starts the thread; nullptr and `error` ("cannot bind 127.0.0.1:18944: ...")
  /// when it cannot.
  static std::unique_ptr<IgtlServer> start(const IgtlServerOptions& options, std::string* error);
  ~IgtlServer();
  IgtlServer(const IgtlServer&) = delete;
  IgtlServer& operator=(const IgtlServer&) = delete;

  /// The port listened on.
  int port() const { return port_; }
  const IgtlServerOptions& options() const { return options_; }
  /// Hands the newest frame to the server thread (a copy under a short lock). Any thread.
  void publish(const IgtlFrame& frame);
  /// Sends `image` once to every client, and again to new clients and on GET_IMAGE.
  void publish_image(std::shared_ptr<const IgtlImage> image);
  /// A TRANSFORM sent with every frame from now on (a registration result); one of the same
  /// name is replaced. Any thread.
  void set_fixed_transform(const IgtlTransform& transform);
  /// The checked TRANSFORMs received since the last call, oldest first (at most 256 kept).
  std::vector<IgtlIncoming> take_incoming();
  /// Every client seen so far (closed ones too, at most the 64 newest).
  std::vector<IgtlClientStats> clients() const;
  /// Frames the server thread has packed so far.
  int64_t frames_packed() const { return frames_packed_.load(); }
  /// Log lines (connections, closes with the reason) since the last call (the newest 1000).
  std::vector<std::string> take_log();

 private:
  IgtlServer() = default;
  struct Client;
  void loop();
  void log(const std::string& line);
  void wake();

  IgtlServerOptions options_;
  int port_ = 0;
  int listen_fd_ = -1;
  int wake_fd_ = -1;                     // eventfd: publish() wakes the server thread
  mutable std::mutex mutex_;             // guards the fields below it
  IgtlFrame latest_;
  int64_t latest_seq_ = 0;
  std::vector<IgtlString> pending_strings_;
  std::shared_ptr<const IgtlImage> image_;
  int64_t image_seq_ = 0;
  std::shared_ptr<const IgtlImage> live_image_;  // the newest frame's image (IgtlFrame::image)
  int64_t live_image_seq_ = 0;
  std::vector<IgtlTransform> fixed_;             // set_fixed_transform()
  std::vector<IgtlIncoming> inbox_;
  std::vector<IgtlClientStats> stats_;   // a copy of the clients' numbers, for clients()
  std::vector<std::string> log_;
  std::atomic<int64_t> frames_packed_{0};
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

}  // namespace acus::app
