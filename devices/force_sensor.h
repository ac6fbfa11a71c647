#pragma once
// Simulated six-axis force/torque sensor between the robot and the needle base (seed 002
// measures the insertion force with one). It samples Snapshot::base_force / base_torque (the
// force and torque on the needle from the tissue, torque about the base) at 1 kHz and reports
// them in the sensor frame (the needle base frame: z along the needle) with
//   reading = clamp(truth + bias + noise, ±range)       per axis
// - noise: white Gaussian, independent per axis and sample, standard deviation σ_n;
// - bias drift: a first-order Gauss–Markov process per axis (a discretised Ornstein–Uhlenbeck
//   process, exact for any sample spacing Δt):
//       b_{k+1} = a·b_k + σ_b·sqrt(1 − a²)·w_k,   a = exp(−Δt/τ),  w_k ~ N(0, 1)
//   starting from `initial_bias`; its stationary standard deviation is σ_b and its correlation
//   time τ. Starting from b_0 = 0, Var b_k = σ_b²·(1 − a^{2k}); over a lag of n samples the
//   correlation is a^n. (τ → ∞ with σ_b²/τ fixed is a random walk of variance 2σ_b²/τ per
//   second; a long τ approximates that thermal drift.)
// - saturation: each axis is clamped to ±range and the sample is flagged.
// The sensor runs on its own clock: the world (a snapshot per FE step, 100 Hz) is held between
// steps, as a real 1 kHz sensor sees a world that changes slower than it samples.

#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <random>

#include "sim/core/pose.h"
#include "sim/snapshot.h"

namespace acus::devices {

/// Force/torque sensor settings (defaults: a Nano17-class transducer, per axis).
struct ForceSensorParams {
  double rate = 1000.0;          // sample rate [Hz]
  double force_noise = 0.005;    // noise standard deviation per force axis [N]
  double torque_noise = 2.5e-5;  // noise standard deviation per torque axis [N m]
  double force_drift = 0.02;     // stationary std of the force bias per axis [N]
  double torque_drift = 1e-4;    // stationary std of the torque bias per axis [N m]
  double drift_time = 60.0;      // bias correlation time τ [s] (> 0)
  double force_range = 12.0;     // saturation per force axis [N]
  double torque_range = 0.12;    // saturation per torque axis [N m]
  uint64_t seed = 1;             // noise and drift seed (deterministic)
  // the bias at t = 0, b_0
  Eigen::Vector3d initial_force_bias = Eigen::Vector3d::Zero();   // b_0 [N]
  Eigen::Vector3d initial_torque_bias = Eigen::Vector3d::Zero();  // b_0 [N m]
};

/// One force/torque reading.
struct FtSample {
  double time = 0.0;                                 // sample instant on the sensor clock [s]
  double world_time = 0.0;                           // simulated time of the snapshot read [s]
  Eigen::Vector3d force = Eigen::Vector3d::Zero();   // force on the needle, sensor frame [N]
  Eigen::Vector3d torque = Eigen::Vector3d::Zero();  // torque about the base, sensor frame [N m]
  Pose frame = Pose::Identity();  // sensor (needle base) pose of the snapshot, to rotate the
                                  // reading into the world: R·force
  bool saturated = false;         // some axis was clamped to its range
};

/// Samples the needle-base wrench from snapshots (see the file comment).
class ForceSensor {
 public:
  explicit ForceSensor(const ForceSensorParams& params);

  /// The reading at the newest sample instant ≤ `now` [s] when one has passed since the last
  /// reading, else nullopt. The drift advances exactly over every instant passed (skipped ones
  /// included); noise is drawn for the returned sample only.
  std::optional<FtSample> sample(const sim::Snapshot& world, double now);
  /// The same with the snapshot's time as the clock.
  std::optional<FtSample> sample(const sim::Snapshot& world) { return sample(world, world.time); }

  /// The current bias (the drift state, what a tare would remove): force [N], torque [N m].
  const Eigen::Vector3d& force_bias() const { return force_bias_; }
  const Eigen::Vector3d& torque_bias() const { return torque_bias_; }
  /// Samples taken so far.
  uint64_t samples() const { return samples_; }
  /// Samples with a saturated axis so far.
  uint64_t saturated_samples() const { return saturated_; }
  const ForceSensorParams& params() const { return params_; }

 private:
  ForceSensorParams params_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> gauss_{0.0, 1.0};
  Eigen::Vector3d force_bias_, torque_bias_;
  int64_t next_index_ = 0;  // index of the next sample instant (instant k at k / rate)
  int64_t bias_index_ = 0;  // instant the bias state belongs to (b_0 at instant 0)
  uint64_t samples_ = 0, saturated_ = 0;
};

}  // namespace acus::devices
