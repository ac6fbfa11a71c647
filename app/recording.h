#pragma once
// Training-session recordings (issue 6 item 6): everything a teleoperated session did at full
// rate, written while it runs and read back by `acus replay`. The format is documented in
// devices/README.md ("Session recordings"); in short:
//
//   file   = preamble, header record, { tick | step | event record }, end record
//   preamble (16 bytes) = "ACRECORD", u32 version (1), u32 reserved (0)
//   record = u8 type, u8 0, u16 0, u32 payload size n, n payload bytes,
//            u32 CRC-32 (ISO-HDLC, as zlib) of the 8 + n bytes before it
//
// Binary and little-endian, written field by field, numbers as IEEE-754 doubles: a replay must
// see exactly the values the session used (a text format would need 17 significant digits per
// number and three times the size: a minute at 1 kHz is ~16 MB here). Records are
// self-delimiting and checksummed so that a truncated or damaged file is caught and named to
// the record, and the end record tells a finished recording from one cut short.
//
// The header carries the scenario's text, so a recording replays without the original file.

#include <Eigen/Core>
#include <cstdint>
#include <fstream>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "app/score.h"
#include "devices/haptic_master.h"
#include "sim/core/pose.h"
#include "sim/snapshot.h"

namespace acus::app {

inline constexpr uint32_t kRecordingVersion = 1;

/// Record types.
enum class RecordType : uint8_t { kHeader = 1, kTick = 2, kStep = 3, kEvent = 4, kEnd = 5 };

/// What was recorded and with what.
struct RecordingHeader {
  std::string acus_version;        // the program that wrote it
  std::string scenario_path;       // the scenario file (relative paths in it resolve from here)
  std::string scenario_text;       // the scenario file's content
  std::string robot;               // slave robot kind, e.g. "needle-driver"
  std::string operator_kind;       // master driver: "scripted", "virtual" or "recorded"
  double device_period = 1e-3;     // device tick [s]
  double time_step = 0.01;         // simulation step [s]
  uint32_t joint_count = 0;        // joints of the slave robot
};

/// One device tick (1 kHz): the master reading, what the slave did, the forces.
struct TickRecord {
  int64_t tick = 0;                 // tick index n, at time n · device_period
  double time = 0.0;                // [s]
  devices::MasterSample master;     // the reading the master end took (pose, grasp, buttons)
  Eigen::Vector3d master_force = Eigen::Vector3d::Zero();  // force rendered on the handle [N]
  uint8_t safety_state = 0;         // devices::SafetyState of the slave after the tick
  uint16_t flags = 0;               // feedback flags sent in the tick
  Pose tool = Pose::Identity();     // measured slave tool pose, robot base frame
  std::vector<double> joints;       // measured joint positions [m or rad]
  Eigen::Vector3d environment_force = Eigen::Vector3d::Zero();  // on the tool, robot frame [N]
  bool has_ft = false;              // a force/torque sample was taken in this tick
  Eigen::Matrix<double, 6, 1> ft = Eigen::Matrix<double, 6, 1>::Zero();  // force [N], torque
                                                                         // [N m], sensor frame
};

/// One simulation step.
struct StepRecord {
  int64_t step = 0;
  double time = 0.0;                                         // [s]
  Pose needle_base = Pose::Identity();                       // commanded needle base, world
  Eigen::Vector3d tip = Eigen::Vector3d::Zero();             // needle tip, world [m]
  Eigen::Vector3d base_force = Eigen::Vector3d::Zero();      // [N]
  Eigen::Vector3d base_torque = Eigen::Vector3d::Zero();     // [N m]
  double insertion_depth = 0.0;                              // needle length in tissue [m]
  int32_t tip_layer = -1;
  bool has_em = false;                                       // an EM tip sample in this step
  Eigen::Vector3d em_tip = Eigen::Vector3d::Zero();          // its position [m]
};

/// The last record: counts (to tell a complete file) and the score.
struct EndRecord {
  int64_t ticks = 0, steps = 0, events = 0;
  SessionScore score;
};

/// A whole recording in memory.
struct Recording {
  RecordingHeader header;
  std::vector<TickRecord> ticks;
  std::vector<StepRecord> steps;
  std::vector<sim::SimEvent> events;
  EndRecord end;
};

/// Writes a recording as the session runs (buffered; the end record is written by finish()).
class RecordingWriter {
 public:
  /// Creates the file and writes the preamble and the header; nullptr and `error` on failure.
  static std::unique_ptr<RecordingWriter> open(const std::string& path,
                                               const RecordingHeader& header, std::string* error);
  void tick(const TickRecord& r);
  void step(const StepRecord& r);
  void event(const sim::SimEvent& e);
  /// Writes the end record with the counts and `score` and closes the file; false and `error`
  /// when the file could not be written.
  bool finish(const SessionScore& score, std::string* error);
  const std::string& path() const { return path_; }
  int64_t ticks() const { return ticks_; }

 private:
  RecordingWriter() = default;
  void write(RecordType type, const std::vector<uint8_t>& payload);
  std::string path_;
  std::ofstream out_;
  std::vector<uint8_t> buffer_;
  int64_t ticks_ = 0, steps_ = 0, events_ = 0;
};

/// A recording, or one message naming the file, the record and what is wrong.
struct RecordingLoad {
  std::optional<Recording> recording;
  std::string error;
  bool ok() const { return recording.has_value(); }
};

/// Reads and checks a recording file.
RecordingLoad read_recording(const std::string& path);
/// Checks and decodes recording bytes; `name` names them in messages.
RecordingLoad parse_recording(std::span<const uint8_t> bytes, const std::string& name);

/// Encoded records, for tests that build damaged files: the preamble, and one framed record.
std::vector<uint8_t> encode_preamble(uint32_t version = kRecordingVersion);
std::vector<uint8_t> encode_record(RecordType type, std::span<const uint8_t> payload);
std::vector<uint8_t> encode_header(const RecordingHeader& h);
std::vector<uint8_t> encode_tick(const TickRecord& r);
std::vector<uint8_t> encode_step(const StepRecord& r);
std::vector<uint8_t> encode_end(const EndRecord& r);

}  // namespace acus::app
