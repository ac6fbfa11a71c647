// `acus experiment inverse-fe-tracking` (issue 7 item 3, seed 000): trajectory tracking of a
// flexible needle with the Jacobian of an FE model in constraint space.
//
// Protocol (per case, per run):
//   1. The plan: the tracker's model (the scenario with every E scaled by the mismatch factor)
//      is driven by a reference robot motion: insertion at the procedure's speed while the
//      needle tilts about the entry point by `kTilt` between 15 and 40 mm of travel. The
//      model's tip path is the planned curved trajectory (reachable by construction for the
//      model, not for the truth, which is stiffer or softer).
//   2. Tracking: the truth world (the file's E, EM tracker noise with the run's seed) is driven
//      by the tracker's command every step; the tracker sees only the EM samples and the
//      robot's base pose.
//   3. Open loop (reference case): the reference robot motion replayed on the truth.
// The tracking error is the distance from the truth's tip to the planned curve, every step
// from the moment the tip is 2 mm inside the foam; mean and max per run, then mean ± std over
// the runs (the paper reports the mean and the max of one insertion).

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

#include "app/commands.h"
#include "app/experiments/experiments.h"
#include "app/experiments/truth_world.h"
#include "app/plot.h"
#include "app/session.h"
#include "guidance/inverse_fe_tracking.h"
#include "sim/simulation.h"

namespace acus::app::experiments {

namespace {

constexpr const char* kScenario = "assets/scenarios/experiment-inverse-fe.toml";
constexpr double kTilt = 6.0 * 3.14159265358979323846 / 180.0;  // total tilt [rad]
constexpr double kShift = 0.008;                                    // base shift [m]
constexpr double kTiltStart = 0.015, kTiltEnd = 0.040;              // travel of the tilt [m]
constexpr double kInside = 0.002;  // depth from which the tracking error counts [m]

// the reference robot motion: insertion along the initial axis while the needle turns about
// its base (the robot's wrist) by up to kTilt: the shaft then pushes the foam sideways and the
// tip's lateral motion depends on the foam's stiffness against the needle's
Pose reference_base(const Scenario& s, double t) {
  const ProcedureParams& p = s.procedure;
  const double total = p.standoff + p.insertion_depth;
  const double travel = std::min(p.insertion_speed * t, total);
  const double inside = travel - p.standoff;  // depth travelled beyond the entry
  const double u = std::clamp((inside - kTiltStart) / (kTiltEnd - kTiltStart), 0.0, 1.0);
  const double angle = kTilt * u * u * (3.0 - 2.0 * u);  // smooth start and stop
  const Eigen::Vector3d d0 = p.direction.normalized();
  const Eigen::Vector3d tip0 = p.entry_point + d0 * inside;  // the straight tip
  // and the base moves sideways by up to kShift, pushing the shaft through the foam
  const Eigen::Vector3d base =
      tip0 - d0 * s.model.needle.length + Eigen::Vector3d::UnitX() * (kShift * u * u * (3.0 - 2.0 * u));
  const Eigen::Vector3d d = Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitY()) * d0;
  return pose_from_z_axis(base, d);
}

double duration(const Scenario& s) {
  const ProcedureParams& p = s.procedure;
  return (p.standoff + p.insertion_depth) / p.insertion_speed;
}

double depth_of(const Scenario& s, const Eigen::Vector3d& tip) {
  return (tip - s.procedure.entry_point).dot(s.procedure.direction.normalized());
}

struct RunResult {
  double mean_error = 0.0, max_error = 0.0;  // [m]
  double shortfall = 0.0;                    // plan left ahead of the tip at the end [m]
  std::vector<double> depth, error;          // per step (inside) [m]
  std::vector<Eigen::Vector3d> tip_path;     // truth tip, every step
  std::vector<double> controller_ms, free_rows, rows;
  std::vector<std::string> warnings;
  bool ok = true;
  std::string problem;
};

// the model's tip path under the reference motion: the plan
std::optional<guidance::PolylinePath> make_plan(const Scenario& model_scenario,
                                                std::string* error) {
  std::optional<sim::Model> model = build_scenario_model(model_scenario, nullptr, error);
  if (!model) return std::nullopt;
  sim::Simulation sim(std::move(*model), reference_base(model_scenario, 0.0));
  const double h = sim.model().solver.time_step;
  const int steps = static_cast<int>(std::ceil(duration(model_scenario) / h));
  std::vector<Eigen::Vector3d> pts;
  std::vector<double> times;  // when the model's tip was there: the plan is a trajectory
  auto tip = [&] { return Eigen::Vector3d(sim.state().needle.x.col(sim.state().needle.x.cols() - 1)); };
  pts.push_back(tip());
  times.push_back(0.0);
  for (int k = 1; k <= steps; ++k) {
    sim.step({reference_base(model_scenario, k * h)});
    if (sim.paused()) {
      if (error) *error = "planning model stopped: " + sim.last_report().problem;
      return std::nullopt;
    }
    if ((tip() - pts.back()).norm() >= 0.5e-3 || k == steps) {
      pts.push_back(tip());
      times.push_back(k * h);
    }
  }
  return guidance::PolylinePath(std::move(pts), std::move(times));
}

RunResult run_once(const Scenario& truth, const Scenario& model_scenario,
                   const guidance::PolylinePath& plan, bool closed_loop, uint64_t seed) {
  RunResult out;
  std::string error;
  auto world = TruthWorld::create(truth, seed, reference_base(truth, 0.0), &error);
  if (!world) {
    out.ok = false;
    out.problem = error;
    return out;
  }
  std::unique_ptr<guidance::InverseFeTracker> tracker;
  if (closed_loop) {
    std::optional<sim::Model> model = build_scenario_model(model_scenario, nullptr, &error);
    if (!model) {
      out.ok = false;
      out.problem = error;
      return out;
    }
    guidance::InverseFeSettings set;
    set.speed = truth.procedure.insertion_speed;
    tracker = std::make_unique<guidance::InverseFeTracker>(
        std::make_unique<sim::Simulation>(std::move(*model), reference_base(model_scenario, 0.0)),
        plan, set, 0.0);
  }
  const double h = world->time_step();
  const int steps = static_cast<int>(std::ceil(duration(truth) / h));
  Pose command = reference_base(truth, 0.0);
  double sum = 0.0;
  int count = 0;
  for (int k = 1; k <= steps; ++k) {
    if (!closed_loop) command = reference_base(truth, k * h);
    if (!world->step(command)) {
      out.ok = false;
      out.problem = "truth world stopped: " + world->problem();
      return out;
    }
    if (tracker) {
      const guidance::Assistance a = tracker->update(world->measurements());
      for (const std::string& w : a.warnings) {
        if (std::find(out.warnings.begin(), out.warnings.end(), w) == out.warnings.end()) {
          out.warnings.push_back(w);
        }
      }
      command = tracker->command();
      if (tracker->last_step().moved) {
        out.controller_ms.push_back(tracker->last_step().controller_seconds * 1e3);
        out.free_rows.push_back(tracker->last_step().free_rows);
        out.rows.push_back(tracker->last_step().rows);
      }
    }
    const Eigen::Vector3d tip = world->truth().needle_tip;
    out.tip_path.push_back(tip);
    const double depth = depth_of(truth, tip);
    if (depth < kInside) continue;
    double dist = 0.0;
    plan.closest(tip, &dist);
    out.depth.push_back(depth);
    out.error.push_back(dist);
    sum += dist;
    ++count;
    out.max_error = std::max(out.max_error, dist);
  }
  out.mean_error = count > 0 ? sum / count : 0.0;
  out.shortfall = plan.length() - plan.closest(world->truth().needle_tip);
  return out;
}

}  // namespace

int run_inverse_fe_tracking(const ExperimentOptions& o, ExperimentResult& result,
                            std::string* error) {
  std::optional<Scenario> truth = load_asset_scenario(kScenario, error);
  if (!truth) return kExitBadInput;
  result.paper = "Adagolodjo et al., T-RO 2019 (seed 000)";
  struct Case {
    const char* name;
    double mismatch;  // model E / truth E
    bool closed_loop;
  };
  const Case cases[] = {{"tracking, model E −30%", 0.7, true},
                        {"tracking, model E +30%", 1.3, true},
                        {"open loop (plan replayed), model E −30%", 0.7, false}};
  std::vector<double> all_controller_ms, all_free_rows, all_rows;
  int case_index = 0;
  for (const Case& c : cases) {
    Scenario model = *truth;
    scale_stiffness(model, c.mismatch);
    std::optional<guidance::PolylinePath> plan = make_plan(model, error);
    if (!plan) return kExitFailure;
    std::vector<double> means, maxes, shortfalls;
    std::vector<RunResult> runs;
    for (int r = 0; r < o.runs; ++r) {
      RunResult rr = run_once(*truth, model, *plan, c.closed_loop, run_seed(o.seed, r, case_index));
      if (!rr.ok) {
        if (error) *error = std::string(c.name) + ", run " + std::to_string(r + 1) + ": " + rr.problem;
        return kExitFailure;
      }
      means.push_back(rr.mean_error * 1e3);
      maxes.push_back(rr.max_error * 1e3);
      shortfalls.push_back(rr.shortfall * 1e3);
      all_controller_ms.insert(all_controller_ms.end(), rr.controller_ms.begin(),
                               rr.controller_ms.end());
      all_free_rows.insert(all_free_rows.end(), rr.free_rows.begin(), rr.free_rows.end());
      all_rows.insert(all_rows.end(), rr.rows.begin(), rr.rows.end());
      for (const std::string& w : rr.warnings) {
        result.warnings.push_back(std::string(c.name) + ", run " + std::to_string(r + 1) + ": " + w);
      }
      runs.push_back(std::move(rr));
    }
    const auto [mm, ms] = mean_std(means);
    const auto [xm, xs] = mean_std(maxes);
    ExperimentRow mean_row;
    mean_row.case_name = std::string(c.name) + ": mean error";
    mean_row.ours_mean = mm;
    mean_row.ours_std = ms;
    mean_row.runs = o.runs;
    ExperimentRow max_row;
    max_row.case_name = std::string(c.name) + ": max error";
    max_row.ours_mean = xm;
    max_row.ours_std = xs;
    max_row.runs = o.runs;
    if (c.closed_loop) {
      mean_row.paper_mean = 1.62;
      max_row.paper_mean = 3.73;
      mean_row.note = "paper: mean of one insertion";
      max_row.note = "paper: max of one insertion";
    } else {
      mean_row.note = max_row.note = "no tracking: the baseline";
    }
    const auto [sm, ss] = mean_std(shortfalls);
    ExperimentRow short_row;
    short_row.case_name = std::string(c.name) + ": plan left at the end";
    short_row.ours_mean = sm;
    short_row.ours_std = ss;
    short_row.runs = o.runs;
    short_row.note = "along the curve, when the procedure's time is up; not in the paper";
    result.rows.push_back(mean_row);
    result.rows.push_back(max_row);
    result.rows.push_back(short_row);

    if (!o.out_dir.empty()) {
      // the plan and each run's tip path in the insertion plane (x against depth)
      PlotSpec path;
      path.title = std::string("inverse-FE tracking: ") + c.name;
      path.x_label = "x [mm]";
      path.y_label = "z [mm]";
      PlotSeries planned;
      planned.label = "planned (model)";
      planned.rgb = {0, 0, 0};
      planned.style = PlotSeries::Style::Dashed;
      for (const Eigen::Vector3d& p : plan->points()) {
        planned.x.push_back(p.x() * 1e3);
        planned.y.push_back(p.z() * 1e3);
      }
      path.series.push_back(planned);
      PlotSpec err;
      err.title = std::string("tracking error: ") + c.name;
      err.x_label = "depth [mm]";
      err.y_label = "error [mm]";
      for (size_t r = 0; r < runs.size(); ++r) {
        PlotSeries s;
        s.label = "run " + std::to_string(r + 1);
        s.rgb = plot_colour(static_cast<int>(r));
        for (const Eigen::Vector3d& p : runs[r].tip_path) {
          s.x.push_back(p.x() * 1e3);
          s.y.push_back(p.z() * 1e3);
        }
        path.series.push_back(s);
        PlotSeries e = s;
        e.x.clear();
        e.y.clear();
        for (size_t i = 0; i < runs[r].depth.size(); ++i) {
          e.x.push_back(runs[r].depth[i] * 1e3);
          e.y.push_back(runs[r].error[i] * 1e3);
        }
        err.series.push_back(e);
      }
      const std::string stem = o.out_dir + "/inverse-fe-case" + std::to_string(case_index + 1);
      std::string perr;
      if (!write_plot_png(path, stem + "-paths.png", &perr) ||
          !write_plot_png(err, stem + "-error.png", &perr)) {
        if (error) *error = perr;
        return kExitFailure;
      }
      result.plots.push_back(stem + "-paths.png");
      result.plots.push_back(stem + "-error.png");
    }
    ++case_index;
  }
  result.metrics.push_back({"controller_ms_median", percentile(all_controller_ms, 0.5)});
  result.metrics.push_back({"controller_ms_p99", percentile(all_controller_ms, 0.99)});
  result.metrics.push_back({"model_free_rows_median", percentile(all_free_rows, 0.5)});
  result.metrics.push_back({"model_rows_median", percentile(all_rows, 0.5)});
  result.metrics.push_back({"controller_steps", static_cast<double>(all_controller_ms.size())});
  result.notes.push_back(
      "the planned curve is the tracker's model driven by a reference motion (insertion at " +
      std::to_string(static_cast<int>(truth->procedure.insertion_speed * 1e3)) +
      " mm/s, a 6° turn of the needle about its base and an 8 mm sideways shift of the base between 15 and 40 mm); the truth's E is the "
      "file's, the model's is scaled by the mismatch");
  result.notes.push_back(
      "the tip is measured by the simulated EM tracker (40 Hz, 0.3 mm RMS), not by the "
      "paper's cameras and markers; the observation corrects the model's tip by a filtered "
      "offset, not by tissue markers");
  result.notes.push_back(
      "controller time: the tip Jacobian (6 linear re-solves on the active set) and the "
      "least-squares step, "
      "beyond the model's FE step; wall time on this machine, shared with other jobs");
  return kExitOk;
}

}  // namespace acus::app::experiments
