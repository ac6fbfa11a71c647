#pragma once
// Simulated electromagnetic tracker (seed 003: a 5-DOF sensor at the needle tip and three 6-DOF
// reference sensors, sampled at 40 Hz with noise). Guidance sees only these measurements, never
// the simulation's truth.
//
// Every sample instant gives one EmFrame: a time stamp and, per tool (the tip sensor, then the
// references), a status and, when the status is OK, a noisy measurement. A tool is
// OUT_OF_VOLUME when its true position is outside the field generator's measurement volume,
// else MISSING with the dropout probability (independent per tool and sample: a Bernoulli
// draw), else OK. Noise, dropouts and reference noise come from three random streams derived
// from one seed, so the tip's noise does not change when dropouts or references are changed.

#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <random>
#include <vector>

#include "sim/core/pose.h"
#include "sim/snapshot.h"

namespace acus::devices {

/// Per-tool tracking status of one sample.
enum class ToolStatus : uint8_t {
  kOk,           // measured
  kMissing,      // no measurement this sample (a dropout: interference, cable, occlusion)
  kOutOfVolume,  // the sensor is outside the measurement volume
};

/// "OK", "MISSING" or "OUT_OF_VOLUME".
const char* to_string(ToolStatus s);

/// The default reference sensor poses: three 6-DOF sensors in the phantom's entry plane
/// (z = 0) at (−50, −50), (50, −50) and (−50, 50) mm, axes along the world axes.
std::vector<Pose> default_em_references();

/// EM tracker settings. The position noise per coordinate σ gives an RMS 3-D error of √3·σ.
struct EmTrackerParams {
  double rate = 40.0;             // sample rate [Hz]
  double position_noise = 0.3e-3 / 1.7320508075688772;  // std of each tip position
                                                        // coordinate [m]: 0.3 mm RMS in 3-D
  double direction_noise = 0.0035;  // standard deviation of the sensor axis angle [rad]
  uint64_t seed = 1;              // noise seed (deterministic)
  // issue 6 item 5: references, dropouts, measurement volume (defaults in code, not yet
  // scenario keys)
  double reference_position_noise = 0.3e-3 / 1.7320508075688772;  // per coordinate [m]:
                                                                  // 0.3 mm RMS in 3-D
  double reference_orientation_noise = 0.002;  // std of each rotation-vector component [rad]
  std::vector<Pose> references = default_em_references();  // world poses of the 6-DOF sensors
  double dropout_probability = 0.0;  // chance that a tool is MISSING in a sample, [0, 1]
  Eigen::Vector3d volume_min{-0.25, -0.25, -0.30};  // measurement volume (world box) [m]:
  Eigen::Vector3d volume_max{0.25, 0.25, 0.20};     // a 500 mm cube around the phantom
};

/// One 5-DOF tip measurement.
struct EmSample {
  double time = 0.0;                               // measurement time [s]
  Eigen::Vector3d position = Eigen::Vector3d::Zero();   // tip position [m]
  Eigen::Vector3d direction = Eigen::Vector3d::UnitZ(); // sensor axis (unit), roll unobservable
};

/// One 6-DOF reference measurement.
struct EmReferenceSample {
  ToolStatus status = ToolStatus::kMissing;
  Pose pose = Pose::Identity();  // measured sensor pose in the tracker (world) frame; valid
                                 // only when status is kOk
};

/// Everything the tracker reports at one sample instant.
struct EmFrame {
  double time = 0.0;                          // measurement time [s]
  ToolStatus tip_status = ToolStatus::kMissing;
  EmSample tip;                               // valid only when tip_status is kOk
  std::vector<EmReferenceSample> references;  // one per configured reference, in order
};

/// Samples the needle tip and the reference sensors from snapshots at the tracker's rate.
class EmTracker {
 public:
  explicit EmTracker(const EmTrackerParams& params);

  /// Returns the frame of a sample instant when one has passed since the last call, else
  /// nullopt (also when the snapshot has no needle).
  std::optional<EmFrame> sample_frame(const sim::Snapshot& world);

  /// Returns a new tip sample when a sample instant has passed since the last one and the tip
  /// was tracked (status OK), else nullopt. Shares the instants with sample_frame().
  std::optional<EmSample> sample(const sim::Snapshot& world);

  const EmTrackerParams& params() const { return params_; }

 private:
  ToolStatus status_of(const Eigen::Vector3d& truth);

  EmTrackerParams params_;
  std::mt19937_64 rng_;          // tip noise
  std::mt19937_64 dropout_rng_;  // dropouts
  std::mt19937_64 ref_rng_;      // reference noise
  std::normal_distribution<double> gauss_{0.0, 1.0};      // with rng_ only (it caches a draw)
  std::normal_distribution<double> ref_gauss_{0.0, 1.0};  // with ref_rng_ only
  std::uniform_real_distribution<double> uniform_{0.0, 1.0};
  double next_time_ = 0.0;
};

}  // namespace acus::devices
