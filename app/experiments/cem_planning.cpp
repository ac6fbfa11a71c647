// `acus experiment cem-planning` (issue 7 item 4, seed 003, Chang et al.): cross-entropy
// planning over a coarse FE model with obstacle costs (eqs. (1)–(5)), then a tracker that
// follows the plan from EM tip samples.
//
// Protocol (per case, per run):
//   1. The planner's model: the scenario with every E scaled by kStiffness (model mismatch) and
//      a mesh kMeshFactor times coarser. The CEM plans K segments of insertion, bevel side
//      (0°/180°) and guide motion for the target, N plans per iteration on two threads.
//   2. The truth world (the file's E and mesh, EM tracker noise with the run's seed) is driven
//      by the tracker, which sees only the EM tip samples and the robot's own joint readings;
//      the insertion stops when the tracked tip reaches the target's depth.
//   3. Scored on the truth: the targeting error |tip − target| at the end (seed 003's
//      "targeting" column, there from the post-operative CT), the EM error (last EM sample −
//      target, seed 003's "EM" column), and for the obstacle case the needle's least distance
//      to the obstacle over the run and whether it entered it.
// Cases: the 8 targets of Table I (assets/scenarios/experiment-cem.toml: Table I's (x, y) =
// (depth, lateral) is [y, 0, −x] mm here); the obstacle case: a narrow structure (a 1.6 mm
// cylinder across the needle's plane) on the straight path to a target 40 mm deep, planned with
// J_obs and, for reference, without it (α = β = 0: the seed's dashed path of Fig. 4).

#include "app/experiments/cem_planning.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "app/commands.h"
#include "app/experiments/experiments.h"
#include "app/experiments/truth_world.h"
#include "app/plot.h"
#include "app/session.h"

namespace acus::app::experiments {

namespace {

constexpr const char* kScenario = "assets/scenarios/experiment-cem.toml";
constexpr double kStiffness = 0.8;   // planning model's E / truth's
constexpr double kMeshFactor = 1.5;  // planning mesh's element sizes / truth's
// Table I of seed 003: targeting error per target [mm] (in the scenario's target order), mean
constexpr double kPaperTargeting[8] = {1.24, 0.47, 0.37, 0.29, 0.10, 0.11, 0.41, 0.24};
constexpr double kPaperMean = 0.40;
constexpr double kPaperVariance = 0.12;   // Table I's "Variance" row
constexpr double kPaperObstacle = 0.63;   // seed 003, section V
// the obstacle case (seed 003 gives no geometry: "a narrow structure"): a cylinder of radius
// 0.4 mm across the needle's plane (along y, 10 mm long) where the unsteered needle (bevel at 0°,
// no guide motion) crosses half the target's depth in the planning model, so that the
// insertion without steering would hit it; the target is 38 mm deep, 1.5 mm lateral (inside the
// unsteered path's end, so a plan without the obstacle cost heads for it along that path)
const Eigen::Vector3d kObstacleTarget(0.0015, 0.0, -0.038);
constexpr double kObstacleRadius = 0.4e-3;
constexpr double kObstacleLength = 0.010;
constexpr double kTimeFactor = 2.0;  // planning model's time step / truth's

std::vector<Eigen::Vector3d> needle_points(const sim::Simulation& sim) {
  std::vector<Eigen::Vector3d> out;
  const Eigen::Matrix3Xd& x = sim.state().needle.x;
  for (int i = 0; i < x.cols(); ++i) out.push_back(x.col(i));
  return out;
}

}  // namespace

Scenario cem_planning_model_scenario(const Scenario& truth, double stiffness_factor,
                                     double mesh_factor, double time_factor) {
  Scenario m = truth;
  m.model.solver.time_step *= time_factor;
  scale_stiffness(m, stiffness_factor);
  sim::BoxPhantomParams& p = m.model.phantom;
  p.element_size *= mesh_factor;
  p.refined_size *= mesh_factor;
  p.depth_size *= mesh_factor;
  return m;
}

Scenario cem_planning_default_model(const Scenario& truth) {
  return cem_planning_model_scenario(truth, kStiffness, kMeshFactor, kTimeFactor);
}

guidance::DriverGeometry cem_driver_geometry(const Scenario& s) {
  guidance::DriverGeometry g;
  g.entry = s.procedure.entry_point;
  g.axis = s.procedure.direction.normalized();
  g.needle_length = s.model.needle.length;
  g.standoff = s.procedure.standoff;
  return g;
}

std::unique_ptr<guidance::CemPlanningAssistant> make_cem_assistant(
    const Scenario& truth, const Scenario& model, const Eigen::Vector3d& target,
    const std::vector<guidance::PointObstacle>& obstacles, const guidance::CemSettings& settings,
    std::string* error) {
  std::string why;
  std::optional<sim::Model> planning = build_scenario_model(model, nullptr, &why);
  if (!planning) {
    if (error) *error = "planning model: " + why;
    return nullptr;
  }
  guidance::CemAssistantParams params;
  params.geometry = cem_driver_geometry(truth);
  params.target = target;
  params.obstacles = obstacles;
  params.settings = settings;
  params.settings.insertion_speed = truth.procedure.insertion_speed;
  params.settings.control_period = truth.model.solver.time_step;
  return std::make_unique<guidance::CemPlanningAssistant>(params, std::move(*planning));
}

bool track_cem_plan(TruthWorld& world, guidance::CemPlanningAssistant& assistant,
                    const Eigen::Vector3d& target, const Eigen::Vector3d& truth_target,
                    const std::vector<guidance::PointObstacle>& obstacles,
                    double needle_outer_diameter, const EmTipMap& map, CemCaseResult& out,
                    std::optional<devices::EmSample>* last_em) {
  const guidance::CemSettings& settings = assistant.params().settings;
  const guidance::DriverGeometry& geometry = assistant.params().geometry;
  const double h = world.time_step();
  const double depth = geometry.depth(target);
  // time enough for the insertion, every rotation and a margin
  const int max_steps = static_cast<int>(
      std::ceil(((depth + geometry.standoff + 0.01) / settings.insertion_speed +
                 20 * 3.14159265358979323846 / settings.max_roll_speed) /
                h));
  out.min_clearance = std::numeric_limits<double>::infinity();
  std::optional<devices::EmSample> last_raw, last_mapped;
  for (int k = 0; k < max_steps; ++k) {
    guidance::Measurements m = world.measurements();
    if (m.tip) {
      last_raw = m.tip;
      if (map) m.tip = map(*m.tip);
      last_mapped = m.tip;
    }
    m.target = target;
    m.insertion = assistant.command().travel;  // the robot's encoders (it follows exactly)
    m.rotation = assistant.command().rotation;
    const guidance::Assistance a = assistant.update(m);
    if (a.stale) ++out.stale_updates;
    if (assistant.last_step().flipped) ++out.tracker_flips;
    if (assistant.last_step().done) break;
    if (!world.step(assistant.command_pose())) {
      out.ok = false;
      out.problem = "truth world stopped: " + world.problem();
      return false;
    }
    out.executed.push_back(world.truth().needle_tip);
    if (!obstacles.empty()) {
      const std::vector<Eigen::Vector3d> pts =
          guidance::refine_polyline(needle_points(world.simulation()), 0.5e-3);
      if (guidance::obstacle_inside_count(pts, obstacles) > 0) out.hit_obstacle = true;
      for (const Eigen::Vector3d& x : pts) {
        for (const guidance::PointObstacle& o : obstacles) {
          out.min_clearance = std::min(out.min_clearance, guidance::obstacle_distance(x, o));
        }
      }
    }
  }
  // the needle's surface touching the obstacle counts as a hit
  if (out.min_clearance < 0.5 * needle_outer_diameter) out.hit_obstacle = true;
  out.targeting_error = (world.truth().needle_tip - truth_target).norm();
  out.em_error = last_mapped ? (last_mapped->position - target).norm() : 0.0;
  if (last_em) *last_em = last_raw;
  return true;
}

CemCaseResult run_cem_case(const Scenario& truth, const Scenario& model,
                           const Eigen::Vector3d& target,
                           const std::vector<guidance::PointObstacle>& obstacles,
                           const guidance::CemSettings& settings, uint64_t seed) {
  CemCaseResult out;
  std::string error;
  std::unique_ptr<guidance::CemPlanningAssistant> assistant =
      make_cem_assistant(truth, model, target, obstacles, settings, &error);
  if (!assistant) {
    out.ok = false;
    out.problem = error;
    return out;
  }
  out.plan = assistant->plan();
  out.warnings = out.plan.warnings;

  auto world = TruthWorld::create(truth, seed, assistant->params().geometry.base_pose(0.0, 0.0, 0.0), &error);
  if (!world) {
    out.ok = false;
    out.problem = error;
    return out;
  }
  track_cem_plan(*world, *assistant, target, target, obstacles, truth.model.needle.outer_diameter,
                 {}, out);
  return out;
}

int run_cem_planning(const ExperimentOptions& o, ExperimentResult& result, std::string* error) {
  std::optional<Scenario> truth = load_asset_scenario(kScenario, error);
  if (!truth) return kExitBadInput;
  if (truth->targets.size() != 8) {
    if (error) *error = truth->path + ": expected the 8 targets of seed 003's Table I, got " +
                        std::to_string(truth->targets.size());
    return kExitBadInput;
  }
  result.paper = "Chang et al., needle manipulation with EM tracking for CT-guided spinal "
                 "injections (seed 003)";
  const Scenario model = cem_planning_default_model(*truth);
  guidance::CemSettings set;  // the defaults of guidance/cem_planning.h
  std::vector<double> plan_seconds, samples, iterations, flips;
  std::vector<double> all_errors, all_em;
  struct Drawn {
    std::string label;
    std::vector<Eigen::Vector3d> planned, executed;
  };
  std::vector<Drawn> drawn;
  const auto record = [&](const std::string& name, int run, const CemCaseResult& c) {
    plan_seconds.push_back(c.plan.wall_seconds);
    samples.push_back(c.plan.samples);
    iterations.push_back(c.plan.iterations);
    flips.push_back(c.tracker_flips);
    for (const std::string& w : c.warnings) {
      result.warnings.push_back(name + ", run " + std::to_string(run + 1) + ": " + w);
    }
    if (c.stale_updates > 0) {
      result.warnings.push_back(name + ", run " + std::to_string(run + 1) + ": " +
                                std::to_string(c.stale_updates) + " stale tracker updates");
    }
  };
  const int runs = std::max(1, o.runs);
  for (size_t t = 0; t < truth->targets.size(); ++t) {
    const Target& target = truth->targets[t];
    std::vector<double> errs, ems;
    for (int r = 0; r < runs; ++r) {
      guidance::CemSettings s = set;
      s.seed = run_seed(o.seed, r, static_cast<int>(100 + t));
      CemCaseResult c = run_cem_case(*truth, model, target.position, {}, s,
                                     run_seed(o.seed, r, static_cast<int>(t)));
      if (!c.ok) {
        if (error) *error = target.name + ", run " + std::to_string(r + 1) + ": " + c.problem;
        return kExitFailure;
      }
      errs.push_back(c.targeting_error * 1e3);
      ems.push_back(c.em_error * 1e3);
      record(target.name, r, c);
      if (r == 0) drawn.push_back({target.name, c.plan.rollout.tip_path, c.executed});
    }
    all_errors.insert(all_errors.end(), errs.begin(), errs.end());
    all_em.insert(all_em.end(), ems.begin(), ems.end());
    const auto [m, sd] = mean_std(errs);
    ExperimentRow row;
    row.case_name = "target " + target.name + ": targeting";
    row.ours_mean = m;
    row.ours_std = sd;
    row.paper_mean = kPaperTargeting[t];
    row.runs = runs;
    row.note = "paper: one insertion, CT-segmented tip";
    result.rows.push_back(row);
  }
  {
    const auto [m, sd] = mean_std(all_errors);
    ExperimentRow row;
    row.case_name = "8 targets of Table I: targeting, mean";
    row.ours_mean = m;
    row.ours_std = sd;
    row.paper_mean = kPaperMean;
    row.paper_std = std::sqrt(kPaperVariance);
    row.runs = static_cast<int>(all_errors.size());
    row.note = "paper std from Table I's variance 0.12 mm²";
    result.rows.push_back(row);
    const auto [em, esd] = mean_std(all_em);
    ExperimentRow em_row;
    em_row.case_name = "8 targets of Table I: EM tip − target, mean";
    em_row.ours_mean = em;
    em_row.ours_std = esd;
    em_row.paper_mean = 0.34;
    em_row.paper_std = std::sqrt(0.01);
    em_row.runs = static_cast<int>(all_em.size());
    em_row.note = "Table I's EM column";
    result.rows.push_back(em_row);
  }

  // the obstacle case, with J_obs and without it
  Eigen::Vector3d obstacle_centre = Eigen::Vector3d::Zero();
  {
    std::optional<sim::Model> pm = build_scenario_model(model, nullptr, error);
    if (!pm) return kExitBadInput;
    const guidance::DriverGeometry g = cem_driver_geometry(*truth);
    const double depth = g.depth(kObstacleTarget);
    guidance::CemPlan unsteered;
    unsteered.insertion.assign(set.segments, depth / set.segments);
    unsteered.insertion[0] += g.standoff;
    unsteered.flip.assign(set.segments, 0);
    unsteered.guide.assign(set.segments, 0.0);
    guidance::CemSettings s = set;
    s.insertion_speed = truth->procedure.insertion_speed;
    const guidance::CemRollout r =
        guidance::rollout_plan(*pm, g, unsteered, kObstacleTarget, {}, s);
    if (r.cost.failed) {
      if (error) *error = "obstacle case: the unsteered insertion diverged in the planning model";
      return kExitFailure;
    }
    for (size_t i = 1; i < r.tip_path.size(); ++i) {
      if (g.depth(r.tip_path[i]) >= 0.5 * depth) {
        obstacle_centre = r.tip_path[i];
        break;
      }
    }
    obstacle_centre.y() = 0.0;
  }
  const Eigen::Vector3d half(0.0, 0.5 * kObstacleLength, 0.0);
  const std::vector<guidance::PointObstacle> obstacles = {guidance::sample_cylinder(
      obstacle_centre - half, obstacle_centre + half, kObstacleRadius, 0.2e-3)};
  for (int variant = 0; variant < 2; ++variant) {
    const bool with_cost = variant == 0;
    const std::string name = with_cost ? "obstacle case" : "obstacle case without J_obs";
    std::vector<double> errs, clear;
    int avoided = 0;
    for (int r = 0; r < runs; ++r) {
      guidance::CemSettings s = set;
      s.seed = run_seed(o.seed, r, 200 + variant);
      if (!with_cost) s.alpha = s.beta = 0.0;
      CemCaseResult c = run_cem_case(*truth, model, kObstacleTarget, obstacles, s,
                                     run_seed(o.seed, r, 50 + variant));
      if (!c.ok) {
        if (error) *error = name + ", run " + std::to_string(r + 1) + ": " + c.problem;
        return kExitFailure;
      }
      errs.push_back(c.targeting_error * 1e3);
      clear.push_back(c.min_clearance * 1e3);
      if (!c.hit_obstacle) ++avoided;
      record(name, r, c);
      if (r == 0) drawn.push_back({name, c.plan.rollout.tip_path, c.executed});
    }
    const auto [m, sd] = mean_std(errs);
    ExperimentRow row;
    row.case_name = name + ": targeting";
    row.ours_mean = m;
    row.ours_std = sd;
    if (with_cost) row.paper_mean = kPaperObstacle;
    row.runs = runs;
    row.note = "obstacle avoided in " + std::to_string(avoided) + "/" + std::to_string(runs) +
               " runs" + (with_cost ? " (paper: avoided)" : " (reference: no obstacle cost)");
    result.rows.push_back(row);
    const auto [cm, csd] = mean_std(clear);
    ExperimentRow crow;
    crow.case_name = name + ": least needle–obstacle distance";
    crow.ours_mean = cm;
    crow.ours_std = csd;
    crow.runs = runs;
    crow.lower_is_better = false;
    crow.note = "truth needle axis to the obstacle's surface points over the run (the needle's "
                "radius is " + std::to_string(truth->model.needle.outer_diameter * 0.5e3).substr(0, 5) +
                " mm)";
    result.rows.push_back(crow);
  }

  result.metrics.push_back({"planning_time_s_median", percentile(plan_seconds, 0.5)});
  result.metrics.push_back({"planning_time_s_max", percentile(plan_seconds, 1.0)});
  result.metrics.push_back({"samples_per_plan_median", percentile(samples, 0.5)});
  result.metrics.push_back({"cem_iterations_median", percentile(iterations, 0.5)});
  result.metrics.push_back({"tracker_flips_mean", mean_std(flips).first});
  result.metrics.push_back({"planning_threads", static_cast<double>(set.workers)});

  if (!o.out_dir.empty()) {
    PlotSpec spec;
    spec.title = "cem-planning: planned (model, dashed) and executed (truth) tip paths";
    spec.title += " (lateral scale stretched)";
    spec.x_label = "lateral x [mm]";
    spec.y_label = "z [mm]";
    spec.equal_axes = false;
    for (size_t i = 0; i < drawn.size(); ++i) {
      PlotSeries planned, executed;
      planned.rgb = executed.rgb = plot_colour(static_cast<int>(i));
      planned.style = PlotSeries::Style::Dashed;
      executed.label = drawn[i].label;
      for (const Eigen::Vector3d& p : drawn[i].planned) {
        planned.x.push_back(p.x() * 1e3);
        planned.y.push_back(p.z() * 1e3);
      }
      for (const Eigen::Vector3d& p : drawn[i].executed) {
        executed.x.push_back(p.x() * 1e3);
        executed.y.push_back(p.z() * 1e3);
      }
      spec.series.push_back(planned);
      spec.series.push_back(executed);
    }
    PlotSeries targets;
    targets.label = "targets";
    targets.style = PlotSeries::Style::Points;
    targets.rgb = {0, 0, 0};
    for (const Target& t : truth->targets) {
      targets.x.push_back(t.position.x() * 1e3);
      targets.y.push_back(t.position.z() * 1e3);
    }
    targets.x.push_back(kObstacleTarget.x() * 1e3);
    targets.y.push_back(kObstacleTarget.z() * 1e3);
    spec.series.push_back(targets);
    PlotSeries obstacle;
    obstacle.label = "obstacle (section)";
    obstacle.style = PlotSeries::Style::Points;
    obstacle.rgb = {200, 0, 0};
    for (int k = 0; k <= 32; ++k) {
      const double a = 2.0 * 3.14159265358979323846 * k / 32;
      obstacle.x.push_back((obstacle_centre.x() + kObstacleRadius * std::cos(a)) * 1e3);
      obstacle.y.push_back((obstacle_centre.z() + kObstacleRadius * std::sin(a)) * 1e3);
    }
    spec.series.push_back(obstacle);
    const std::string path = o.out_dir + "/cem-planning-paths.png";
    std::string perr;
    if (!write_plot_png(spec, path, &perr)) {
      if (error) *error = perr;
      return kExitFailure;
    }
    result.plots.push_back(path);
    // the obstacle case alone
    PlotSpec zoom;
    zoom.title = "cem-planning: obstacle case, planned (dashed) and executed tip paths";
    zoom.x_label = "lateral x [mm]";
    zoom.y_label = "z [mm]";
    for (size_t i = 0; i < drawn.size(); ++i) {
      if (drawn[i].label.rfind("obstacle", 0) != 0) continue;
      zoom.series.push_back(spec.series[2 * i]);
      zoom.series.push_back(spec.series[2 * i + 1]);
    }
    PlotSeries t;
    t.label = "target";
    t.style = PlotSeries::Style::Points;
    t.rgb = {0, 0, 0};
    t.x = {kObstacleTarget.x() * 1e3};
    t.y = {kObstacleTarget.z() * 1e3};
    zoom.series.push_back(t);
    zoom.series.push_back(obstacle);
    const std::string zpath = o.out_dir + "/cem-planning-obstacle.png";
    if (!write_plot_png(zoom, zpath, &perr)) {
      if (error) *error = perr;
      return kExitFailure;
    }
    result.plots.push_back(zpath);
  }

  char buf[512];
  std::snprintf(buf, sizeof buf,
                "planning model: every E ×%.1f, element sizes ×%.1f and time step ×%.0f of the "
                "truth's; CEM: K = "
                "%d segments, N = %d plans per iteration, %d elites, at most %d iterations, "
                "smoothing %.1f, %d threads",
                kStiffness, kMeshFactor, kTimeFactor, set.segments, set.samples, set.elites,
                set.max_iterations, set.smoothing, set.workers);
  result.notes.push_back(buf);
  result.notes.push_back(
      "Table I's targets (x, y) are (depth, lateral) in the seed's F_f (tip on the skin at the "
      "origin); here [y, 0, −x] mm, lateral in the bevel's plane");
  result.notes.push_back(
      "the lateral guide is modelled as a translation of the needle base across the axis; the "
      "seed's phantom moduli and needle are not given: 15 kPa over 45 kPa gel over a rigid "
      "bone layer, a 0.5 mm nitinol wire with a 30° bevel");
  result.notes.push_back(
      "the tracker: guide by the plan (feed-forward), insertion to the EM tip's target depth, "
      "bevel kept while a circular-arc prediction of the terminal error stays within 0.3 mm, "
      "else switched bang-bang (guidance/cem_planning.h); the paper's tip is from a "
      "post-operative CT, ours is the simulation's truth");
  result.notes.push_back(
      "the obstacle case's geometry is ours (the seed gives none): a 0.8 mm thick cylinder across "
      "the needle's plane, on the planning model's unsteered path at half of the 38 mm depth "
      "of a target 1.5 mm lateral; a hit is the needle's surface touching it");
  return kExitOk;
}

}  // namespace acus::app::experiments
