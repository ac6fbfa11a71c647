#pragma once
// app::ScoreKeeper: the training score of a session (issue 6 item 6), accumulated step by step
// from the published snapshots, so that the GUI shows it while the session runs and the report
// and `acus replay` print it at the end. Every number comes from the truth world (the
// snapshot), not from the noisy sensors: it grades the operator, not the tracker.
//
//  - targeting error: |tip − target| at the last step, and its part across the insertion axis;
//  - time: simulated time from the first step in which teleoperation was engaged to the last
//    such step (the operator releases the pedal when done); without teleoperation, from the
//    first to the last step in which the tip advanced along the axis;
//  - peak force: the largest |base force| (force on the needle from the tissue) of any step;
//  - lateral tissue displacement: the largest displacement of any tissue node since t = 0
//    across the insertion axis, over all steps (how far the needle pushed the tissue sideways).

#include <Eigen/Core>
#include <cstdint>
#include <iosfwd>
#include <nlohmann/json.hpp>
#include <optional>
#include <vector>

#include "sim/snapshot.h"

namespace acus::app {

/// The score of a session so far (SI units).
struct SessionScore {
  bool valid = false;                 // at least one step was scored
  double targeting_error = 0.0;       // |tip − target| at the last step [m]
  double lateral_targeting_error = 0.0;  // the same across the insertion axis [m]
  double time = 0.0;                  // engaged (or advancing) time, see the file comment [s]
  double peak_force = 0.0;            // largest |base force| [N]
  double peak_force_time = 0.0;       // when it happened [s]
  double lateral_displacement = 0.0;  // largest tissue displacement across the axis [m]
  int64_t steps = 0;                  // steps scored
};

/// Accumulates a SessionScore (see the file comment).
class ScoreKeeper {
 public:
  /// Starts from the rest state `initial` (node positions at t = 0), scoring towards `target`
  /// along the insertion direction `axis` (unit) [m].
  ScoreKeeper(const sim::Snapshot& initial, const Eigen::Vector3d& target,
              const Eigen::Vector3d& axis);
  /// Scores one step; `engaged` tells whether teleoperation was engaged in it (nullopt: the
  /// session is not teleoperated).
  void add(const sim::Snapshot& step, std::optional<bool> engaged);
  const SessionScore& score() const { return score_; }

 private:
  std::vector<Eigen::Vector3f> rest_;
  Eigen::Vector3d target_, axis_;
  SessionScore score_;
  double first_time_ = -1.0;        // first engaged (or advancing) step [s]
  double last_depth_ = 0.0;         // tip depth along the axis at the last step [m]
  bool have_depth_ = false;
};

/// The score as JSON (mm, N, s: the report's units), for `acus run --report` and `acus replay`.
nlohmann::json score_json(const SessionScore& s);
/// Prints the score, one line per number.
void print_score(const SessionScore& s, std::ostream& out);

}  // namespace acus::app
