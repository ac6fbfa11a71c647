#include "app/recording.h"

#include <bit>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <iterator>

#include "devices/crc32.h"

namespace acus::app {

namespace {

constexpr char kMagic[8] = {'A', 'C', 'R', 'E', 'C', 'O', 'R', 'D'};
constexpr size_t kPreambleSize = 16;
constexpr size_t kFrameSize = 12;                     // 8 bytes before the payload, 4 after
constexpr uint32_t kMaxPayload = 64u * 1024u * 1024u;  // larger is a damaged size field
constexpr size_t kMaxJoints = 16;

// -------------------------------------------------------------------------------------------
// [SECTION] little-endian field writer and reader

struct Out {
  std::vector<uint8_t> b;
  void u8(uint8_t v) { b.push_back(v); }
  void u16(uint16_t v) {
    for (int i = 0; i < 2; ++i) b.push_back(static_cast<uint8_t>(v >> (8 * i)));
  }
  void u32(uint32_t v) {
    for (int i = 0; i < 4; ++i) b.push_back(static_cast<uint8_t>(v >> (8 * i)));
  }
  void u64(uint64_t v) {
    for (int i = 0; i < 8; ++i) b.push_back(static_cast<uint8_t>(v >> (8 * i)));
  }
  void i32(int32_t v) { u32(static_cast<uint32_t>(v)); }
  void i64(int64_t v) { u64(static_cast<uint64_t>(v)); }
  void f64(double v) { u64(std::bit_cast<uint64_t>(v)); }
  void vec(const Eigen::Vector3d& v) {
    for (int i = 0; i < 3; ++i) f64(v[i]);
  }
  void pose(const Pose& p) {
    vec(p.translation());
    const Eigen::Quaterniond q(p.linear());
    f64(q.w());
    f64(q.x());
    f64(q.y());
    f64(q.z());
  }
  void str(const std::string& s) {
    u32(static_cast<uint32_t>(s.size()));
    b.insert(b.end(), s.begin(), s.end());
  }
};

// Reads a payload; the first problem (too short, a non-finite number, a bad value) is kept
// with the field's name, and every later read returns zeros.
struct In {
  std::span<const uint8_t> b;
  size_t at = 0;
  std::string error;

  bool ok() const { return error.empty(); }
  bool need(size_t n, const char* field) {
    if (!ok()) return false;
    if (b.size() - at < n) {
      error = "payload too short at field '" + std::string(field) + "' (" +
              std::to_string(b.size()) + " bytes)";
      return false;
    }
    return true;
  }
  uint64_t bits(size_t n, const char* field) {
    if (!need(n, field)) return 0;
    uint64_t v = 0;
    for (size_t i = 0; i < n; ++i) v |= static_cast<uint64_t>(b[at + i]) << (8 * i);
    at += n;
    return v;
  }
  uint8_t u8(const char* f) { return static_cast<uint8_t>(bits(1, f)); }
  uint16_t u16(const char* f) { return static_cast<uint16_t>(bits(2, f)); }
  uint32_t u32(const char* f) { return static_cast<uint32_t>(bits(4, f)); }
  int32_t i32(const char* f) { return static_cast<int32_t>(u32(f)); }
  int64_t i64(const char* f) { return static_cast<int64_t>(bits(8, f)); }
  double f64(const char* f) {
    const double v = std::bit_cast<double>(bits(8, f));
    if (ok() && !std::isfinite(v)) error = "field '" + std::string(f) + "' is not finite";
    return ok() ? v : 0.0;
  }
  Eigen::Vector3d vec(const char* f) {
    Eigen::Vector3d v;
    for (int i = 0; i < 3; ++i) v[i] = f64(f);
    return v;
  }
  Pose pose(const char* f) {
    Pose p = Pose::Identity();
    const Eigen::Vector3d t = vec(f);
    const double w = f64(f), x = f64(f), y = f64(f), z = f64(f);
    Eigen::Quaterniond q(w, x, y, z);
    if (ok() && std::abs(q.norm() - 1.0) > 1e-6) {
      error = "field '" + std::string(f) + "' has a non-unit quaternion (norm " +
              std::to_string(q.norm()) + ")";
    }
    if (!ok()) return p;
    p.linear() = q.toRotationMatrix();
    p.translation() = t;
    return p;
  }
  bool flag(const char* f) {
    const uint8_t v = u8(f);
    if (ok() && v > 1) error = "field '" + std::string(f) + "' must be 0 or 1, got " + std::to_string(v);
    return v == 1;
  }
  std::string str(const char* f) {
    const uint32_t n = u32(f);
    if (!need(n, f)) return {};
    std::string s(reinterpret_cast<const char*>(b.data() + at), n);
    at += n;
    return s;
  }
  void end(const char* what) {
    if (ok() && at != b.size()) {
      error = std::string(what) + " payload has " + std::to_string(b.size()) +
              " bytes, expected " + std::to_string(at);
    }
  }
};

const char* type_name(uint8_t t) {
  switch (static_cast<RecordType>(t)) {
    case RecordType::kHeader: return "header";
    case RecordType::kTick: return "tick";
    case RecordType::kStep: return "step";
    case RecordType::kEvent: return "event";
    case RecordType::kEnd: return "end";
  }
  return "unknown";
}

// -------------------------------------------------------------------------------------------
// [SECTION] payloads

void put_tick(Out& o, const TickRecord& r) {
  o.i64(r.tick);
  o.f64(r.time);
  o.pose(r.master.pose);
  o.f64(r.master.grasp);
  o.u8(static_cast<uint8_t>((r.master.buttons.pedal ? 1 : 0) | (r.master.buttons.estop ? 2 : 0) |
                            (r.master.buttons.reinit ? 4 : 0)));
  o.vec(r.master_force);
  o.u8(r.safety_state);
  o.u16(r.flags);
  o.pose(r.tool);
  o.vec(r.environment_force);
  o.u8(r.has_ft ? 1 : 0);
  for (int i = 0; i < 6; ++i) o.f64(r.ft[i]);
  o.u8(static_cast<uint8_t>(r.joints.size()));
  for (double q : r.joints) o.f64(q);
}

TickRecord get_tick(In& in) {
  TickRecord r;
  r.tick = in.i64("tick");
  r.time = in.f64("time");
  r.master.time = r.time;
  r.master.pose = in.pose("master.pose");
  r.master.grasp = in.f64("master.grasp");
  const uint8_t buttons = in.u8("master.buttons");
  if (in.ok() && buttons > 7) in.error = "field 'master.buttons' has unknown bits: " + std::to_string(buttons);
  r.master.buttons.pedal = buttons & 1;
  r.master.buttons.estop = buttons & 2;
  r.master.buttons.reinit = buttons & 4;
  r.master_force = in.vec("master_force");
  r.safety_state = in.u8("safety_state");
  if (in.ok() && r.safety_state > 4) in.error = "field 'safety_state' must be 0..4, got " + std::to_string(r.safety_state);
  r.flags = in.u16("flags");
  r.tool = in.pose("tool");
  r.environment_force = in.vec("environment_force");
  r.has_ft = in.flag("has_ft");
  for (int i = 0; i < 6; ++i) r.ft[i] = in.f64("ft");
  const uint8_t n = in.u8("joint_count");
  if (in.ok() && n > kMaxJoints) in.error = "field 'joint_count' is " + std::to_string(n) + ", at most 16";
  for (uint8_t i = 0; i < n && in.ok(); ++i) r.joints.push_back(in.f64("joints"));
  in.end("tick");
  return r;
}

void put_step(Out& o, const StepRecord& r) {
  o.i64(r.step);
  o.f64(r.time);
  o.pose(r.needle_base);
  o.vec(r.tip);
  o.vec(r.base_force);
  o.vec(r.base_torque);
  o.f64(r.insertion_depth);
  o.i32(r.tip_layer);
  o.u8(r.has_em ? 1 : 0);
  o.vec(r.em_tip);
}

StepRecord get_step(In& in) {
  StepRecord r;
  r.step = in.i64("step");
  r.time = in.f64("time");
  r.needle_base = in.pose("needle_base");
  r.tip = in.vec("tip");
  r.base_force = in.vec("base_force");
  r.base_torque = in.vec("base_torque");
  r.insertion_depth = in.f64("insertion_depth");
  r.tip_layer = in.i32("tip_layer");
  r.has_em = in.flag("has_em");
  r.em_tip = in.vec("em_tip");
  in.end("step");
  return r;
}

void put_event(Out& o, const sim::SimEvent& e) {
  o.f64(e.t_s);
  o.str(e.kind);
  o.i32(e.layer);
  o.str(e.layer_name);
  o.f64(e.depth_m);
  o.f64(e.material_depth_m);
  o.u8(e.rupture ? 1 : 0);
}

sim::SimEvent get_event(In& in) {
  sim::SimEvent e;
  e.t_s = in.f64("time");
  e.kind = in.str("kind");
  e.layer = in.i32("layer");
  e.layer_name = in.str("layer_name");
  e.depth_m = in.f64("depth");
  e.material_depth_m = in.f64("material_depth");
  e.rupture = in.flag("rupture");
  in.end("event");
  return e;
}

void put_header(Out& o, const RecordingHeader& h) {
  o.str(h.acus_version);
  o.str(h.scenario_path);
  o.str(h.scenario_text);
  o.str(h.robot);
  o.str(h.operator_kind);
  o.f64(h.device_period);
  o.f64(h.time_step);
  o.u32(h.joint_count);
}

RecordingHeader get_header(In& in) {
  RecordingHeader h;
  h.acus_version = in.str("acus_version");
  h.scenario_path = in.str("scenario_path");
  h.scenario_text = in.str("scenario_text");
  h.robot = in.str("robot");
  h.operator_kind = in.str("operator");
  h.device_period = in.f64("device_period");
  h.time_step = in.f64("time_step");
  h.joint_count = in.u32("joint_count");
  if (in.ok() && !(h.device_period > 0.0)) in.error = "field 'device_period' must be > 0";
  if (in.ok() && !(h.time_step > 0.0)) in.error = "field 'time_step' must be > 0";
  if (in.ok() && h.joint_count > kMaxJoints) in.error = "field 'joint_count' must be at most 16";
  in.end("header");
  return h;
}

void put_end(Out& o, const EndRecord& r) {
  o.i64(r.ticks);
  o.i64(r.steps);
  o.i64(r.events);
  const SessionScore& s = r.score;
  o.u8(s.valid ? 1 : 0);
  o.f64(s.targeting_error);
  o.f64(s.lateral_targeting_error);
  o.f64(s.time);
  o.f64(s.peak_force);
  o.f64(s.peak_force_time);
  o.f64(s.lateral_displacement);
  o.i64(s.steps);
}

EndRecord get_end(In& in) {
  EndRecord r;
  r.ticks = in.i64("ticks");
  r.steps = in.i64("steps");
  r.events = in.i64("events");
  SessionScore& s = r.score;
  s.valid = in.flag("score.valid");
  s.targeting_error = in.f64("score.targeting_error");
  s.lateral_targeting_error = in.f64("score.lateral_targeting_error");
  s.time = in.f64("score.time");
  s.peak_force = in.f64("score.peak_force");
  s.peak_force_time = in.f64("score.peak_force_time");
  s.lateral_displacement = in.f64("score.lateral_displacement");
  s.steps = in.i64("score.steps");
  in.end("end");
  return r;
}

uint32_t read_u32(std::span<const uint8_t> b, size_t at) {
  return static_cast<uint32_t>(b[at]) | static_cast<uint32_t>(b[at + 1]) << 8 |
         static_cast<uint32_t>(b[at + 2]) << 16 | static_cast<uint32_t>(b[at + 3]) << 24;
}

std::string hex(uint32_t v) {
  char s[16];
  std::snprintf(s, sizeof s, "0x%08x", v);
  return s;
}

}  // namespace

// -------------------------------------------------------------------------------------------
// [SECTION] encoding

std::vector<uint8_t> encode_preamble(uint32_t version) {
  Out o;
  o.b.assign(std::begin(kMagic), std::end(kMagic));
  o.u32(version);
  o.u32(0);
  return o.b;
}

std::vector<uint8_t> encode_record(RecordType type, std::span<const uint8_t> payload) {
  Out o;
  o.u8(static_cast<uint8_t>(type));
  o.u8(0);
  o.u16(0);
  o.u32(static_cast<uint32_t>(payload.size()));
  o.b.insert(o.b.end(), payload.begin(), payload.end());
  o.u32(devices::crc32(o.b));
  return o.b;
}

std::vector<uint8_t> encode_header(const RecordingHeader& h) {
  Out o;
  put_header(o, h);
  return o.b;
}
std::vector<uint8_t> encode_tick(const TickRecord& r) {
  Out o;
  put_tick(o, r);
  return o.b;
}
std::vector<uint8_t> encode_step(const StepRecord& r) {
  Out o;
  put_step(o, r);
  return o.b;
}
std::vector<uint8_t> encode_end(const EndRecord& r) {
  Out o;
  put_end(o, r);
  return o.b;
}

// -------------------------------------------------------------------------------------------
// [SECTION] writer

std::unique_ptr<RecordingWriter> RecordingWriter::open(const std::string& path,
                                                       const RecordingHeader& header,
                                                       std::string* error) {
  std::unique_ptr<RecordingWriter> w(new RecordingWriter());
  w->path_ = path;
  w->out_.open(path, std::ios::binary | std::ios::trunc);
  if (!w->out_) {
    if (error) *error = path + ": cannot create the recording";
    return nullptr;
  }
  const std::vector<uint8_t> pre = encode_preamble();
  w->out_.write(reinterpret_cast<const char*>(pre.data()), static_cast<std::streamsize>(pre.size()));
  w->write(RecordType::kHeader, encode_header(header));
  if (!w->out_) {
    if (error) *error = path + ": cannot write the recording";
    return nullptr;
  }
  return w;
}

void RecordingWriter::write(RecordType type, const std::vector<uint8_t>& payload) {
  buffer_ = encode_record(type, payload);
  out_.write(reinterpret_cast<const char*>(buffer_.data()),
             static_cast<std::streamsize>(buffer_.size()));
}

void RecordingWriter::tick(const TickRecord& r) {
  write(RecordType::kTick, encode_tick(r));
  ++ticks_;
}

void RecordingWriter::step(const StepRecord& r) {
  write(RecordType::kStep, encode_step(r));
  ++steps_;
}

void RecordingWriter::event(const sim::SimEvent& e) {
  Out o;
  put_event(o, e);
  write(RecordType::kEvent, o.b);
  ++events_;
}

bool RecordingWriter::finish(const SessionScore& score, std::string* error) {
  EndRecord end;
  end.ticks = ticks_;
  end.steps = steps_;
  end.events = events_;
  end.score = score;
  write(RecordType::kEnd, encode_end(end));
  out_.close();
  if (!out_) {
    if (error) *error = path_ + ": cannot write the recording";
    return false;
  }
  return true;
}

// -------------------------------------------------------------------------------------------
// [SECTION] reader

RecordingLoad read_recording(const std::string& path) {
  RecordingLoad out;
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    out.error = path + ": cannot open file";
    return out;
  }
  std::ifstream in(path, std::ios::binary);
  std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) {
    out.error = path + ": cannot read file";
    return out;
  }
  return parse_recording(bytes, path);
}

RecordingLoad parse_recording(std::span<const uint8_t> b, const std::string& name) {
  RecordingLoad out;
  auto fail = [&](const std::string& what) {
    out.error = name + ": " + what;
    out.recording.reset();
    return out;
  };
  if (b.size() < kPreambleSize || std::memcmp(b.data(), kMagic, sizeof kMagic) != 0) {
    return fail("not an Acus session recording (it does not start with \"ACRECORD\")");
  }
  const uint32_t version = read_u32(b, 8);
  if (version != kRecordingVersion) {
    return fail("recording version " + std::to_string(version) + ", this acus reads version " +
                std::to_string(kRecordingVersion));
  }
  if (read_u32(b, 12) != 0) return fail("preamble: reserved field must be 0");

  Recording rec;
  bool have_header = false, have_end = false;
  size_t at = kPreambleSize;
  int64_t index = 0;  // record number, the header is record 0
  for (; at < b.size(); ++index) {
    const std::string where = "record " + std::to_string(index) + " (byte " + std::to_string(at) + ")";
    if (have_end) return fail(where + ": data after the end record");
    if (b.size() - at < 8) {
      return fail(where + ": truncated: " + std::to_string(b.size() - at) +
                  " bytes left, a record needs at least 12");
    }
    const uint8_t type = b[at];
    const std::string what = where + ", " + type_name(type);
    const uint32_t n = read_u32(b, at + 4);
    if (b[at + 1] != 0 || b[at + 2] != 0 || b[at + 3] != 0) return fail(what + ": reserved bytes must be 0");
    if (n > kMaxPayload) return fail(what + ": payload size " + std::to_string(n) + " is beyond 64 MiB");
    if (b.size() - at < kFrameSize + n) {
      return fail(what + ": truncated: the record needs " + std::to_string(kFrameSize + n) +
                  " bytes, " + std::to_string(b.size() - at) + " are left");
    }
    const uint32_t stored = read_u32(b, at + 8 + n);
    const uint32_t computed = devices::crc32(b.subspan(at, 8 + n));
    if (stored != computed) {
      return fail(what + ": bad CRC (stored " + hex(stored) + ", computed " + hex(computed) + ")");
    }
    In in;
    in.b = b.subspan(at + 8, n);
    at += kFrameSize + n;
    if (!have_header && type != static_cast<uint8_t>(RecordType::kHeader)) {
      return fail(what + ": the first record must be the header");
    }
    switch (static_cast<RecordType>(type)) {
      case RecordType::kHeader:
        if (have_header) return fail(what + ": a second header");
        rec.header = get_header(in);
        have_header = true;
        break;
      case RecordType::kTick: {
        TickRecord t = get_tick(in);
        if (!in.ok()) break;
        const int64_t expected = rec.ticks.empty() ? t.tick : rec.ticks.back().tick + 1;
        if (t.tick != expected || t.tick < 0) {
          return fail(what + ": tick " + std::to_string(t.tick) + " where tick " +
                      std::to_string(expected) + " was expected (ticks are consecutive)");
        }
        if (t.joints.size() != rec.header.joint_count) {
          return fail(what + ": " + std::to_string(t.joints.size()) +
                      " joints, the header says " + std::to_string(rec.header.joint_count));
        }
        rec.ticks.push_back(std::move(t));
        break;
      }
      case RecordType::kStep: {
        StepRecord s = get_step(in);
        if (!in.ok()) break;
        if (!rec.steps.empty() && s.step != rec.steps.back().step + 1) {
          return fail(what + ": step " + std::to_string(s.step) + " follows step " +
                      std::to_string(rec.steps.back().step) + " (steps are consecutive)");
        }
        rec.steps.push_back(s);
        break;
      }
      case RecordType::kEvent:
        rec.events.push_back(get_event(in));
        break;
      case RecordType::kEnd:
        rec.end = get_end(in);
        have_end = true;
        break;
      default:
        return fail(what + ": unknown record type " + std::to_string(type));
    }
    if (!in.ok()) return fail(what + ": " + in.error);
  }
  if (!have_header) return fail("truncated: no header record");
  if (!have_end) {
    return fail("truncated: no end record after record " + std::to_string(index - 1) +
                " (the session did not finish writing it)");
  }
  const auto count_mismatch = [&](const char* what, int64_t said, size_t has) {
    return fail("end record: " + std::to_string(said) + " " + what + " announced, the file has " +
                std::to_string(has));
  };
  if (rec.end.ticks != static_cast<int64_t>(rec.ticks.size())) return count_mismatch("ticks", rec.end.ticks, rec.ticks.size());
  if (rec.end.steps != static_cast<int64_t>(rec.steps.size())) return count_mismatch("steps", rec.end.steps, rec.steps.size());
  if (rec.end.events != static_cast<int64_t>(rec.events.size())) return count_mismatch("events", rec.end.events, rec.events.size());
  out.recording = std::move(rec);
  return out;
}

}  // namespace acus::app
