// Microbenchmarks of the steering controllers beyond the FE step (issue 7): the inverse-FE
// tracker's control step (seed 000: the tip Jacobian in constraint space, 6 re-solves of the
// constraint problem with the current W on the step's active set, and the damped least squares), on the needle
// benchmark's state after its warm-up insertion (~33 constraint points, ~100 rows). The goal is
// <= 1.5 ms per step.

#include <benchmark/benchmark.h>

#include <memory>

#include "app/scenario.h"
#include "app/session.h"
#include "guidance/inverse_fe_tracking.h"
#include "sim/needle_tissue.h"

namespace {

std::unique_ptr<acus::app::Session> warmed_needle_session(std::string* error) {
  acus::app::ScenarioLoad load =
      acus::app::load_scenario(std::string(ACUS_SOURCE_DIR) + "/assets/scenarios/bench-needle.toml");
  if (!load.ok()) {
    *error = load.error;
    return nullptr;
  }
  auto s = acus::app::Session::create(*load.scenario, error);
  if (!s) return nullptr;
  s->run_until(load.scenario->bench_warmup);
  return s;
}

void BM_InverseFeControlStep(benchmark::State& state) {
  std::string error;
  static std::unique_ptr<acus::app::Session> session = warmed_needle_session(&error);
  if (!session) {
    state.SkipWithError(error.c_str());
    return;
  }
  const acus::sim::Simulation& sim = session->simulation();
  const acus::sim::NeedleTissue* nt = sim.interaction();
  int free_rows = 0;
  Eigen::Matrix<double, 6, 1> e;
  e << 1e-4, -2e-4, 1e-4, 0, 0, 0;
  for (auto _ : state) {
    const acus::sim::TipJacobian j = nt->tip_jacobian(sim.state());
    if (!j.ok) {
      state.SkipWithError(j.problem.c_str());
      break;
    }
    free_rows += j.free_rows;
    benchmark::DoNotOptimize(acus::guidance::damped_least_squares(j.J, e, 0.02));
  }
  state.counters["rows"] = nt->haptic_problem().rows_count();
  state.counters["free_rows"] = benchmark::Counter(free_rows, benchmark::Counter::kAvgIterations);
}
BENCHMARK(BM_InverseFeControlStep)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
