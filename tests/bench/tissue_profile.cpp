// acus_tissue_profile: per-step timings of the tissue simulation on a scenario, for profiling
// and for choosing the refactorisation policy.
//
//   acus_tissue_profile SCENARIO [--steps N] [--warmup N] [--policy every-step|every-n|async]
//                                [--at-rest] [--tol T] [--interval N] [--trace] [--callgrind]
//
// Steps the scenario's sim::Simulation as `acus bench` does (the scenario's indenter moves the
// tissue; --at-rest drops it) and prints min / median / mean / p99 / max of the stages and of
// the whole step, the PCG iterations per step and how often the step's thread factorised.
// --tol and --interval override the PCG tolerance and the every-n interval; --trace prints
// every step.
// --callgrind collects instructions only during the timed steps (run under valgrind
// --tool=callgrind --collect-atstart=no); TissueSolver::dynamic_step, find_bad_element and
// compute_stress then carry the per-stage inclusive counts.

#include <valgrind/callgrind.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "tests/bench/step_stats.h"
#include "tests/bench/tissue_bench_common.h"

namespace {

using Clock = std::chrono::steady_clock;

using acus::bench::Stats;
using acus::bench::stats;

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr,
                 "usage: %s SCENARIO [--steps N] [--warmup N] [--policy every-step|every-n|async] "
                 "[--at-rest] [--callgrind]\n",
                 argv[0]);
    return 2;
  }
  std::string path = argv[1];
  int steps = 200, warmup = 0;
  bool at_rest = false, callgrind = false, trace = false;
  double tol = -1.0;
  int interval = -1;
  acus::sim::RefactorPolicy policy = acus::sim::TissueSolverSettings{}.refactor;
  for (int i = 2; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--steps" && i + 1 < argc) {
      steps = std::atoi(argv[++i]);
    } else if (a == "--warmup" && i + 1 < argc) {
      warmup = std::atoi(argv[++i]);
    } else if (a == "--policy" && i + 1 < argc) {
      const std::string p = argv[++i];
      if (p == "every-step") {
        policy = acus::sim::RefactorPolicy::EveryStep;
      } else if (p == "every-n") {
        policy = acus::sim::RefactorPolicy::EveryN;
      } else if (p == "async") {
        policy = acus::sim::RefactorPolicy::Async;
      } else {
        std::fprintf(stderr, "unknown policy %s\n", p.c_str());
        return 2;
      }
    } else if (a == "--tol" && i + 1 < argc) {
      tol = std::atof(argv[++i]);
    } else if (a == "--interval" && i + 1 < argc) {
      interval = std::atoi(argv[++i]);
    } else if (a == "--trace") {
      trace = true;
    } else if (a == "--at-rest") {
      at_rest = true;
    } else if (a == "--callgrind") {
      callgrind = true;
    } else {
      std::fprintf(stderr, "unknown argument %s\n", a.c_str());
      return 2;
    }
  }
  std::string error;
  auto rig = acus::bench::TissueRig::create(
      path, policy, at_rest, &error, [&](acus::sim::TissueSolverSettings& t) {
        if (tol > 0.0) t.cg_tolerance = tol;
        if (interval > 0) t.refactor_interval = interval;
      });
  if (!rig) {
    std::fprintf(stderr, "%s\n", error.c_str());
    return 2;
  }
  for (int i = 0; i < warmup; ++i) rig->step();

  std::vector<double> t_asm, t_fac, t_sol, t_str, t_oth, t_tot, cg;
  int factorised = 0, max_cg = 0, steps_with_cg = 0;
  bool paused = false;
  if (callgrind) CALLGRIND_TOGGLE_COLLECT;
  for (int i = 0; i < steps && !paused; ++i) {
    const auto t0 = Clock::now();
    paused = !rig->step();
    const auto t1 = Clock::now();
    rig->sim->fill_snapshot(rig->snap);
    const double total = std::chrono::duration<double>(t1 - t0).count();
    const double as = rig->stage("assemble"), fa = rig->stage("factorise"),
                 so = rig->stage("solve"), st = rig->stage("stress");
    t_asm.push_back(as);
    t_fac.push_back(fa);
    t_sol.push_back(so);
    t_str.push_back(st);
    t_oth.push_back(total - as - fa - so - st);
    t_tot.push_back(total);
    const int c = rig->sim->last_report().cg_iterations;
    if (trace) {
      std::printf("step %d: %.3f ms (solve %.3f), %d PCG iterations%s\n", i, 1e3 * total,
                  1e3 * so, c, rig->sim->last_report().factorised ? ", factorised" : "");
    }
    cg.push_back(c);
    factorised += rig->sim->last_report().factorised ? 1 : 0;
    max_cg = std::max(max_cg, c);
    steps_with_cg += c > 0 ? 1 : 0;
  }
  if (callgrind) CALLGRIND_TOGGLE_COLLECT;

  const auto& model = rig->sim->model();
  std::printf("%s: %ld nodes, %zu elements, policy %s%s, %zu steps (after %d)%s\n",
              path.c_str(), static_cast<long>(model.mesh.nodes.cols()), model.mesh.tets.size(),
              acus::sim::refactor_policy_name(policy), at_rest ? ", at rest" : "", t_tot.size(),
              warmup, paused ? " PAUSED" : "");
  std::printf("%-20s %9s %9s %9s %9s %9s\n", "[ms]", "min", "median", "mean", "p99", "max");
  auto row = [](const char* name, const std::vector<double>& v) {
    const Stats s = stats(v);
    std::printf("%-20s %9.3f %9.3f %9.3f %9.3f %9.3f\n", name, 1e3 * s.min, 1e3 * s.median,
                1e3 * s.mean, 1e3 * s.p99, 1e3 * s.max);
  };
  row("assemble", t_asm);
  row("factorise", t_fac);
  row("solve", t_sol);
  row("stress", t_str);
  row("other (check, ...)", t_oth);
  row("step", t_tot);
  const Stats c = stats(cg);
  std::printf("PCG iterations per step: mean %.2f, median %.1f, max %d, steps with any %d/%zu; "
              "step-thread factorisations %d\n",
              c.mean, c.median, max_cg, steps_with_cg, cg.size(), factorised);
  return paused ? 1 : 0;
}
