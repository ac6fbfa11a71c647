// `acus experiment force-events` (issue 7 item 5, seed 002). See force_events.h.
//
// Per case (one constraint distance):
//   1. the truth world (FE simulation) is driven once along the scripted insertion; each step's
//      wrench, base pose and the commanded insertion are recorded, with the truth's puncture
//      events (the ground truth of the delays; the method never sees them);
//   2. `runs` times, a fresh force sensor (devices::ForceSensor: 1 kHz, noise, bias drift, with
//      its own seed) and a noisy insertion reading sample that record, and the force-event
//      assistant (guidance/force_events.h) runs on those measurements once per dt = 10 ms. The
//      world is deterministic for a given base trajectory, so replaying it with new sensor
//      noise is the same as re-running it, at a quarter of the cost;
//   2b. online: the method's own simulation (the scenario's layers off by the mismatch factors)
//      runs along run 0's insertion inside the assistant, its layers' interaction law updated
//      between its steps (guidance::OnlineModelParams); its force RMS error against the
//      measured force is the online column;
//   3. the method's own simulation (the scenario's layers off by the mismatch factors) is run
//      along the same commanded trajectory; its force is compared with the measured one, the
//      estimates of run 0 correct its layers (correct_materials), and it is rebuilt and run
//      again, `corrections` times; a trial that does not lower the force error is rejected
//      and the next one takes half the step.

#include "app/experiments/force_events.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <random>

#include "app/commands.h"
#include "app/experiments/experiments.h"
#include "app/experiments/truth_world.h"
#include "app/plot.h"
#include "app/session.h"
#include "devices/force_sensor.h"
#include "guidance/force_events.h"
#include "sim/core/units.h"
#include "sim/needle_tissue.h"

namespace acus::app::experiments {

namespace {

// one FE step of a world as a sensor sees it
struct Sample {
  double time = 0.0;                // [s]
  Eigen::Vector3d force = Eigen::Vector3d::Zero();   // Snapshot::base_force [N]
  Eigen::Vector3d torque = Eigen::Vector3d::Zero();  // [N m]
  Pose base = Pose::Identity();
  double insertion = 0.0;           // commanded insertion (the robot's joint) [m]
  double depth = 0.0;               // true tip depth below the entry surface (plots) [m]
};

struct Recording {
  std::vector<Sample> samples;
  std::vector<sim::SimEvent> punctures;  // truth's "puncture" events, in order
  std::string problem;                   // non-empty: the simulation paused
};

// the scripted insertion (as app/session.cpp): the tip starts `standoff` before the entry and
// advances at constant speed to `insertion_depth` past it
struct Script {
  Eigen::Vector3d entry, dir;
  double standoff, speed, depth, needle_length;
  explicit Script(const Scenario& s)
      : entry(s.procedure.entry_point),
        dir(s.procedure.direction.normalized()),
        standoff(s.procedure.standoff),
        speed(s.procedure.insertion_speed),
        depth(s.procedure.insertion_depth),
        needle_length(s.model.needle.length) {}
  double travel(double t) const { return std::min(speed * t, standoff + depth); }
  Pose base(double t) const {
    const Eigen::Vector3d tip = entry - dir * standoff + dir * travel(t);
    return pose_from_z_axis(tip - dir * needle_length, dir);
  }
  double duration() const { return (standoff + depth) / speed + 0.3; }
};

Recording record(const Scenario& s, uint64_t seed, std::string* error) {
  Recording rec;
  const Script script(s);
  auto world = TruthWorld::create(s, seed, script.base(0.0), error);
  if (!world) return rec;
  const double h = world->time_step();
  const int steps = static_cast<int>(std::ceil(script.duration() / h));
  for (int i = 1; i <= steps; ++i) {
    const double t = i * h;
    if (!world->step(script.base(t))) {
      rec.problem = world->problem();
      break;
    }
    const sim::Snapshot& snap = world->truth();
    Sample smp;
    smp.time = snap.time;
    smp.force = snap.base_force;
    smp.torque = snap.base_torque;
    smp.base = snap.needle_base;
    smp.insertion = script.travel(t);
    smp.depth = sim::tip_depth(world->simulation().model(), snap.needle_tip);
    rec.samples.push_back(smp);
  }
  for (const sim::SimEvent& e : world->truth().events) {
    if (e.kind == "puncture") rec.punctures.push_back(e);
  }
  return rec;
}

// the assistant on a recording, through a sensor with `seed` (noise = false: the model's own
// force, read exactly)
struct Replay {
  std::unique_ptr<guidance::ForceEventsAssistant> assistant;
  std::vector<double> force;  // the axial force the assistant used, one per recorded step [N]
};

Replay replay(const Recording& rec, const Scenario& s, const std::vector<sim::Material>& layers,
              uint64_t seed, bool noise, double encoder_noise,
              std::unique_ptr<sim::Simulation> online_model = nullptr) {
  Replay r;
  guidance::ForceEventsParams params;
  params.period = s.model.solver.time_step;
  params.kalman.period = params.period;
  params.min_friction_span = guidance::friction_span_for(s.model.interaction.constraint_distance);
  params.kalman.measurement_noise = std::max(encoder_noise, 1e-6);
  r.assistant = std::make_unique<guidance::ForceEventsAssistant>(params, layers);
  if (online_model) r.assistant->attach_model(std::move(online_model));
  devices::ForceSensorParams ft;
  ft.seed = run_seed(seed, 0, 2);
  devices::ForceSensor sensor(ft);
  std::mt19937_64 rng(run_seed(seed, 0, 3));
  std::normal_distribution<double> gauss(0.0, 1.0);
  const Eigen::Vector3d dir = s.procedure.direction.normalized();
  sim::Snapshot snap;
  for (const Sample& smp : rec.samples) {
    guidance::Measurements m;
    m.time = smp.time;
    m.insertion_direction = dir;
    m.entry_point = s.procedure.entry_point;
    m.base_pose = smp.base;
    m.insertion = smp.insertion + (noise ? encoder_noise * gauss(rng) : 0.0);
    devices::FtSample reading;
    if (noise) {
      snap.time = smp.time;
      snap.base_force = smp.force;
      snap.base_torque = smp.torque;
      snap.needle_base = smp.base;
      std::optional<devices::FtSample> f = sensor.sample(snap);
      if (!f) continue;  // cannot happen at 1 kHz against 100 Hz steps
      reading = *f;
    } else {
      reading.time = reading.world_time = smp.time;
      reading.frame = smp.base;
      reading.force = smp.base.linear().transpose() * smp.force;
    }
    m.base_force = reading;
    r.assistant->update(m);
    r.force.push_back(guidance::axial_force(reading, dir));
  }
  r.assistant->finish();
  return r;
}

// the true axial force of a recording (plots)
std::vector<double> true_axial(const Recording& rec, const Eigen::Vector3d& dir) {
  std::vector<double> out;
  for (const Sample& smp : rec.samples) out.push_back(-smp.force.dot(dir));
  return out;
}

double rms_difference(const std::vector<double>& a, const std::vector<double>& b) {
  const size_t n = std::min(a.size(), b.size());
  if (n == 0) return 0.0;
  double s = 0.0;
  for (size_t i = 0; i < n; ++i) s += (a[i] - b[i]) * (a[i] - b[i]);
  return std::sqrt(s / static_cast<double>(n));
}

std::string fmt(const char* f, double a) {
  char buf[96];
  std::snprintf(buf, sizeof buf, f, a);
  return buf;
}

// a layer table with the mismatch applied
std::vector<sim::Material> mismatched(const std::vector<sim::Material>& truth,
                                      const ForceEventsMismatch& mm) {
  std::vector<sim::Material> out = truth;
  if (!mm.enabled) return out;
  for (sim::Material& m : out) {
    if (m.rigid) continue;
    m.young_modulus *= mm.young_modulus;
    m.puncture_force *= mm.puncture_force;
    m.cutting_force *= mm.cutting_force;
    m.friction *= mm.friction;
  }
  return out;
}

// RMS relative error of the interaction parameters of the layers (model against truth)
double parameter_error(const std::vector<sim::Material>& model,
                       const std::vector<sim::Material>& truth) {
  double s = 0.0;
  int n = 0;
  for (size_t i = 0; i < model.size() && i < truth.size(); ++i) {
    const double rel[] = {model[i].young_modulus / truth[i].young_modulus - 1.0,
                          model[i].puncture_force / truth[i].puncture_force - 1.0,
                          model[i].cutting_force / truth[i].cutting_force - 1.0,
                          model[i].friction / truth[i].friction - 1.0};
    for (double r : rel) {
      s += r * r;
      ++n;
    }
  }
  return n ? std::sqrt(s / n) : 0.0;
}

// a + w (b − a) for the parameters correct_materials changes (w = 1: b)
std::vector<sim::Material> blend_materials(const std::vector<sim::Material>& a,
                                           const std::vector<sim::Material>& b, double w) {
  std::vector<sim::Material> out = a;
  for (size_t i = 0; i < out.size() && i < b.size(); ++i) {
    auto mix = [w](double x, double y) { return x + w * (y - x); };
    out[i].puncture_force = mix(a[i].puncture_force, b[i].puncture_force);
    out[i].cutting_force = mix(a[i].cutting_force, b[i].cutting_force);
    out[i].friction = mix(a[i].friction, b[i].friction);
    // the modulus is corrected by a ratio: blended geometrically
    out[i].young_modulus = a[i].young_modulus * std::pow(b[i].young_modulus / a[i].young_modulus, w);
  }
  return out;
}

}  // namespace

std::vector<ForceEventsCase> force_events_default_cases() {
  // seed 002, "III – Layer change detection" table (dt = 10 ms): ground truth + … ms
  return {
      {"assets/scenarios/experiment-force-events-5mm.toml", "5 mm", {30, 50, 40, 60}},
      {"assets/scenarios/experiment-force-events-10mm.toml", "10 mm", {30, 30, 40, 50}},
      {"assets/scenarios/experiment-force-events-20mm.toml", "20 mm", {30, 50, 30, 50}},
  };
}

int run_force_events_protocol(const ForceEventsProtocol& p, ExperimentResult& result,
                              std::string* error) {
  result.experiment = "force-events";
  result.paper = "force sensor for online estimation and parametrisation (seed 002, slides)";
  const std::vector<ForceEventsCase> cases =
      p.cases.empty() ? force_events_default_cases() : p.cases;
  const int runs = std::max(1, p.runs);
  int false_total = 0, missed_total = 0, detected_total = 0, expected_total = 0;
  std::vector<double> all_delays;

  for (size_t c = 0; c < cases.size(); ++c) {
    const ForceEventsCase& cs = cases[c];
    std::optional<Scenario> s = load_asset_scenario(cs.scenario, error);
    if (!s) return kExitBadInput;
    const Eigen::Vector3d dir = s->procedure.direction.normalized();
    const std::vector<sim::Material> truth_layers = s->model.layers;
    const std::vector<sim::Material> model_layers = mismatched(truth_layers, p.mismatch);

    // 1. the truth
    Recording rec = record(*s, run_seed(p.seed, 0, static_cast<int>(10 * c)), error);
    if (rec.samples.empty()) return kExitFailure;
    if (!rec.problem.empty()) {
      result.warnings.push_back(cs.label + ": the truth simulation paused: " + rec.problem);
    }
    const size_t n_layers = truth_layers.size();

    // 2. the runs: delays per layer, false detections, missed layers
    std::vector<std::vector<double>> delays(n_layers);
    int false_case = 0, missed_case = 0;
    std::unique_ptr<Replay> first;
    for (int r = 0; r < runs; ++r) {
      const uint64_t seed = run_seed(p.seed, r, static_cast<int>(10 * c + 1));
      auto rp = std::make_unique<Replay>(replay(rec, *s, model_layers, seed, true,
                                                p.encoder_noise));
      const auto& det = rp->assistant->events();
      std::vector<bool> used(det.size(), false);
      for (const sim::SimEvent& gt : rec.punctures) {
        if (gt.layer < 0 || gt.layer >= static_cast<int>(n_layers)) continue;
        ++expected_total;
        // the first unmatched detection from one step before to 300 ms after the truth
        bool found = false;
        for (size_t k = 0; k < det.size(); ++k) {
          const double dt = det[k].time - gt.t_s;
          if (used[k] || dt < -0.0105 || dt > 0.3) continue;
          used[k] = true;
          delays[gt.layer].push_back(dt * 1e3);
          all_delays.push_back(dt * 1e3);
          found = true;
          ++detected_total;
          break;
        }
        if (!found) ++missed_case;
      }
      for (bool u : used) false_case += u ? 0 : 1;
      if (r == 0) first = std::move(rp);
    }
    false_total += false_case;
    missed_total += missed_case;
    for (size_t l = 0; l < n_layers; ++l) {
      ExperimentRow row;
      row.case_name = cs.label + ", " + truth_layers[l].name;
      row.unit = "ms";
      const auto [mean, sd] = mean_std(delays[l]);
      row.ours_mean = mean;
      row.ours_std = sd;
      if (l < cs.paper_delay_ms.size()) row.paper_mean = cs.paper_delay_ms[l];
      row.runs = static_cast<int>(delays[l].size());
      row.note = "detection delay";
      if (static_cast<int>(delays[l].size()) < runs) {
        row.note += ", missed in " + std::to_string(runs - static_cast<int>(delays[l].size())) +
                    " of " + std::to_string(runs) + " runs";
      }
      if (delays[l].empty()) {
        row.ours_mean = std::nan("");
        row.note = "never detected";
      }
      result.rows.push_back(row);
    }
    const std::string key = "cd" + std::to_string(static_cast<int>(std::lround(
                                       s->model.interaction.constraint_distance / units::kMm)));
    result.metrics.push_back({key + "_false_detections_per_run",
                              static_cast<double>(false_case) / runs});
    result.metrics.push_back({key + "_missed_layers_per_run",
                              static_cast<double>(missed_case) / runs});
    result.metrics.push_back({key + "_true_punctures", static_cast<double>(rec.punctures.size())});

    // 2b. online: the method's own (mismatched) simulation runs along run 0's insertion and its
    // current layer's interaction law is updated between its steps (guidance::OnlineModelParams);
    // its force at each sample came from parameters learned on earlier samples only
    double online_rms = 0.0, online_param_err = 0.0;
    std::vector<double> online_force;
    size_t online_updates = 0, online_friction_updates = 0;
    {
      Scenario ms = *s;
      ms.model.layers = model_layers;
      std::optional<sim::Model> mm = build_scenario_model(ms, nullptr, error);
      if (!mm) return kExitFailure;
      const Pose base0 = Script(*s).base(0.0);
      Replay on = replay(rec, *s, model_layers, run_seed(p.seed, 0, static_cast<int>(10 * c + 1)),
                         true, p.encoder_noise,
                         std::make_unique<sim::Simulation>(std::move(*mm), base0));
      const guidance::ForceEventsTrace& tr = on.assistant->trace();
      online_rms = rms_difference(tr.model_force, tr.force);
      online_force = tr.model_force;
      online_updates = on.assistant->online_updates().size();
      for (const guidance::OnlineUpdate& u : on.assistant->online_updates()) {
        online_friction_updates += u.field == "friction" ? 1 : 0;
      }
      online_param_err = parameter_error(on.assistant->model()->model().layers, truth_layers);
      if (on.assistant->model()->paused()) {
        result.warnings.push_back(cs.label + ": the online model simulation paused: " +
                                  on.assistant->model()->last_report().problem);
      }
    }

    // 3. the parametrisation of the method's own simulation, from run 0's estimates. Each trial
    // corrects the best model so far; a trial whose force error against the measured force is
    // not lower is rejected and the next trial takes half the step (a trust region: the
    // estimator is biased where the friction rises in steps, so a full step can overshoot).
    const std::vector<double> measured = first->force;
    std::vector<sim::Material> layers = model_layers, best = model_layers;
    std::vector<guidance::LayerEstimate> best_estimates;
    std::vector<double> model_rms, param_err;
    std::vector<std::vector<double>> model_force;
    std::vector<int> accepted;
    size_t kept = 0;  // the trial whose model the method keeps
    double best_rms = std::numeric_limits<double>::infinity(), step = 1.0;
    for (int it = 0; it <= p.corrections; ++it) {
      Scenario ms = *s;
      ms.model.layers = layers;
      Recording mrec = record(ms, run_seed(p.seed, it, static_cast<int>(10 * c + 5)), error);
      if (mrec.samples.empty()) return kExitFailure;
      if (!mrec.problem.empty()) {
        result.warnings.push_back(cs.label + ": the model simulation paused: " + mrec.problem);
      }
      // the model's own estimates: the same estimator on its (exact) force
      Replay mr = replay(mrec, ms, layers, 0, false, 0.0);
      const double rms = rms_difference(mr.force, measured);
      model_rms.push_back(rms);
      param_err.push_back(parameter_error(layers, truth_layers));
      model_force.push_back(mr.force);
      if (rms < best_rms) {
        best_rms = rms;
        best = layers;
        best_estimates = mr.assistant->estimates();
        kept = model_rms.size() - 1;
        accepted.push_back(1);
        step = 1.0;
      } else {
        accepted.push_back(0);
        step *= 0.5;
      }
      if (it == p.corrections) break;
      std::vector<sim::Material> full = best;
      guidance::correct_materials(first->assistant->estimates(), best_estimates, full);
      layers = blend_materials(best, full, step);
    }
    model_force.back() = model_force[kept];  // the plots show the model the method keeps
    {
      // what run 0 estimated against the truth's layers (the corrected model's inputs)
      std::string line = cs.label + ": run 0 estimates (truth) per layer:";
      const auto& est = first->assistant->estimates();
      for (size_t l = 0; l < n_layers && l < est.size(); ++l) {
        const guidance::LayerEstimate& e = est[l];
        char buf[256];
        if (!e.punctured) {
          std::snprintf(buf, sizeof buf, " %s not detected;", truth_layers[l].name.c_str());
        } else {
          std::snprintf(buf, sizeof buf,
                        " %s puncture %.2f N (%.2f), cutting %.2f N (%.2f), friction %s N/mm "
                        "(%.3f), k %.3f N/mm;",
                        truth_layers[l].name.c_str(), e.puncture_force,
                        truth_layers[l].puncture_force, e.cutting_force,
                        truth_layers[l].cutting_force,
                        e.friction_known ? fmt("%.3f", e.friction * units::kMm).c_str() : "?",
                        truth_layers[l].friction * units::kMm, e.stiffness * units::kMm);
        }
        line += buf;
      }
      result.notes.push_back(line);
    }
    for (size_t it = 0; it < model_rms.size(); ++it) {
      const std::string name = it == 0 ? "initial" : "trial" + std::to_string(it);
      result.metrics.push_back({key + "_model_force_rms_" + name + "_n", model_rms[it]});
      result.metrics.push_back({key + "_model_parameter_rms_rel_error_" + name, param_err[it]});
      if (it > 0) result.metrics.push_back({key + "_" + name + "_accepted", double(accepted[it])});
    }
    result.metrics.push_back({key + "_model_force_rms_kept_n", best_rms});
    result.metrics.push_back({key + "_model_force_rms_online_n", online_rms});
    result.metrics.push_back({key + "_model_parameter_rms_rel_error_online", online_param_err});
    result.metrics.push_back({key + "_online_updates", static_cast<double>(online_updates)});
    result.metrics.push_back(
        {key + "_online_friction_updates", static_cast<double>(online_friction_updates)});

    // plots of the case
    if (!p.out_dir.empty()) {
      const auto& tr = first->assistant->trace();
      std::vector<double> depth_mm;
      for (const Sample& smp : rec.samples) depth_mm.push_back(smp.depth / units::kMm);
      PlotSpec fd;
      fd.title = "force-events, constraint distance " + cs.label + ": base force vs tip depth";
      fd.x_label = "tip depth [mm]";
      fd.y_label = "axial force [N]";
      PlotSeries meas{"measured (run 0)", depth_mm, measured, plot_colour(0)};
      PlotSeries truth_f{"truth", depth_mm, true_axial(rec, dir), plot_colour(7),
                         PlotSeries::Style::Dashed};
      PlotSeries m0{"model, mismatched", depth_mm, model_force.front(), plot_colour(1),
                    PlotSeries::Style::Dashed};
      PlotSeries m1{"model, corrected", depth_mm, model_force.back(), plot_colour(2)};
      PlotSeries m2{"model, online", depth_mm, online_force, plot_colour(5)};
      PlotSeries gt{"true puncture", {}, {}, plot_colour(3), PlotSeries::Style::Points};
      PlotSeries dt{"detected puncture", {}, {}, plot_colour(4), PlotSeries::Style::Points};
      auto at = [&](double t, PlotSeries& ps) {
        for (size_t i = 0; i < rec.samples.size() && i < measured.size(); ++i) {
          if (rec.samples[i].time >= t - 1e-9) {
            ps.x.push_back(depth_mm[i]);
            ps.y.push_back(measured[i]);
            return;
          }
        }
      };
      for (const sim::SimEvent& e : rec.punctures) at(e.t_s, gt);
      for (const guidance::DetectedEvent& e : first->assistant->events()) at(e.time, dt);
      fd.series = {truth_f, meas, m0, m1, m2, gt, dt};
      std::string perr;
      const std::string f1 = p.out_dir + "/force-events-" + key + "-force.png";
      if (write_plot_png(fd, f1, &perr)) {
        result.plots.push_back(f1);
      } else {
        result.warnings.push_back(perr);
      }
      // the estimates vs time, each on its own scale (k [N/mm], d [N s/mm], friction [N/mm])
      PlotSpec ep;
      ep.title = "force-events, " + cs.label + ": RLS k, d and friction estimate (run 0)";
      ep.x_label = "time [s]";
      ep.y_label = "k [N/mm], d [N s/mm], friction [N/mm]";
      PlotSeries ks{"k (RLS)", tr.time, {}, plot_colour(0)};
      PlotSeries ds{"d (RLS)", tr.time, {}, plot_colour(1)};
      PlotSeries fs{"friction estimate", tr.time, {}, plot_colour(2)};
      for (size_t i = 0; i < tr.time.size(); ++i) {
        ks.y.push_back(tr.stiffness[i] * units::kMm);
        ds.y.push_back(tr.damping[i] * units::kMm);
        fs.y.push_back(tr.friction[i] * units::kMm);
      }
      PlotSeries dtt{"detected puncture", {}, {}, plot_colour(4), PlotSeries::Style::Points};
      for (const guidance::DetectedEvent& e : first->assistant->events()) {
        dtt.x.push_back(e.time);
        dtt.y.push_back(0.0);
      }
      ep.series = {ks, ds, fs, dtt};
      const std::string f2 = p.out_dir + "/force-events-" + key + "-estimates.png";
      if (write_plot_png(ep, f2, &perr)) {
        result.plots.push_back(f2);
      } else {
        result.warnings.push_back(perr);
      }
    }
    std::string trials;
    for (size_t it = 1; it < model_rms.size(); ++it) {
      trials += (it > 1 ? ", " : "") + fmt("%.3f N", model_rms[it]) + (accepted[it] ? " kept" : " rejected");
    }
    result.notes.push_back(
        cs.label + ": " + std::to_string(rec.punctures.size()) + " true punctures; model force " +
        "RMS error against the measured force " + fmt("%.3f N", model_rms.front()) + " with the " +
        "mismatched layers, " + fmt("%.3f N", best_rms) + " kept after " +
        std::to_string(p.corrections) + " correction trial(s) from the estimates (" + trials +
        "); online (updated between the model's steps during run 0's insertion, " +
        std::to_string(online_updates) + " updates): " + fmt("%.3f N", online_rms));
  }
  const auto [dm, ds] = mean_std(all_delays);
  result.metrics.push_back({"mean_delay_ms", dm});
  result.metrics.push_back({"std_delay_ms", ds});
  result.metrics.push_back({"false_detections_total", static_cast<double>(false_total)});
  result.metrics.push_back({"missed_layers_total", static_cast<double>(missed_total)});
  result.metrics.push_back({"detected_total", static_cast<double>(detected_total)});
  result.metrics.push_back({"expected_total", static_cast<double>(expected_total)});
  result.notes.push_back(
      "Delay = time of the sample at which the detector fires minus the truth's puncture event "
      "(the FE step in which the tip force passed the layer's puncture force); one force sample "
      "per dt = 10 ms, so delays are multiples of 10 ms. The seed's table gives one number per "
      "cell (no spread): its values are the paper column.");
  result.notes.push_back(
      "Deviations from the seed: the phantom is an FE model (coarse mesh, thinner liver) with "
      "Acus' own puncture/cutting/friction laws, not the seed's SOFA scene; runs differ only in "
      "the force sensor's noise and bias drift and the insertion reading's noise (the world is "
      "replayed: it is deterministic for a given trajectory); friction is estimated from the "
      "slope of the force between punctures, a step the seed lists as future work.");
  result.notes.push_back(
      std::string("Model mismatch ") + (p.mismatch.enabled ? "on" : "off") + ": the method's "
      "simulation starts with E × " + fmt("%.2f", p.mismatch.young_modulus) + ", puncture force × " +
      fmt("%.2f", p.mismatch.puncture_force) + ", cutting force × " +
      fmt("%.2f", p.mismatch.cutting_force) + ", friction × " + fmt("%.2f", p.mismatch.friction) +
      " of the truth's; the estimates of run 0 correct it against the same estimator run on the "
      "model's own force (forces and friction by the difference, E by the ratio of the RLS "
      "stiffnesses), and it is rebuilt and re-run along the same commanded insertion (E is in "
      "the tissue's factor). Online, the same mismatched model runs along run 0's insertion and "
      "its current layer's puncture force, cutting force and friction are updated between its "
      "steps (sim::Simulation::set_layer_interaction): its error is the online column.");
  return kExitOk;
}

int run_force_events(const ExperimentOptions& o, ExperimentResult& result, std::string* error) {
  ForceEventsProtocol p;
  if (o.runs > 0) p.runs = o.runs;
  p.seed = o.seed;
  p.out_dir = o.out_dir;
  return run_force_events_protocol(p, result, error);
}

}  // namespace acus::app::experiments
