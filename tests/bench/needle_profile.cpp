// acus_needle_profile: per-step trace of the needle–tissue step on a scenario, for profiling
// the coupled step (issue 4 item 6) the way `acus bench` runs it.
//
//   acus_needle_profile SCENARIO [--steps N] [--warmup-seconds T] [--trace] [--callgrind]
//
// Runs the scenario's session (its scripted insertion) untimed to the warm-up time (the
// scenario's [bench] warmup_s by default), then N steps, and prints per stage min / median /
// mean / p99 / max, the tissue PCG iterations and the CC stage's new tissue columns per step.
// --trace prints every step. --callgrind collects instructions only during the N steps (run
// under valgrind --tool=callgrind --instr-atstart=no --collect-atstart=no).

#include <valgrind/callgrind.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <string>
#include <vector>

#include "app/scenario.h"
#include "app/session.h"
#include "sim/needle_tissue.h"
#include "tests/bench/step_stats.h"

using acus::bench::Stats;
using acus::bench::stats;

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr,
                 "usage: %s SCENARIO [--steps N] [--warmup-seconds T] [--trace] [--callgrind]\n",
                 argv[0]);
    return 2;
  }
  const std::string path = argv[1];
  int steps = 200;
  double warmup = -1.0;
  bool trace = false, callgrind = false;
  for (int i = 2; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--steps" && i + 1 < argc) {
      steps = std::atoi(argv[++i]);
    } else if (a == "--warmup-seconds" && i + 1 < argc) {
      warmup = std::atof(argv[++i]);
    } else if (a == "--trace") {
      trace = true;
    } else if (a == "--callgrind") {
      callgrind = true;
    } else {
      std::fprintf(stderr, "unknown argument %s\n", a.c_str());
      return 2;
    }
  }
  acus::app::ScenarioLoad load = acus::app::load_scenario(path);
  if (!load.ok()) {
    std::fprintf(stderr, "%s\n", load.error.c_str());
    return 2;
  }
  std::string error;
  auto session = acus::app::Session::create(*load.scenario, &error);
  if (!session) {
    std::fprintf(stderr, "%s\n", error.c_str());
    return 2;
  }
  if (warmup < 0.0) warmup = load.scenario->bench_warmup;
  session->run_until(warmup);
  const acus::sim::Simulation& sim = session->simulation();
  std::map<std::string, std::vector<double>> stage;
  std::vector<double> total, cg, rows, columns, solves, guess;
  if (callgrind) {
    CALLGRIND_START_INSTRUMENTATION;
    CALLGRIND_TOGGLE_COLLECT;
  }
  for (int i = 0; i < steps && !sim.paused(); ++i) {
    session->step();
    const acus::sim::Snapshot& s = session->snapshot();
    total.push_back(s.step_seconds);
    for (const auto& st : s.stages) stage[st.name].push_back(st.seconds);
    const int c = sim.last_report().cg_iterations;
    const int cols = sim.interaction() ? sim.interaction()->report().tissue_columns : 0;
    cg.push_back(c);
    solves.push_back(sim.last_report().tissue_solves);
    if (sim.last_report().guess_residual >= 0.0) guess.push_back(sim.last_report().guess_residual);
    rows.push_back(s.constraint_rows);
    columns.push_back(cols);
    if (trace) {
      auto get = [&](const char* n) {
        for (const auto& st : s.stages) {
          if (st.name == std::string(n)) return 1e3 * st.seconds;
        }
        return 0.0;
      };
      std::printf("step %4d t %.2f: %7.3f ms  FM %6.3f (solve %6.3f, %d PCG, %d solves%s, "
                  "start %.1e, res %.1e)  CC %6.3f (%d new)  SC %5.3f  corr %5.3f  rows %d\n",
                  i, s.time, 1e3 * s.step_seconds, get("FM"), get("solve"), c,
                  sim.last_report().tissue_solves,
                  sim.last_report().factorised ? ", factorised" : "",
                  sim.last_report().guess_residual, s.tissue_residual, get("CC"),
                  cols, get("SC"), get("correction"), s.constraint_rows);
    }
  }
  if (callgrind) {
    CALLGRIND_TOGGLE_COLLECT;
    CALLGRIND_STOP_INSTRUMENTATION;
  }
  std::printf("%s: %zu steps after %.2f s%s; CC relative error %.2e\n", path.c_str(),
              total.size(), warmup, sim.paused() ? " PAUSED" : "", sim.compliance_error());
  std::printf("%-20s %9s %9s %9s %9s %9s\n", "[ms]", "min", "median", "mean", "p99", "max");
  auto row = [](const std::string& name, const std::vector<double>& v, double scale) {
    const Stats s = stats(v);
    std::printf("%-20s %9.3f %9.3f %9.3f %9.3f %9.3f\n", name.c_str(), scale * s.min,
                scale * s.median, scale * s.mean, scale * s.p99, scale * s.max);
  };
  for (const auto& [name, v] : stage) row(name, v, 1e3);
  row("step", total, 1e3);
  row("PCG iterations", cg, 1.0);
  row("tissue solves", solves, 1.0);
  if (!guess.empty()) row("PCG start residual", guess, 1.0);
  row("constraint rows", rows, 1.0);
  row("new tissue columns", columns, 1.0);
  return sim.paused() ? 1 : 0;
}
