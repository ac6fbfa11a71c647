// Microbenchmarks of the sim foundation: mesh generation, surface extraction, mesh checks and
// snapshot publication at the default phantom's size.

#include <benchmark/benchmark.h>

#include "sim/box_phantom.h"
#include "sim/model.h"
#include "sim/simulation.h"
#include "sim/tet_mesh.h"
#include "sim/tissue_solver.h"

namespace {

acus::sim::BoxPhantomParams default_phantom() {
  acus::sim::BoxPhantomParams p;
  p.size = {0.06, 0.06, 0.05};
  p.layer_thickness = {0.02, 0.03};
  return p;
}

void BM_MakeBoxPhantom(benchmark::State& state) {
  const auto p = default_phantom();
  for (auto _ : state) benchmark::DoNotOptimize(acus::sim::make_box_phantom(p));
}
BENCHMARK(BM_MakeBoxPhantom)->Unit(benchmark::kMillisecond);

void BM_BoundarySurface(benchmark::State& state) {
  const auto m = acus::sim::make_box_phantom(default_phantom());
  for (auto _ : state) benchmark::DoNotOptimize(acus::sim::boundary_surface(m));
}
BENCHMARK(BM_BoundarySurface)->Unit(benchmark::kMillisecond);

void BM_CheckMesh(benchmark::State& state) {
  const auto m = acus::sim::make_box_phantom(default_phantom());
  for (auto _ : state) benchmark::DoNotOptimize(acus::sim::check_mesh(m, 2));
}
BENCHMARK(BM_CheckMesh)->Unit(benchmark::kMillisecond);

void BM_FillSnapshot(benchmark::State& state) {
  acus::sim::ModelParams mp;
  mp.phantom = default_phantom();
  mp.layers = {acus::sim::Material{}, acus::sim::Material{}};
  auto b = acus::sim::build_model(mp);
  acus::sim::Simulation sim(std::move(*b.model), acus::Pose::Identity());
  acus::sim::Snapshot snap;
  for (auto _ : state) {
    sim.fill_snapshot(snap);
    benchmark::DoNotOptimize(snap.nodes.data());
  }
}
BENCHMARK(BM_FillSnapshot)->Unit(benchmark::kMicrosecond);

}  // namespace

// ---------------------------------------------------------------------------------------------
// tissue solver at the size of assets/scenarios/bench-tissue.toml (3,468 nodes, 16,896 tets)

namespace {

acus::sim::Model bench_tissue_model() {
  acus::sim::ModelParams mp;
  mp.phantom.size = {0.064, 0.064, 0.044};
  mp.phantom.layer_thickness = {0.044};
  mp.phantom.element_size = mp.phantom.refined_size = mp.phantom.depth_size = 0.004;
  mp.phantom.refine_radius = 0.0;
  acus::sim::Material gel;
  gel.young_modulus = 25e3;
  gel.rayleigh_mass = 1.0;
  gel.rayleigh_stiffness = 0.01;
  mp.layers = {gel};
  return std::move(*acus::sim::build_model(mp).model);
}

void BM_TissueDynamicStep(benchmark::State& state) {
  const acus::sim::Model m = bench_tissue_model();
  acus::sim::TissueSolverSettings set;
  set.refactor = static_cast<acus::sim::RefactorPolicy>(state.range(0));
  acus::sim::TissueSolver solver(m, set);
  acus::sim::State s = acus::sim::make_rest_state(m, acus::Pose::Identity());
  int cg = 0;
  for (auto _ : state) {
    const auto r = solver.dynamic_step(s, 0.01);
    cg += r.cg_iterations;
  }
  state.SetLabel(acus::sim::refactor_policy_name(set.refactor));
  state.counters["cg_per_step"] = benchmark::Counter(cg, benchmark::Counter::kAvgIterations);
}
BENCHMARK(BM_TissueDynamicStep)->Arg(0)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

// the element pass (rotations, stress, internal forces, inversion check) that compute_stress
// runs when the positions changed; two position sets alternate so that it always runs
void BM_TissueStress(benchmark::State& state) {
  const acus::sim::Model m = bench_tissue_model();
  acus::sim::TissueSolver solver(m, {});
  acus::sim::State s = acus::sim::make_rest_state(m, acus::Pose::Identity());
  solver.dynamic_step(s, 0.01);
  acus::sim::State s2 = s;
  solver.dynamic_step(s2, 0.01);
  bool which = false;
  for (auto _ : state) {
    solver.compute_stress(which ? s : s2);
    which = !which;
  }
}
BENCHMARK(BM_TissueStress)->Unit(benchmark::kMillisecond);

}  // namespace

// ---------------------------------------------------------------------------------------------
// the Simulation step on the benchmark scenarios (from static equilibrium, the scenario's
// indenter moving the tissue, or at rest)

#include "tests/bench/tissue_bench_common.h"

namespace {

// args: policy (0 every-step, 1 every-n, 2 async), scenario (0 bench-tissue, 1 -large),
// motion (0 the scenario's indenter, 1 at rest)
void BM_TissueScenarioStep(benchmark::State& state) {
  const auto policy = static_cast<acus::sim::RefactorPolicy>(state.range(0));
  const char* file = state.range(1) == 0 ? "bench-tissue.toml" : "bench-tissue-large.toml";
  std::string error;
  auto rig = acus::bench::TissueRig::create(acus::bench::scenario_path(file), policy,
                                            state.range(2) != 0, &error);
  if (!rig) {
    state.SkipWithError(error.c_str());
    return;
  }
  int cg = 0, factorised = 0;
  for (auto _ : state) {
    if (!rig->step()) {
      state.SkipWithError(rig->sim->last_report().problem.c_str());
      break;
    }
    cg += rig->sim->last_report().cg_iterations;
    factorised += rig->sim->last_report().factorised ? 1 : 0;
  }
  state.SetLabel(std::string(acus::sim::refactor_policy_name(policy)) + " " + file +
                 (state.range(2) ? " at rest" : " indented"));
  state.counters["cg_per_step"] = benchmark::Counter(cg, benchmark::Counter::kAvgIterations);
  state.counters["factor_per_step"] =
      benchmark::Counter(factorised, benchmark::Counter::kAvgIterations);
}
BENCHMARK(BM_TissueScenarioStep)
    ->ArgsProduct({{0, 1, 2}, {0, 1}, {0, 1}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace

// ---------------------------------------------------------------------------------------------
// one product with the implicit Euler matrix at the bench-tissue size: element by element
// (arg 1), or assembling A in place then one symmetric sparse product (arg 0); the PCG uses the
// first until a factorisation or an iteration needs the assembled matrix

namespace {

void BM_TissueSystemProduct(benchmark::State& state) {
  const acus::sim::Model m = bench_tissue_model();
  acus::sim::TissueSolver solver(m, {});
  acus::sim::State s = acus::sim::make_rest_state(m, acus::Pose::Identity());
  solver.dynamic_step(s, 0.01);
  solver.compute_stress(s);
  const Eigen::VectorXd p = Eigen::VectorXd::Random(solver.free_dofs());
  const bool matrix_free = state.range(0) != 0;
  for (auto _ : state) benchmark::DoNotOptimize(solver.system_product(s, 0.01, p, matrix_free));
  state.SetLabel(matrix_free ? "matrix-free" : "assemble + SpMV");
}
BENCHMARK(BM_TissueSystemProduct)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

}  // namespace

// ---------------------------------------------------------------------------------------------
// The CC stage's tissue columns of one constraint point (issue 4 item 2): A_F⁻¹ N_p for a point
// spread over the 4 nodes of an element near the top surface (3 columns, x y z), through the
// factor's single-precision copy at the bench-tissue size. Arg 1: the 3 columns at once, the
// forward solve restricted to the elimination-tree reach of the 12 non-zero rows (what
// TissueSolver::factor_solve_columns does). Arg 0, for comparison: 3 dense columns one at a
// time, i.e. 3 full forward + backward solves, the cost of the solves before the blocked,
// sparse one (the same kernels over the whole tree).

namespace {

void BM_CompliancePointColumns(benchmark::State& state) {
  const acus::sim::Model m = bench_tissue_model();
  acus::sim::TissueSolver solver(m, {});  // async: the dynamic matrix factorised at equilibrium
  acus::sim::State s = acus::sim::make_rest_state(m, acus::Pose::Identity());
  solver.static_solve(s);
  const int nf = solver.free_dofs();
  // the element with the highest centroid (the needle enters from the top)
  size_t top = 0;
  double zmax = -1e300;
  for (size_t e = 0; e < m.mesh.tets.size(); ++e) {
    double z = 0.0;
    for (int k = 0; k < 4; ++k) z += 0.25 * m.mesh.nodes(2, m.mesh.tets[e][k]);
    if (z > zmax) {
      zmax = z;
      top = e;
    }
  }
  Eigen::MatrixXd b = Eigen::MatrixXd::Zero(nf, 3);
  for (int k = 0; k < 4; ++k) {
    const int d = solver.node_dof(m.mesh.tets[top][k]);
    if (d < 0) continue;
    for (int c = 0; c < 3; ++c) b(d + c, c) = 0.25;
  }
  const bool blocked = state.range(0) != 0;
  Eigen::MatrixXd x(nf, 3);
  Eigen::MatrixXd one(nf, 1);
  const Eigen::VectorXd dense = Eigen::VectorXd::Random(nf);
  for (auto _ : state) {
    if (blocked) {
      x = b;
      solver.factor_solve_columns(x);
    } else {
      for (int c = 0; c < 3; ++c) {
        one.col(0) = dense;
        solver.factor_solve_columns(one);
        x.col(c) = one.col(0);
      }
    }
    benchmark::DoNotOptimize(x.data());
  }
  state.SetLabel(blocked ? "3 columns at once, sparse forward" : "3 dense columns, one by one");
}
BENCHMARK(BM_CompliancePointColumns)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

}  // namespace
