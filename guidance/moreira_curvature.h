#pragma once
// Bevel-tip needle steering with biomechanics-based and online curvature estimation (seed 004,
// Moreira et al.): the circular-arc tip model (eqs. 5-9), the offline radius from the tissue's
// Young's modulus (eq. 4), the online radius from a circle fitted to the last tracked tip poses
// (PCA plane + least squares), their fusion by an indirect Kalman filter (Fig. 5), and the
// rotation chosen by golden-section search over two rotations minimising eq. 10.
//
// Axes. The paper's tip frame has x_t along the needle and bends in its xz_t plane; Acus's tip
// frame (sim/, pose_from_z_axis) has z along the needle and the bevel curves the path towards
// +x. So the paper's (x_inc, z_inc) are Acus's (z, x) below; nothing else changes.
//
// Index
// [SECTION] model: eq. 4, eqs. 7-9
// [SECTION] online fit: PCA plane, least-squares circle
// [SECTION] fusion: the indirect Kalman filter
// [SECTION] search: golden section, eq. 10
// [SECTION] path: the spline around an obstacle
// [SECTION] the assistant

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "guidance/assistant.h"

namespace acus::guidance::moreira {

// -------------------------------------------------------------------------------------------
// [SECTION] model
// -------------------------------------------------------------------------------------------

/// Offline radius of curvature from the tissue's Young's modulus `e` [Pa], eq. (4), seed 004:
/// r = 17900·E^-0.49 + 25.98 with r in mm and E in Pa. Returns r [m].
double offline_radius(double e);

/// Incremental tip motion over an insertion step `step` [m] on an arc of radius `radius` [m],
/// in the tip frame (Acus axes: z forward, +x towards the bevel), eqs. (7)-(8), seed 004.
Eigen::Vector3d incremental_motion(double step, double radius);

/// A tip pose: position [m] and orientation (columns: bevel direction x, y, needle axis z).
struct TipPose {
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  Eigen::Matrix3d r = Eigen::Matrix3d::Identity();
};

/// The tip after rotating the needle by `alpha` [rad] about its axis and inserting `step` [m]
/// on an arc of radius `radius` [m]: eq. (9), seed 004, p(k+1) = p(k) + R(k)·p_inc(k) with
/// R(k) = R_tip(k)·R_axis(alpha); the orientation turns by step/radius about the tip's y axis
/// (the arc's tangent at its end, which eq. 9 leaves implicit and the look-ahead needs).
TipPose predict(const TipPose& tip, double alpha, double step, double radius);

// -------------------------------------------------------------------------------------------
// [SECTION] online fit
// -------------------------------------------------------------------------------------------

/// The plane of a point set by principal component analysis (seed 004: "PCA ... to find the
/// plane where the deflection path is performed").
struct PlaneFit {
  bool ok = false;                               // false: fewer than 3 points
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  Eigen::Vector3d u = Eigen::Vector3d::UnitX();  // first principal axis (largest spread)
  Eigen::Vector3d v = Eigen::Vector3d::UnitY();  // second principal axis
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  // smallest spread
  Eigen::Vector3d variances = Eigen::Vector3d::Zero();  // along u, v, normal [m²]
};

/// Fits the plane through `pts` [m].
PlaneFit fit_plane(const std::vector<Eigen::Vector3d>& pts);

/// A least-squares circle in a plane.
struct CircleFit {
  bool ok = false;            // false: too few points or a degenerate set
  double curvature = 0.0;     // 1/radius [1/m]; 0 for a straight line
  double radius = 0.0;        // [m]; infinity for a straight line
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();  // [m] (meaningless when curvature is 0)
  double rms = 0.0;           // RMS geometric distance of the points to the circle [m]
  double curvature_std = 0.0;  // standard error of the curvature from the residuals [1/m]
};

/// Least-squares circle through 2-D points (Pratt's algebraic fit, which stays well posed as
/// the arc straightens: the curvature tends to 0 instead of the radius blowing up), with the
/// curvature's standard error from the residual variance and a local quadratic's covariance.
CircleFit fit_circle(const std::vector<Eigen::Vector2d>& pts);

/// An arc fitted to 3-D tip positions: PCA plane, then the circle of the projected points
/// (seed 004's online estimation).
struct ArcFit {
  PlaneFit plane;
  CircleFit circle;
};
ArcFit fit_arc(const std::vector<Eigen::Vector3d>& pts);

/// One tracked tip pose of a multi-block fit, with the robot readings taken with it.
struct TrackedPose {
  Eigen::Vector3d p = Eigen::Vector3d::Zero();  // measured tip position [m]
  Eigen::Matrix3d r = Eigen::Matrix3d::Identity();  // measured tip frame (see TipPose) [-]
  double insertion = 0.0;  // insertion joint reading [m]
  double roll = 0.0;       // axial rotation joint reading [rad]
};

/// The arc model fitted across blocks (see fit_span).
struct SpanFit {
  bool ok = false;             // false: too few poses, too short a span, or no convergence
  double curvature = 0.0;      // signed: > 0 bends towards the bevel [1/m]
  double curvature_std = 0.0;  // standard error from the residuals and the Jacobian [1/m]
  double rms = 0.0;            // RMS distance of the poses to the fitted model [m]
  double span = 0.0;           // insertion covered by the poses [m]
  int iterations = 0;          // Levenberg-Marquardt iterations
};

/// An Acus extension of seed 004's online estimation. The paper fits a circle to one block of
/// 30 poses (1.2 s, no rotation inside). At its 1 mm/s that is a 1.2 mm arc: its sagitta, about
/// 2 µm for a 100 mm radius, is far below any tracker's noise, so such a fit cannot resolve the
/// curvature (its curvature error exceeds the curvature). This fits one curvature to the poses
/// of several blocks instead. The rotations between the blocks are known from the robot's roll
/// readings, so the path is the model's chain of arcs, eq. (9), from pose to pose: at each pose
/// the recorded roll change is applied and the insertion since the last pose is inserted, times
/// a scale c (the tip's advance per unit of base insertion).
///
/// Unknowns, 7: the first pose's position (3), two small turns of its measured frame about its
/// x and y axes (the roll comes from the robot), the signed curvature, and c. They are solved
/// by Levenberg-Marquardt on the position residuals. The curvature's standard error comes from
/// σ²(JᵀJ)⁻¹, with σ² the residual variance. It reduces to a circle fit when no rotation lies
/// inside the span, and it stays well posed for a straight path: the curvature tends to 0 ± its
/// error, while a radius would blow up.
SpanFit fit_span(const std::vector<TrackedPose>& poses);

// -------------------------------------------------------------------------------------------
// [SECTION] fusion
// -------------------------------------------------------------------------------------------

/// The indirect feed-forward Kalman filter of seed 004 (Fig. 5): it estimates the error
/// e = r_on − r_off between the online and offline radii, modelled as a random walk in its
/// derivative (states e and ė, one step per fused measurement), and corrects the offline radius
/// with it: r = r_off + ê. Q = 0.01 and R = 0.1 as in the paper; the steady-state gain depends
/// only on Q/R, so the unit the radii are expressed in does not change it.
class IndirectKalman {
 public:
  /// `q` system noise (discrete white-noise acceleration intensity), `r` measurement noise.
  explicit IndirectKalman(double q = 0.01, double r = 0.1);
  /// One prediction + update with the measured error `e` [m]; returns the estimated error.
  double update(double e);
  /// Estimated error ê [m] (0 before any update).
  double error() const { return x_[0]; }
  /// The gain of the last update (position and rate rows).
  const Eigen::Vector2d& gain() const { return k_; }
  /// The fused radius r_off + ê [m].
  double fused(double r_off) const { return r_off + x_[0]; }
  int updates() const { return n_; }

 private:
  double q_, r_;
  Eigen::Vector2d x_ = Eigen::Vector2d::Zero();
  Eigen::Matrix2d p_;
  Eigen::Vector2d k_ = Eigen::Vector2d::Zero();
  int n_ = 0;
};

/// Steady-state gains (α, β) of the two-state filter above in closed form (Kalata's tracking
/// index λ = √(q/r) for a unit step): r_ = (4 + λ − √(8λ + λ²))/4, α = 1 − r_², β = 2(2 − α) −
/// 4√(1 − α). For tests and documentation.
Eigen::Vector2d steady_state_gain(double q, double r);

// -------------------------------------------------------------------------------------------
// [SECTION] search
// -------------------------------------------------------------------------------------------

/// Golden-section search of the minimum of `f` on [lo, hi] to within `tol`; `evaluations`
/// counts calls of f when given.
double golden_section(const std::function<double(double)>& f, double lo, double hi, double tol,
                      int* evaluations = nullptr);

/// The minimum of a periodic `f` on [-π, π): the best of `samples` evenly spaced angles
/// brackets it and golden-section search refines it within the neighbouring samples.
double minimise_angle(const std::function<double(double)>& f, int samples, double tol,
                      int* evaluations = nullptr);

/// Eq. (10), seed 004: J = ‖p̂(k+1) − p_path(k+1) + p̂(k+2) − p_path(k+2)‖ for the rotations
/// `a1`, `a2` [rad] applied at steps k and k+1 of length `step` [m] on radius `radius` [m].
/// `path_at` gives the path point at the depth of a predicted tip.
double lookahead_cost(const TipPose& tip, double a1, double a2, double step, double radius,
                      const std::function<Eigen::Vector3d(const Eigen::Vector3d&)>& path_at);

/// The two rotations minimising eq. (10) (nested golden-section searches: the outer over the
/// rotation at k, the inner over the one at k+1).
struct RotationPlan {
  double alpha = 0.0;       // rotation to apply now [rad], in [-π, π)
  double alpha_next = 0.0;  // the one planned for the next step [rad]
  double cost = 0.0;        // J [m]
  int evaluations = 0;
};
RotationPlan plan_rotations(const TipPose& tip, double step, double radius,
                            const std::function<Eigen::Vector3d(const Eigen::Vector3d&)>& path_at);

// -------------------------------------------------------------------------------------------
// [SECTION] path
// -------------------------------------------------------------------------------------------

/// A planned path: points from the entry to the target at (about) equal spacing along depth.
struct PlannedPath {
  std::vector<Eigen::Vector3d> points;  // [m]
  std::vector<double> depth;            // depth of each point along the insertion axis [m]
  double max_curvature = 0.0;           // largest curvature of the path [1/m]
  bool reachable = true;                // false: the target was moved to the reachable set
  Eigen::Vector3d planned_target = Eigen::Vector3d::Zero();  // where the path ends [m]
  std::vector<std::string> warnings;
};

/// Plans the path from `entry` along `axis` (unit) to `target`, passing `obstacles` with
/// `clearance` [m] on their side away from the target line: lateral offsets are clamped cubic
/// splines of depth (tangent along the axis at the entry, natural at the target) through the
/// entry, one via point per obstacle near the line, and the target; points every `spacing` [m]
/// (seed 004: 1.2 mm). A target or via point the needle cannot reach with radius `min_radius`
/// [m] (lateral offset beyond r − √(r² − d²) at depth d) is pulled onto that bound, with a
/// warning: a best-effort plan.
PlannedPath plan_path(const Eigen::Vector3d& entry, const Eigen::Vector3d& axis,
                      const Eigen::Vector3d& target, const std::vector<ObstacleSphere>& obstacles,
                      double clearance, double spacing, double min_radius);

/// The path point at depth `d` along the path's axis (linear between points; beyond the end,
/// continued along the last segment).
Eigen::Vector3d path_point_at_depth(const PlannedPath& path, double d);

// -------------------------------------------------------------------------------------------
// [SECTION] the assistant
// -------------------------------------------------------------------------------------------

/// A layer of the method's own tissue model (from the mould or a pre-operative scan; may
/// differ from the truth: model mismatch).
struct ModelLayer {
  double top_depth = 0.0;       // depth of the layer's top below the entry surface [m]
  double young_modulus = 25e3;  // the method's (ARFI) estimate [Pa]
};

/// Settings of the method; defaults are the paper's.
struct MoreiraParams {
  std::vector<ModelLayer> layers{ModelLayer{}};  // the method's layer map
  double period = 1.2;            // steering and online-estimation period [s]
  double tracking_rate = 25.0;    // tip poses are resampled at this rate [Hz]
  int window = 30;                // tip poses in one online fit
  double insertion_speed = 1e-3;  // commanded insertion speed [m/s] (for the step length)
  double path_spacing = 1.2e-3;   // spacing of the planned path's points [m]
  double clearance = 2e-3;        // distance kept from an obstacle's surface [m]
  double kalman_q = 0.01;         // system noise covariance
  double kalman_r = 0.1;          // measurement noise covariance
  double fit_gate = 0.5;          // an online fit is fused only when its curvature's standard
                                  // error is below this fraction of the offline curvature
  int fit_blocks = 1;             // blocks (periods) of poses per online fit: 1 is the paper's
                                  // one-block PCA + circle fit, more uses fit_span (Acus)
  double stale_after = 0.25;      // no fresh tip for this long: the assistance is stale [s]
  bool use_online = true;         // false: the offline radius only (an ablation)
};

/// One entry of the curvature history (for the paper's Fig. 8).
struct CurvatureRecord {
  double time = 0.0;        // [s]
  double depth = 0.0;       // tip depth along the axis [m]
  double r_offline = 0.0;   // [m]
  double r_online = 0.0;    // [m]; NaN when the fit was not usable
  bool online_used = false; // the fit passed the gate and was fused
  double r_fused = 0.0;     // [m]
};

/// The seed-004 steering assistant: every `period` it fits the last `window` tip poses (taken
/// at `tracking_rate` from the tracker's samples), fuses the online radius with the offline
/// one of the layer the tip is in, and plans the two rotations; its suggestion is the
/// remaining axial rotation to the planned roll and the insertion over the next period.
class MoreiraAssistant final : public Assistant {
 public:
  explicit MoreiraAssistant(MoreiraParams p);
  const char* name() const override { return "moreira-curvature"; }
  Assistance update(const Measurements& m) override;

  /// Plans the path (on the first update, or now when called); exposed for tests.
  const PlannedPath& path() const { return path_; }
  const std::vector<CurvatureRecord>& curvature_history() const { return history_; }
  /// The offline radius of the method's layer at depth `d` [m].
  double offline_radius_at(double d) const;
  /// Roll the method has commanded so far (sum of its applied rotations) [rad].
  double planned_roll() const { return planned_roll_; }
  int decisions() const { return decisions_; }

 private:
  struct Sample {
    double time;
    Eigen::Vector3d p, d;
  };
  void plan(const Measurements& m);
  TipPose tip_pose(const Sample& s, const Pose& base) const;
  void decide(const Measurements& m);

  MoreiraParams p_;
  IndirectKalman filter_;
  PlannedPath path_;
  bool planned_ = false;
  Eigen::Vector3d axis_ = -Eigen::Vector3d::UnitZ(), entry_ = Eigen::Vector3d::Zero();
  std::vector<Sample> samples_;        // resampled tip poses since the last rotation
  std::vector<TrackedPose> span_;      // resampled poses of the last fit_blocks blocks
  double last_sample_time_ = -1e9;     // time of the last resampled pose [s]
  double last_em_time_ = -1e9;         // tracker time stamp of the last pose taken [s]
  double next_decision_ = 0.0;         // [s]
  double planned_roll_ = 0.0;          // target roll of the base [rad]
  double last_radius_ = 0.0;           // radius used for the last plan [m]
  RotationPlan last_plan_;
  std::vector<CurvatureRecord> history_;
  std::vector<Eigen::Vector3d> predicted_;
  int decisions_ = 0;
};

}  // namespace acus::guidance::moreira
