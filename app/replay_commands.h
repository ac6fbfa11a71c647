#pragma once
// `acus replay FILE`: plays a recorded training session back into its scenario (the one
// carried in the recording, or --scenario) by feeding the recorded master readings to the
// master end at the recorded ticks (devices::RecordedMaster), and checks that the slave and the
// needle do exactly what they did: every step's tip against the recording, bit for bit, and
// the robot's joints at every step's last tick. Prints the score. Exit codes as in commands.h:
// 2 for a bad, truncated or corrupt recording (the message names the file and the record) or a
// scenario that does not fit it, 1 when the replay diverges from the recording.

#include <cstdint>
#include <iosfwd>
#include <optional>
#include <string>

#include "app/recording.h"
#include "app/score.h"

namespace acus::app {

/// Options of `acus replay`.
struct ReplayOptions {
  std::string file;                       // the recording
  std::optional<std::string> scenario;    // replay into this scenario file instead
  std::optional<std::string> report;      // JSON report path
  std::optional<std::string> csv;         // directory for the recording as CSV (run_export.h)
};

/// What a replay found.
struct ReplayResult {
  int64_t steps = 0;                 // steps replayed and compared
  int64_t ticks = 0;                 // device ticks replayed
  double max_tip_deviation = 0.0;    // largest |tip − recorded tip| [m]
  double max_joint_deviation = 0.0;  // largest |q − recorded q| at the steps' last ticks
  int64_t first_divergent_step = -1; // first step whose tip or joints differ, -1 none
  SessionScore score;                // the replayed session's score
  SessionScore recorded_score;       // the score in the recording's end record
  bool identical() const { return first_divergent_step < 0; }
};

/// Replays `rec` (read from `name`); nullopt, `error` and `*exit_code` = 2 when the scenario
/// cannot be loaded or does not fit the recording.
std::optional<ReplayResult> replay_recording(const Recording& rec, const std::string& name,
                                             const std::optional<std::string>& scenario,
                                             std::string* error, int* exit_code);

/// `acus replay FILE [--scenario FILE] [--report FILE.json]`.
int cmd_replay(const ReplayOptions& o);

}  // namespace acus::app
