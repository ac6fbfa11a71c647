#pragma once
// The simulated world an experiment's assistant acts on (issue 7): the FE simulation (the
// truth), driven by a commanded needle-base pose, sampled by the simulated EM tracker and the
// base force sensor. The assistant gets measurements() only; the experiment scores against
// truth().
//
// Model mismatch: a model-based method builds its own simulation from a copy of the scenario
// changed with scale_stiffness() (or any other field); the truth world keeps the file's values.

#include <memory>
#include <optional>
#include <string>

#include "app/scenario.h"
#include "devices/em_tracker.h"
#include "devices/force_sensor.h"
#include "devices/ultrasound.h"
#include "guidance/assistant.h"
#include "guidance/us_tip_detection.h"
#include "sim/simulation.h"
#include "sim/snapshot.h"

namespace acus::app::experiments {

/// Finds a file shipped with Acus (e.g. "assets/scenarios/default.toml"): relative to the
/// working directory first, then to the source tree. Returns the path as given when neither
/// exists (the loader then names it).
std::string asset_path(const std::string& relative);

/// Loads a shipped scenario; nullopt with `error` set ("file:line: ...") when it is bad.
std::optional<Scenario> load_asset_scenario(const std::string& relative, std::string* error);

/// Multiplies every layer's Young's modulus by `factor` (model mismatch, e.g. 0.7 or 1.3).
void scale_stiffness(Scenario& s, double factor);

/// Seeds of the world's random streams, derived from one experiment seed and a run index so
/// that runs differ and a given (seed, run) is reproducible.
uint64_t run_seed(uint64_t experiment_seed, int run, int stream);

/// The truth world.
class TruthWorld {
 public:
  /// Builds the simulation; the tracker and force sensor use `seed` (scenario noise settings
  /// otherwise). nullptr with `error` set when the scenario's model cannot be built.
  static std::unique_ptr<TruthWorld> create(const Scenario& s, uint64_t seed,
                                            const Pose& initial_base, std::string* error);

  /// Takes the tip from the simulated ultrasound instead of the EM tracker (issue 8): frames at
  /// the probe's rate, the tip detected in each (guidance/us_tip_detection.h), its direction
  /// from the recent detections (UsTipTracker). Until the first detection (the needle outside
  /// the tissue is not imaged) the tip is the robot's kinematic one: base × (0, 0, needle
  /// length), a straight needle along the base's z axis. After it, a frame without a detection
  /// gives no new sample (the method sees the tip age grow, as for an EM dropout).
  void use_ultrasound(const devices::UltrasoundParams& probe,
                      const guidance::UsTipDetectionParams& detection);
  /// The detection errors against the truth so far; null without use_ultrasound().
  const guidance::UsTipErrorStats* ultrasound_errors() const {
    return us_ ? &us_->errors() : nullptr;
  }

  /// One FE step with the needle base commanded to `base`; false once the simulation has
  /// paused (diverged; the reason is in problem()).
  bool step(const Pose& base);

  /// What the devices measured, newest samples, with the scenario's plan (entry, axis, first
  /// target) and the commanded base pose as the robot's own reading.
  guidance::Measurements measurements() const;

  /// The EM tracker's newest frame (tip and reference sensors, tracker frame) and whether the
  /// last step() made it; none with use_ultrasound() or before the first sample.
  const std::optional<devices::EmFrame>& em_frame() const { return em_frame_; }
  bool em_frame_fresh() const { return em_frame_fresh_; }

  const sim::Snapshot& truth() const { return snapshot_; }
  sim::Simulation& simulation() { return *sim_; }
  const Scenario& scenario() const { return scenario_; }
  double time() const { return snapshot_.time; }
  double time_step() const { return sim_->model().solver.time_step; }
  const Pose& base() const { return base_; }
  std::string problem() const { return sim_->last_report().problem; }

 private:
  TruthWorld() = default;
  void sample();

  Scenario scenario_;
  std::unique_ptr<sim::Simulation> sim_;
  std::unique_ptr<devices::EmTracker> tracker_;
  std::unique_ptr<devices::ForceSensor> force_sensor_;
  sim::Snapshot snapshot_;
  Pose base_ = Pose::Identity();
  std::optional<devices::EmSample> tip_;
  bool tip_fresh_ = false;
  std::optional<devices::EmFrame> em_frame_;
  bool em_frame_fresh_ = false;
  std::optional<devices::FtSample> force_;
  std::unique_ptr<guidance::UsTipSource> us_;  // the ultrasound tip source (use_ultrasound)
};

}  // namespace acus::app::experiments
