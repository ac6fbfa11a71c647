#pragma once
// sim::Simulation: owns a Model and its State and advances them one fixed step at a time
// through named, timed stages (DESIGN.md: FM -> CD -> CC -> SC -> correction).
//
// The step: FM (the tissue's implicit Euler step, sim/tissue_solver.h, with its sub-stages
// assemble / factorise / solve; the needle beam's), then the needle–tissue constraint stages
// CD, CC, SC and the correction (sim/needle_tissue.h), then the stress. With the interaction
// disabled the needle is a kinematic straight shaft that does not touch the tissue.

#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include "sim/model.h"
#include "sim/snapshot.h"
#include "sim/state.h"

namespace acus::sim {

class TissueSolver;
class NeedleTissue;
struct LayerInteraction;

/// Inputs of one step.
struct StepInputs {
  Pose needle_base = Pose::Identity();  // commanded needle base (robot end-effector) pose
};

/// What the last step did (counted numerics, shown to the operator).
struct StepReport {
  bool ok = true;            // false when the step failed even at the smallest sub-step
  int halvings = 0;          // how often the step was retried with a halved time step
  int bad_element = -1;      // the element that failed, if any
  std::string problem;       // why it failed (names the step and element)
  int cg_iterations = 0;     // PCG iterations of the tissue solve
  int tissue_solves = 0;     // the tissue solve's forward + backward solves with its factor
  double guess_residual = -1.0;  // relative residual of the tissue PCG's starting point
  bool from_guess = false;   // the tissue PCG started from its history guess
  bool factorised = false;   // a factorisation happened on the step's thread
  double residual = 0.0;     // relative residual of the tissue solve
  int constraint_rows = 0;           // needle–tissue constraint rows
  int constraint_iterations = 0;     // PGS sweeps
  double constraint_residual = 0.0;  // PGS residual [m]
  bool constraint_converged = true;  // false: the PGS hit its iteration cap (flagged, not fatal)
};

/// The surface topology a Simulation publishes in its snapshots for `model` (boundary
/// triangles, then the inner layer interfaces; every tetrahedron with its layer). Public for
/// tools that draw a model without simulating it (tests/bench/frame_profile.cpp).
std::shared_ptr<const SurfaceTopology> make_surface_topology(const Model& model);

/// The simulation.
class Simulation {
 public:
  /// Takes ownership of the model; the needle starts at `initial_base`. With
  /// model.solver.start_at_equilibrium the tissue starts settled under gravity.
  Simulation(Model model, const Pose& initial_base);
  ~Simulation();
  Simulation(const Simulation&) = delete;
  Simulation& operator=(const Simulation&) = delete;

  /// Advances one time step of model().solver.time_step seconds. When paused (a step failed
  /// after every retry) it does nothing until reset().
  void step(const StepInputs& inputs);

  /// Returns to the initial state with the needle at the initial base pose, with the solvers
  /// rebuilt (no factor, PCG history or compliance cache from before), so that the steps after
  /// a reset repeat those of a fresh simulation exactly (with a deterministic refactorisation
  /// policy). Costs what construction costs (a factorisation; the initial equilibrium again).
  void reset();

  /// Changes layer k's needle–tissue interaction (puncture force, cutting force, friction per
  /// length: sim/needle_tissue.h, LayerInteraction) from the next step on, between steps, with
  /// no refactorisation: they bound constraint rows only. model().layers[k] follows, so that
  /// model() stays what the simulation runs and a reset() keeps the change. Young's modulus,
  /// ν and ρ stay as built (they are in the tissue's factor: change them by building a new
  /// Simulation). False, with `error` naming the layer and field, and nothing changed, for a
  /// bad layer index, a rigid layer, a negative or non-finite value, or a model without
  /// interaction.
  bool set_layer_interaction(int k, const LayerInteraction& li, std::string* error = nullptr);

  /// Copies the current state into `out` (reusing its storage).
  void fill_snapshot(Snapshot& out) const;

  const Model& model() const { return model_; }
  const State& state() const { return state_; }
  const StepReport& last_report() const { return report_; }
  /// True after a step failed at every retry; the message is in last_report().problem.
  bool paused() const { return paused_; }
  /// The needle–tissue coupling (null when model().interaction.enabled is false).
  const NeedleTissue* interaction() const { return needle_.get(); }
  /// The last step's compliance error against the tissue's current factor (see
  /// NeedleTissue::compliance_error); 0 without interaction rows. Costs 3 tissue solves per
  /// constraint point.
  double compliance_error() const;
  /// Steps that needed at least one halving since the start.
  int64_t retried_steps() const { return retried_steps_; }

 private:
  void start();
  bool advance_tissue(double h);
  bool interact(const StepInputs& in, double h, std::chrono::steady_clock::time_point t0);
  void stage_add(const char* name, double seconds);
  void apply_prescribed(double t);

  Model model_;
  State state_;
  State backup_;
  Pose initial_base_;
  std::unique_ptr<TissueSolver> tissue_;
  std::unique_ptr<NeedleTissue> needle_;  // null when the interaction is disabled
  std::shared_ptr<const SurfaceTopology> topology_;
  std::vector<StageTime> stages_;
  StepReport report_;
  bool paused_ = false;
  bool rupture_retry_ = false;  // this step is being redone after a rupture
  int64_t retried_steps_ = 0;
  double step_seconds_ = 0.0;
};


}  // namespace acus::sim
