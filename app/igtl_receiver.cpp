#include "app/igtl_receiver.h"

#include <igtlMessageHeader.h>
#include <igtlStatusMessage.h>
#include <igtlStringMessage.h>
#include <igtlTransformMessage.h>
#include <igtl_util.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>

namespace acus::app {

namespace {

constexpr size_t kTransformBody = 48;   // 12 big-endian floats (IGTL_TRANSFORM_SIZE)
constexpr size_t kStatusHeader = 30;    // code, subcode, error name (IGTL_STATUS_HEADER_SIZE)
constexpr size_t kStringHeader = 4;     // encoding, length
constexpr size_t kExtHeaderMin = 12;    // version 2: the extended header

uint64_t be(const uint8_t* p, int bytes) {
  uint64_t v = 0;
  for (int i = 0; i < bytes; ++i) v = (v << 8) | p[i];
  return v;
}

void put_be(uint8_t* p, int bytes, uint64_t v) {
  for (int i = bytes - 1; i >= 0; --i) {
    p[i] = static_cast<uint8_t>(v & 0xff);
    v >>= 8;
  }
}

// A fixed-size name field up to its first NUL; "" with `bad` set to the offending byte when a
// byte before it is not printable ASCII.
std::string name_field(const uint8_t* p, size_t size, int* bad) {
  std::string s;
  *bad = -1;
  for (size_t i = 0; i < size && p[i] != 0; ++i) {
    if (p[i] < 0x20 || p[i] > 0x7e) {
      *bad = p[i];
      return {};
    }
    s += static_cast<char>(p[i]);
  }
  return s;
}

std::string hex(int byte) {
  char b[8];
  std::snprintf(b, sizeof b, "0x%02x", byte & 0xff);
  return b;
}

// Text of at most `n` bytes, non-printable bytes replaced (for logs and the session).
std::string printable(const char* p, size_t n) {
  std::string s;
  for (size_t i = 0; i < n && p[i] != '\0'; ++i) {
    const unsigned char c = static_cast<unsigned char>(p[i]);
    s += (c >= 0x20 && c <= 0x7e) ? static_cast<char>(c) : '?';
  }
  return s;
}

struct TypeRule {
  const char* name;
  IgtlIncoming::Kind kind;
  uint64_t min_body, max_body;  // header version 1 [bytes]
};

constexpr TypeRule kTypes[] = {
    {"TRANSFORM", IgtlIncoming::Kind::Transform, kTransformBody, kTransformBody},
    {"GET_TRANS", IgtlIncoming::Kind::GetTransform, 0, 0},
    {"GET_IMAGE", IgtlIncoming::Kind::GetImage, 0, 0},
    {"GET_STATUS", IgtlIncoming::Kind::GetStatus, 0, 0},
    {"STATUS", IgtlIncoming::Kind::Status, kStatusHeader + 1, IgtlReceiver::kMaxTextBody},
    {"STRING", IgtlIncoming::Kind::String, kStringHeader, IgtlReceiver::kMaxTextBody},
};

const TypeRule* rule_of(const std::string& type) {
  for (const TypeRule& r : kTypes) {
    if (type == r.name) return &r;
  }
  return nullptr;
}

}  // namespace

bool IgtlReceiver::fail(const std::string& what) {
  error_ = what;
  return false;
}

std::string IgtlReceiver::describe_partial() const {
  if (!have_header_) {
    return "truncated header (" + std::to_string(buf_.size()) + " of " +
           std::to_string(kHeaderSize) + " bytes)";
  }
  return "truncated body of " + type_ + " '" + device_ + "' (" +
         std::to_string(buf_.size() - kHeaderSize) + " of " + std::to_string(body_size_) +
         " bytes)";
}

bool IgtlReceiver::check_header() {
  const uint8_t* h = buf_.data();
  const uint64_t version = be(h, 2);
  if (version != 1 && version != 2) {
    return fail("header version: " + std::to_string(version) + " (expected 1 or 2)");
  }
  version_ = static_cast<int>(version);
  int bad = -1;
  type_ = name_field(h + 2, 12, &bad);
  if (bad >= 0) return fail("header type: non-printable byte " + hex(bad));
  if (type_.empty()) return fail("header type: empty");
  device_ = name_field(h + 14, 20, &bad);
  if (bad >= 0) return fail("header device_name: non-printable byte " + hex(bad));
  const TypeRule* rule = rule_of(type_);
  if (rule == nullptr) return fail("header type: unknown message type '" + type_ + "'");
  body_size_ = be(h + 42, 8);
  const uint64_t lo = version_ == 1 ? rule->min_body : rule->min_body + kExtHeaderMin;
  const uint64_t hi = version_ == 1 ? rule->max_body : rule->max_body + kExtHeaderMin + kMaxQueryBody;
  if (body_size_ < lo || body_size_ > hi) {
    const std::string expected = lo == hi ? std::to_string(lo)
                                          : std::to_string(lo) + " to " + std::to_string(hi);
    return fail("header body_size: " + std::to_string(body_size_) + " bytes for " + type_ +
                " version " + std::to_string(version_) + " (expected " + expected + ")");
  }
  have_header_ = true;
  return true;
}

bool IgtlReceiver::finish_message(std::vector<IgtlIncoming>* out) {
  uint8_t* body = buf_.data() + kHeaderSize;
  const uint64_t crc = be(buf_.data() + 50, 8);
  if (crc64(body, body_size_, 0) != crc) return fail("CRC-64 of the " + type_ + " body does not match the header");
  if (version_ == 2) {
    // extended header, content, metadata header, metadata: keep the content and repack it as
    // a version 1 message, so one path unpacks both
    const uint64_t ext = be(body, 2), meta_header = be(body + 2, 2), meta = be(body + 4, 4);
    if (ext < kExtHeaderMin) {
      return fail("extended header ext_header_size: " + std::to_string(ext) + " (at least 12)");
    }
    if (ext + meta_header + meta > body_size_) {
      return fail("extended header: ext_header_size + metadata sizes (" +
                  std::to_string(ext + meta_header + meta) + ") exceed body_size " +
                  std::to_string(body_size_));
    }
    const uint64_t content = body_size_ - ext - meta_header - meta;
    const TypeRule* rule = rule_of(type_);
    if (content < rule->min_body || content > rule->max_body) {
      return fail(type_ + " content: " + std::to_string(content) + " bytes (expected " +
                  std::to_string(rule->min_body) + " to " + std::to_string(rule->max_body) + ")");
    }
    std::vector<uint8_t> v1(buf_.begin(), buf_.begin() + kHeaderSize);
    v1.insert(v1.end(), body + ext, body + ext + content);
    put_be(v1.data(), 2, 1);
    put_be(v1.data() + 42, 8, content);
    put_be(v1.data() + 50, 8, crc64(v1.data() + kHeaderSize, content, 0));
    buf_.swap(v1);
    body_size_ = content;
    body = buf_.data() + kHeaderSize;
  }

  // the library unpacks the header and the body and checks the CRC again
  igtl::MessageHeader::Pointer header = igtl::MessageHeader::New();
  header->InitPack();
  std::memcpy(header->GetPackPointer(), buf_.data(), kHeaderSize);
  header->Unpack();
  auto unpack = [&](igtl::MessageBase* msg) {
    msg->SetMessageHeader(header);
    msg->AllocatePack();
    std::memcpy(msg->GetPackBodyPointer(), body, body_size_);
    return (msg->Unpack(1) & igtl::MessageHeader::UNPACK_BODY) != 0;
  };
  IgtlIncoming in;
  in.kind = rule_of(type_)->kind;
  in.device = device_;
  switch (in.kind) {
    case IgtlIncoming::Kind::Transform: {
      igtl::TransformMessage::Pointer msg = igtl::TransformMessage::New();
      if (!unpack(msg.GetPointer())) return fail("TRANSFORM body: the library cannot unpack it");
      igtl::Matrix4x4 m;
      msg->GetMatrix(m);
      for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 4; ++c) {
          if (!std::isfinite(m[r][c])) {
            return fail("TRANSFORM '" + device_ + "' matrix[" + std::to_string(r) + "][" +
                        std::to_string(c) + "]: " + (std::isnan(m[r][c]) ? "NaN" : "infinite"));
          }
          in.matrix(r, c) = m[r][c];
        }
      }
      const double t = in.matrix.block<3, 1>(0, 3).norm();
      if (t > kMaxTranslationMm) {
        return fail("TRANSFORM '" + device_ + "' translation: " + std::to_string(t) +
                    " mm from the origin (at most " + std::to_string(kMaxTranslationMm) + ")");
      }
      break;
    }
    case IgtlIncoming::Kind::Status: {
      // the library reads the message string up to its NUL: it must have one
      if (body[body_size_ - 1] != 0) return fail("STATUS status_message: not NUL-terminated");
      igtl::StatusMessage::Pointer msg = igtl::StatusMessage::New();
      if (!unpack(msg.GetPointer())) return fail("STATUS body: the library cannot unpack it");
      in.text = printable(reinterpret_cast<const char*>(body) + kStatusHeader, body_size_ - kStatusHeader);
      break;
    }
    case IgtlIncoming::Kind::String: {
      // the library copies `length` bytes: they must be in the body
      const uint64_t length = be(body + 2, 2);
      if (length != body_size_ - kStringHeader) {
        return fail("STRING length: " + std::to_string(length) + " bytes, the body holds " +
                    std::to_string(body_size_ - kStringHeader));
      }
      igtl::StringMessage::Pointer msg = igtl::StringMessage::New();
      if (!unpack(msg.GetPointer())) return fail("STRING body: the library cannot unpack it");
      in.text = printable(reinterpret_cast<const char*>(body) + kStringHeader, length);
      break;
    }
    default:
      break;  // GET_*: header only
  }
  out->push_back(std::move(in));
  ++messages_;
  buf_.clear();
  have_header_ = false;
  return true;
}

bool IgtlReceiver::feed(const uint8_t* data, size_t n, std::vector<IgtlIncoming>* out) {
  if (!error_.empty()) return false;
  while (n > 0) {
    const size_t want = have_header_ ? kHeaderSize + body_size_ : kHeaderSize;
    const size_t take = std::min(n, want - buf_.size());
    buf_.insert(buf_.end(), data, data + take);
    data += take;
    n -= take;
    if (buf_.size() < want) break;
    if (!have_header_) {
      if (!check_header()) return false;
      if (body_size_ > 0) continue;
    }
    if (!finish_message(out)) return false;
  }
  return true;
}

}  // namespace acus::app
