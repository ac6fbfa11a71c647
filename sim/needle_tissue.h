#pragma once
// Needle–tissue interaction by constraints (issue 4): the free-motion / constraint-correction
// pipeline of seed 000 (Adagolodjo et al., after SOFA and Courtecuisse et al.), with the force
// phases of seed 002 (deformation before puncture, a drop at puncture, friction growing with
// the inserted length) and seed 002's constraint distance between sliding points.
//
// One step (Simulation::step calls the stages in this order, each timed):
//   FM  free motion: the tissue (implicit Euler, sim/tissue_solver.h) and the needle
//       (co-rotational Timoshenko beam, sim/timoshenko_beam.h, base clamped to the robot pose)
//       advance without each other: u_free.
//   CD  constraint definition at the free positions: the tip touching the tissue surface
//       (Bullet, sim/collision.h), the tissue material point the tip cuts from (point location
//       in a bounding-volume tree), the sliding points along the inserted shaft. Each point
//       gives 1–3 rows with directions e_r: violation δ_r = e_r·(p_needle − p_tissue).
//   CC  compliance W = H A⁻¹ Hᵀ = W_needle + W_tissue: the needle's through its banded factor,
//       the tissue's through its CHOLMOD factor, per material point X_p = A⁻¹ N_p (3 columns)
//       cached while the factor is unchanged (a material point never changes its element or
//       barycentric weights), and W_pq = N_pᵀ X_q.
//   SC  projected Gauss–Seidel on δ = δ_free + W λ with the row laws (sim/constraint_solver.h),
//       warm-started from the last step's forces.
//   correction  u = u_free + A⁻¹ Hᵀ λ for both bodies (velocities gain Δu/h), then the events:
//       puncture, layer changes, sliding points created every constraint distance and released
//       ahead of a retracting tip.
//
// Row laws:
//   contact (before the puncture of a layer's boundary): one unilateral row along the
//       surface normal; the layer is punctured when its force exceeds the layer's puncture
//       force.
//   tip (inside): two bilateral rows across the cutting direction d (the tip cannot cut
//       sideways) and one axial row bounded by the resistance of the tissue ahead:
//       λ ∈ [−F, 0] with F the layer's puncture force while its boundary is intact (the tip
//       presses the tissue, which deforms) and its cutting force once punctured (the tip cuts:
//       the force drops). The axial violation is the tip's advance past its tissue point this
//       step.
//   sliding point: two bilateral rows across the shaft and one axial friction row. Friction
//       law: stick–slip with a constant limit (Karnopp's model): the tissue point sticks to the
//       shaft while the axial force is below F_f = (friction per length of its layer) ×
//       (constraint distance) and slips at F_f. The total friction thus grows linearly with
//       the inserted length, as seed 002 measures; it does not depend on the lateral force
//       (so an unbent needle still feels it, as in gelatin).
//
// Signs: λ_r is the force on the needle along e_r (the tissue gets −e_r λ_r); base_force is the
// sum of these forces on the needle, what a force sensor between the robot and the needle reads
// (tissue side; the needle's own weight and inertia excluded).

#include <Eigen/Core>
#include <memory>
#include <string>

#include "sim/constraint_solver.h"
#include "sim/core/pose.h"
#include "sim/model.h"
#include "sim/state.h"
#include "sim/timoshenko_beam.h"

namespace acus::sim {

class TissueSolver;

using Vec6d = Eigen::Matrix<double, 6, 1>;

/// The last step's constraint problem, as the haptic loop re-solves it (issue 4 item 7):
/// between two FE steps a base pose b' changes the free violations by G·(δt, δθ) (the needle
/// follows its base rigidly in free motion), and W stays.
struct HapticProblem {
  Eigen::MatrixXd W;              // compliance (m x m) [m/N]
  Eigen::VectorXd delta_free;     // free violation at the step's base pose (m) [m]
  ConstraintRows rows;            // row laws
  Eigen::VectorXd lambda;         // the step's solution (warm start) [N]
  Eigen::MatrixXd G;              // (m x 6) d δ_free / d(δt, δθ) of the base [m/m, m/rad]
  Eigen::Matrix3Xd direction;     // e_r, force direction on the needle (3 x m)
  Eigen::Matrix3Xd arm;           // row point − base position (3 x m) [m]
  Pose base = Pose::Identity();   // the step's base pose
  PgsSettings settings;
  int rows_count() const { return static_cast<int>(delta_free.size()); }
};

/// Force at haptic rate: holds a HapticProblem and re-solves it for new base poses with a few
/// warm-started Gauss–Seidel sweeps, without allocating (after the first set()).
class HapticForce {
 public:
  /// Copies the problem in; false (and no force until the next set) when it is invalid.
  bool set(const HapticProblem& p);
  /// The wrench on the needle from the tissue [N, N m about the step's base position] for the
  /// base pose `base`; zero when there is no problem or the pose is not finite.
  Vec6d wrench(const Pose& base, int sweeps = 10);
  /// Rows of the held problem.
  int rows() const { return solver_.rows(); }

 private:
  ConstraintSolver solver_;
  Eigen::MatrixXd g_;
  Eigen::Matrix3Xd dir_, arm_;
  Eigen::VectorXd free0_, free_;
  Pose base_ = Pose::Identity();
  bool valid_ = false;
};

/// The needle tip's response to a small motion of the base, from the last step's constraint
/// problem only (seed 000, "the Jacobian of the simulation in the constraint space", J[:, i] from
/// a perturbation of DOF i): a base motion shifts the free violation by G δX (plus the elastic
/// response of the free motion to the loads it turns), the constraint problem is re-solved with
/// the same W (no refactorisation, no new free motion) keeping the step's active set, which
/// makes the re-solve linear and the Jacobian its exact derivative while no row changes state;
/// the tip moves rigidly with the base plus the needle's compliance times the change of forces.
struct TipJacobian {
  bool ok = false;
  std::string problem;                                  // why not, when !ok
  Eigen::Vector3d tip = Eigen::Vector3d::Zero();        // tip position after the step [m]
  Eigen::Vector3d direction = Eigen::Vector3d::UnitZ(); // tip tangent (unit)
  // d(tip, direction) / d(δt, δθ) of the base: rows 0-2 position [m/m, m/rad], rows 3-5
  // direction [1/m, 1/rad]; columns: base translation x, y, z, then rotation vector x, y, z
  // (world frame, about the base position)
  Eigen::Matrix<double, 6, 6> J = Eigen::Matrix<double, 6, 6>::Zero();
  int solves = 0;                                       // constraint re-solves (one per DOF,
                                                        // 0 without rows)
  int free_rows = 0;                                    // rows of the active set not at a bound
};

/// What the interaction stages of the last step did.
struct InteractionReport {
  bool ok = true;
  std::string problem;          // why a stage failed
  int rows = 0;                 // constraint rows
  int points = 0;               // constraint points (contact, tip, sliding)
  int iterations = 0;           // PGS sweeps
  double residual = 0.0;        // PGS residual [m]
  bool converged = true;        // PGS met its tolerance
  int tissue_columns = 0;       // tissue compliance columns computed this step (cache misses)
  double needle_fm_seconds = 0.0;
  double cd_seconds = 0.0, cc_seconds = 0.0, sc_seconds = 0.0, correction_seconds = 0.0;
};

/// A layer's needle–tissue interaction law, the part of a Material that acts only on constraint
/// rows (the tip's axial bound and the sliding points' friction bound): it can change between
/// two steps without a refactorisation, unlike the layer's E, ν or ρ, which are in the tissue's
/// system matrix (seed 002: "parametrization of the real-time simulation"). SI units.
struct LayerInteraction {
  double puncture_force = 1.0;  // the tip's axial bound while the layer is intact [N]
  double cutting_force = 0.5;   // the tip's axial bound once it is punctured [N]
  double friction = 20.0;       // axial friction per inserted length [N/m]; one sliding point
                                // slips at friction × constraint distance
};

/// The interaction part of `m`.
LayerInteraction layer_interaction_of(const Material& m);

/// Empty when `li` can be the interaction of layer `k` of `model` (0 <= k < layers, the layer
/// not rigid, every value finite and >= 0); else why not, naming the layer and the field.
std::string check_layer_interaction(const Model& model, int k, const LayerInteraction& li);

/// The needle and its constraints with the tissue, bound to one model.
class NeedleTissue {
 public:
  explicit NeedleTissue(const Model& model);
  ~NeedleTissue();
  NeedleTissue(const NeedleTissue&) = delete;
  NeedleTissue& operator=(const NeedleTissue&) = delete;

  /// The needle straight at `base`, at rest, no contact; interaction state cleared.
  void reset(State& s, const Pose& base) const;

  /// Before FM: the last step's constraint forces become external loads of both bodies'
  /// free motions (tissue: state.f_ext), so that the free motion is already close to the
  /// constrained one and the correction is small (the tissue's extrapolated PCG guess stays
  /// good); SC then solves for the total forces and the correction applies the difference.
  void apply_predicted_forces(State& s);
  /// FM (needle part): clamps the base to `base` and makes one implicit Euler step of the
  /// needle under gravity. False (with report().problem) when the beam solve fails.
  bool free_motion(State& s, const Pose& base, double h);
  /// CD: builds the constraint points and rows at the free positions.
  void define(State& s);
  /// CC: W = W_needle + W_tissue. False when the tissue has no factor.
  bool compliance(TissueSolver& tissue);
  /// SC: projected Gauss–Seidel (a non-converged solve is reported, not fatal).
  bool solve();
  /// Correction of both bodies and the events (puncture, layers, sliding points), base force.
  void correct(State& s, TissueSolver& tissue, double h);

  /// The tissue under a pressing tip failed (the correction inverted elements): the layer it
  /// presses on is punctured now, with a "puncture" event marked as a rupture. False when the
  /// tip was not pressing on an intact layer (then the failure is a real one).
  bool rupture(State& s) const;

  /// Changes layer k's interaction law from the next step on (CD builds the rows from it): the
  /// tip's axial bound, the friction bound of the sliding points in that layer (including those
  /// made before the change) and the puncture test. False, with `error` set and nothing
  /// changed, when check_layer_interaction refuses it. The Model is not changed (see
  /// Simulation::set_layer_interaction, which keeps both in step).
  bool set_layer_interaction(int k, const LayerInteraction& li, std::string* error = nullptr);
  /// Layer k's interaction law as used now (the Model's until set_layer_interaction).
  const LayerInteraction& layer_interaction(int k) const;

  const InteractionReport& report() const;
  /// The last step's problem for HapticForce (empty when there are no rows).
  const HapticProblem& haptic_problem() const;
  /// The tip Jacobian of the last step (see TipJacobian); `s` is the state after that step.
  TipJacobian tip_jacobian(const State& s) const;
  /// The needle beam (section, stiffness, point_at).
  const TimoshenkoBeam& beam() const;
  /// Dense W of the last step (m x m).
  const Eigen::MatrixXd& compliance_matrix() const;
  /// ‖W − W_exact‖_F / ‖W_exact‖_F of the last step, W_exact with every tissue column
  /// recomputed from the tissue's current factor (what the column cache approximates; costs
  /// 3 solves per constraint point: for tests and `acus bench`).
  double compliance_error(TissueSolver& tissue) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Tip depth below the rest entry surface (the model's top, z max) [m].
double tip_depth(const Model& model, const Eigen::Vector3d& tip);

}  // namespace acus::sim
