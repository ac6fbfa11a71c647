#pragma once
// Inverse-FE trajectory tracking (seed 000, Adagolodjo et al., T-RO 2019): the needle base is
// driven so that the tip follows a planned curve, with the Jacobian of a finite-element model
// of needle and tissue estimated in constraint space.
//
// Per control step (one FE step of the model):
//   1. the model simulation advances with the base pose the robot reports;
//   2. the tip is estimated: the model's tip plus an offset filtered from the EM tracker
//      samples (the observation that corrects the model, which is stiffer or softer than the
//      truth), the same for the direction;
//   3. E = (n − t, η (d − τ)): tip position against the reference point t of the curve, tip
//      direction against the curve's tangent τ, with η turning an angle into a length
//      (the objective E(X, p_n, p_v, m) = (n − t, ηθ), seed 000);
//   4. J = ∂E/∂X from sim::NeedleTissue::tip_jacobian (one constraint re-solve per base DOF
//      with the model's current W, no refactorisation: "J[:, i] from E(X + δX_i)", seed 000);
//   5. dX = −(JᵀJ + μ²I)⁻¹ Jᵀ(k E − Δt) (damped least squares: the seed's dX = J⁻¹E,
//      regularised because J is rank-deficient about the needle axis, with a gain k < 1 and the
//      reference's own motion Δt over the step as feed-forward), clamped per step.
// The reference t advances along the curve at the insertion speed, so the along-path
// component of E drives the insertion. Measurements older than `stale_after` stop the motion
// and mark the assistance stale.

#include <Eigen/Core>
#include <memory>
#include <vector>

#include "guidance/assistant.h"
#include "sim/core/pose.h"

namespace acus::sim {
class Simulation;
}

namespace acus::guidance {

/// A curve given by points (at least 2), parametrised by arc length.
class PolylinePath {
 public:
  PolylinePath() = default;
  explicit PolylinePath(std::vector<Eigen::Vector3d> points);
  /// A trajectory: `times` [s] (non-decreasing, one per point) say when each point is to be
  /// reached; invalid when the sizes differ or the times decrease.
  PolylinePath(std::vector<Eigen::Vector3d> points, std::vector<double> times);
  bool valid() const { return pts_.size() >= 2 && length_ > 0.0 && times_ok_; }
  /// True when the path has times (a trajectory), see arc_at_time.
  bool timed() const { return !times_.empty(); }
  /// Arc length reached at time t [s] (linear in time between points; clamped to the ends).
  double arc_at_time(double t) const;
  double length() const { return length_; }
  /// Point at arc length s (clamped to [0, length]).
  Eigen::Vector3d point_at(double s) const;
  /// Unit tangent at arc length s (of the segment holding s).
  Eigen::Vector3d tangent_at(double s) const;
  /// Arc length of the closest point to p, and its distance in `distance`.
  double closest(const Eigen::Vector3d& p, double* distance = nullptr) const;
  const std::vector<Eigen::Vector3d>& points() const { return pts_; }

 private:
  std::vector<Eigen::Vector3d> pts_;
  std::vector<double> arc_;  // arc length at each point
  std::vector<double> times_;  // empty: a geometric path
  bool times_ok_ = true;
  double length_ = 0.0;
};

/// Settings of the tracker.
struct InverseFeSettings {
  double eta = 0.005;              // η: length per radian of direction error [m/rad]
  double gain = 0.3;               // fraction of the error corrected per step (0, 1]: below 1
                                   // the loop tolerates a model Jacobian that is off
  double damping = 0.02;           // μ of the damped least squares (of J's scale, 1 ≈ rigid)
  double speed = 0.005;            // advance of the reference along the curve [m/s] (a path
                                   // without times; a timed one gives the reference itself)
  double max_translation = 0.2e-3; // per control step, along the needle and sideways each [m]
  double max_rotation = 0.004;     // per control step [rad]
  double observer_gain = 0.05;     // α of the offset filter per EM sample (0, 1]
  double stale_after = 0.15;       // tip measurement age that stops the motion [s]
  double unreachable_error = 5e-3; // a tracking error beyond this gives a warning [m]
};

/// A numeric summary of the last control step (for logs, plots and the benchmark).
struct InverseFeStep {
  Eigen::Vector3d reference = Eigen::Vector3d::Zero();   // t [m]
  Eigen::Vector3d tip_estimate = Eigen::Vector3d::Zero();  // n [m]
  Eigen::Matrix<double, 6, 1> error = Eigen::Matrix<double, 6, 1>::Zero();  // E
  Eigen::Matrix<double, 6, 1> dx = Eigen::Matrix<double, 6, 1>::Zero();     // base twist
  double controller_seconds = 0.0;  // Jacobian + least squares (wall time) [s]
  int free_rows = 0;                // rows of the model's active set not at a bound
  int rows = 0;                     // constraint rows of the model
  bool moved = false;
};

/// One DLS step: dX = −(JᵀJ + μ²I)⁻¹ JᵀE. Exposed for tests.
Eigen::Matrix<double, 6, 1> damped_least_squares(const Eigen::Matrix<double, 6, 6>& J,
                                                 const Eigen::Matrix<double, 6, 1>& E,
                                                 double damping);

/// Applies a base twist (translation [m], rotation vector [rad] about the base position, both
/// in the world frame) to a pose.
Pose apply_twist(const Pose& base, const Eigen::Matrix<double, 6, 1>& twist);

/// The tracker. It owns the model simulation (built by the caller from the model scenario,
/// whose parameters may differ from the truth's) and commands the base.
class InverseFeTracker final : public Assistant {
 public:
  /// `model` must start with the same base pose as the robot; `start_time` is when the
  /// reference starts moving along `path` (it waits at the path's start before).
  InverseFeTracker(std::unique_ptr<sim::Simulation> model, PolylinePath path,
                   const InverseFeSettings& settings, double start_time = 0.0);
  ~InverseFeTracker() override;

  const char* name() const override { return "inverse-fe-tracking"; }
  /// One control step: steps the model with m.base_pose, estimates the tip, computes the next
  /// base pose (command()) and the assistance.
  Assistance update(const Measurements& m) override;

  /// The base pose to command for the next step (autonomous mode).
  const Pose& command() const { return command_; }
  const InverseFeStep& last_step() const { return last_; }
  const PolylinePath& path() const { return path_; }
  /// The model's simulation (read-only).
  const sim::Simulation& model() const;

 private:
  std::unique_ptr<sim::Simulation> model_;
  PolylinePath path_;
  InverseFeSettings set_;
  double start_time_;
  Pose command_ = Pose::Identity();
  bool have_offset_ = false;
  Eigen::Vector3d offset_ = Eigen::Vector3d::Zero();       // measured − model tip [m]
  Eigen::Vector3d dir_offset_ = Eigen::Vector3d::Zero();   // measured − model direction
  double last_sample_time_ = -1.0;
  InverseFeStep last_;
  bool warned_unreachable_ = false;
};

}  // namespace acus::guidance
