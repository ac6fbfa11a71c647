#include "app/session.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <thread>

#include "app/assistants.h"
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
  // issue 5, a huge mesh: the FE set-up grows much faster than the mesh (on the 2-core
  // machine of README "Performance", acus bench to its first step: 25k nodes 20 s and
  // 1.1 GB, 50k nodes 72 s and 2.6 GB, 100k nodes 10.5 min and 7.3 GB), so a session refuses
  // a mesh above the cap rather than leave the window unopened for minutes; the renderer
  // copes with larger ones (decimation)
  const int nodes = static_cast<int>(build.model->mesh.nodes.cols());
  if (nodes > scenario.max_fe_nodes) {
    if (error) {
      *error = scenario.path + ": phantom: the mesh has " + std::to_string(nodes) +
               " nodes, more than simulation.max_nodes = " + std::to_string(scenario.max_fe_nodes) +
               " (the FE set-up takes about a minute at 50k nodes and 10 minutes and 7 GB at "
               "100k on a 2-core desktop, and its steps run far below real time); coarsen the "
               "mesh, or raise simulation.max_nodes";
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
  const Pose start = s->commanded_base(0.0);
  s->sim_ = std::make_unique<sim::Simulation>(std::move(*model), start);
  s->tracker_ = std::make_unique<devices::EmTracker>(scenario.em_tracker);
  s->force_sensor_ = std::make_unique<devices::ForceSensor>(scenario.force_sensor);
  s->entry_ = scenario.procedure.entry_point;
  std::string why;
  s->assistant_ = make_assistant(scenario.assistant.method, scenario, start, &why);
  if (!s->assistant_) {
    if (error) *error = scenario.path + ": [assistant] method: " + why;
    return nullptr;
  }
  s->status_.assistant_method = scenario.assistant.method;
  s->make_tip_source();
  s->manual_base_ = start;
  const std::string& drive = scenario.assistant.drive;
  if (drive == "scripted") s->status_.mode = DriveMode::Scripted;
  if (drive == "manual") s->status_.mode = DriveMode::Manual;
  if (drive == "assisted") s->status_.mode = DriveMode::Assisted;
  if (drive == "autonomous") s->status_.mode = DriveMode::Autonomous;
  s->status_.scenario_name = scenario.name;
  if (s->rig_) s->rig_->set_drive(s->robot_drive());
  s->start_device_thread();
  for (const auto& w : warnings) s->status_.log.push_back("warning: " + w);
  s->status_.log.push_back("model: " + std::to_string(s->sim_->model().mesh.nodes.cols()) +
                           " nodes, " + std::to_string(s->sim_->model().mesh.tets.size()) +
                           " tetrahedra, " + std::to_string(s->sim_->model().surface.size()) +
                           " surface triangles");
  s->publish();
  return s;
}

// The assistant's tip comes from the simulated EM tracker, except for seed 004's method with
// [moreira] tracker = "ultrasound": then from the probe's tip detection, as in its experiment
// (guidance::UsTipSource; the probe from [devices.ultrasound], or its defaults).
void Session::make_tip_source() {
  us_tip_.reset();
  if (status_.assistant_method == "moreira-curvature" && scenario_.moreira.tracker == "ultrasound") {
    guidance::UsTipDetectionParams detection;
    detection.needle_diameter = scenario_.model.needle.outer_diameter;
    us_tip_ = std::make_unique<guidance::UsTipSource>(scenario_.ultrasound, detection);
  }
  // an external tracker, once it has sent a pose, outranks both (set_external_tip)
  if (external_tip_source_.empty()) {
    tip_source_ = us_tip_ ? "ultrasound (tip detection)" : DevicesView{}.tip_source;
  }
}

bool Session::make_rig(std::string* error) {
  std::unique_ptr<devices::HapticMaster> master;
  std::string kind = options_.operator_kind;
  if (options_.recorded) {
    master = std::make_unique<devices::RecordedMaster>(*options_.recorded, scenario_.teleop.master);
    kind = "recorded";
  }
  rig_.reset();  // an old rig's device thread stops first
  rig_ = TeleopRig::create(scenario_, scripted_start(), std::move(master), kind, error);
  return rig_ != nullptr;
}

void Session::start_device_thread() {
  if (!rig_ || !options_.device_thread || lockstep_for_recording_) return;
  rig_->start_thread(sim_->state().time, options_.device_loop);
}

RobotDrive Session::robot_drive() const {
  if (!rig_) return RobotDrive::None;
  if (status_.mode == DriveMode::Teleop) return RobotDrive::Teleop;
  // the needle driver carries the base in every other mode (its joints, limits and lateral
  // guide execute what the session commands); the Raven arm only under teleoperation
  return rig_->can_drive_directly() ? RobotDrive::Direct : RobotDrive::None;
}

// Direct drive: the needle driver reaches insertion, roll and the lateral guide (the robot
// base's z, twist and x); a base target off the guide's line (robot y) or tilted, or beyond a
// joint range, is noted once in the log (the robot follows the reachable part, clamped).
void Session::note_unreachable(const Pose& want) {
  auto once = [this](const std::string& kind, const std::string& line) {
    if (std::find(direct_warned_.begin(), direct_warned_.end(), kind) != direct_warned_.end()) return;
    direct_warned_.push_back(kind);
    char t[32];
    std::snprintf(t, sizeof(t), "%.2f s: ", sim_->state().time);
    status_.log.push_back(t + line);
  };
  const Pose tool = rig_->world_from_robot().inverse() * want;
  const double off = std::abs(tool.translation().y());
  const double tilt = std::acos(std::clamp(tool.linear()(2, 2), -1.0, 1.0));
  if (off > 1e-4 || tilt > 1e-3) {
    char line[200];
    std::snprintf(line, sizeof(line),
                  "needle driver: a base target %.1f mm off the guide's line and tilted %.1f deg "
                  "is not reachable: insertion, roll and guide follow it",
                  units::to_mm(off), units::to_deg(tilt));
    once("unreachable", line);
  }
  if (status_.teleop.direct_clamped) {
    once("clamped", "needle driver: a base target beyond a joint range was clamped (insertion, "
                    "guide: [teleop] guide_range_mm)");
  }
}

void Session::refresh_devices() {
  if (!devices_threaded()) return;
  rig_->sync(snapshot_);
  publish_devices();
}

void Session::publish_devices() {
  if (!rig_) return;
  const std::string recording = status_.teleop.recording;
  status_.teleop = rig_->view();
  status_.teleop.recording = recording;
  status_.devices.device_thread = rig_->threaded();
  status_.devices.loop = rig_->loop_stats();
}

Pose Session::scripted_start() const {
  const ProcedureParams& p = scenario_.procedure;
  const Eigen::Vector3d dir = p.direction.normalized();
  const Eigen::Vector3d tip = p.entry_point - dir * p.standoff;
  return pose_from_z_axis(tip - dir * scenario_.model.needle.length, dir);
}

Pose Session::commanded_base(double t) const {
  if (status_.mode == DriveMode::Manual || status_.mode == DriveMode::Assisted ||
      status_.mode == DriveMode::Autonomous) {
    return manual_base_;
  }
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
  if (status_.mode == DriveMode::Autonomous || exec_.active) execute(h);
  const RobotDrive drive = robot_drive();
  if (drive == RobotDrive::None) {
    in.needle_base = commanded_base(t);
  } else {
    // the robot carries the base: the device ticks of (t - h, t] first (lock-step), or the
    // device thread's newest state, then the base where the tool is
    rig_->set_drive(drive);
    if (drive == RobotDrive::Direct) {
      const Pose want = commanded_base(t);
      rig_->command_base(want);
      note_unreachable(want);
    }
    if (rig_->threaded()) {
      rig_->sync(snapshot_);
    } else {
      rig_->advance_to(t, snapshot_, recorder_.get());
    }
    in.needle_base = rig_->needle_base();
  }
  const bool teleop = rig_ && drive != RobotDrive::None;
  const bool was_paused = sim_->paused();
  sim_->step(in);
  if (teleop) rig_->publish(*sim_);
  if (sim_->paused() && !was_paused) status_.log.push_back("error: " + sim_->last_report().problem);
  publish();
}

void Session::set_target(const Eigen::Vector3d& target) {
  target_override_ = target;
  const ProcedureParams& p = scenario_.procedure;
  status_.target = target;
  status_.target_moved = true;
  status_.target_depth = (target - p.entry_point).dot(p.direction.normalized());
}

void Session::set_external_tip(const Eigen::Vector3d& position, const Eigen::Vector3d& direction,
                               const std::string& source) {
  if (external_tip_source_ != source) {
    external_tip_source_ = source;
    tip_source_ = "OpenIGTLink '" + source + "'";
    status_.log.push_back("the tip is now measured by " + tip_source_ +
                          " (the simulated EM tip no longer reaches the assistant)");
  }
  devices::EmSample s;
  s.time = snapshot_.time;  // taken now, between steps
  s.position = position;
  s.direction = direction.normalized();
  external_tip_ = s;
  ++status_.devices.external_tip_samples;
  status_.devices.external_tip_time = s.time;
}

void Session::add_obstacle(const guidance::ObstacleSphere& obstacle) {
  if (added_obstacles_.size() < 64) added_obstacles_.push_back(obstacle);
}

void Session::clear_obstacles() { added_obstacles_.clear(); }

void Session::set_pedal(bool pressed) {
  if (!rig_ || rig_->virtual_master() == nullptr) return;
  devices::MasterButtons b;
  b.pedal = pressed;
  rig_->virtual_master()->set_buttons(b);
}

bool Session::start_recording(const std::string& path, std::string* error) {
  if (devices_threaded()) {
    // a recording must replay bit for bit: the device ticks go back to lock-step, from t = 0
    lockstep_for_recording_ = true;
    status_.log.push_back("recording: the session restarts with the device ticks in lock-step "
                          "(a recording must replay exactly)");
    reset();
  }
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
  lockstep_for_recording_ = false;  // the device thread again from the next reset
  return ok;
}

void Session::run_until(double seconds) {
  // the small tolerance keeps run_until(1.0) from taking one extra step through rounding
  const double h = sim_->model().solver.time_step;
  while (sim_->state().time + 0.5 * h < seconds && !sim_->paused()) {
    wait_for_assistant();
    step();
  }
}

void Session::publish_assistance() {
  status_.assistance = assistant_->update(measurements(std::nullopt));
}

void Session::wait_for_assistant() {
  while (status_.assistance.busy) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    publish_assistance();
  }
}

void Session::set_mode(DriveMode mode) {
  if (mode == status_.mode) return;
  if (mode == DriveMode::Teleop && (!rig_ || status_.step > 0)) {
    status_.log.push_back(rig_ ? "teleoperation: reset to teleoperate again"
                               : "teleoperation: the scenario has no [teleop]");
    return;
  }
  if (mode == DriveMode::Manual || mode == DriveMode::Assisted || mode == DriveMode::Autonomous) {
    manual_base_ = snapshot_.needle_base;
  }
  exec_ = Execution{};
  status_.execution.settling = false;
  status_.execution.what.clear();
  status_.mode = mode;
  if (rig_) rig_->set_drive(robot_drive());
  const char* what = "scripted insertion";
  switch (mode) {
    case DriveMode::Manual: what = "manual mode: the keyboard drives the needle"; break;
    case DriveMode::Teleop: what = "teleoperation"; break;
    case DriveMode::Assisted:
      what = "assisted mode: the keyboard drives the needle, the arrow shows the suggestion";
      break;
    case DriveMode::Autonomous: what = "autonomous mode: the robot executes the suggestions"; break;
    case DriveMode::Scripted: break;
  }
  status_.log.push_back(std::string(what) + " (" + status_.assistant_method + ")");
}

bool Session::set_assistant(const std::string& method, std::string* error) {
  std::string why;
  std::unique_ptr<guidance::Assistant> a = make_assistant(method, scenario_, scripted_start(), &why);
  if (!a) {
    if (error) *error = why;
    status_.log.push_back("error: " + why);
    return false;
  }
  scenario_.assistant.method = method;
  status_.assistant_method = method;
  status_.log.push_back("assistant: " + method + " (the session restarts)");
  reset_with(std::move(a));
  return true;
}

void Session::use_assistant(std::unique_ptr<guidance::Assistant> assistant,
                            const std::string& name) {
  assistant_ = std::move(assistant);
  status_.assistant_method = name;
  make_tip_source();
  exec_ = Execution{};
}

bool Session::apply_suggestion() {
  if (status_.mode == DriveMode::Autonomous || status_.mode == DriveMode::Teleop) return false;
  if (status_.mode != DriveMode::Assisted) set_mode(DriveMode::Assisted);
  const guidance::Assistance& a = status_.assistance;
  if (!a.valid || a.stale || !a.suggestion.any) return false;
  if (a.suggestion.base_pose) {
    manual_base_ = *a.suggestion.base_pose;
    ++status_.execution.executed;
    return true;
  }
  return latch(a);
}

// Takes a suggestion for execution. Insertion counts from the entry surface (the method sees
// the tip there when it starts), so a tip still above the surface first goes down to it; a
// suggested entry point (seed 001) is accepted once, before the tip reaches the surface.
bool Session::latch(const guidance::Assistance& a) {
  const guidance::Suggestion& s = a.suggestion;
  Execution e;
  e.rotation = s.rotation;
  e.lateral = s.base_translation;
  e.pivot = s.pivot;
  e.insertion = s.insertion;
  // the scenario's settle_s when given, else the pause the method asks for
  e.settle = scenario_.assistant.settle >= 0.0 ? scenario_.assistant.settle : s.settle;
  const Eigen::Vector3d dir = scenario_.procedure.direction.normalized();
  if (last_tip_) {
    const double depth = (last_tip_->position - entry_).dot(dir);
    if (depth < 0.0 && s.insertion > 0.0) e.insertion += -depth;
    if (depth < 0.0 && a.suggested_entry && !entry_accepted_) {
      Eigen::Vector3d d = *a.suggested_entry - entry_;  // from the planned entry: the tip is
      d -= d.dot(dir) * dir;                             // above it (its samples are noisy)
      if (d.norm() > 5e-5) {
        e.lateral += d;
        e.pivot.reset();  // the entry move is a translation
        entry_ = *a.suggested_entry;
        entry_accepted_ = true;
        char line[96];
        std::snprintf(line, sizeof(line), "suggested entry accepted (%.1f mm from the planned one)",
                      units::to_mm((entry_ - scenario_.procedure.entry_point).norm()));
        status_.log.push_back(line);
      }
    }
  }
  e.active = std::abs(e.rotation) > 1e-6 || e.lateral.norm() > 1e-7 || std::abs(e.insertion) > 1e-7;
  if (!e.active) return false;
  exec_ = e;
  if (!s.text.empty()) {
    char t[32];
    std::snprintf(t, sizeof(t), "%.2f s: ", sim_->state().time);
    status_.log.push_back(t + ("executing: " + s.text));
  }
  return true;
}

// One step of the execution at the [assistant] speed limits: rotation, then the lateral motion,
// then the insertion; then the pause the method asked for. Stale assistance holds the base.
void Session::execute(double h) {
  ExecutionView& view = status_.execution;
  const double t = sim_->state().time;
  const guidance::Assistance& a = status_.assistance;
  const AssistantSettings& lim = scenario_.assistant;
  char buf[128];
  view.settling = false;
  if (a.stale) {
    view.what = "holding: the assistance is stale (no fresh tip reading)";
    return;
  }
  if (!exec_.active) {
    if (status_.mode != DriveMode::Autonomous) return;
    if (t < exec_.settle_until) {
      view.settling = true;
      std::snprintf(buf, sizeof(buf), "holding still %.1f s (the method measures at rest)",
                    exec_.settle_until - t);
      view.what = buf;
      return;
    }
    if (!a.valid || !a.suggestion.any) {
      view.what = a.valid ? "nothing suggested: holding" : "waiting for a tip reading";
      return;
    }
    if (a.suggestion.base_pose) {
      manual_base_ = *a.suggestion.base_pose;  // a continuous controller: its own limits
      view.what = "following the controller: " + a.suggestion.text;
      return;
    }
    if (!latch(a)) {
      view.what = "on target: nothing to execute";
      return;
    }
  }
  Execution& e = exec_;
  Pose& b = manual_base_;
  if (std::abs(e.rotation) > 1e-6) {
    const double d = std::clamp(e.rotation, -lim.max_rotation_speed * h, lim.max_rotation_speed * h);
    b.linear() = b.linear() * Eigen::AngleAxisd(d, Eigen::Vector3d::UnitZ()).matrix();
    e.rotation -= d;
    std::snprintf(buf, sizeof(buf), "rotating the needle, %.0f deg left", units::to_deg(e.rotation));
  } else if (e.lateral.norm() > 1e-7) {
    const double n = e.lateral.norm();
    const Eigen::Vector3d axis = b.linear().col(2);
    const double arm = e.pivot ? (*e.pivot - b.translation()).dot(axis) : 0.0;
    // a translation at the lateral speed limit; a turn about the pivot at the turn rate limit
    const double limit = arm > 1e-3 ? lim.max_turn_speed * h * arm : lim.max_lateral_speed * h;
    const Eigen::Vector3d step = e.lateral * std::min(1.0, limit / n);
    if (arm > 1e-3) {
      // a turn about the pivot that moves the base by `step`: ω × (b − p) = step with
      // b − p = −arm·axis gives ω = (step × axis) / arm
      const Eigen::Vector3d w = step.cross(axis) / arm;
      const Eigen::Matrix3d r = Eigen::AngleAxisd(w.norm(), w.normalized()).matrix();
      b.translation() = *e.pivot + r * (b.translation() - *e.pivot);
      b.linear() = r * b.linear();
    } else {
      b.translation() += step;
    }
    e.lateral -= step;
    std::snprintf(buf, sizeof(buf), "moving the base sideways, %.2f mm left", units::to_mm(e.lateral.norm()));
  } else if (std::abs(e.insertion) > 1e-7) {
    // at the procedure's insertion speed (the one the methods plan with), within the limit
    const double v = std::min(lim.max_insertion_speed, scenario_.procedure.insertion_speed);
    const double d = std::clamp(e.insertion, -v * h, v * h);
    b.translation() += b.linear().col(2) * d;
    e.insertion -= d;
    std::snprintf(buf, sizeof(buf), "%s, %.1f mm left", d >= 0.0 ? "inserting" : "retracting",
                  units::to_mm(std::abs(e.insertion)));
  } else {
    e.active = false;
    e.settle_until = t + e.settle;
    ++view.executed;
    view.what = "suggestion executed";
    return;
  }
  view.what = buf;
}

void Session::jog(const Eigen::Vector3d& translation, double rotation) {
  if (status_.mode == DriveMode::Teleop && rig_ && rig_->virtual_master()) {
    // the handle moves so that the tool would move by `translation`: master = robot axes here
    devices::VirtualMaster& m = *rig_->virtual_master();
    Pose p = m.pose();  // not read(): that is the device thread's
    const Eigen::Matrix3d robot_from_world = scripted_start().linear().transpose();
    p.translation() += robot_from_world * translation / scenario_.teleop.motion_scale;
    p.linear() = p.linear() * Eigen::AngleAxisd(rotation, Eigen::Vector3d::UnitZ()).matrix();
    m.set_pose(p);
    return;
  }
  // the operator takes over: an autonomous session becomes assisted (the arrow stays)
  if (status_.mode == DriveMode::Autonomous) set_mode(DriveMode::Assisted);
  if (status_.mode != DriveMode::Assisted) set_mode(DriveMode::Manual);
  exec_.active = false;
  manual_base_.translation() += translation;
  manual_base_.linear() =
      manual_base_.linear() * Eigen::AngleAxisd(rotation, Eigen::Vector3d::UnitZ()).matrix();
}

void Session::reset() { reset_with(nullptr); }

// Back to t = 0 running `assistant`, or (null) the scenario's method made anew.
void Session::reset_with(std::unique_ptr<guidance::Assistant> assistant) {
  sim_->reset();
  manual_base_ = sim_->state().needle_base;
  status_.tip_trail.clear();
  status_.tip_history.clear();
  status_.em_tip_history.clear();
  status_.em_tip.reset();
  status_.forces.clear();
  events_logged_ = 0;
  next_history_depth_ = 0.0;
  tracker_ = std::make_unique<devices::EmTracker>(scenario_.em_tracker);
  force_sensor_ = std::make_unique<devices::ForceSensor>(scenario_.force_sensor);
  if (!assistant) {
    // it was made from the same scenario once: it cannot fail now
    std::string why;
    assistant = make_assistant(scenario_.assistant.method, scenario_, sim_->state().needle_base, &why);
    if (!assistant) status_.log.push_back("error: " + why);
  }
  if (assistant) {
    assistant_ = std::move(assistant);
    status_.assistant_method = scenario_.assistant.method;
  }
  make_tip_source();
  last_tip_.reset();
  last_force_.reset();
  entry_ = scenario_.procedure.entry_point;
  entry_accepted_ = false;
  warned_.clear();
  exec_ = Execution{};
  status_.execution = ExecutionView{};
  status_.devices = DevicesView{};
  external_tip_.reset();  // the external source stays; its poses from before the reset go
  status_.log.push_back("reset");
  if (rig_) {
    std::string error;
    make_rig(&error);  // it was made from the same scenario once: it cannot fail now
    rig_->set_drive(robot_drive());
    start_device_thread();
  }
  direct_warned_.clear();
  score_.reset();
  publish();
}

guidance::Measurements Session::measurements(const std::optional<devices::EmSample>& fresh) const {
  const ProcedureParams& p = scenario_.procedure;
  const Eigen::Vector3d dir = p.direction.normalized();
  guidance::Measurements m;
  m.time = snapshot_.time;
  m.tip = last_tip_;
  m.tip_fresh = fresh.has_value();
  m.tip_age = last_tip_ ? snapshot_.time - last_tip_->time : 0.0;
  m.base_force = last_force_;
  // the robot's own reading of where it put the base, relative to the start pose
  m.base_pose = snapshot_.needle_base;
  const Pose start = scripted_start();
  m.insertion = (m.base_pose.translation() - start.translation()).dot(dir);
  const Eigen::Matrix3d r = start.linear().transpose() * m.base_pose.linear();
  m.rotation = std::atan2(r(1, 0), r(0, 0));
  m.entry_point = entry_;
  m.insertion_direction = dir;
  m.target = target_override_                ? *target_override_
             : scenario_.targets.empty() ? Eigen::Vector3d(p.entry_point + dir * p.insertion_depth)
                                         : scenario_.targets.front().position;
  if (scenario_.moreira.obstacle) {
    m.obstacles.push_back({*scenario_.moreira.obstacle, scenario_.moreira.obstacle_radius});
  }
  m.obstacles.insert(m.obstacles.end(), added_obstacles_.begin(), added_obstacles_.end());
  return m;
}

void Session::publish() {
  sim_->fill_snapshot(snapshot_);
  // the EM frame (tip and references; the same random streams as EmTracker::sample)
  std::optional<devices::EmSample> em;
  DevicesView& dv = status_.devices;
  if (const std::optional<devices::EmFrame> frame = tracker_->sample_frame(snapshot_)) {
    ++dv.em_frames;
    dv.em_last_time = frame->time;
    dv.em_tip_status = devices::to_string(frame->tip_status);
    dv.em_references.clear();
    dv.em_reference_poses.resize(frame->references.size(), Pose::Identity());
    dv.em_reference_seen.resize(frame->references.size(), false);
    for (size_t i = 0; i < frame->references.size(); ++i) {
      const auto& r = frame->references[i];
      dv.em_references.push_back(devices::to_string(r.status));
      if (r.status == devices::ToolStatus::kOk) {
        dv.em_reference_poses[i] = r.pose;
        dv.em_reference_seen[i] = true;
      }
    }
    if (frame->tip_status == devices::ToolStatus::kOk) {
      em = frame->tip;
    } else {
      ++dv.em_tip_missing;
    }
  }
  if (!external_tip_source_.empty()) {
    // an external tracker measures the tip (set_external_tip): the simulated sensor's tip
    // sample is dropped, and the newest external pose is this update's fresh sample
    em = external_tip_;
    external_tip_.reset();
  } else if (us_tip_) {
    // seed 004's tip tracking: the probe's detection replaces the EM tip (its references stay)
    em = us_tip_->sample(snapshot_, snapshot_.needle_base, sim_->model().needle.length,
                         scenario_.procedure.direction.normalized());
    const guidance::UsTipErrorStats& e = us_tip_->errors();
    dv.us_frames = e.frames;
    dv.us_found = e.found;
    dv.us_error_mean = e.mean();
  }
  if (dv.tip_source != tip_source_) dv.tip_source = tip_source_;  // a reset clears the view
  if (em) last_tip_ = em;
  if (auto f = force_sensor_->sample(snapshot_)) last_force_ = f;
  dv.em_rate = tracker_->params().rate;
  dv.em_noise_rms = tracker_->params().position_noise * std::sqrt(3.0);
  dv.ft_rate = force_sensor_->params().rate;
  dv.ft_samples = force_sensor_->samples();
  dv.ft_saturated = force_sensor_->saturated_samples();
  dv.has_ft = last_force_.has_value();
  if (last_force_) dv.ft = *last_force_;
  dv.ft_bias = force_sensor_->force_bias();

  const ProcedureParams& p = scenario_.procedure;
  const Eigen::Vector3d dir = p.direction.normalized();
  const guidance::Measurements m = measurements(em);
  status_.execution.active = exec_.active;  // derived: the view of exec_
  status_.assistance = assistant_->update(m);
  for (const std::string& w : status_.assistance.warnings) {
    // once per kind of warning: the same text with other numbers is not logged again
    std::string kind;
    for (char c : w) {
      if (!std::isdigit(static_cast<unsigned char>(c)) && c != '.') kind += c;
    }
    if (std::find(warned_.begin(), warned_.end(), kind) != warned_.end()) continue;
    if (warned_.size() < 64) warned_.push_back(kind);
    status_.log.push_back("assistant: " + w);
  }
  status_.time = snapshot_.time;
  status_.step = snapshot_.step;
  status_.insertion_depth = std::max(0.0, (snapshot_.needle_tip - p.entry_point).dot(dir));
  status_.target_depth = (m.target - p.entry_point).dot(dir);
  status_.target = m.target;
  status_.target_moved = target_override_.has_value();
  status_.obstacles = m.obstacles;
  if (last_tip_) status_.em_tip = last_tip_->position;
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
  if (mark && status_.tip_history.size() < 64) {
    status_.tip_history.push_back(tip);
    if (last_tip_) status_.em_tip_history.push_back(last_tip_->position);
  }

  // the score, and the recording of this step
  const bool teleop = status_.mode == DriveMode::Teleop && rig_;
  if (!score_) {
    score_ = std::make_unique<ScoreKeeper>(snapshot_, m.target, dir);  // t = 0: the rest state
  } else {
    score_->add(snapshot_, teleop ? std::optional<bool>(rig_->engaged_in_last_advance())
                                  : std::nullopt);
  }
  status_.score = score_->score();
  publish_devices();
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
