// `acus experiment moreira-curvature` (issue 7 item 2): seed 004's three cases on the truth
// world. The method (guidance/moreira_curvature.h) sees only the EM tip samples (resampled at
// its tracking rate), the robot's own joint readings and the planning data (entry, axis, target
// from imaging, obstacle); it never reads the FE state. Its tissue model is the scenario's
// [moreira] layer map, whose moduli and interface depths differ from the truth's layers.

#include "app/experiments/moreira_curvature.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>

#include "app/experiments/experiments.h"
#include "app/experiments/truth_world.h"
#include "app/plot.h"
#include "sim/core/units.h"

namespace acus::app::experiments {

namespace {

using guidance::moreira::CurvatureRecord;
using guidance::moreira::MoreiraAssistant;
using guidance::moreira::MoreiraParams;

constexpr double kInf = std::numeric_limits<double>::infinity();

struct CaseSpec {
  const char* name;
  const char* file;
  double paper_mean, paper_std;  // [mm]
};

const CaseSpec kCases[] = {
    {"case 1: two-layer gelatin 25/90 kPa", "assets/scenarios/experiment-moreira-case1.toml", 0.42,
     0.17},
    {"case 2: embedded stiffer tissue", "assets/scenarios/experiment-moreira-case2.toml", 1.56, 0.52},
    {"case 3: moving target x = 85 + 2 sin(πt) mm", "assets/scenarios/experiment-moreira-case3.toml",
     1.63, 0.29},
};

std::string fmt(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

Eigen::Vector3d target_at(const Scenario& s, double t) {
  const Eigen::Vector3d axis = s.procedure.direction.normalized();
  const Eigen::Vector3d t0 = s.targets.empty()
                                 ? Eigen::Vector3d(s.procedure.entry_point +
                                                   axis * s.procedure.insertion_depth)
                                 : s.targets.front().position;
  return t0 + axis * s.moreira.target_amplitude *
                  std::sin(2.0 * units::kPi * s.moreira.target_frequency * t);
}

}  // namespace

MoreiraParams moreira_params(const Scenario& s) {
  MoreiraParams p;
  const MoreiraSettings& m = s.moreira;
  p.layers.clear();
  for (size_t i = 0; i < m.model_layer_top.size(); ++i) {
    p.layers.push_back({m.model_layer_top[i], m.model_young_modulus[i]});
  }
  p.period = m.period;
  p.tracking_rate = m.tracking_rate;
  p.window = m.window;
  p.insertion_speed = s.procedure.insertion_speed;
  p.clearance = m.clearance;
  p.kalman_q = m.kalman_q;
  p.kalman_r = m.kalman_r;
  p.fit_gate = m.fit_gate;
  p.fit_blocks = m.fit_blocks;
  return p;
}

bool run_moreira_insertion(const Scenario& s, uint64_t seed, MoreiraRun& out, std::string* error) {
  if (!s.moreira.present) {
    if (error) *error = s.path + ": missing table [moreira] (the method's layer map and settings)";
    return false;
  }
  const ProcedureParams& proc = s.procedure;
  const Eigen::Vector3d axis = proc.direction.normalized();
  const double length = s.model.needle.length;
  // the needle driver: insertion along the axis and axial rotation (seed 004's 2-DOF device)
  auto base_at = [&](double advance, double roll) {
    const Eigen::Vector3d tip = proc.entry_point - axis * proc.standoff + axis * advance;
    Pose b = pose_from_z_axis(tip - axis * length, axis);
    b.rotate(Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ()));
    return b;
  };
  auto world = TruthWorld::create(s, seed, base_at(0.0, 0.0), error);
  if (!world) return false;
  if (s.moreira.tracker == "ultrasound") {
    // issue 8: the tip from the simulated ultrasound (seed 004's tracker) instead of the EM
    devices::UltrasoundParams us = s.ultrasound;
    us.seed = run_seed(seed, 0, 3);
    guidance::UsTipDetectionParams detection;
    detection.needle_diameter = s.model.needle.outer_diameter;
    world->use_ultrasound(us, detection);
  }
  MoreiraAssistant assistant(moreira_params(s));
  std::vector<guidance::ObstacleSphere> obstacles;
  if (s.moreira.obstacle) obstacles.push_back({*s.moreira.obstacle, s.moreira.obstacle_radius});

  const double h = world->time_step();
  const double v = proc.insertion_speed;
  const double travel = proc.standoff + proc.insertion_depth + s.moreira.target_amplitude;
  const double max_time = 1.5 * travel / v + 10.0;
  double advance = 0.0, roll = 0.0;
  // truth samples of the tip, split into blocks of constant commanded roll (for the truth's
  // own radius: a circle fitted to the exact tip positions of each block)
  std::vector<std::vector<Eigen::Vector3d>> blocks(1);
  double last_roll = 0.0;
  out = MoreiraRun{};
  out.obstacle_clearance = kInf;
  while (world->time() < max_time) {
    guidance::Measurements m = world->measurements();
    m.rotation = roll;
    m.insertion = advance;
    m.target = target_at(s, m.time);
    m.obstacles = obstacles;
    const guidance::Assistance a = assistant.update(m);
    for (const std::string& w : a.warnings) {
      if (w.rfind("tracker dropout", 0) == 0) continue;  // counted as stale steps
      if (std::find(out.warnings.begin(), out.warnings.end(), w) == out.warnings.end()) {
        out.warnings.push_back(w);
      }
    }
    if (a.stale) {
      ++out.stale_steps;  // hold: neither insert nor rotate while blind
    } else {
      if (a.valid && a.remaining_depth <= 0.0 && m.tip && (m.tip->position - proc.entry_point).dot(axis) > 0.0) {
        out.reached = true;
        break;
      }
      const double max_step = s.moreira.max_roll_speed * h;
      roll += std::clamp(a.suggestion.rotation, -max_step, max_step);
      advance += v * h;
    }
    if (!world->step(base_at(advance, roll))) {
      out.diverged = true;
      if (error) *error = s.path + ": the truth simulation stopped: " + world->problem();
      return false;
    }
    const Eigen::Vector3d tip = world->truth().needle_tip;
    out.truth_path.push_back(tip);
    if (roll != last_roll) {
      blocks.emplace_back();
      last_roll = roll;
    }
    if ((tip - proc.entry_point).dot(axis) > 0.0) blocks.back().push_back(tip);
    for (const auto& o : obstacles) {
      out.obstacle_clearance = std::min(out.obstacle_clearance, (tip - o.centre).norm() - o.radius);
    }
  }
  out.stop_time = world->time();
  if (world->ultrasound_errors()) out.ultrasound = *world->ultrasound_errors();
  out.target_at_stop = target_at(s, out.stop_time);
  const Eigen::Vector3d tip = world->truth().needle_tip;
  const Eigen::Vector3d miss = tip - out.target_at_stop;
  out.error = miss.norm();
  out.lateral_error = (miss - axis * miss.dot(axis)).norm();
  out.decisions = assistant.decisions();
  out.curvature = assistant.curvature_history();
  for (const CurvatureRecord& c : out.curvature) out.fits_used += c.online_used ? 1 : 0;
  out.planned_path = assistant.path().points;
  if (!out.reached) out.warnings.push_back("the insertion timed out before the target depth");
  for (const auto& b : blocks) {
    if (b.size() < 20) continue;
    const auto fit = guidance::moreira::fit_arc(b);
    if (!fit.circle.ok) continue;
    const double mid = (b[b.size() / 2] - proc.entry_point).dot(axis);
    out.truth_radius.emplace_back(mid, fit.circle.radius);
  }
  return true;
}

int run_moreira_curvature(const ExperimentOptions& o, ExperimentResult& result, std::string* error) {
  result.paper = "Moreira et al., biomechanics-based curvature estimation (seed 004)";
  const auto wall_start = std::chrono::steady_clock::now();
  int case_index = 0;
  bool any_ultrasound = false;  // a case took its tip from the ultrasound
  for (const CaseSpec& c : kCases) {
    ++case_index;
    std::string load_error;
    auto s = load_asset_scenario(c.file, &load_error);
    if (!s) {
      if (error) *error = load_error;
      return 2;
    }
    if (!s->moreira.present) {
      if (error) *error = s->path + ": missing table [moreira]";
      return 2;
    }
    if (!o.tracker.empty()) s->moreira.tracker = o.tracker;
    any_ultrasound = any_ultrasound || s->moreira.tracker == "ultrasound";
    std::vector<double> errors, lateral;
    std::vector<MoreiraRun> runs;
    guidance::UsTipErrorStats us;  // the ultrasound tip detection over the case's runs
    int fits = 0, decisions = 0;
    double min_clearance = kInf;
    for (int r = 0; r < o.runs; ++r) {
      MoreiraRun run;
      std::string run_error;
      if (!run_moreira_insertion(*s, run_seed(o.seed, r, 10 + case_index), run, &run_error)) {
        if (!run.diverged) {
          if (error) *error = run_error;
          return 1;
        }
        // a numerical failure of the truth world is reported, not hidden or retried
        result.warnings.push_back("case " + std::to_string(case_index) + " run " +
                                  std::to_string(r + 1) + " excluded: " + run_error);
        continue;
      }
      errors.push_back(units::to_mm(run.error));
      lateral.push_back(units::to_mm(run.lateral_error));
      fits += run.fits_used;
      decisions += run.decisions;
      min_clearance = std::min(min_clearance, run.obstacle_clearance);
      if (run.ultrasound) {
        us.frames += run.ultrasound->frames;
        us.found += run.ultrasound->found;
        us.not_found += run.ultrasound->not_found;
        us.sum += run.ultrasound->sum;
        us.sum_sq += run.ultrasound->sum_sq;
        us.max = std::max(us.max, run.ultrasound->max);
        us.axis_sum += run.ultrasound->axis_sum;
      }
      for (const std::string& w : run.warnings) {
        const std::string tagged = "case " + std::to_string(case_index) + ": " + w;
        if (std::find(result.warnings.begin(), result.warnings.end(), tagged) == result.warnings.end()) {
          result.warnings.push_back(tagged);
        }
      }
      if (run.stale_steps > 0) {
        result.warnings.push_back("case " + std::to_string(case_index) + " run " + std::to_string(r + 1) +
                                  ": assistance stale for " + std::to_string(run.stale_steps) +
                                  " steps (tracker dropout), robot held");
      }
      runs.push_back(std::move(run));
    }
    const auto [mean, sd] = mean_std(errors);
    ExperimentRow row;
    row.case_name = c.name;
    row.ours_mean = errors.empty() ? std::numeric_limits<double>::quiet_NaN() : mean;
    row.ours_std = sd;
    row.paper_mean = c.paper_mean;
    row.paper_std = c.paper_std;
    row.runs = static_cast<int>(errors.size());
    const auto [lat_mean, lat_sd] = mean_std(lateral);
    row.note = "lateral " + fmt("%.2f", lat_mean) + " ± " + fmt("%.2f", lat_sd) + " mm; fits fused " +
               std::to_string(fits) + "/" + std::to_string(decisions);
    if (std::isfinite(min_clearance)) {
      row.note += min_clearance > 0.0 ? "; obstacle avoided (min clearance " +
                                            fmt("%.1f", units::to_mm(min_clearance)) + " mm)"
                                      : "; OBSTACLE HIT (" + fmt("%.1f", -units::to_mm(min_clearance)) +
                                            " mm inside)";
    }
    if (us.frames > 0) {
      row.note += "; tip from ultrasound: detection error " + fmt("%.2f", units::to_mm(us.mean())) +
                  " ± " + fmt("%.2f", units::to_mm(us.stddev())) + " mm (max " +
                  fmt("%.2f", units::to_mm(us.max)) + "), found in " + std::to_string(us.found) +
                  "/" + std::to_string(us.frames) + " frames";
      const std::string k = "case" + std::to_string(case_index) + "_us_";
      result.metrics.emplace_back(k + "error_mean_mm", units::to_mm(us.mean()));
      result.metrics.emplace_back(k + "error_std_mm", units::to_mm(us.stddev()));
      result.metrics.emplace_back(k + "error_max_mm", units::to_mm(us.max));
      result.metrics.emplace_back(k + "frames_found", static_cast<double>(us.found));
      result.metrics.emplace_back(k + "frames", static_cast<double>(us.frames));
    }
    result.rows.push_back(row);
    result.metrics.emplace_back("case" + std::to_string(case_index) + "_online_fits_fused",
                                static_cast<double>(fits));
    result.metrics.emplace_back("case" + std::to_string(case_index) + "_decisions",
                                static_cast<double>(decisions));

    if (!o.out_dir.empty() && !runs.empty()) {
      // Fig. 8: the radius estimates of the first run against depth, with the truth's
      const MoreiraRun& r0 = runs.front();
      PlotSpec fig;
      fig.title = "radius of curvature, case " + std::to_string(case_index) + " (run 1)";
      fig.x_label = "insertion depth [mm]";
      fig.y_label = "radius [mm]";
      PlotSeries off{"offline r(E), eq. 4", {}, {}, plot_colour(0), PlotSeries::Style::Dashed};
      PlotSeries on{"online fit (fused)", {}, {}, plot_colour(1), PlotSeries::Style::Points};
      PlotSeries rejected{"online fit (gated out)", {}, {}, plot_colour(4), PlotSeries::Style::Points};
      PlotSeries fused{"fused (Kalman)", {}, {}, plot_colour(2), PlotSeries::Style::Line};
      PlotSeries truth{"truth (circle fit to FE tip)", {}, {}, plot_colour(3), PlotSeries::Style::Points};
      int clipped = 0;
      for (const CurvatureRecord& rec : r0.curvature) {
        const double d = units::to_mm(rec.depth);
        if (std::isfinite(rec.r_offline)) {
          off.x.push_back(d);
          off.y.push_back(units::to_mm(rec.r_offline));
          fused.x.push_back(d);
          fused.y.push_back(units::to_mm(rec.r_fused));
        }
        if (std::isfinite(rec.r_online)) {
          if (rec.r_online > 0.4) {
            ++clipped;
            continue;
          }
          PlotSeries& dst = rec.online_used ? on : rejected;
          dst.x.push_back(d);
          dst.y.push_back(units::to_mm(rec.r_online));
        }
      }
      for (const auto& [d, rad] : r0.truth_radius) {
        if (rad > 0.4) continue;
        truth.x.push_back(units::to_mm(d));
        truth.y.push_back(units::to_mm(rad));
      }
      if (clipped > 0) rejected.label += " (" + std::to_string(clipped) + " above 400 mm not shown)";
      for (PlotSeries* p : {&off, &fused, &on, &rejected, &truth}) {
        if (!p->x.empty()) fig.series.push_back(*p);
      }
      const std::string f1 = o.out_dir + "/moreira_curvature_case" + std::to_string(case_index) + ".png";
      std::string plot_error;
      if (write_plot_png(fig, f1, &plot_error)) {
        result.plots.push_back(f1);
      } else {
        result.warnings.push_back(f1 + ": " + plot_error);
      }
      // tip paths (lateral x against depth) vs the planned path, the target and the obstacle
      PlotSpec paths;
      paths.title = "tip paths, case " + std::to_string(case_index);
      paths.x_label = "depth [mm]";
      paths.y_label = "lateral x [mm]";
      const Eigen::Vector3d axis = s->procedure.direction.normalized();
      const Eigen::Vector3d entry = s->procedure.entry_point;
      auto depth_of = [&](const Eigen::Vector3d& p) { return units::to_mm((p - entry).dot(axis)); };
      PlotSeries plan{"planned path", {}, {}, {0, 0, 0}, PlotSeries::Style::Dashed};
      for (const auto& p : r0.planned_path) {
        plan.x.push_back(depth_of(p));
        plan.y.push_back(units::to_mm(p.x()));
      }
      paths.series.push_back(plan);
      for (size_t i = 0; i < runs.size(); ++i) {
        PlotSeries tp{"run " + std::to_string(i + 1), {}, {}, plot_colour(static_cast<int>(i)),
                      PlotSeries::Style::Line};
        for (size_t k = 0; k < runs[i].truth_path.size(); k += 5) {
          const auto& p = runs[i].truth_path[k];
          if (depth_of(p) < 0.0) continue;
          tp.x.push_back(depth_of(p));
          tp.y.push_back(units::to_mm(p.x()));
        }
        paths.series.push_back(tp);
      }
      PlotSeries tgt{"target at stop", {}, {}, {200, 0, 0}, PlotSeries::Style::Points};
      for (const auto& r : runs) {
        tgt.x.push_back(depth_of(r.target_at_stop));
        tgt.y.push_back(units::to_mm(r.target_at_stop.x()));
      }
      paths.series.push_back(tgt);
      if (s->moreira.obstacle) {
        PlotSeries ob{"obstacle", {}, {}, {120, 120, 120}, PlotSeries::Style::Line};
        for (int k = 0; k <= 48; ++k) {
          const double th = 2.0 * units::kPi * k / 48;
          const Eigen::Vector3d c0 = *s->moreira.obstacle;
          ob.x.push_back(depth_of(c0) + units::to_mm(s->moreira.obstacle_radius) * std::cos(th));
          ob.y.push_back(units::to_mm(c0.x() + s->moreira.obstacle_radius * std::sin(th)));
        }
        paths.series.push_back(ob);
      }
      const std::string f2 = o.out_dir + "/moreira_paths_case" + std::to_string(case_index) + ".png";
      if (write_plot_png(paths, f2, &plot_error)) {
        result.plots.push_back(f2);
      } else {
        result.warnings.push_back(f2 + ": " + plot_error);
      }
    }
  }
  const double wall =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  result.metrics.emplace_back("wall_time_s", wall);
  result.notes = {
      "targeting error = |FE tip − target centre| when the tracked tip reached the target depth "
      "(the paper's stop rule); the verdict compares the mean",
      any_ultrasound
          ? "the tip comes from the simulated 2-D ultrasound as in the paper (25 Hz, plane 0.5 mm "
            "behind the tip, median/threshold/erosion/dilation detection; [devices.ultrasound]), "
            "the robot's kinematic tip until the needle is first seen in tissue"
          : "the paper tracks the tip in 2-D ultrasound at 25 Hz; here the simulated EM tip sensor "
            "(40 Hz, noise as in each scenario's [devices.em_tracker]) is resampled at 25 Hz "
            "(--tracker ultrasound: the simulated ultrasound)",
      "insertion at the scenario's speed (5 mm/s, the paper 1 mm/s, to keep the protocol within "
      "minutes): the 1.2 s steering period and the 30-pose block then span 6 mm of insertion, "
      "and the look-ahead points of eq. 10 are the planned-path points at the predicted depths "
      "6 and 12 mm ahead (the 1.2 mm path is interpolated)",
      "model mismatch: the method's layer map ([moreira] model_layer_top_mm / "
      "model_young_modulus_kpa) differs from the FE truth's layers in modulus and interface "
      "depth; eq. 4 itself is only approximately what the FE bevel model produces",
      "case 2/3 'chicken breast' is modelled as a stiffer, inhomogeneous layered block (two "
      "slabs of different modulus, seen by the method as one layer) under and over 15 % "
      "gelatin; the FE phantom is layered, so 'embedded' is through depth only",
      "the obstacle is a sphere known to the planner; it is not in the FE mesh, so avoiding it is "
      "scored from the truth tip path (min clearance in the note)",
      "online fits are fused only when their curvature's standard error is below fit_gate × "
      "the offline curvature (the paper fuses every block; with 0.1 mm tracker noise a 6 mm block rarely "
      "determines a 100 mm radius, so most are gated out: 'fits fused' in the note). [moreira] "
      "fit_blocks > 1 fits one curvature across several blocks instead (an Acus extension, see the README)",
      "runs of a case differ in the tracker and force-sensor noise streams (seeded), not in the "
      "phantom",
  };
  return 0;
}

}  // namespace acus::app::experiments
