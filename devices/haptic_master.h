#pragma once
// Haptic masters (DESIGN.md, devices/): the HapticMaster interface a real driver would implement
// (e.g. a Force Dimension sigma.7 through its SDK), and simulated implementations: a virtual
// master set by the GUI or code, and a scripted operator model for headless runs and tests.
// The defaults describe a device of the sigma.7 class (seed 001 teleoperates a Raven II from
// one): a translation workspace of about Ø 190 mm × 130 mm, rotations of about ±70°, a grasp
// of 25 mm and a continuous force of 20 N.

#include <Eigen/Core>
#include <cstdint>
#include <mutex>
#include <random>
#include <vector>

#include "sim/core/pose.h"

namespace acus::devices {

/// Buttons of the master.
struct MasterButtons {
  bool pedal = false;   // clutch / dead-man pedal pressed: teleoperation may engage
  bool estop = false;   // E-stop pressed
  bool reinit = false;  // re-initialisation requested (after an E-stop or a fault)
};

/// One reading of the handle.
struct MasterSample {
  double time = 0.0;                  // reading time [s]
  Pose pose = Pose::Identity();       // handle pose in the master base frame [m]
  double grasp = 0.0;                 // gripper opening [m]
  MasterButtons buttons;
};

/// Workspace and force capability of a master.
struct MasterParams {
  double workspace_radius = 0.095;       // translation cylinder radius (x, y) [m]
  double workspace_half_height = 0.065;  // translation cylinder half height (z) [m]
  double max_tilt = 1.22;                // largest rotation from the home orientation [rad] (70°)
  double max_grasp = 0.025;              // gripper opening range [m]
  double force_limit = 20.0;             // largest force the handle renders [N]
};

/// A haptic master device.
class HapticMaster {
 public:
  virtual ~HapticMaster() = default;
  /// Reads the handle at time `now` [s] (monotonic clock of the caller).
  virtual MasterSample read(double now) = 0;
  /// Renders `force` [N] on the handle: a non-finite force gives zero, one above the limit is
  /// scaled down to it. Returns the force actually rendered.
  virtual Eigen::Vector3d apply_force(const Eigen::Vector3d& force) = 0;
  /// Workspace and force limit.
  virtual const MasterParams& params() const = 0;
};

/// Returns `force` limited as a master renders it: zero if non-finite, scaled to `limit` [N]
/// when longer; `saturated` (optional) tells whether it was changed.
Eigen::Vector3d limit_force(const Eigen::Vector3d& force, double limit, bool* saturated = nullptr);

/// Returns `pose` moved into the master workspace (translation clamped to the cylinder,
/// rotation angle to max_tilt); `clamped` (optional) tells whether it changed.
Pose clamp_to_workspace(const Pose& pose, const MasterParams& p, bool* clamped = nullptr);

/// Shared behaviour of the simulated masters: force limiting and the last rendered force.
class SimulatedMaster : public HapticMaster {
 public:
  explicit SimulatedMaster(const MasterParams& params) : params_(params) {}
  Eigen::Vector3d apply_force(const Eigen::Vector3d& force) override;
  const MasterParams& params() const override { return params_; }
  /// Last force rendered [N].
  Eigen::Vector3d rendered_force() const { return force_; }
  /// Number of force requests that were saturated or non-finite.
  uint64_t saturated_count() const { return saturated_; }

 protected:
  MasterParams params_;

 private:
  Eigen::Vector3d force_ = Eigen::Vector3d::Zero();
  uint64_t saturated_ = 0;
};

/// A master whose handle is set by code or the GUI (thread-safe: set from any thread, read
/// from the device thread; read never waits: if a setter holds the lock it returns the
/// previous reading).
class VirtualMaster : public SimulatedMaster {
 public:
  explicit VirtualMaster(const MasterParams& params = {}) : SimulatedMaster(params) {}
  /// Moves the handle; a pose outside the workspace is clamped to it (returns true then).
  bool set_pose(const Pose& pose);
  /// Sets the gripper opening [m], clamped to [0, max_grasp].
  void set_grasp(double grasp);
  /// Sets the buttons.
  void set_buttons(const MasterButtons& buttons);
  /// The handle pose last set (any thread but the device thread's read()).
  Pose pose() const;
  MasterSample read(double now) override;

 private:
  mutable std::mutex mutex_;
  MasterSample pending_;   // guarded by mutex_
  MasterSample last_;      // device thread only
};

/// A point of the operator's intended path.
struct OperatorWaypoint {
  double time = 0.0;                                  // [s]
  Eigen::Vector3d position = Eigen::Vector3d::Zero(); // intended handle position [m]
  double roll = 0.0;                                  // intended rotation about the handle z [rad]
  MasterButtons buttons;                              // buttons held from this time on
};

/// Scripted operator settings.
struct ScriptedOperatorParams {
  std::vector<OperatorWaypoint> path;  // by increasing time; positions linearly interpolated
  double start_time = 0.0;             // clock reading at which the path's time 0 is [s]
  double reaction_delay = 0.15;        // the hand follows the path this much later [s]
  double max_speed = 0.10;             // voluntary speed limit [m/s]
  double max_roll_rate = 3.0;          // voluntary roll rate limit [rad/s]
  double tremor_amplitude = 1e-4;      // physiological tremor amplitude per axis [m]
  double tremor_min_frequency = 8.0;   // tremor frequency drawn uniformly in [min, max] [Hz]
  double tremor_max_frequency = 12.0;
  uint64_t seed = 1;                   // tremor frequency and phases (deterministic)
};

/// An operator model holding a simulated master: it follows a path with a reaction delay and a
/// speed limit, adds 8–12 Hz tremor, and presses buttons at the path's times (without delay:
/// they are the operator's decisions). Readings must come at non-decreasing times.
class ScriptedOperator : public SimulatedMaster {
 public:
  ScriptedOperator(const ScriptedOperatorParams& op, const MasterParams& params = {});
  MasterSample read(double now) override;
  /// The intended (path) position at time `t` [s], without delay, limit or tremor.
  Eigen::Vector3d path_position(double t) const;
  /// Tremor frequency drawn from the seed [Hz].
  double tremor_frequency() const { return tremor_frequency_; }

 private:
  ScriptedOperatorParams op_;
  double tremor_frequency_ = 10.0;
  Eigen::Vector3d tremor_phase_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d hand_ = Eigen::Vector3d::Zero();  // voluntary hand position [m]
  double roll_ = 0.0;                               // voluntary roll [rad]
  double last_time_ = 0.0;
  bool started_ = false;
  double path_roll(double t) const;
  MasterButtons path_buttons(double t) const;
};

/// A master that plays back recorded readings (training replay, issue 6 item 6): read(now)
/// returns the newest recorded sample whose time is ≤ now (within 1 ns), with its time set to
/// `now`; before the first sample, the first one. Readings must come at non-decreasing times.
/// Driving a replay from the recorded readings at the recorded instants, rather than from a
/// clock, is what makes it reproduce the session exactly.
class RecordedMaster : public SimulatedMaster {
 public:
  explicit RecordedMaster(std::vector<MasterSample> samples, const MasterParams& params = {});
  MasterSample read(double now) override;
  /// Readings past the last recorded sample (the recording ran out: the last one is held).
  uint64_t held_after_end() const { return held_after_end_; }

 private:
  std::vector<MasterSample> samples_;
  size_t next_ = 0;  // first sample not yet returned
  uint64_t held_after_end_ = 0;
};

}  // namespace acus::devices
