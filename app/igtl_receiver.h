#pragma once
// app::IgtlReceiver: the receive path of the OpenIGTLink server (issue 8 item 6), one per
// client. It cuts the client's byte stream into messages and checks each one before anything
// acts on it: the network is hostile. Header fields are validated from the raw bytes (version,
// type, device name, body size against a per-type bound), then the body is unpacked and its
// CRC-64 checked with the OpenIGTLink library's message classes (protocol header version 1;
// version 2 bodies, which carry an extended header and metadata, are checked with the
// library's crc64 and their content unpacked with its byte-order helpers). Any defect makes
// feed() return false with error() naming the field; the server then closes that client.
//
// No sockets and no session here: the fuzz target (tests/fuzz/igtl_fuzz.cpp) drives exactly
// this code.

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace acus::app {

/// A checked message from a client.
struct IgtlIncoming {
  enum class Kind {
    Transform,     // TRANSFORM: a pose (Slicer RAS, mm), e.g. "Target"
    GetTransform,  // GET_TRANS: send the transforms now
    GetImage,      // GET_IMAGE: send the CT volume
    GetStatus,     // GET_STATUS: send the status now
    Status,        // STATUS from the client (accepted, not acted on)
    String,        // STRING from the client (accepted, not acted on)
  };
  Kind kind = Kind::Transform;
  std::string device;                                     // header device name (printable)
  Eigen::Matrix4d matrix = Eigen::Matrix4d::Identity();   // TRANSFORM: as sent [mm]
  std::string text;                                       // STRING / STATUS text
};

/// Incremental parser of one client's stream.
class IgtlReceiver {
 public:
  static constexpr size_t kHeaderSize = 58;          // the protocol's fixed header
  static constexpr uint64_t kMaxTextBody = 65536;    // STRING, STATUS bodies [bytes]
  static constexpr uint64_t kMaxQueryBody = 4096;    // GET_* (header only; v2: metadata)
  static constexpr double kMaxTranslationMm = 1e4;   // |translation| of a TRANSFORM [mm]

  /// Consumes `n` bytes; appends each complete checked message to `out`. False when the
  /// stream is malformed: error() says which field and why; feed() must not be called again.
  bool feed(const uint8_t* data, size_t n, std::vector<IgtlIncoming>* out);
  /// What was wrong, e.g. "header body_size: 4294967296 bytes for TRANSFORM (expected 48)".
  const std::string& error() const { return error_; }
  /// True when part of a message has been received (at end of stream: a truncated message);
  /// describe_partial() says how much.
  bool mid_message() const { return !buf_.empty(); }
  std::string describe_partial() const;
  /// Messages accepted so far.
  int64_t messages() const { return messages_; }

 private:
  bool fail(const std::string& what);
  bool check_header();
  bool finish_message(std::vector<IgtlIncoming>* out);

  std::vector<uint8_t> buf_;   // the current message so far (header, then body)
  uint64_t body_size_ = 0;     // of the current message, once its header is checked
  bool have_header_ = false;
  int version_ = 1;
  std::string type_, device_;
  std::string error_;
  int64_t messages_ = 0;
};

}  // namespace acus::app
