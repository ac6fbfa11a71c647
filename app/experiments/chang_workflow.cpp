// `acus experiment chang-workflow` (issue 8 item 4, seed 003, Chang et al., sections II-A,
// III and V, Table I): registration, pre-operative CT, planning, insertion and post-operative
// CT for the 8 targets of Table I, each step through the simulated devices.
//
// Per target (per run):
//   1. EM -> FE (section III-A): the robot moves the tip 8 mm and 3 mm before the entry on the
//      insertion axis (p1, p2), moves the guide 5 mm at p2 (p3) and puts the tip on the entry
//      point (p0); 50 EM tip samples are averaged at each, in F_w (reference 0, its pose the
//      mean of its samples: the phantom does not move); eqs. (6)-(9) give T_f_w.
//   2. Pre-operative CT with the needle above the skin; copper markers by threshold,
//      components, volume and sphericity (section III-B); CT -> EM by ICP against the markers'
//      CAD positions mapped into F_w through the measured reference poses; eq. (12)'s RMS is
//      Table I's "ICP error".
//   3. The target is picked in that CT (the truth target expressed in F_c), mapped
//      F_c -> F_w -> F_f -> simulator through the estimated registrations; the CEM planner of
//      cem-planning plans on its coarse, softer model.
//   4. The tracker follows the plan with the EM tip samples mapped through the same chain.
//   5. Post-operative CT; the needle segmented (eq. (10)) and fitted with the slice and tip
//      compensations (eq. (11)).
//   6. Table I: ICP error; CT to EM = |CT tip − T_c_w · last EM tip|; EM = |last EM tip − T_w_c ·
//      target| in F_w; targeting = |CT tip − target| in F_c.
// The truth is used only for scoring diagnostics (CT tip vs truth tip and the like).

#include "app/experiments/chang_workflow.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <optional>
#include <tuple>

#include "app/commands.h"
#include "app/experiments/cem_planning.h"
#include "app/experiments/experiments.h"
#include "app/experiments/truth_world.h"
#include "app/plot.h"
#include "devices/ct_scanner.h"
#include "guidance/ct_needle.h"
#include "guidance/ct_registration.h"
#include "guidance/ct_segmentation.h"

namespace acus::app::experiments {

namespace {

constexpr const char* kScenario = "assets/scenarios/experiment-chang.toml";

// Table I of seed 003, per target in the scenario's order: ICP error, CT to EM, EM, targeting
// [mm]; then its mean and variance rows
constexpr double kPaper[8][4] = {{1.02, 0.89, 0.39, 1.24}, {1.01, 0.07, 0.41, 0.47},
                                 {1.01, 0.46, 0.28, 0.37}, {1.02, 0.16, 0.43, 0.29},
                                 {1.02, 0.24, 0.27, 0.10}, {1.01, 0.24, 0.14, 0.11},
                                 {1.02, 0.27, 0.43, 0.41}, {1.01, 0.15, 0.37, 0.24}};
constexpr double kPaperMean[4] = {1.02, 0.31, 0.34, 0.40};
constexpr double kPaperVariance[4] = {0.00, 0.06, 0.01, 0.12};  // [mm²]
constexpr const char* kColumns[4] = {"ICP error", "CT to EM", "EM", "targeting"};

// A fresh EM frame's tip (when OK) and reference poses (those OK), tracker frame.
struct EmLog {
  std::vector<Eigen::Vector3d> tips;
  std::vector<std::vector<Pose>> references;  // per reference sensor
};

void log_frame(const TruthWorld& w, EmLog* log) {
  if (!log || !w.em_frame_fresh() || !w.em_frame()) return;
  const devices::EmFrame& f = *w.em_frame();
  if (log->references.size() < f.references.size()) log->references.resize(f.references.size());
  for (size_t i = 0; i < f.references.size(); ++i) {
    if (f.references[i].status == devices::ToolStatus::kOk) {
      log->references[i].push_back(f.references[i].pose);
    }
  }
}

// The robot's registration moves: drives the base from (travel, guide) to the new values at
// `speed` of the tip, waits `settle`, then collects `samples` fresh EM tip samples (tracker
// frame) and logs every reference pose on the way. nullopt with `error` when the world stops or
// the tip is not tracked for 4 s.
struct Drive {
  TruthWorld& world;
  const guidance::DriverGeometry& g;
  const ChangSettings& s;
  double travel = 0.0, guide = 0.0;
  EmLog log;

  bool step_to(const Pose& base, std::string* error) {
    if (!world.step(base)) {
      *error = "the truth world stopped: " + world.problem();
      return false;
    }
    log_frame(world, &log);
    return true;
  }

  std::optional<Eigen::Vector3d> move_and_sample(double to_travel, double to_guide,
                                                 std::string* error) {
    const double h = world.time_step();
    const double dist = std::hypot(to_travel - travel, to_guide - guide);
    const int n = std::max(1, static_cast<int>(std::ceil(dist / (s.robot_speed * h))));
    for (int k = 1; k <= n; ++k) {
      const double a = static_cast<double>(k) / n;
      if (!step_to(g.base_pose(travel + a * (to_travel - travel), 0.0, guide + a * (to_guide - guide)),
                   error)) {
        return std::nullopt;
      }
    }
    travel = to_travel;
    guide = to_guide;
    const Pose base = g.base_pose(travel, 0.0, guide);
    for (double t = 0.0; t < s.settle_time; t += h) {
      if (!step_to(base, error)) return std::nullopt;
    }
    std::vector<Eigen::Vector3d> tips;
    const double give_up = world.time() + 4.0 + s.samples_per_point / world.scenario().em_tracker.rate;
    while (static_cast<int>(tips.size()) < s.samples_per_point) {
      if (world.time() > give_up) {
        *error = "the EM tip sensor gave " + std::to_string(tips.size()) + " of " +
                 std::to_string(s.samples_per_point) + " samples at a registration point";
        return std::nullopt;
      }
      if (!step_to(base, error)) return std::nullopt;
      if (world.em_frame_fresh() && world.em_frame()->tip_status == devices::ToolStatus::kOk) {
        tips.push_back(world.em_frame()->tip.position);
      }
    }
    return guidance::average(tips);
  }
};

Eigen::Vector3d rotate(const Pose& T, const Eigen::Vector3d& d) { return T.linear() * d; }

}  // namespace

Pose fe_frame(const guidance::DriverGeometry& g) {
  Pose T = Pose::Identity();
  const Eigen::Vector3d x = g.axis.normalized();
  const Eigen::Vector3d y = g.lateral();
  T.linear().col(0) = x;
  T.linear().col(1) = y;
  T.linear().col(2) = x.cross(y);
  T.translation() = g.entry;
  return T;
}

double expected_icp_rms(double sigma, int markers) {
  if (markers <= 2) return 0.0;
  return sigma * std::sqrt(3.0 - 6.0 / markers);
}

ChangRegistration chang_register(const std::vector<Eigen::Vector3d>& ct_markers,
                                 const std::vector<Eigen::Vector3d>& em_markers) {
  ChangRegistration r;
  r.icp = guidance::register_ct_to_em(ct_markers, em_markers);
  if (!r.icp.error.empty()) {
    r.error = "CT -> EM registration: " + r.icp.error;
  } else if (!r.icp.converged) {
    r.error = "CT -> EM registration: ICP did not converge";
  }
  return r;
}

ChangNeedle chang_find_needle(const devices::CtVolume& post_op, const ChangSettings& settings,
                              double diameter, double bevel_angle,
                              const Eigen::Vector3d& towards_tip_c) {
  ChangNeedle out;
  guidance::NeedleSegmentationParams np;
  np.threshold = settings.needle_threshold;
  np.max_points = settings.needle_max_points;
  out.segmentation = guidance::segment_needle(post_op, np);
  if (!out.segmentation.error.empty()) {
    out.error = out.segmentation.error;
    return out;
  }
  guidance::NeedleFitParams fp;
  // eq. (11): L_b the bevel's slanted length, D the diameter: L_c = sqrt(L_b² − D²)
  fp.tip_compensation = guidance::tip_compensation(diameter / std::sin(bevel_angle), diameter);
  fp.fit_length = settings.needle_fit_length;
  out.fit = guidance::fit_needle(out.segmentation, towards_tip_c, fp);
  if (!out.fit.error.empty()) out.error = "needle fit: " + out.fit.error;
  return out;
}

ChangCaseResult run_chang_case(const Scenario& truth, const Scenario& model,
                               const Eigen::Vector3d& target, const ChangSettings& settings,
                               uint64_t seed, uint64_t holder_seed) {
  ChangCaseResult out;
  auto fail = [&](const std::string& stage, const std::string& why) {
    out.ok = false;
    out.stage = stage;
    out.problem = why;
    return out;
  };
  const guidance::DriverGeometry g = cem_driver_geometry(truth);
  const Pose T_sim_f = fe_frame(g);
  std::string error;
  auto world = TruthWorld::create(truth, seed, g.base_pose(0.0, 0.0, 0.0), &error);
  if (!world) return fail("registration", error);

  // 1. EM -> FE: the three-point frame of eqs. (6)-(9), seed 003, from averaged tip samples
  Drive drive{*world, g, settings, 0.0, 0.0, {}};
  const double standoff = g.standoff;  // travel at which the tip is on the entry point
  const auto p1 = drive.move_and_sample(standoff - settings.p1_offset, 0.0, &error);
  if (!p1) return fail("registration", error);
  const auto p2 = drive.move_and_sample(standoff - settings.p2_offset, 0.0, &error);
  if (!p2) return fail("registration", error);
  const auto p3 = drive.move_and_sample(standoff - settings.p2_offset, settings.p3_guide, &error);
  if (!p3) return fail("registration", error);
  const auto p0 = drive.move_and_sample(standoff, 0.0, &error);
  if (!p0) return fail("registration", error);
  // back to the start of the plan (the tip `standoff` above the skin) for the pre-op scan
  if (!drive.move_and_sample(0.0, 0.0, &error)) return fail("registration", error);
  const size_t refs = truth.em_tracker.references.size();
  if (refs == 0 || drive.log.references.size() < refs) {
    return fail("registration", "the EM tracker has no reference sensors");
  }
  std::vector<Pose> ref_mean;
  for (size_t i = 0; i < refs; ++i) {
    if (drive.log.references[i].empty()) {
      return fail("registration", "EM reference " + std::to_string(i) + " was never tracked");
    }
    ref_mean.push_back(guidance::average_pose(drive.log.references[i]));
  }
  const Pose T_w_tracker = ref_mean[0].inverse();  // F_w: reference 0 (seed 003, Fig. 3)
  const guidance::FrameRegistration reg = guidance::three_point_frame(
      T_w_tracker * *p0, T_w_tracker * *p1, T_w_tracker * *p2, T_w_tracker * *p3);
  if (!reg.T_f_w) return fail("registration", "three-point frame: " + reg.error);
  const Pose T_f_w = *reg.T_f_w;

  // 2. pre-operative CT, markers, CT -> EM by ICP (Fig. 6, eq. (12), seed 003)
  devices::CtScannerParams ct = truth.ct;
  if (settings.voxel_size > 0.0) ct.voxel_size = settings.voxel_size;
  ct.marker_error_seed = holder_seed;
  ct.seed = run_seed(seed, 0, 10);
  const devices::CtScan pre = devices::CtScanner(ct).scan(world->truth());
  if (!pre.volume) return fail("pre-op CT", pre.error);
  const guidance::MarkerSegmentation seg = guidance::segment_markers(*pre.volume);
  std::vector<Eigen::Vector3d> ct_markers;
  for (const guidance::SegmentedMarker& m : seg.markers) ct_markers.push_back(m.centre);
  std::vector<std::vector<Eigen::Vector3d>> layouts;
  for (const devices::CtMarkerHolder& h : ct.holders) layouts.push_back(h.markers);  // CAD
  const std::vector<Eigen::Vector3d> em_markers = guidance::markers_in_reference0(ref_mean, layouts);
  out.markers_found = static_cast<int>(ct_markers.size());
  out.markers_expected = static_cast<int>(em_markers.size());
  const ChangRegistration reg_ct = chang_register(ct_markers, em_markers);
  if (!reg_ct.error.empty()) return fail("pre-op CT", reg_ct.error);
  const guidance::IcpResult& icp = reg_ct.icp;
  out.icp_rms = icp.rms;
  const Pose T_w_c = icp.transform;

  // 3. the target picked in the pre-op CT, through the estimated chain into the simulator
  const Eigen::Vector3d target_c = ct.frame.inverse() * target;
  const Eigen::Vector3d target_w = T_w_c * target_c;
  out.target_f = T_f_w * target_w;
  const Pose T_sim_w = T_sim_f * T_f_w;
  const Eigen::Vector3d target_sim = T_sim_f * out.target_f;
  out.target_mapping_error = (target_sim - target).norm();
  {
    // the truth of T_f_w (diagnostic): F_w is reference 0's true pose in the world
    const Pose truth_f_w = T_sim_f.inverse() * truth.em_tracker.references[0];
    const Eigen::Vector3d tw = truth.em_tracker.references[0].inverse() * target;
    out.em_frame_error = (T_f_w * tw - truth_f_w * tw).norm();
  }
  std::unique_ptr<guidance::CemPlanningAssistant> assistant =
      make_cem_assistant(truth, model, target_sim, {}, settings.cem, &error);
  if (!assistant) return fail("planning", error);
  out.plan = assistant->plan();
  out.warnings = out.plan.warnings;

  // 4. insertion: the tracker on EM tip samples mapped tracker -> F_w -> F_f -> simulator
  const Pose T_sim_tracker = T_sim_w * T_w_tracker;
  const EmTipMap map = [&](const devices::EmSample& s) {
    devices::EmSample m = s;
    m.position = T_sim_tracker * s.position;
    m.direction = rotate(T_sim_tracker, s.direction).normalized();
    return m;
  };
  CemCaseResult track;
  std::optional<devices::EmSample> last_em;
  if (!track_cem_plan(*world, *assistant, target_sim, target, {}, truth.model.needle.outer_diameter,
                      map, track, &last_em)) {
    return fail("insertion", track.problem);
  }
  out.tracker_flips = track.tracker_flips;
  out.stale_updates = track.stale_updates;
  out.truth_targeting = track.targeting_error;
  if (!last_em) return fail("insertion", "no EM tip sample during the insertion");
  const Eigen::Vector3d em_w = T_w_tracker * last_em->position;
  out.em_tip_f = T_f_w * em_w;

  // 5. post-operative CT: the needle (Figs. 8, 9; eqs. (10), (11), seed 003)
  ct.seed = run_seed(seed, 0, 11);
  const devices::CtScan post = devices::CtScanner(ct).scan(world->truth());
  if (!post.volume) return fail("post-op CT", post.error);
  const Pose T_c_w = T_w_c.inverse();
  const Eigen::Vector3d towards_tip_c = rotate(T_c_w * T_sim_w.inverse(), g.axis.normalized());
  const ChangNeedle found = chang_find_needle(*post.volume, settings, truth.model.needle.outer_diameter,
                                              truth.model.needle.bevel_angle, towards_tip_c);
  const guidance::NeedleSegmentation& needle = found.segmentation;
  out.needle_clouds = needle.clouds;
  out.needle_lines = needle.lines;
  out.needle_points = static_cast<int>(needle.points.size());
  if (!found.error.empty()) return fail("post-op CT", found.error);
  const guidance::NeedleFit& fit = found.fit;
  out.needle_slices = static_cast<int>(fit.centroids.size());
  const Eigen::Vector3d tip_c = fit.tip;
  out.ct_tip_f = T_f_w * (T_w_c * tip_c);

  // 6. Table I's columns
  out.ct_to_em = (tip_c - T_c_w * em_w).norm();
  out.em_error = (em_w - target_w).norm();
  out.targeting = (tip_c - target_c).norm();
  out.ct_tip_error = (tip_c - ct.frame.inverse() * world->truth().needle_tip).norm();
  out.ok = true;
  return out;
}

std::string chang_report(const Scenario& truth, const ChangSettings& settings,
                         const std::vector<std::vector<ChangCaseResult>>& cases,
                         const std::string& out_dir, ExperimentResult& result) {
  std::vector<double> all[4], ct_tip, truth_err, mapping, frame_err, plan_s;
  struct Drawn {
    Eigen::Vector3d target, ct_tip, em_tip;
  };
  std::vector<Drawn> drawn;
  for (size_t t = 0; t < truth.targets.size() && t < 8; ++t) {
    const Target& target = truth.targets[t];
    std::vector<double> col[4];
    std::vector<std::string> failures;
    const std::vector<ChangCaseResult> none;
    const std::vector<ChangCaseResult>& runs = t < cases.size() ? cases[t] : none;
    for (size_t r = 0; r < runs.size(); ++r) {
      const ChangCaseResult& c = runs[r];
      const std::string who = target.name + ", run " + std::to_string(r + 1);
      for (const std::string& w : c.warnings) result.warnings.push_back(who + ": " + w);
      if (!c.ok) {
        failures.push_back(c.stage + ": " + c.problem);
        result.warnings.push_back(who + ": stopped at " + c.stage + ": " + c.problem);
        continue;
      }
      if (c.stale_updates > 0) {
        result.warnings.push_back(who + ": " + std::to_string(c.stale_updates) +
                                  " stale tracker updates");
      }
      const double v[4] = {c.icp_rms, c.ct_to_em, c.em_error, c.targeting};
      for (int k = 0; k < 4; ++k) {
        col[k].push_back(v[k] * 1e3);
        all[k].push_back(v[k] * 1e3);
      }
      ct_tip.push_back(c.ct_tip_error * 1e3);
      truth_err.push_back(c.truth_targeting * 1e3);
      mapping.push_back(c.target_mapping_error * 1e3);
      frame_err.push_back(c.em_frame_error * 1e3);
      plan_s.push_back(c.plan.wall_seconds);
      if (drawn.size() == t) drawn.push_back({c.target_f, c.ct_tip_f, c.em_tip_f});
    }
    for (int k = 0; k < 4; ++k) {
      ExperimentRow row;
      row.case_name = target.name + ": " + kColumns[k];
      row.runs = static_cast<int>(col[k].size());
      if (col[k].empty()) {
        row.ours_mean = row.ours_std = std::numeric_limits<double>::quiet_NaN();
      } else {
        std::tie(row.ours_mean, row.ours_std) = mean_std(col[k]);
      }
      row.paper_mean = kPaper[t][k];
      if (runs.empty()) {
        row.note = "not run";
      } else if (!failures.empty()) {
        row.note = std::to_string(failures.size()) + " of " + std::to_string(runs.size()) +
                   " runs failed: " + failures.front();
      }
      result.rows.push_back(row);
    }
  }
  for (int k = 0; k < 4; ++k) {
    ExperimentRow row;
    row.case_name = std::string("mean of the 8 targets: ") + kColumns[k];
    row.runs = static_cast<int>(all[k].size());
    if (all[k].empty()) {
      row.ours_mean = row.ours_std = std::numeric_limits<double>::quiet_NaN();
    } else {
      std::tie(row.ours_mean, row.ours_std) = mean_std(all[k]);
    }
    row.paper_mean = kPaperMean[k];
    row.paper_std = std::sqrt(kPaperVariance[k]);
    row.note = std::string("paper std from Table I's variance ") +
               (k == 0 ? "0.00" : k == 1 ? "0.06" : k == 2 ? "0.01" : "0.12") + " mm²";
    if (k == 0) row.note += "; this column is the calibrated input (see the notes)";
    result.rows.push_back(row);
  }
  const auto diagnostic = [&](const std::string& name, const std::vector<double>& v,
                              const std::string& note) {
    ExperimentRow row;
    row.case_name = name;
    row.runs = static_cast<int>(v.size());
    if (v.empty()) {
      row.ours_mean = row.ours_std = std::numeric_limits<double>::quiet_NaN();
    } else {
      std::tie(row.ours_mean, row.ours_std) = mean_std(v);
    }
    row.note = note;
    result.rows.push_back(row);
  };
  diagnostic("truth: post-op CT tip − truth tip", ct_tip, "segmentation and fit error");
  diagnostic("truth: truth tip − truth target", truth_err, "what cem-planning scores");
  diagnostic("truth: target through the estimated CT → EM → FE chain − truth target", mapping,
             "registration error at the target");
  diagnostic("truth: EM → FE frame (eqs. 6–9) error at the target", frame_err,
             "estimated vs true T_f_w applied to the target");

  const double sigma = truth.ct.marker_position_error;
  int markers = 0;
  for (const devices::CtMarkerHolder& h : truth.ct.holders) markers += static_cast<int>(h.markers.size());
  result.metrics.push_back({"marker_position_error_mm", sigma * 1e3});
  result.metrics.push_back({"expected_icp_rms_mm", expected_icp_rms(sigma, markers) * 1e3});
  result.metrics.push_back({"planning_time_s_median", percentile(plan_s, 0.5)});
  result.metrics.push_back({"planning_time_s_max", percentile(plan_s, 1.0)});

  if (!out_dir.empty() && !drawn.empty()) {
    // targets and reached tips in F_f (depth x, lateral y), as seed 003 measures them
    PlotSpec spec;
    spec.title = "chang-workflow: targets and tips in F_f (through the estimated registrations)";
    spec.x_label = "depth x [mm]";
    spec.y_label = "lateral y [mm]";
    spec.equal_axes = true;
    PlotSeries tg, ctt, emt;
    tg.label = "targets (picked in the pre-op CT)";
    ctt.label = "tips in the post-op CT";
    emt.label = "last EM tip samples";
    tg.style = ctt.style = emt.style = PlotSeries::Style::Points;
    tg.rgb = {0, 0, 0};
    ctt.rgb = plot_colour(1);
    emt.rgb = plot_colour(2);
    for (const Drawn& d : drawn) {
      tg.x.push_back(d.target.x() * 1e3);
      tg.y.push_back(d.target.y() * 1e3);
      ctt.x.push_back(d.ct_tip.x() * 1e3);
      ctt.y.push_back(d.ct_tip.y() * 1e3);
      emt.x.push_back(d.em_tip.x() * 1e3);
      emt.y.push_back(d.em_tip.y() * 1e3);
    }
    spec.series = {tg, ctt, emt};
    const std::string path = out_dir + "/chang-workflow-tips.png";
    std::string perr;
    if (!write_plot_png(spec, path, &perr)) return perr;
    result.plots.push_back(path);
    // Table I's columns: our mean ± std (bars) and the paper's mean
    PlotSpec bars;
    bars.title = "chang-workflow: Table I columns, ours (mean ± std, 8 targets) and seed 003";
    bars.x_label = "column: 1 ICP, 2 CT to EM, 3 EM, 4 targeting";
    bars.y_label = "error [mm]";
    PlotSeries ours, paper;
    ours.label = "ours, mean";
    paper.label = "seed 003, mean";
    ours.style = paper.style = PlotSeries::Style::Points;
    ours.rgb = plot_colour(0);
    paper.rgb = {200, 0, 0};
    for (int k = 0; k < 4; ++k) {
      const auto [m, sd] = all[k].empty() ? std::pair<double, double>{NAN, NAN} : mean_std(all[k]);
      ours.x.push_back(k + 1.0);
      ours.y.push_back(m);
      paper.x.push_back(k + 1.15);
      paper.y.push_back(kPaperMean[k]);
      PlotSeries bar;
      bar.rgb = plot_colour(0);
      bar.x = {k + 1.0, k + 1.0};
      bar.y = {m - sd, m + sd};
      bars.series.push_back(bar);
      PlotSeries pbar;
      pbar.rgb = {200, 0, 0};
      const double ps = std::sqrt(kPaperVariance[k]);
      pbar.x = {k + 1.15, k + 1.15};
      pbar.y = {kPaperMean[k] - ps, kPaperMean[k] + ps};
      bars.series.push_back(pbar);
    }
    bars.series.push_back(ours);
    bars.series.push_back(paper);
    const std::string bpath = out_dir + "/chang-workflow-columns.png";
    if (!write_plot_png(bars, bpath, &perr)) return perr;
    result.plots.push_back(bpath);
  }

  char buf[600];
  std::snprintf(buf, sizeof buf,
                "calibrated input: [devices.ct] marker_position_error_mm = %.2f in %s, chosen in "
                "closed form so that the expected ICP RMS σ·sqrt(3 − 6/W) over W = %d markers is "
                "the paper's 1.02 mm (%.3f mm expected); the simulated markers otherwise have no "
                "manufacturing or CAD error (RMS ~0.03 mm). CT to EM, EM and targeting are "
                "outputs",
                sigma * 1e3, kScenario, markers, expected_icp_rms(sigma, markers) * 1e3);
  result.notes.push_back(buf);
  result.notes.push_back(
      "per target: EM -> FE by the three-point frame (eqs. 6-9; tip 8 and 3 mm before the entry, "
      "guide +5 mm, tip on the entry; 50 EM samples each), pre-op CT (needle above the skin), "
      "markers, CT -> EM ICP (eq. 12), target picked in the CT and mapped through the estimated "
      "registrations, CEM plan on the coarse model (as cem-planning), EM-feedback tracker, "
      "post-op CT, needle segmentation (eq. 10) and fit with slice and tip compensation (eq. 11)");
  std::snprintf(buf, sizeof buf,
                "needle in CT: threshold %d HU (below the bone's 1000 HU, removed by the size filter, "
                "as the seed's low threshold; higher ones break the 0.5 mm wire into pieces), "
                "the tip's line through the slice centroids of its last %.0f mm (the needle is "
                "steered, so curved), tip compensation L_c = D cot(bevel) = %.2f mm",
                settings.needle_threshold, settings.needle_fit_length * 1e3,
                guidance::tip_compensation(
                    truth.model.needle.outer_diameter / std::sin(truth.model.needle.bevel_angle),
                    truth.model.needle.outer_diameter) * 1e3);
  result.notes.push_back(buf);
  result.notes.push_back(
      "F_w is reference 0's mean measured pose over the registration (the phantom does not "
      "move); the CT frame is the same for both scans; EM noise is the scenario's tracker's");
  return {};
}

int run_chang_workflow(const ExperimentOptions& o, ExperimentResult& result, std::string* error) {
  std::optional<Scenario> truth = load_asset_scenario(kScenario, error);
  if (!truth) return kExitBadInput;
  if (truth->targets.size() != 8) {
    if (error) *error = truth->path + ": expected the 8 targets of seed 003's Table I, got " +
                        std::to_string(truth->targets.size());
    return kExitBadInput;
  }
  if (truth->em_tracker.references.empty() || truth->ct.holders.empty()) {
    if (error) *error = truth->path + ": the workflow needs EM references and CT marker holders";
    return kExitBadInput;
  }
  result.paper = "Chang et al., needle manipulation with EM tracking for CT-guided spinal "
                 "injections (seed 003), Table I";
  const Scenario model = cem_planning_default_model(*truth);
  const ChangSettings settings;  // CEM defaults of guidance/cem_planning.h, as cem-planning
  const int runs = std::max(1, o.runs);
  std::vector<std::vector<ChangCaseResult>> cases(truth->targets.size());
  for (size_t t = 0; t < truth->targets.size(); ++t) {
    for (int r = 0; r < runs; ++r) {
      ChangSettings s = settings;
      s.cem.seed = run_seed(o.seed, r, static_cast<int>(100 + t));
      // the printed holders are the same for every target of a run (the markers' faults are a
      // property of the parts); each run is another set of holders
      cases[t].push_back(run_chang_case(*truth, model, truth->targets[t].position, s,
                                        run_seed(o.seed, r, static_cast<int>(t)),
                                        run_seed(o.seed, r, 300)));
      std::fprintf(stderr, "acus: chang-workflow: %s, run %d: %s\n", truth->targets[t].name.c_str(),
                   r + 1, cases[t].back().ok ? "done" : cases[t].back().problem.c_str());
    }
  }
  const std::string perr = chang_report(*truth, settings, cases, o.out_dir, result);
  if (!perr.empty()) {
    if (error) *error = perr;
    return kExitFailure;
  }
  return kExitOk;
}

}  // namespace acus::app::experiments
