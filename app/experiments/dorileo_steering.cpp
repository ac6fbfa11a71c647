// `acus experiment dorileo-steering` (issue 7.1): seed 001's needle steering protocol on the
// simulated world. Per case (a scenario file with a [dorileo] table):
//   1. a surface compression test in the truth world with the base force sensor (the tissue
//      stiffness the FE phantom shows; the paper's Kt comes from such a test);
//   2. unsteered reference insertions at the planned entry straight above the target, in the
//      same ~30 mm steps with pauses (the "linear reference"); the deflections measured by the
//      EM tracker at their pauses give the method's preoperative H0 (eq. (8)), as the paper's
//      H0 comes from preliminary experiments;
//   3. steered insertions: entry-point suggestion, then per pause the node N_i from the EM tip,
//      H adapted (eq. (8)), and the base rotated laterally about the entry point (or the tip) so
//      that the predicted final tip N̂_F lies on the target (§2.2); the last step ends when the
//      measured tip reaches the target depth.
// Scores come from the truth: the tip's lateral distance from the target where the truth tip
// path crosses the target depth (in the first image plane for 2-D cases, eq. (9) for 3-D).

#include "app/experiments/dorileo_steering.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>

#include "app/commands.h"
#include "app/experiments/experiments.h"
#include "app/experiments/truth_world.h"
#include "app/plot.h"
#include "sim/core/units.h"

namespace acus::app::experiments {

namespace {

using guidance::DorileoParams;
using guidance::DorileoSteering;
using guidance::PlanePoint;

std::string fixed(double v, int digits) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.*f", digits, v);
  return buf;
}

// The needle base pose that puts the tip at `tip` along `dir`, rolled about the needle axis.
Pose base_for_tip(const Eigen::Vector3d& tip, const Eigen::Vector3d& dir, double length,
                  double roll) {
  Pose b = pose_from_z_axis(tip - dir * length, dir);
  b.rotate(Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ()));
  return b;
}

// A rotation of the whole base pose about the point `pivot` by `angle` about `axis`.
Pose rotate_about(const Pose& base, const Eigen::Vector3d& pivot, const Eigen::Vector3d& axis,
                  double angle) {
  const Eigen::Matrix3d r = Eigen::AngleAxisd(angle, axis).toRotationMatrix();
  Pose out = base;
  out.linear() = r * base.linear();
  out.translation() = pivot + r * (base.translation() - pivot);
  return out;
}

// One insertion: the truth world, the assistant watching the measurements, the robot (the
// commanded base pose) and the truth tip path for scoring.
class InsertionRun {
 public:
  InsertionRun(std::unique_ptr<TruthWorld> world, const DorileoParams& params,
               const Eigen::Vector3d& target, const Pose& base)
      : world_(std::move(world)), assistant_(params), target_(target), base_(base) {
    entry_ = world_->scenario().procedure.entry_point;
    assistance_ = assistant_.update(measurements());
  }

  guidance::Measurements measurements() const {
    guidance::Measurements m = world_->measurements();
    m.target = target_;          // the target as imaged (static, as in seed 001 §3.1)
    m.entry_point = entry_;      // the plan's entry (the suggested one once accepted)
    return m;
  }

  // One FE step at the commanded base; false when the simulation paused.
  bool step(const Pose& base) {
    base_ = base;
    if (!world_->step(base_)) return false;
    tips_.push_back(world_->truth().needle_tip);
    assistance_ = assistant_.update(measurements());
    return true;
  }

  // Keeps the current assistance's warnings (called where the protocol acts on it).
  void note_warnings() {
    for (const std::string& w : assistance_.warnings) {
      if (std::find(warnings_.begin(), warnings_.end(), w) == warnings_.end()) {
        warnings_.push_back(w);
      }
    }
  }

  bool hold(double seconds) {
    const int n = std::max(1, static_cast<int>(std::lround(seconds / world_->time_step())));
    for (int k = 0; k < n; ++k) {
      if (!step(base_)) return false;
    }
    return true;
  }

  // Advances the base along its own axis by `travel` at the insertion speed; with
  // `stop_depth` > 0 it stops early once a fresh tip sample is that deep.
  bool advance(double travel, double stop_depth) {
    const double speed = world_->scenario().procedure.insertion_speed;
    const int n = std::max(1, static_cast<int>(std::ceil(travel / (speed * world_->time_step()))));
    const Eigen::Vector3d dir = base_.linear().col(2);
    for (int k = 0; k < n; ++k) {
      Pose b = base_;
      b.translation() += dir * (travel / n);
      if (!step(b)) return false;
      const guidance::Measurements m = measurements();
      if (stop_depth > 0.0 && m.tip_fresh && depth_of(m.tip->position) >= stop_depth) break;
    }
    return true;
  }

  // Moves the base laterally by `shift` over `seconds` (the tip above the surface).
  bool translate(const Eigen::Vector3d& shift, double seconds) {
    const Pose start = base_;
    const int n = std::max(1, static_cast<int>(std::lround(seconds / world_->time_step())));
    for (int k = 1; k <= n; ++k) {
      Pose b = start;
      b.translation() += shift * (static_cast<double>(k) / n);
      if (!step(b)) return false;
    }
    return true;
  }

  // Rotates the base about `pivot` by `angle` about `axis`, ramped over `seconds`.
  bool turn(const Eigen::Vector3d& pivot, const Eigen::Vector3d& axis, double angle,
            double seconds) {
    const Pose start = base_;
    const int n = std::max(1, static_cast<int>(std::lround(seconds / world_->time_step())));
    for (int k = 1; k <= n; ++k) {
      if (!step(rotate_about(start, pivot, axis, angle * k / n))) return false;
    }
    return true;
  }

  // Holds for `seconds` and returns the mean of the fresh EM tip samples meanwhile.
  std::optional<Eigen::Vector3d> hold_and_measure(double seconds) {
    const int n = std::max(1, static_cast<int>(std::lround(seconds / world_->time_step())));
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    int count = 0;
    for (int k = 0; k < n; ++k) {
      if (!step(base_)) return std::nullopt;
      const guidance::Measurements m = measurements();
      if (m.tip_fresh) {
        sum += m.tip->position;
        ++count;
      }
    }
    if (count == 0) return std::nullopt;
    return Eigen::Vector3d(sum / count);
  }

  // Holds until the assistant has measured a new node (at most `limit` seconds).
  bool wait_for_node(double limit) {
    const int before = assistant_.measured_nodes();
    const int n = std::max(1, static_cast<int>(std::lround(limit / world_->time_step())));
    for (int k = 0; k < n && assistant_.measured_nodes() == before; ++k) {
      if (!step(base_)) return false;
    }
    return assistant_.measured_nodes() > before;
  }

  double depth_of(const Eigen::Vector3d& p) const {
    const ProcedureParams& pr = world_->scenario().procedure;
    return (p - pr.entry_point).dot(pr.direction.normalized());
  }

  void accept_entry(const Eigen::Vector3d& e) { entry_ = e; }

  TruthWorld& world() { return *world_; }
  DorileoSteering& assistant() { return assistant_; }
  const guidance::Assistance& assistance() const { return assistance_; }
  const Pose& base() const { return base_; }
  const Eigen::Vector3d& entry() const { return entry_; }
  const std::vector<Eigen::Vector3d>& tips() const { return tips_; }
  const std::vector<std::string>& warnings() const { return warnings_; }

 private:
  std::unique_ptr<TruthWorld> world_;
  DorileoSteering assistant_;
  Eigen::Vector3d target_;
  Pose base_;
  Eigen::Vector3d entry_ = Eigen::Vector3d::Zero();
  guidance::Assistance assistance_;
  std::vector<Eigen::Vector3d> tips_;
  std::vector<std::string> warnings_;
};

// Scores an insertion from the truth tip path: the first crossing of the target depth.
void score(const std::vector<Eigen::Vector3d>& tips, const Eigen::Vector3d& entry,
           const Eigen::Vector3d& dir, const Eigen::Vector3d& target, const Eigen::Vector3d& u,
           DorileoInsertion& out) {
  const double depth = (target - entry).dot(dir);
  auto lateral = [&](const Eigen::Vector3d& p) {
    const Eigen::Vector3d e = p - target;
    return Eigen::Vector3d(e - e.dot(dir) * dir);
  };
  out.path.clear();
  for (size_t k = 0; k < tips.size(); ++k) {
    const double d = (tips[k] - entry).dot(dir);
    out.path.emplace_back(lateral(tips[k]).dot(u), d);
    if (k == 0 || out.ok) continue;
    const double d0 = (tips[k - 1] - entry).dot(dir);
    if (d0 < depth && d >= depth) {
      const double s = (depth - d0) / (d - d0);
      const Eigen::Vector3d e = lateral(tips[k - 1] + s * (tips[k] - tips[k - 1]));
      out.plane_error = std::abs(e.dot(u));
      out.error_3d = e.norm();  // eq. (9), seed 001, with N_y = T_y
      out.ok = true;
    }
  }
  if (!out.ok && out.problem.empty()) out.problem = "the tip never reached the target depth";
}

// One insertion, steered or not.
// With `test_turn` != 0 (unsteered only) the base turns by that angle about the tip at the
// first pause: the lateral manipulation test that measures the steering efficacy.
DorileoInsertion run_insertion(const Scenario& s, const DorileoProtocol& d,
                               const DorileoParams& params, double depth, bool steered,
                               uint64_t seed, std::string* error, double test_turn = 0.0) {
  DorileoInsertion out;
  out.steered = steered;
  out.target_depth = depth;
  const ProcedureParams& pr = s.procedure;
  const Eigen::Vector3d dir = pr.direction.normalized();
  const Eigen::Vector3d target = pr.entry_point + dir * depth;
  const Pose base0 = base_for_tip(pr.entry_point - dir * pr.standoff, dir, s.model.needle.length,
                                  d.roll);
  std::unique_ptr<TruthWorld> world = TruthWorld::create(s, seed, base0, error);
  if (!world) {
    out.problem = error ? *error : "cannot build the world";
    return out;
  }
  InsertionRun run(std::move(world), params, target, base0);
  auto fail = [&](const std::string& why) {
    out.problem = why + ": " + run.world().problem();
    return out;
  };
  // preoperative: the suggested entry point (Fig. 6.I); the robot moves the tip above it
  if (steered && run.assistance().suggested_entry) {
    const Eigen::Vector3d e = *run.assistance().suggested_entry;
    run.accept_entry(e);
    if (!run.translate(e - pr.entry_point, 0.3)) return fail("moving to the entry");
  }
  out.entry = run.entry();
  const int nodes_limit = 64;
  const double node_wait = params.settle_time + params.averaging_time + 1.0;
  double next = run.assistance().suggestion.insertion;
  bool first = true;
  for (int i = 0; i < nodes_limit; ++i) {
    const guidance::DeflectionPlane& plane = run.assistant().plane(0);
    const double node_depth = plane.nodes().back().y();
    const double remaining = depth - node_depth;
    const bool last = next >= remaining - 1e-4;
    // the step's eq. (3) prediction, to compare with the node it reaches
    const auto ref = plane.reference(params.reference);
    const double h = plane.h();
    const double kn = run.assistant().needle_stiffness_now();
    const double travel = (first ? pr.standoff : 0.0) + next;
    first = false;
    if (last) {
      if (!run.advance(travel + 4e-3, depth)) return fail("final step");
      break;
    }
    if (!run.advance(travel, 0.0)) return fail("insertion step");
    if (!run.wait_for_node(node_wait)) {
      if (!out.problem.empty()) return out;
      out.problem = "no tip node measured in the pause (tracker dropout?)";
      break;
    }
    const PlanePoint n = run.assistant().plane(0).nodes().back();
    if (const auto p = guidance::predict_tip(ref.first, ref.second, n.y(),
                                             params.tissue_stiffness, kn, h)) {
      out.step_prediction_errors.push_back(std::abs(p->x() - n.x()));
    }
    const guidance::Assistance& a = run.assistance();
    if (steered) run.note_warnings();
    if (test_turn != 0.0 && run.assistant().measured_nodes() == 1) {
      out.test_turn_depth = n.y();
      const Eigen::Vector3d axis = dir.cross(run.assistant().lateral_axis(0));
      if (!run.turn(run.measurements().tip->position, axis, test_turn, d.steer_time)) {
        return fail("test turn");
      }
    }
    if (steered && a.suggestion.lateral_angle > 0.0 && !a.stale) {
      // the lateral base motion of §2.2: the base moves by the suggested translation, turning
      // about the entry point (an RCM at the skin) or about the tip (the paper's pivot)
      const Eigen::Vector3d b = run.base().translation();
      const Eigen::Vector3d pivot = d.pivot_at_tip
                                        ? Eigen::Vector3d(run.measurements().tip->position)
                                        : run.entry();
      const double arm = (pivot - b).dot(dir);
      const double angle = a.suggestion.base_translation.norm() / arm;
      out.steering_angles.push_back(a.suggestion.lateral_angle);
      if (!run.turn(pivot, a.suggestion.lateral_axis, angle, d.steer_time)) {
        return fail("steering");
      }
    }
    if (!run.hold(d.relaxation)) return fail("relaxation");
    next = run.assistance().suggestion.insertion;
    if (!(next > 0.0)) break;
  }
  const std::optional<Eigen::Vector3d> final_tip = run.hold_and_measure(0.25);
  if (!final_tip) return fail("final hold");
  out.final_lateral = (*final_tip - run.entry()).dot(run.assistant().lateral_axis(0));
  out.final_depth = (*final_tip - run.entry()).dot(dir);
  for (int k = 0; k < 2; ++k) out.h[k] = run.assistant().plane(k).h_history();
  out.warnings = run.warnings();
  score(run.tips(), pr.entry_point, dir, target, run.assistant().lateral_axis(0), out);
  return out;
}

std::vector<double> errors_of(const std::vector<DorileoInsertion>& v, bool three_d) {
  std::vector<double> e;
  for (const DorileoInsertion& r : v) {
    if (r.ok) e.push_back(units::to_mm(three_d ? r.error_3d : r.plane_error));
  }
  return e;
}

// The paper's numbers per case (seed 001 Tables 1 and 2).
struct PaperCase {
  const char* key;            // scenario file stem after "experiment-dorileo-"
  const char* label;
  double mean = 0.0, std = 0.0;
  std::vector<double> per_run;  // targeting errors of Table 1 / 2 [mm]
  const char* unsteered_note;
};

const std::vector<PaperCase>& paper_cases() {
  static const std::vector<PaperCase> cases = {
      {"homogeneous", "homogeneous (Kt = 490 N/m)", 0.55, 0.47,
       {0.0, 0.5, 0.7, 0.2, 0.2, 0.2, 0.9, 0.9, 0.0, 0.7, 0.2, 1.2, 1.0, 0.2, 0.9, 1.7, 0.2, 0.2},
       "paper: 'up to 10 mm' from the linear reference (no mean given)"},
      {"multilayer", "multi-layer (Kt = 130 N/m)", 0.88, 0.38, {1.0, 0.5, 1.4, 0.5, 1.0},
       "paper: no unsteered multi-layer figure"},
      {"3d", "3-D, axial + sagittal planes (eq. 9)", 0.49, 0.22, {0.42, 0.73, 0.30},
       "paper: 11.18 mm (Table 2, sample 4(L), free insertion, 20G, 87 mm)"},
  };
  return cases;
}

bool write_case_plots(const DorileoCaseReport& rep, const PaperCase& pc, bool three_d,
                      const std::string& out_dir, ExperimentResult& result) {
  std::string error;
  PlotSpec paths;
  paths.title = std::string("seed 001, ") + pc.label + ": truth tip paths";
  paths.x_label = "lateral offset from the target in the image plane [mm]";
  paths.y_label = "depth below the surface [mm] (negative down)";
  auto add_path = [&](const DorileoInsertion& r, bool first, const char* what) {
    PlotSeries ser;
    ser.label = first ? what : "";
    for (const Eigen::Vector2d& p : r.path) {
      if (p.y() < 0.0) continue;
      ser.x.push_back(units::to_mm(p.x()));
      ser.y.push_back(-units::to_mm(p.y()));
    }
    ser.rgb = plot_colour(r.steered ? 0 : 1);
    ser.style = r.steered ? PlotSeries::Style::Line : PlotSeries::Style::Dashed;
    paths.series.push_back(ser);
  };
  for (size_t k = 0; k < rep.unsteered.size(); ++k) add_path(rep.unsteered[k], k == 0, "unsteered");
  for (size_t k = 0; k < rep.steered.size(); ++k) add_path(rep.steered[k], k == 0, "steered");
  // (the extension's paths are in the error plot only, to keep this one readable)
  PlotSeries targets;
  targets.label = "targets";
  targets.style = PlotSeries::Style::Points;
  targets.rgb = plot_colour(3);
  for (const DorileoInsertion& r : rep.steered) {
    targets.x.push_back(0.0);
    targets.y.push_back(-units::to_mm(r.target_depth));
  }
  if (!targets.x.empty()) paths.series.push_back(targets);
  const std::string stem = out_dir + "/dorileo-" + pc.key;
  if (!write_plot_png(paths, stem + "-paths.png", &error)) {
    result.warnings.push_back(error);
    return false;
  }
  result.plots.push_back(stem + "-paths.png");

  PlotSpec errs;
  errs.title = std::string("seed 001, ") + pc.label + ": final targeting error per run";
  errs.x_label = "run";
  errs.y_label = three_d ? "3-D error, eq. (9) [mm]" : "image-plane error [mm]";
  PlotSeries ours, paper;
  ours.label = "Acus (steered)";
  ours.style = PlotSeries::Style::Points;
  ours.rgb = plot_colour(0);
  const std::vector<double> e = errors_of(rep.steered, three_d);
  for (size_t k = 0; k < e.size(); ++k) {
    ours.x.push_back(static_cast<double>(k + 1));
    ours.y.push_back(e[k]);
  }
  const std::vector<double> e2 = errors_of(rep.steered_efficacy, three_d);
  PlotSeries ext;
  ext.label = "Acus + steering efficacy (extension)";
  ext.style = PlotSeries::Style::Points;
  ext.rgb = plot_colour(1);
  for (size_t k = 0; k < e2.size(); ++k) {
    ext.x.push_back(static_cast<double>(k + 1));
    ext.y.push_back(e2[k]);
  }
  paper.label = "paper (Table 1 / 2)";
  paper.style = PlotSeries::Style::Points;
  paper.rgb = plot_colour(2);
  for (size_t k = 0; k < pc.per_run.size() && k < std::max<size_t>(e.size(), 1); ++k) {
    paper.x.push_back(static_cast<double>(k + 1));
    paper.y.push_back(pc.per_run[k]);
  }
  errs.series = {ours, paper};
  if (!ext.x.empty()) errs.series.push_back(ext);
  if (!write_plot_png(errs, stem + "-errors.png", &error)) {
    result.warnings.push_back(error);
    return false;
  }
  result.plots.push_back(stem + "-errors.png");
  return true;
}

}  // namespace

double surface_stiffness_test(const Scenario& s, uint64_t seed, std::string* error) {
  const ProcedureParams& pr = s.procedure;
  const Eigen::Vector3d dir = pr.direction.normalized();
  const double standoff = 2e-3, indent = 3e-3, speed = 2e-3;
  const Pose base0 = base_for_tip(pr.entry_point - dir * standoff, dir, s.model.needle.length, 0.0);
  std::unique_ptr<TruthWorld> w = TruthWorld::create(s, seed, base0, error);
  if (!w) return 0.0;
  const double h = w->time_step();
  const int n = static_cast<int>(std::ceil((standoff + indent) / (speed * h)));
  std::vector<double> travel, force;
  double baseline = 0.0;
  int baseline_n = 0;
  for (int k = 1; k <= n; ++k) {
    const double t = std::min(standoff + indent, speed * h * k);
    Pose b = base0;
    b.translation() += dir * t;
    if (!w->step(b)) break;
    const guidance::Measurements m = w->measurements();
    if (!m.base_force) continue;
    const double f = -m.base_force->force.z();  // axial push of the tissue on the needle [N]
    if (t < 0.5 * standoff) {
      baseline += f;
      ++baseline_n;
    }
    travel.push_back(t);
    force.push_back(f);
  }
  if (baseline_n > 0) baseline /= baseline_n;
  // the loaded part: from where the force rises clearly above the sensor's baseline
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  int cnt = 0;
  for (size_t k = 0; k < travel.size(); ++k) {
    if (force[k] - baseline < 0.05) continue;
    sx += travel[k];
    sy += force[k];
    sxx += travel[k] * travel[k];
    sxy += travel[k] * force[k];
    ++cnt;
  }
  const double den = cnt * sxx - sx * sx;
  if (cnt < 3 || !(std::abs(den) > 0.0)) {
    if (error) *error = "surface compression test: the tip never loaded the surface";
    return 0.0;
  }
  return (cnt * sxy - sx * sy) / den;
}

int run_dorileo_case(const std::string& scenario_file, int steered_runs, int unsteered_runs,
                     uint64_t seed, DorileoCaseReport& report, std::string* error,
                     bool with_efficacy) {
  std::optional<Scenario> s = load_asset_scenario(scenario_file, error);
  if (!s) return kExitBadInput;
  if (!s->dorileo) {
    if (error) *error = s->path + ": missing required table 'dorileo' (seed 001's protocol)";
    return kExitBadInput;
  }
  const DorileoProtocol& d = *s->dorileo;
  report.name = s->name;
  std::string err;
  report.surface_stiffness = surface_stiffness_test(*s, run_seed(seed, 999, 3), &err);
  if (!err.empty()) {
    if (error) *error = err;
    return kExitFailure;
  }

  // the method's own parameters: the paper's Kt and the catalogue needle, both off by the
  // mismatch factors
  DorileoParams p;
  p.tissue_stiffness = d.tissue_stiffness * d.model_stiffness_factor;
  p.needle_young_modulus = s->model.needle.young_modulus * d.model_needle_modulus_factor;
  p.needle_outer_diameter = s->model.needle.outer_diameter;
  p.needle_inner_diameter = s->model.needle.inner_diameter;
  p.step = d.step;
  p.three_d = d.three_d;
  p.max_steering_angle = d.max_steering_angle;
  if (d.three_d) p.image_lateral = Eigen::Vector3d::UnitX();  // the axial plane's lateral axis

  // unsteered references (they also give H0)
  const int nu = std::min(unsteered_runs, d.unsteered_runs);
  double hsum[2] = {0.0, 0.0};
  int hn = 0;
  for (int r = 0; r < nu; ++r) {
    const double depth = d.target_depths[static_cast<size_t>(r) % d.target_depths.size()];
    DorileoInsertion ins = run_insertion(*s, d, p, depth, false, run_seed(seed, 1000 + r, 1), &err);
    for (int k = 0; k < 2; ++k) {
      for (size_t j = 1; j < ins.h[k].size(); ++j) hsum[k] += ins.h[k][j];
    }
    hn += static_cast<int>(ins.h[0].size()) - 1;
    report.unsteered.push_back(std::move(ins));
  }
  if (hn > 0) {
    p.h0 = hsum[0] / hn;
    p.h0_second = hsum[1] / hn;
  }
  report.method = p;

  const int ns = std::min<int>(steered_runs, static_cast<int>(d.target_depths.size()));
  for (int r = 0; r < ns; ++r) {
    report.steered.push_back(
        run_insertion(*s, d, p, d.target_depths[static_cast<size_t>(r)], true,
                      run_seed(seed, r, 1), &err));
  }
  if (!with_efficacy || report.unsteered.empty() || !report.unsteered[0].ok) return kExitOk;

  // Acus extension: the lateral manipulation test (the first reference again, same seed, with
  // a known turn about the tip at its first pause); the tracker's final tips give the fraction
  // of the turn the path followed
  const DorileoInsertion& ref = report.unsteered[0];
  const double turn = 2.0 * units::kDeg;
  DorileoInsertion twin =
      run_insertion(*s, d, p, ref.target_depth, false, run_seed(seed, 1000, 1), &err, turn);
  const double lever = ref.final_depth - twin.test_turn_depth;
  if (twin.ok && twin.test_turn_depth > 0.0 && lever > 1e-3) {
    const double k = (twin.final_lateral - ref.final_lateral) / (turn * lever);
    report.steering_efficacy = std::clamp(k, 0.1, 1.0);
  }
  DorileoParams pe = p;
  pe.steering_efficacy = report.steering_efficacy;
  for (int r = 0; r < ns; ++r) {
    report.steered_efficacy.push_back(
        run_insertion(*s, d, pe, d.target_depths[static_cast<size_t>(r)], true,
                      run_seed(seed, r, 1), &err));
  }
  return kExitOk;
}

int run_dorileo_steering(const ExperimentOptions& o, ExperimentResult& result,
                         std::string* error) {
  const auto t0 = std::chrono::steady_clock::now();
  result.paper = "Dorileô, Zemiti, Krut, Poignet, Mechatronics 2022 (seed 001)";
  for (const PaperCase& pc : paper_cases()) {
    const std::string file = std::string("assets/scenarios/experiment-dorileo-") + pc.key + ".toml";
    DorileoCaseReport rep;
    const int rc = run_dorileo_case(file, o.runs, o.runs, o.seed, rep, error, true);
    if (rc != kExitOk) return rc;
    const std::optional<Scenario> s = load_asset_scenario(file, error);
    if (!s) return kExitBadInput;
    const bool three_d = s->dorileo->three_d;
    const std::vector<double> steered = errors_of(rep.steered, three_d);
    const std::vector<double> unsteered = errors_of(rep.unsteered, three_d);
    const auto [sm, ss] = mean_std(steered);
    const auto [um, us] = mean_std(unsteered);

    ExperimentRow row;
    row.case_name = std::string(pc.label) + ", steered";
    row.ours_mean = steered.empty() ? std::nan("") : sm;
    row.ours_std = ss;
    row.paper_mean = pc.mean;
    row.paper_std = pc.std;
    row.runs = static_cast<int>(steered.size());
    row.note = three_d ? "eq. (9) error at the target depth" : "image-plane error at the target depth";
    result.rows.push_back(row);

    const std::vector<double> ext = errors_of(rep.steered_efficacy, three_d);
    if (!ext.empty()) {
      const auto [em, es] = mean_std(ext);
      ExperimentRow er = row;
      er.case_name = std::string(pc.label) + ", steered + measured steering efficacy (Acus)";
      er.ours_mean = em;
      er.ours_std = es;
      er.runs = static_cast<int>(ext.size());
      er.note = "extension, not the paper's method: turns scaled by 1/k, k = " +
                fixed(rep.steering_efficacy, 2) + " from a lateral manipulation test";
      result.rows.push_back(er);
    }

    ExperimentRow ref;
    ref.case_name = std::string(pc.label) + ", unsteered";
    ref.ours_mean = unsteered.empty() ? std::nan("") : um;
    ref.ours_std = us;
    ref.runs = static_cast<int>(unsteered.size());
    ref.note = std::string("deflection from the linear reference; ") + pc.unsteered_note;
    result.rows.push_back(ref);

    if (three_d && !steered.empty() && um > 0.0) {
      ExperimentRow red;
      red.case_name = std::string(pc.label) + ", error reduction vs unsteered";
      red.unit = "%";
      red.ours_mean = 100.0 * (1.0 - sm / um);
      red.paper_mean = 100.0 * (1.0 - 0.49 / 11.18);
      red.lower_is_better = false;
      red.runs = row.runs;
      red.note = "1 − mean steered / mean unsteered (paper: > 95%)";
      result.rows.push_back(red);
    }

    const std::string k = pc.key;
    result.metrics.push_back({k + "_truth_surface_stiffness_n_per_m", rep.surface_stiffness});
    result.metrics.push_back({k + "_method_kt_n_per_m", rep.method.tissue_stiffness});
    result.metrics.push_back({k + "_method_needle_e_gpa", rep.method.needle_young_modulus / 1e9});
    result.metrics.push_back({k + "_h0", rep.method.h0});
    result.metrics.push_back({k + "_steering_efficacy", rep.steering_efficacy});
    if (three_d) result.metrics.push_back({k + "_h0_second_plane", rep.method.h0_second});
    std::vector<double> pred, angles;
    for (const DorileoInsertion& r : rep.steered) {
      for (double e : r.step_prediction_errors) pred.push_back(units::to_mm(e));
      for (double a : r.steering_angles) angles.push_back(std::abs(units::to_deg(a)));
    }
    result.metrics.push_back({k + "_step_prediction_error_mean_mm", mean_std(pred).first});
    result.metrics.push_back(
        {k + "_max_steering_angle_deg",
         angles.empty() ? 0.0 : *std::max_element(angles.begin(), angles.end())});
    for (const DorileoInsertion& r : rep.steered_efficacy) {
      if (!r.ok) {
        result.warnings.push_back(std::string(pc.key) + " (efficacy), target " +
                                  fixed(units::to_mm(r.target_depth), 0) + " mm: " + r.problem);
      }
    }
    for (const DorileoInsertion& r : rep.steered) {
      if (!r.ok) {
        result.warnings.push_back(std::string(pc.key) + ", target " +
                                  fixed(units::to_mm(r.target_depth), 0) + " mm: " + r.problem);
      }
      for (const std::string& w : r.warnings) {
        result.warnings.push_back(std::string(pc.key) + ", target " +
                                  fixed(units::to_mm(r.target_depth), 0) + " mm: " + w);
      }
    }
    if (!o.out_dir.empty()) write_case_plots(rep, pc, three_d, o.out_dir, result);
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  result.metrics.push_back({"runtime_s", seconds});
  result.notes = {
      "Truth: the FE world (co-rotational tetrahedra, Timoshenko needle, bevel steering) driven "
      "through the needle base; the method sees the EM tip samples (40 Hz, 0.3 mm RMS), the "
      "robot's base pose and the planned entry/target only.",
      "Kt mapping: each phantom's modulus was chosen so that a surface compression test in the "
      "FE world (tip pressed 3 mm into the surface, slope of the base force sensor's axial force "
      "over the travel) gives about the paper's Kt; the measured value is the "
      "*_truth_surface_stiffness_n_per_m metric.",
      "Model mismatch (on): the method uses Kt = 1.3 × the paper's value and the needle's E = "
      "0.9 × the truth's (model_stiffness_factor, model_needle_modulus_factor in the scenario).",
      "H0 comes from the unsteered reference insertions of the same case (mean of the H_i that "
      "eq. (8) gives at their pauses), as the paper's H0 comes from preliminary experiments; "
      "with --runs N only N references run.",
      "Extension rows (not the paper's method, marked 'Acus'): the first reference insertion "
      "is repeated with the same seed and a 2 deg turn about the tip at its first pause (a "
      "lateral manipulation test like the paper's Fig. 5); the tracker's final tips give the "
      "fraction k of the turn the path followed, and the steered insertions are run again "
      "with the method turning the base by φ/k and taking its axis as turned by k times the "
      "base's turn.",
      "Steering: between steps the robot turns the base about the measured tip N_i (the "
      "paper's pivot for φ; pivot = \"entry\" turns it about the entry point instead, by the "
      "angle that moves the base as far). In the FE world the tip follows a base turn only "
      "partly: a 2 deg turn at 32 mm depth moved the tip 30 mm further by 0.40 mm instead of "
      "the 1.13 mm the model assumes (0.31 mm turning about the entry), as a beam held by an "
      "elastic foundation should; the paper's model has no term for this.",
      "Deviations: relaxation pauses of the scenario's length (0.3 s after each step and "
      "after steering, plus the assistant's 0.3 s settle and 0.25 s averaging) instead of ~5 "
      "s, to keep the FE protocol to minutes (the FE tissue is elastic with little damping, it "
      "settles in that time); each node N_i is the mean of the EM samples over 0.25 s at rest "
      "(the paper clicks the tip on a video frame); the multi-layer Table 1 depth printed "
      "'10' is taken as 104 mm (the column's mean 111.86 needs 104.3); the 3-D case is an FE "
      "two-layer phantom with a 20G needle rolled 35 deg, not ex vivo pork, and its Kt cannot "
      "be taken from the paper (it prints 0.21 GPa); errors are scored on the truth tip path "
      "where it crosses the target depth.",
  };
  return kExitOk;
}

}  // namespace acus::app::experiments
