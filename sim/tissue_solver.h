#pragma once
// Co-rotational linear-tetrahedron tissue solver: static equilibrium (Newton) and implicit
// Euler dynamics, A = M/h² + D/h + K with Rayleigh damping D = αM + βK and lumped mass,
// assembled in place into a fixed sparsity pattern and factorised by SuiteSparse CHOLMOD
// (supernodal) through Eigen's CholmodSupport. CHOLMOD stays inside tissue_solver.cpp.

#include <Eigen/Core>
#include <memory>
#include <string>

#include "sim/model.h"
#include "sim/state.h"

namespace acus::sim {

/// What one solve did, for the step report and the timing table.
struct TissueSolveReport {
  bool ok = true;
  std::string problem;                 // why it failed, naming the element if there is one
  int bad_element = -1;                // inverted or non-finite element, -1 if none
  bool factorised = false;             // a factorisation happened on the step's thread
  int cg_iterations = 0;               // PCG iterations (0 for a direct solve)
  int factor_solves = 0;               // forward + backward solves with a factor (direct
                                       // answers, PCG preconditionings), CC columns excluded
  double guess_residual = -1.0;        // relative residual of the PCG's starting point
                                       // (history guess or direct answer), -1 if no PCG
  bool from_guess = false;             // the PCG started from the history guess
  int newton_iterations = 0;           // static solve iterations
  double residual = 0.0;               // final relative residual
  double assemble_seconds = 0.0;       // co-rotation + in-place assembly [s]
  double factor_seconds = 0.0;         // factorisation on the step's thread [s]
  double solve_seconds = 0.0;          // triangular solves / PCG [s]
};

/// The tissue solver bound to one model.
class ForkJoin;

class TissueSolver {
 public:
  /// Precomputes rest data, element stiffness, lumped mass and the sparsity pattern.
  TissueSolver(const Model& model, const TissueSolverSettings& settings);
  ~TissueSolver();
  TissueSolver(const TissueSolver&) = delete;
  TissueSolver& operator=(const TissueSolver&) = delete;

  /// One implicit Euler step of length h [s] with gravity (one linearisation per step).
  TissueSolveReport dynamic_step(State& state, double h);

  /// Newton iterations to static equilibrium under gravity from the current positions. When the
  /// model is dynamic and the policy is async or every-n, it also factorises the dynamic matrix
  /// of the model's time step at the equilibrium (at load time), so that the first dynamic step
  /// does not factorise on its own time.
  TissueSolveReport static_solve(State& state);

  /// Von Mises stress per element from the co-rotated strain into state.tet_von_mises [Pa];
  /// also refreshes the element rotations at the current positions.
  ///
  /// compute_stress, find_bad_element, dynamic_step and static_solve share one element pass
  /// (rotations, stress, internal forces, inversion check) kept for the positions it was made
  /// at: a call at bitwise the same positions reuses it, any other positions redo it. So the
  /// usual step (dynamic_step, find_bad_element, compute_stress, next dynamic_step) makes one
  /// pass, and changing a State by any means (rollback, reset, a caller) needs no notice.
  void compute_stress(State& state);

  /// Cauchy stress of element e in world axes (Voigt xx, yy, zz, xy, yz, zx) [Pa].
  Eigen::Matrix<double, 6, 1> element_stress(const State& state, int e) const;

  /// Recomputes every element rotation from scratch (SVD polar decomposition) at the state's
  /// positions, discarding the warm starts; used after a failed step is rolled back.
  void reset_rotations(const State& state);

  /// Checks every element: returns the first with non-finite positions or det F <= 0, else -1.
  /// Runs (or reuses) the element pass at the state's positions, see compute_stress; not to be
  /// called concurrently with the other members.
  int find_bad_element(const State& state) const;

  /// The same check (the same first element, or -1) without the element pass: only each
  /// element's det F, so nothing is kept for compute_stress. For positions that change again
  /// before the stress is wanted (the tissue's free motion, before the needle's correction).
  int find_inverted_element(const State& state) const;

  /// For tests and benchmarks: A p with A = M/h² + D/h + K the implicit Euler matrix at the
  /// state's positions (free DOFs, p and the result of size free_dofs()), from the assembled
  /// matrix or element by element (the PCG uses both: products are matrix-free until a
  /// factorisation or a PCG iteration needs the assembled matrix).
  Eigen::VectorXd system_product(const State& state, double h, const Eigen::VectorXd& p,
                                 bool matrix_free);

  /// Lumped nodal masses [kg].
  const Eigen::VectorXd& lumped_mass() const;

  /// Number of free degrees of freedom (3 per node that is not fixed).
  int free_dofs() const;

  /// Free-DOF index of node `node`'s x coordinate (y, z follow), -1 for a fixed node.
  int node_dof(int node) const;

  /// Constraint compliance (CC stage, issue 4): the serial number of the factor that
  /// factor_solve_columns uses, i.e. the one the last solve used directly or as its PCG
  /// preconditioner; it changes whenever another factor is swapped in or a factor is remade,
  /// so compliance columns cached with it stay valid while it is unchanged. 0: no factor yet.
  long factor_serial() const;

  /// Solves A_F X = B in place for each column of B (free_dofs() rows) with A_F the matrix of
  /// the current factor: the last step's A under every-step; an A a few steps old under every-n
  /// and async (the compliance of Courtecuisse et al.'s asynchronous preconditioner). Uses the
  /// single-precision copy of the factor when it has one. False without a factor or for a
  /// wrong size.
  bool factor_solve_columns(Eigen::Ref<Eigen::MatrixXd> b);

  /// The step's second core (a helper thread when the settings' threads is 2), for the other
  /// stages of the step to share (sim/fork_join.h); not to be used concurrently with the solver.
  ForkJoin& fork_join();

  /// For tests and benchmarks: the cores the current factor's single-precision solves run on,
  /// 2 when the settings allow a second thread and the factor's elimination tree splits into
  /// two parts of similar work, else 1 (also without a factor).
  int solve_parts() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace acus::sim
