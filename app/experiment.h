#pragma once
// `acus experiment NAME`: each steering method's paper protocol run headless on the simulated
// world (issue 7). An experiment fills an ExperimentResult (rows side by side with the paper,
// plots, notes); this file prints it as a markdown table or as JSON:
//   {"experiment": NAME, "rows": [{"case": …, "ours_mean_mm": …, "ours_std_mm": …,
//     "paper_mean_mm": …, "paper_std_mm": …, "runs": …}, …], …}
// A row whose unit is not mm names its keys with its unit ("ours_mean_ms" …); a paper value the
// paper does not give is null.
//
// The experiments themselves live in app/experiments/ (one file per method) and are listed in
// app/experiments/registry.cpp.

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace acus::app {

/// Options of `acus experiment`.
struct ExperimentOptions {
  std::string name;
  int runs = 0;           // runs per case; 0 = the protocol's own number
  uint64_t seed = 1;      // every random stream of the experiment derives from it
  bool json = false;      // print JSON instead of the markdown table
  std::string out_dir;    // where plots go (PNG); empty: no plots
  bool list = false;      // list the experiments instead of running one
  std::string tracker;    // moreira-curvature: "em" or "ultrasound" overrides each case's
                          // [moreira] tracker; empty: the scenario's
};

/// One line of the comparison: our result for a case next to the paper's.
struct ExperimentRow {
  std::string case_name;
  std::string unit = "mm";             // unit of the four numbers below
  double ours_mean = 0.0;
  double ours_std = 0.0;
  std::optional<double> paper_mean;    // nullopt: the paper gives none
  std::optional<double> paper_std;
  int runs = 0;
  bool lower_is_better = true;         // for the verdict column
  std::string note;                    // e.g. "max error", "no steering"
};

/// Everything an experiment reports.
struct ExperimentResult {
  std::string experiment;              // its name
  std::string paper;                   // short citation, e.g. "Dorileô et al. 2022 (seed 001)"
  std::vector<ExperimentRow> rows;
  std::vector<std::pair<std::string, double>> metrics;  // other figures, unit in the name
                                                         // (e.g. "planning_time_ms")
  std::vector<std::string> plots;      // PNG files written
  std::vector<std::string> notes;      // protocol details, deviations from the paper
  std::vector<std::string> warnings;   // unreachable targets, dropouts, non-converged solves
};

/// A registered experiment. `run` returns 0 (kExitOk), 1 on a runtime failure or 2 on bad
/// input, with `error` set when it is not 0.
struct ExperimentInfo {
  std::string name;
  std::string seed;        // the source paper's file prefix, e.g. "001"
  std::string summary;     // one line for --list
  int default_runs = 1;    // runs per case when --runs is not given
  std::function<int(const ExperimentOptions&, ExperimentResult&, std::string* error)> run;
};

/// Every experiment, in the order of issue 7 (app/experiments/registry.cpp).
const std::vector<ExperimentInfo>& experiment_registry();

/// The row's verdict against the paper: "better", "worse", "equal" or "" without a paper value.
std::string verdict(const ExperimentRow& row);
/// The markdown report: a title, the table (case, runs, ours, paper, verdict, note), metrics,
/// notes, warnings and plots.
std::string format_markdown(const ExperimentResult& r);
/// The JSON report (see the file comment), with "paper", "metrics", "notes", "warnings" and
/// "plots" beside "rows".
std::string format_json(const ExperimentResult& r);

/// Sample mean and standard deviation (n − 1; 0 for fewer than two values).
std::pair<double, double> mean_std(const std::vector<double>& v);

/// The q-quantile (0 ≤ q ≤ 1) of v, interpolated between neighbouring ranks; 0 when v is empty.
double percentile(std::vector<double> v, double q);

/// `acus experiment`: runs one experiment or lists them.
int cmd_experiment(const ExperimentOptions& o);

}  // namespace acus::app
