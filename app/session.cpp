#include "app/session.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "guidance/straight_line.h"
#include "sim/core/units.h"

namespace acus::app {

namespace {

// "path:line" or "path" when the line is unknown. (Appending, not `":" + std::to_string(n)`:
// GCC 12 at -O3 warns falsely (-Wrestrict) about a literal plus a temporary string.)
std::string where(const std::string& path, int line) {
  std::string s = path;
  if (line > 0) s.append(":").append(std::to_string(line));
  return s;
}

}  // namespace

std::optional<sim::Model> build_scenario_model(const Scenario& scenario,
                                               std::vector<std::string>* warnings,
                                               std::string* error) {
  sim::ModelBuild build = sim::build_model(scenario.model);
  if (!build.model && build.bad_probe >= 0) {
    if (error) {
      const size_t i = static_cast<size_t>(build.bad_probe);
      const int line = i < scenario.probe_lines.size() ? scenario.probe_lines[i] : 0;
      *error = where(scenario.path, line) + ": probes[" + std::to_string(i) + "]: " +
               build.errors[0];
    }
    return std::nullopt;
  }
  if (!build.model && build.bad_prescribed >= 0) {
    if (error) {
      const size_t i = static_cast<size_t>(build.bad_prescribed);
      const int line = i < scenario.prescribed_lines.size() ? scenario.prescribed_lines[i] : 0;
      *error = where(scenario.path, line) + ": phantom.prescribed[" + std::to_string(i) +
               "] selects no node";
    }
    return std::nullopt;
  }
  if (!build.model) {
    if (error) {
      *error = scenario.path + ": phantom: " +
               (build.errors.empty() ? std::string("cannot build the model") : build.errors[0]);
      for (size_t i = 1; i < build.errors.size(); ++i) *error += "\n  " + build.errors[i];
    }
    return std::nullopt;
  }
  if (warnings) *warnings = build.warnings;
  return std::move(build.model);
}

std::unique_ptr<Session> Session::create(const Scenario& scenario, std::string* error,
                                         const SessionOptions& options) {
  std::vector<std::string> warnings;
  std::optional<sim::Model> model = build_scenario_model(scenario, &warnings, error);
  if (!model) return nullptr;
  std::unique_ptr<Session> s(new Session());
  s->scenario_ = scenario;
  s->options_ = options;
  if (scenario.teleop.enabled) {
    s->status_.mode = DriveMode::Teleop;
    if (!s->make_rig(error)) return nullptr;
  }
  s->sim_ = std::make_unique<sim::Simulation>(std::move(*model), s->commanded_base(0.0));
  s->tracker_ = std::make_unique<devices::EmTracker>(scenario.em_tracker);
  s->assistant_ = std::make_unique<guidance::StraightLineAssistant>();
  s->status_.scenario_name = scenario.name;
  for (const auto& w : warnings) s->status_.log.push_back("warning: " + w);
  s->status_.log.push_back("model: " + std::to_string(s->sim_->model().mesh.nodes.cols()) +
                           " nodes, " + std::to_string(s->sim_->model().mesh.tets.size()) +
                           " tetrahedra, " + std::to_string(s->sim_->model().surface.size()) +
                           " surface triangles");
  s->publish();
  return s;
}

bool Session::make_rig(std::string* error) {
  std::unique_ptr<devices::HapticMaster> master;
  std::string kind = options_.operator_kind;
  if (options_.recorded) {
    master = std::make_unique<devices::RecordedMaster>(*options_.recorded, scenario_.teleop.master);
    kind = "recorded";
  }
  rig_ = TeleopRig::create(scenario_, scripted_start(), std::move(master), kind, error);
  return rig_ != nullptr;
}

Pose Session::scripted_start() const {
  const ProcedureParams& p = scenario_.procedure;
  const Eigen::Vector3d dir = p.direction.normalized();
  const Eigen::Vector3d tip = p.entry_point - dir * p.standoff;
  return pose_from_z_axis(tip - dir * scenario_.model.needle.length, dir);
}

Pose Session::commanded_base(double t) const {
  if (status_.mode == DriveMode::Manual) return manual_base_;
  if (status_.mode == DriveMode::Teleop && rig_) return rig_->needle_base();
  // scripted insertion: the tip starts `standoff` above the entry point and advances at
  // constant speed along the axis until it is `insertion_depth` beyond the entry point
  const ProcedureParams& p = scenario_.procedure;
  const Eigen::Vector3d dir = p.direction.normalized();
  const double travel = std::min(p.insertion_speed * t, p.standoff + p.insertion_depth);
  const Eigen::Vector3d tip = p.entry_point - dir * p.standoff + dir * travel;
  const Eigen::Vector3d base = tip - dir * scenario_.model.needle.length;
  return pose_from_z_axis(base, dir);
}

void Session::step() {
  const double h = sim_->model().solver.time_step;
  sim::StepInputs in;
  const double t = sim_->state().time + h;
  const bool teleop = status_.mode == DriveMode::Teleop && rig_;
  // teleoperation: the device ticks of (t - h, t] first, then the base where the tool is
  if (teleop) rig_->advance_to(t, snapshot_, recorder_.get());
  in.needle_base = commanded_base(t);
  const bool was_paused = sim_->paused();
  sim_->step(in);
  if (teleop) rig_->publish(*sim_);
  if (sim_->paused() && !was_paused) status_.log.push_back("error: " + sim_->last_report().problem);
  publish();
}

void Session::set_pedal(bool pressed) {
  if (!rig_ || rig_->virtual_master() == nullptr) return;
  devices::MasterButtons b;
  b.pedal = pressed;
  rig_->virtual_master()->set_buttons(b);
}

bool Session::start_recording(const std::string& path, std::string* error) {
  RecordingHeader h;
  h.acus_version = "acus 0.1.0";
  h.scenario_path = scenario_.path;
  h.scenario_text = scenario_.text;
  h.time_step = sim_->model().solver.time_step;
  h.robot = "none";
  h.operator_kind = "none";
  if (rig_) rig_->describe(h);
  recorder_ = RecordingWriter::open(path, h, error);
  if (!recorder_) return false;
  events_recorded_ = snapshot_.events.size();
  status_.teleop.recording = path;
  status_.log.push_back("recording to " + path);
  return true;
}

bool Session::finish_recording(std::string* error) {
  if (!recorder_) return true;
  const bool ok = recorder_->finish(status_.score, error);
  status_.log.push_back("recording written: " + recorder_->path());
  recorder_.reset();
  status_.teleop.recording.clear();
  return ok;
}

void Session::run_until(double seconds) {
  // the small tolerance keeps run_until(1.0) from taking one extra step through rounding
  const double h = sim_->model().solver.time_step;
  while (sim_->state().time + 0.5 * h < seconds && !sim_->paused()) step();
}

void Session::set_mode(DriveMode mode) {
  if (mode == status_.mode) return;
  if (mode == DriveMode::Teleop && (!rig_ || status_.step > 0)) {
    status_.log.push_back(rig_ ? "teleoperation: reset to teleoperate again"
                               : "teleoperation: the scenario has no [teleop]");
    return;
  }
  if (mode == DriveMode::Manual) manual_base_ = snapshot_.needle_base;
  status_.mode = mode;
  status_.log.push_back(mode == DriveMode::Manual   ? "manual mode: the keyboard drives the needle"
                        : mode == DriveMode::Teleop ? "teleoperation"
                                                    : "scripted insertion");
}

void Session::jog(const Eigen::Vector3d& translation, double rotation) {
  if (status_.mode == DriveMode::Teleop && rig_ && rig_->virtual_master()) {
    // the handle moves so that the tool would move by `translation`: master = robot axes here
    devices::VirtualMaster& m = *rig_->virtual_master();
    const devices::MasterSample now = m.read(sim_->state().time);
    Pose p = now.pose;
    const Eigen::Matrix3d robot_from_world = scripted_start().linear().transpose();
    p.translation() += robot_from_world * translation / scenario_.teleop.motion_scale;
    p.linear() = p.linear() * Eigen::AngleAxisd(rotation, Eigen::Vector3d::UnitZ()).matrix();
    m.set_pose(p);
    return;
  }
  set_mode(DriveMode::Manual);
  manual_base_.translation() += translation;
  manual_base_.linear() =
      manual_base_.linear() * Eigen::AngleAxisd(rotation, Eigen::Vector3d::UnitZ()).matrix();
}

void Session::reset() {
  sim_->reset();
  manual_base_ = sim_->state().needle_base;
  status_.tip_trail.clear();
  status_.tip_history.clear();
  status_.forces.clear();
  events_logged_ = 0;
  next_history_depth_ = 0.0;
  tracker_ = std::make_unique<devices::EmTracker>(scenario_.em_tracker);
  assistant_ = std::make_unique<guidance::StraightLineAssistant>();
  last_tip_.reset();
  status_.log.push_back("reset");
  if (rig_) {
    std::string error;
    make_rig(&error);  // it was made from the same scenario once: it cannot fail now
  }
  score_.reset();
  publish();
}

void Session::publish() {
  sim_->fill_snapshot(snapshot_);
  const std::optional<devices::EmSample> em = tracker_->sample(snapshot_);
  if (em) last_tip_ = em;

  const ProcedureParams& p = scenario_.procedure;
  const Eigen::Vector3d dir = p.direction.normalized();
  guidance::Measurements m;
  m.time = snapshot_.time;
  m.tip = last_tip_;
  m.entry_point = p.entry_point;
  m.insertion_direction = dir;
  m.target = scenario_.targets.empty() ? Eigen::Vector3d(p.entry_point + dir * p.insertion_depth)
                                       : scenario_.targets.front().position;
  status_.assistance = assistant_->update(m);
  status_.time = snapshot_.time;
  status_.step = snapshot_.step;
  status_.insertion_depth = std::max(0.0, (snapshot_.needle_tip - p.entry_point).dot(dir));
  status_.target_depth = (m.target - p.entry_point).dot(dir);
  status_.last_step_seconds = snapshot_.step_seconds;

  // histories for the plots and overlays, thinned by halves when full
  auto thin = [](auto& v) {
    if (v.size() < SessionStatus::kMaxSamples) return;
    size_t j = 0;
    for (size_t i = 0; i < v.size(); i += 2) v[j++] = v[i];
    v.resize(j);
  };
  const Eigen::Vector3d& tip = snapshot_.needle_tip;
  if (status_.tip_trail.empty() || (tip - status_.tip_trail.back()).norm() >= 0.5 * units::kMm) {
    thin(status_.tip_trail);
    status_.tip_trail.push_back(tip);
  }
  const Eigen::Vector3d axis = snapshot_.needle_base.linear().col(2);
  ForceSample f;
  f.time = snapshot_.time;
  f.depth = status_.insertion_depth;
  f.axial = -snapshot_.base_force.dot(axis);
  f.lateral = (snapshot_.base_force - snapshot_.base_force.dot(axis) * axis).norm();
  if (status_.forces.empty() || status_.forces.back().time < f.time) {
    thin(status_.forces);
    status_.forces.push_back(f);
  }
  // N_i fiducials: every 10 mm of depth and at each puncture
  constexpr double kHistoryStep = 10.0 * units::kMm;
  if (next_history_depth_ <= 0.0) next_history_depth_ = kHistoryStep;
  bool mark = status_.insertion_depth >= next_history_depth_;
  if (mark) {
    next_history_depth_ = (std::floor(status_.insertion_depth / kHistoryStep) + 1.0) * kHistoryStep;
  }
  // new events go to the log (the snapshot keeps every event since the start)
  for (; events_logged_ < snapshot_.events.size(); ++events_logged_) {
    const sim::SimEvent& e = snapshot_.events[events_logged_];
    char line[160];
    std::snprintf(line, sizeof(line), "%.2f s: %s%s%s at %.1f mm", e.t_s, e.kind.c_str(),
                  e.layer_name.empty() ? "" : " of ", e.layer_name.c_str(),
                  units::to_mm(e.depth_m));
    status_.log.push_back(line);
    if (e.kind == "puncture") mark = true;
  }
  if (mark && status_.tip_history.size() < 64) status_.tip_history.push_back(tip);

  // the score, and the recording of this step
  const bool teleop = status_.mode == DriveMode::Teleop && rig_;
  if (!score_) {
    score_ = std::make_unique<ScoreKeeper>(snapshot_, m.target, dir);  // t = 0: the rest state
  } else {
    score_->add(snapshot_, teleop ? std::optional<bool>(rig_->engaged_in_last_advance())
                                  : std::nullopt);
  }
  status_.score = score_->score();
  if (rig_) {
    const std::string recording = status_.teleop.recording;
    status_.teleop = rig_->view();
    status_.teleop.recording = recording;
  }
  if (recorder_ && snapshot_.step > 0) {
    StepRecord r;
    r.step = snapshot_.step;
    r.time = snapshot_.time;
    r.needle_base = snapshot_.needle_base;
    r.tip = snapshot_.needle_tip;
    r.base_force = snapshot_.base_force;
    r.base_torque = snapshot_.base_torque;
    r.insertion_depth = snapshot_.insertion_depth;
    r.tip_layer = snapshot_.tip_layer;
    r.has_em = em.has_value();
    if (em) r.em_tip = em->position;
    recorder_->step(r);
    for (; events_recorded_ < snapshot_.events.size(); ++events_recorded_) {
      recorder_->event(snapshot_.events[events_recorded_]);
    }
  }
  // keep the log bounded
  if (status_.log.size() > 200) status_.log.erase(status_.log.begin(), status_.log.end() - 200);
}

}  // namespace acus::app
