#pragma once
// Cross-entropy-method (CEM) planning over an FE model and a tracker that follows the plan from
// EM tip feedback (seed 003, Chang et al., section II-F; its ref. [28], Wang et al. 2024).
//
// The device (seed 003, II-C/II-D): a 2-DOF needle driver (insertion, axial rotation fixed at
// 0° or 180°) behind a needle guide on a lateral linear stage. Here the guide's motion is a
// translation of the needle base perpendicular to the insertion axis, in the bevel's plane
// (the base frame's x axis, towards which the bevel bends the path at 0°).
//
// The plan: K segments along the insertion; segment k advances the needle by ℓ_k while the
// guide moves by Δg_k (simultaneously, "contour mode"), after rotating the needle to r_k ∈
// {0°, 180°} with the insertion paused ("rotation is performed before insertion", seed 003).
// CEM: N plans per iteration sampled from a Gaussian per segment for ℓ and Δg and a Bernoulli
// per segment for r; each plan runs forward through the whole insertion in a coarse FE model (its
// own sim::Simulation, E and mesh differ from the truth); the elites (lowest cost) refit the
// means, standard deviations and probabilities, smoothed; iterate until converged or a cap.
//
// The cost, eqs. (1)–(5) of seed 003:
//   J = J_f(X_f) + Σ_s J_s(X_s, U_s) + J_obs                                  (1)
//   J_f   = w_t |tip_f − target|² + w_c · compression(X_f)   (targeting, tissue compression)
//   J_s   = w_g Δg_s² + w_r 1(r_s ≠ r_{s−1})                  (guide motion, rotations)
//   J_obs = α J_in + β J_dist                                                 (2)
//   J_in   = Σ_n Σ_m 1(x_n ∈ O_m)                                             (3)
//   J_dist = Σ_n Σ_m max(0, d_thresh − d(x_n, O_m))                           (4)
//   d(x_n, O_m) = min_i |x_n − o_m^(i)|                                       (5)
// with x_n the needle's nodes in the final state (refined to `needle_point_spacing` along the
// shaft, so a narrow structure between two beam nodes is not missed) and O_m obstacle m as a
// point set (sampled sphere or cylinder surface) with the solid it bounds for the inside test.
//
// The tracker (seed 003 cites a hybrid MPC + bang-bang controller, ref. [28]; this is a
// documented reading of it, not a copy): the insertion advances at the set speed and stops when
// the EM tip reaches the target's depth; the guide follows the plan's guide motion (feed-
// forward, by insertion travel); the bevel is chosen by a two-option model-predictive step at
// every fresh EM sample: the terminal lateral position at the target depth is predicted for
// each bevel side with a circular arc from the EM tip's position and direction,
//   x_T(σ) = x + θ r + ½ σ κ r²         (σ = ±1 the side the bevel bends to, r remaining depth)
// (κ the model's curvature, calibrated by one straight rollout of the planning model). While the
// prediction with the plan's bevel stays within `band` of the target the plan's rotation is
// kept; beyond it the bevel is switched bang-bang to the side whose prediction is nearer the
// target (at most once per `min_flip_travel` of insertion, none in the last `freeze_depth`).
// With obstacles, until the tip is below the deepest obstacle point the tracker follows the
// planned path instead (which goes round them): the same two-option step with the prediction at
// the look-ahead depth d + H (H = `obstacle_horizon`) against the plan's tip there, the plan's
// bevel while the deviation predicted there stays within `band`; then it aims at the target.
// Constraint of the step: a side whose arc over the next H of depth comes within
// `obstacle_margin` of an obstacle is not taken when the other side's does not.

#include <Eigen/Core>
#include <atomic>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "guidance/assistant.h"
#include "sim/core/pose.h"
#include "sim/model.h"

namespace acus::guidance {

/// An obstacle O_m of seed 003 as a set of points o_m^(i), with the solid they sample (a sphere
/// or a capped cylinder) for the inside test of eq. (3).
struct PointObstacle {
  enum class Shape { Sphere, Cylinder };
  Shape shape = Shape::Sphere;
  Eigen::Vector3d a = Eigen::Vector3d::Zero();  // sphere centre, or cylinder axis start [m]
  Eigen::Vector3d b = Eigen::Vector3d::Zero();  // cylinder axis end (unused for a sphere) [m]
  double radius = 0.0;                          // [m]
  std::vector<Eigen::Vector3d> points;          // o_m^(i): sampled surface points [m]
  /// True when x is inside or on the solid (the indicator of eq. (3)).
  bool contains(const Eigen::Vector3d& x) const;
};

/// Samples a sphere's surface with points about `spacing` apart (latitude rings).
PointObstacle sample_sphere(const ObstacleSphere& sphere, double spacing);
/// Samples a capped cylinder's surface (axis a → b, radius) with points about `spacing` apart.
PointObstacle sample_cylinder(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double radius,
                              double spacing);

/// d(x, O) = min_i |x − o^(i)| (eq. (5), seed 003); +inf for an obstacle without points [m].
double obstacle_distance(const Eigen::Vector3d& x, const PointObstacle& o);
/// J_in = Σ_n Σ_m 1(x_n ∈ O_m) (eq. (3), seed 003).
int obstacle_inside_count(const std::vector<Eigen::Vector3d>& needle_points,
                          const std::vector<PointObstacle>& obstacles);
/// J_dist = Σ_n Σ_m max(0, d_thresh − d(x_n, O_m)) (eq. (4), seed 003) [m].
double obstacle_proximity(const std::vector<Eigen::Vector3d>& needle_points,
                          const std::vector<PointObstacle>& obstacles, double d_thresh);
/// The needle polyline resampled so that neighbouring points are at most `spacing` apart
/// (the original nodes kept, points added on each segment).
std::vector<Eigen::Vector3d> refine_polyline(const std::vector<Eigen::Vector3d>& nodes,
                                             double spacing);
/// Tissue compression of a state: mean over the tissue nodes of |x − X| (displacement from
/// rest) [m].
double tissue_compression(const Eigen::Matrix3Xd& x, const Eigen::Matrix3Xd& rest);

/// Where the driver and the needle are: the tip starts `standoff` before `entry` on `axis`.
struct DriverGeometry {
  Eigen::Vector3d entry = Eigen::Vector3d::Zero();       // entry point on the skin [m]
  Eigen::Vector3d axis = -Eigen::Vector3d::UnitZ();      // insertion direction (unit)
  double needle_length = 0.11;                           // base to tip [m]
  double standoff = 0.001;                               // tip before the entry at travel 0 [m]
  /// The lateral (guide) direction: the base frame's x axis at 0° rotation (the bevel side).
  Eigen::Vector3d lateral() const;
  /// The needle base pose for an insertion travel [m], rotation [rad] and guide offset [m].
  Pose base_pose(double travel, double rotation, double guide) const;
  /// Depth of a point along the axis below the entry [m].
  double depth(const Eigen::Vector3d& p) const { return (p - entry).dot(axis.normalized()); }
};

/// A plan: K segments along the insertion.
struct CemPlan {
  std::vector<double> insertion;  // ℓ_k: advance of segment k [m] (segment 0 also covers the
                                  // standoff before the entry)
  std::vector<int> flip;          // r_k: 0 (bevel at 0°) or 1 (180°) during segment k
  std::vector<double> guide;      // Δg_k: guide motion during segment k [m]
  int segments() const { return static_cast<int>(insertion.size()); }
};

/// One driver command per FE step (the plan turned into a schedule).
struct DriverCommand {
  double travel = 0.0;    // insertion travel from the start [m]
  double rotation = 0.0;  // axial rotation [rad]
  double guide = 0.0;     // guide offset from the start [m]
};

/// The cost of one plan, term by term (eqs. (1)–(5), seed 003), all weighted except the raw
/// figures at the end.
struct CemCost {
  double target = 0.0;       // w_t |tip_f − target|²
  double compression = 0.0;  // w_c · compression
  double guide = 0.0;        // Σ_s w_g Δg_s²
  double rotation = 0.0;     // Σ_s w_r 1(r_s ≠ r_{s−1})
  double inside = 0.0;       // α J_in
  double proximity = 0.0;    // β J_dist
  double total = 0.0;        // J
  // raw figures
  double target_error = 0.0;   // |tip_f − target| [m]
  double compression_m = 0.0;  // mean nodal displacement [m]
  int inside_count = 0;        // J_in
  double min_obstacle_distance = 0.0;  // min over needle points and obstacles [m] (inf: none)
  bool failed = false;         // the model simulation diverged (J = +inf)
};

/// Weights and limits of the planner and the tracker (plain, SI, no scenario needed).
struct CemSettings {
  // plan
  int segments = 4;                  // K
  double insertion_speed = 0.005;    // [m/s]
  double max_roll_speed = 12.566;    // axial rotation speed (720°/s) [rad/s]
  double max_guide = 0.008;          // |guide offset| limit of the stage [m]
  // CEM
  int samples = 12;                  // N plans per iteration
  int elites = 3;                    // kept per iteration
  int max_iterations = 4;            // cap
  double smoothing = 0.7;            // new = s · elite fit + (1 − s) · old
  double initial_guide_std = 1.5e-3; // σ of Δg at the start [m]
  double initial_insertion_std = 1.0e-3;  // σ of ℓ at the start [m]
  double initial_flip_probability = 0.5;
  double min_std = 0.05e-3;          // floor of the σs while iterating [m]
  double converged_std = 0.1e-3;     // converged: every σ below this and every p within
  double converged_probability = 0.05;  // this of 0 or 1
  int workers = 2;                   // threads (one simulation each); fixed, not the machine's
                                     // core count, so that results do not depend on it
  uint64_t seed = 1;                 // sampling seed
  const std::atomic<bool>* cancel = nullptr;  // set and true: planning stops before the next
                                     // sample (the result is the best so far, `cancelled`)
  // cost (eqs. (1)–(5))
  double w_target = 1e6;             // w_t [1/m²]: 1 mm of error costs 1
  double w_compression = 2e3;        // w_c [1/m]: 0.5 mm mean displacement costs 1
  double w_guide = 2e4;              // w_g [1/m²]: a 2 mm guide move costs 0.08
  double w_rotation = 0.05;          // w_r per flip of the bevel
  double alpha = 100.0;              // α per needle point inside an obstacle
  double beta = 1e3;                 // β [1/m]: per needle point, 1 mm inside d_thresh costs 1
  double d_thresh = 1.5e-3;          // d_thresh [m]
  double needle_point_spacing = 1e-3;  // refinement of the needle nodes for J_obs [m]
  double unreachable_error = 1.5e-3; // a best plan missing by more than this → warning [m]
  // tracker
  double band = 0.3e-3;              // predicted terminal error kept without a flip [m]
  double min_flip_travel = 2e-3;     // insertion between two tracker flips [m]
  double freeze_depth = 2e-3;        // no tracker flip within this of the target depth [m]
  double stale_after = 0.15;         // tip sample age that stops the motion [s]
  double obstacle_horizon = 8e-3;    // depth over which the tracker checks its arcs against the
                                     // obstacles [m]
  double obstacle_margin = 0.4e-3;   // an arc point nearer than this to an obstacle point (or in
                                     // it) is a collision [m] (needle radius plus a margin)
  double control_period = 0.02;      // assumed period of the first update [s] (later ones use
                                     // the measured time between updates)
};

/// What the forward run of one plan in a model produced.
struct CemRollout {
  CemCost cost;
  std::vector<Eigen::Vector3d> tip_path;     // tip after every step [m]
  std::vector<DriverCommand> commands;       // the schedule that was run
  std::vector<Eigen::Vector3d> needle_final; // needle nodes at the end, base first [m]
  Eigen::Vector3d tip_final = Eigen::Vector3d::Zero();
};

/// The planner's result.
struct CemPlanResult {
  CemPlan plan;
  CemRollout rollout;             // the best plan's rollout in the planning model
  int iterations = 0;
  int samples = 0;                // plans simulated (all iterations)
  bool converged = false;
  double wall_seconds = 0.0;
  double curvature = 0.0;         // κ of the planning model (straight rollout) [1/m], signed
                                  // (> 0: towards +lateral at 0°)
  std::vector<double> best_cost;  // best J after each iteration
  std::vector<std::string> warnings;
  bool cancelled = false;         // stopped through CemSettings::cancel
};

/// Turns a plan into one command per time step h (rotation first, then insertion with the
/// guide moving in proportion, per segment).
std::vector<DriverCommand> plan_schedule(const CemPlan& plan, const CemSettings& s, double h);

/// The step costs Σ_s J_s of a plan (guide motion and rotations, eq. (1)); `out` gets them.
void plan_step_costs(const CemPlan& plan, const CemSettings& s, CemCost& out);

/// J_f and J_obs of a final state (eqs. (1)–(5)) added into `out`, and its total.
void final_costs(const Eigen::Vector3d& tip, const std::vector<Eigen::Vector3d>& needle_nodes,
                 double compression, const Eigen::Vector3d& target,
                 const std::vector<PointObstacle>& obstacles, const CemSettings& s,
                 CemCost& out);

/// Runs a plan forward in a fresh simulation of `model` (the needle at the schedule's start).
CemRollout rollout_plan(const sim::Model& model, const DriverGeometry& g, const CemPlan& plan,
                        const Eigen::Vector3d& target, const std::vector<PointObstacle>& obstacles,
                        const CemSettings& s);

/// The cross-entropy planner over a model (copied; one simulation per sample and worker).
CemPlanResult cem_plan(const sim::Model& model, const DriverGeometry& g,
                       const Eigen::Vector3d& target, const std::vector<PointObstacle>& obstacles,
                       const CemSettings& s);

/// Everything the assistant needs, without a scenario (the app fills it from one).
struct CemAssistantParams {
  DriverGeometry geometry;
  Eigen::Vector3d target = Eigen::Vector3d::Zero();  // [m]
  std::vector<PointObstacle> obstacles;
  CemSettings settings;
};

/// The tracker's numbers of the last update (for logs and plots).
struct CemTrackStep {
  DriverCommand command;            // what it commands now
  double reference_lateral = 0.0;   // plan's tip at the EM tip's depth, lateral [m]
  double predicted_keep = 0.0;      // x_T with the current bevel − target lateral [m]
  double predicted_flip = 0.0;      // x_T with the other bevel − target lateral [m]
  bool flipped = false;             // the tracker switched the bevel in this update
  bool done = false;                // the EM tip reached the target depth
};

/// The CEM planner and tracker behind guidance::Assistant.
class CemPlanningAssistant final : public Assistant {
 public:
  /// `planning_model` is the planner's own (coarse, mismatched) model.
  CemPlanningAssistant(const CemAssistantParams& params, sim::Model planning_model);
  ~CemPlanningAssistant() override;

  const char* name() const override { return "cem-planning"; }

  /// Runs the planner now (update() does on its first call otherwise).
  const CemPlanResult& plan();
  /// Uses a plan made elsewhere (tests, a replay).
  void set_plan(CemPlanResult result);
  bool planned() const { return planned_; }
  /// The parameters it was built with.
  const CemAssistantParams& params() const { return p_; }
  const CemPlanResult& plan_result() const { return result_; }

  /// One tracker update: returns the assistance; command() is the next driver command.
  Assistance update(const Measurements& m) override;

  const DriverCommand& command() const { return cmd_; }
  Pose command_pose() const;
  const CemTrackStep& last_step() const { return last_; }

 private:
  double plan_guide_at(double travel) const;
  Eigen::Vector3d plan_tip_at_depth(double depth) const;

  CemAssistantParams p_;
  sim::Model model_;
  CemPlanResult result_;
  bool planned_ = false;
  DriverCommand cmd_;          // current command
  int bevel_ = 0;              // 0/1 currently chosen by the tracker
  bool overridden_ = false;    // the tracker has taken the bevel from the plan
  double last_flip_travel_ = -1.0;
  double last_sample_time_ = -1.0;
  double last_update_time_ = -1.0;
  double clear_depth_ = 0.0;   // below this depth no obstacle remains ahead [m]
  double rotation_target_ = 0.0;
  bool done_ = false;
  CemTrackStep last_;
};

}  // namespace acus::guidance
