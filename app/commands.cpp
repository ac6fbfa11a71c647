#include "app/commands.h"
#include "app/experiment.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <optional>
#include <set>
#include <thread>
#include <nlohmann/json.hpp>
#include <thread>
#include <vector>

#include "app/frame.h"
#include "app/igtl_server.h"
#include "app/igtl_session.h"
#include "app/run_export.h"
#include "devices/ct_scanner.h"
#include "guidance/moreira_curvature.h"
#include "app/ui.h"
#include "app/scenario.h"
#include "app/session.h"
#include "app/sim_runner.h"
#include "sim/core/units.h"
#include "sim/mesh_io.h"
#include "sim/probe.h"

namespace acus::app {

namespace {

using Clock = std::chrono::steady_clock;

// Loads the scenario and builds the session; prints the error and sets `code` on failure.
std::unique_ptr<Session> open_session(const std::string& path, int* code,
                                      const SessionOptions& options = {}) {
  ScenarioLoad load = load_scenario(path);
  if (!load.ok()) {
    std::cerr << "acus: " << load.error << "\n";
    *code = kExitBadInput;
    return nullptr;
  }
  std::string error;
  auto session = Session::create(*load.scenario, &error, options);
  if (!session) {
    std::cerr << "acus: " << error << "\n";
    *code = kExitBadInput;
    return nullptr;
  }
  for (const auto& line : session->status().log) {
    if (line.rfind("warning", 0) == 0) std::cerr << "acus: " << path << ": " << line << "\n";
  }
  *code = kExitOk;
  return session;
}

double duration_of(const Scenario& s) {
  if (s.teleop.enabled) return teleop_duration(s);
  const auto& p = s.procedure;
  return (p.standoff + p.insertion_depth) / p.insertion_speed;
}

struct Stats {
  double min = 0, mean = 0, median = 0, max = 0, p99 = 0;  // [s]
};

nlohmann::json vec_mm(const Eigen::Vector3d& v) {
  return {units::to_mm(v.x()), units::to_mm(v.y()), units::to_mm(v.z())};
}

}  // namespace

double procedure_duration(const std::string& scenario_path) {
  ScenarioLoad load = load_scenario(scenario_path);
  return load.ok() ? duration_of(*load.scenario) : 0.0;
}

int cmd_gui(const std::string& scenario, const GuiIgtlOptions& igtl, bool scan_ct) {
  int code = 0;
  // a teleoperated scenario: the window's keys drive a virtual master
  SessionOptions gui_options;
  gui_options.operator_kind = "virtual";
  // the window: the device ticks on their own 1 kHz thread (app/teleop_rig.h, DeviceClock)
  const char* display_env = std::getenv("DISPLAY");
  const char* wayland_env = std::getenv("WAYLAND_DISPLAY");
  gui_options.device_thread = (display_env != nullptr && *display_env != '\0') ||
                              (wayland_env != nullptr && *wayland_env != '\0');
  auto session = open_session(scenario, &code, gui_options);
  if (!session) return code;
  const char* display = std::getenv("DISPLAY");
  const char* wayland = std::getenv("WAYLAND_DISPLAY");
  if ((display == nullptr || *display == '\0') && (wayland == nullptr || *wayland == '\0')) {
    // no display: the same UI, offscreen, after one simulated second
    const std::string out = "acus-gui.png";
    std::cerr << "acus: no display (DISPLAY and WAYLAND_DISPLAY are not set): rendering the UI "
                 "offscreen after 1 s of simulation instead\n";
    session->run_until(1.0);
    std::string error;
    if (write_screenshot(*session, 1280, 800, out, &error) != 0) {
      std::cerr << "acus: screenshot: " << error << "\n";
      return kExitFailure;
    }
    std::cout << out << "\n";
    return kExitOk;
  }
  std::string error;
  IgtlServerOptions igtl_options;
  igtl_options.bind = igtl.bind;
  if (igtl.port) igtl_options.port = *igtl.port;
  const int rc = run_gui(*session, &error, igtl_options, igtl.port.has_value(), scan_ct);
  if (rc != 0) std::cerr << "acus: " << error << "\n";
  return rc;
}

int cmd_mesh(const MeshOptions& o) {
  const std::string ext = std::filesystem::path(o.out).extension().string();
  if (ext != ".vtu" && ext != ".msh") {
    std::cerr << "acus: mesh: --out must end in .vtu or .msh, got " << o.out << "\n";
    return kExitBadInput;
  }
  int code = 0;
  auto session = open_session(o.scenario, &code);
  if (!session) return code;
  session->run_until(o.seconds);
  const sim::Model& model = session->simulation().model();
  const sim::State& state = session->simulation().state();
  std::string error;
  if (ext == ".vtu") {
    error = sim::write_vtu(o.out, model.mesh, &state.x, &state.tet_von_mises);
  } else {
    std::vector<std::string> names;
    for (const auto& layer : model.layers) names.push_back(layer.name);
    error = sim::write_msh(o.out, model.mesh, names);
  }
  if (!error.empty()) {
    std::cerr << "acus: mesh: " << error << "\n";
    return kExitBadInput;
  }
  std::cout << o.out << ": " << model.mesh.nodes.cols() << " nodes, " << model.mesh.tets.size()
            << " tetrahedra" << (ext == ".vtu" ? ", state at t = " : ", rest mesh in metres")
            << (ext == ".vtu" ? std::to_string(state.time) + " s" : std::string()) << "\n";
  return session->simulation().paused() ? kExitFailure : kExitOk;
}

// The window's way of running (SimulationRunner paced to real time, the device ticks on their
// own 1 kHz thread) for `seconds` of simulated time; prints the device loop's statistics.
bool run_like_the_window(Session& session, double seconds) {
  {
    SimulationRunner runner(session, /*running=*/true, Pacing::RealTime);
    // bounded: a simulation that pauses on an error never gets there
    const auto deadline = Clock::now() + std::chrono::duration<double>(4.0 * seconds + 10.0);
    while (Clock::now() < deadline) {
      runner.update();
      if (runner.latest().status.time + 1e-9 >= seconds) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  }  // the simulation thread joined; the device thread keeps running with the session
  const SessionStatus& st = session.status();
  const devices::DeviceLoopStats& l = st.devices.loop;
  std::printf("device thread   %llu ticks (%s), %.2f s simulated in %lld steps\n",
              static_cast<unsigned long long>(l.ticks), l.realtime ? "SCHED_FIFO" : "normal scheduling",
              st.time, static_cast<long long>(st.step));
  std::printf("period          p50 %.3f ms, p99 %.3f ms, p99.9 %.3f ms, max %.3f ms\n",
              1e3 * l.period.p50, 1e3 * l.period.p99, 1e3 * l.period.p999, 1e3 * l.period.max);
  std::printf("late > 1 ms     %llu ticks, %llu instants skipped\n",
              static_cast<unsigned long long>(l.late), static_cast<unsigned long long>(l.skipped));
  return st.time + 1e-9 >= seconds;
}

int cmd_screenshot(const ScreenshotOptions& o) {
  int code = 0;
  SessionOptions so;
  if (o.device_thread) {
    so.operator_kind = "virtual";  // the window's master
    so.device_thread = true;
  }
  auto session = open_session(o.scenario, &code, so);
  if (!session) return code;
  if (o.device_thread) {
    if (!session->devices_threaded()) {
      std::cerr << "acus: screenshot: --device-thread needs a scenario with [teleop]: "
                << o.scenario << " has none\n";
      return kExitBadInput;
    }
    if (!run_like_the_window(*session, o.seconds)) {
      std::cerr << "acus: screenshot: the simulation did not reach " << o.seconds << " s\n";
    }
  } else {
    session->run_until(o.seconds);
  }
  std::string error;
  render::DrawOptions options;
  if (o.cut == "off") options.cut = render::CutPlane::Off;
  if (o.cut == "sagittal") options.cut = render::CutPlane::Sagittal;
  if (o.cut == "axial") options.cut = render::CutPlane::Axial;
  if (o.cut == "facing") options.cut = render::CutPlane::Facing;
  std::optional<render::OrbitCamera> camera;
  if (!o.view.empty()) {
    const render::CameraPreset preset = o.view == "front"    ? render::CameraPreset::Front
                                        : o.view == "side"   ? render::CameraPreset::Side
                                        : o.view == "top"    ? render::CameraPreset::Top
                                        : o.view == "needle" ? render::CameraPreset::Needle
                                                             : render::CameraPreset::Oblique;
    camera.emplace();
    const sim::Snapshot& snap = session->snapshot();
    frame_tissue(compute_layout(static_cast<float>(o.width), static_cast<float>(o.height)), snap,
                 *camera);
    render::apply_preset(*camera, preset, snap.needle_base.linear().col(2).cast<float>());
  }
  UiFrame f;
  f.status = &session->status();
  f.snapshot = &session->snapshot();
  f.scenario = &session->scenario();
  f.devices_tab = o.device_thread;
  ImagingView imaging;
  if (o.ct) {
    // the GUI's scan and registration (app/ct_imaging.h), here on this thread
    char label[48];
    std::snprintf(label, sizeof(label), "now, t = %.2f s", session->snapshot().time);
    std::string last_stage;
    auto image = std::make_shared<const CtImage>(scan_and_register(
        session->snapshot(), session->scenario(), measured_references(session->status().devices),
        label, [&](double fr, std::string_view stage) {
          if (stage == last_stage) return;
          last_stage = stage;
          std::fprintf(stderr, "acus: screenshot: CT %3.0f%% %.*s\n", 100.0 * fr,
                       static_cast<int>(stage.size()), stage.data());
        }));
    if (!image->volume) {
      std::cerr << "acus: screenshot: " << o.scenario << ": [devices.ct]: " << image->error << "\n";
      return kExitBadInput;
    }
    const Eigen::Vector3i& d = image->volume->dims;
    std::fprintf(stderr,
                 "acus: screenshot: CT %d x %d x %d voxels, %d of %d markers, ICP RMS (eq. 12) "
                 "%.3f mm, scan and registration %.2f s%s%s\n",
                 d.x(), d.y(), d.z(), image->markers_found, image->markers_expected,
                 units::to_mm(image->icp_rms), image->seconds, image->error.empty() ? "" : "; ",
                 image->error.c_str());
    imaging.image = image;
    f.imaging = &imaging;
    f.imaging_tab = !o.device_thread;
  }
  if (write_ui_png(f, o.width, o.height, o.out, &error, &options, camera ? &*camera : nullptr) != 0) {
    std::cerr << "acus: screenshot: " << error << "\n";
    return kExitFailure;
  }
  std::cout << o.out << "\n";
  return kExitOk;
}

int cmd_run(const RunOptions& o) {
  int code = 0;
  {
    // output directories first: a bad one fails before the run, not after it
    std::string error;
    if ((o.plots && !prepare_output_dir(*o.plots, "--plots", &error)) ||
        (o.csv && !prepare_output_dir(*o.csv, "--csv", &error))) {
      std::cerr << "acus: run: " << error << "\n";
      return kExitBadInput;
    }
  }
  auto session = open_session(o.scenario, &code);
  if (!session) return code;
  const double seconds = o.seconds > 0.0 ? o.seconds : duration_of(session->scenario());
  if (o.record) {
    std::string error;
    if (!session->start_recording(*o.record, &error)) {
      std::cerr << "acus: " << error << "\n";
      return kExitBadInput;
    }
  }
  // OpenIGTLink (issue 8 item 6): the server thread streams the state; received TRANSFORMs
  // are applied here, between steps; the run is paced to real time for a live view
  std::unique_ptr<IgtlServer> igtl;
  IgtlPublisher igtl_publisher;
  std::set<std::string> igtl_ignored;
  if (o.igtl_port) {
    IgtlServerOptions io;
    io.port = *o.igtl_port;
    io.bind = o.igtl_bind;
    std::string error;
    igtl = IgtlServer::start(io, &error);
    if (!igtl) {
      std::cerr << "acus: " << error << "\n";
      return kExitBadInput;
    }
    if (o.igtl_ct) {
      // the pre-operative scan and seed 003's registration against the EM references measured
      // at the start (app/ct_imaging.h), as the GUI's Imaging tab does
      const CtImage scan =
          scan_and_register(session->snapshot(), session->scenario(),
                            measured_references(session->status().devices), "pre-op");
      if (!scan.volume) {
        std::cerr << "acus: " << o.scenario << ": [devices.ct]: " << scan.error << "\n";
        return kExitBadInput;
      }
      const Eigen::Vector3i& d = scan.volume->dims;
      std::fprintf(stderr, "acus: igtl: CT %d x %d x %d voxels scanned in %.2f s, served as IMAGE 'CT'\n",
                   d.x(), d.y(), d.z(), scan.seconds);
      if (scan.registered) {
        std::fprintf(stderr, "acus: igtl: %d of %d markers, ICP RMS (eq. 12, seed 003) %.3f mm, "
                     "served as TRANSFORM 'CtToEm'\n", scan.markers_found, scan.markers_expected,
                     units::to_mm(scan.icp_rms));
      } else {
        std::fprintf(stderr, "acus: igtl: CT %s (no TRANSFORM 'CtToEm')\n", scan.error.c_str());
      }
      serve_ct(*igtl, session->scenario(), scan);
    }
    igtl->publish(igtl_publisher.frame(session->scenario(), session->snapshot(), session->status()));
  }
  const auto t0 = Clock::now();
  std::vector<double> step_s;
  std::map<std::string, std::vector<double>> stage_s;
  const double h = session->simulation().model().solver.time_step;
  // every step's tip and base force (issue 4 item 4)
  nlohmann::json tip_trajectory = nlohmann::json::array();
  nlohmann::json base_force = nlohmann::json::array();
  // the same series (and more) for --csv and --plots (app/run_export.h)
  RunSeries series;
  series.name = session->status().scenario_name;
  series.entry = session->scenario().procedure.entry_point;
  series.axis = session->scenario().procedure.direction.normalized();
  series.assistant = session->status().assistant_method;
  const bool keep_series = o.plots || o.csv;
  int constraint_not_converged = 0;
  while (session->snapshot().time + 0.5 * h < seconds && !session->simulation().paused()) {
    session->wait_for_assistant();  // a planning assistant first (headless)
    if (igtl) {
      for (const IgtlIncoming& in : igtl->take_incoming()) {
        const std::string line = apply_igtl(*session, in, &igtl_ignored);
        if (!line.empty()) {
          session->log(line);
          std::cerr << "acus: " << line << "\n";
        }
      }
      const auto due = t0 + std::chrono::duration_cast<Clock::duration>(
                                std::chrono::duration<double>(session->snapshot().time));
      std::this_thread::sleep_until(due);  // real time
    }
    session->step();
    if (igtl) igtl->publish(igtl_publisher.frame(session->scenario(), session->snapshot(), session->status()));
    const sim::Snapshot& snap = session->snapshot();
    step_s.push_back(snap.step_seconds);
    for (const auto& st : snap.stages) stage_s[st.name].push_back(st.seconds);
    if (o.report) {
      tip_trajectory.push_back(
          {{"t_s", snap.time}, {"tip_m", {snap.needle_tip.x(), snap.needle_tip.y(), snap.needle_tip.z()}}});
      base_force.push_back(
          {{"t_s", snap.time}, {"force_n", {snap.base_force.x(), snap.base_force.y(), snap.base_force.z()}}});
    }
    if (keep_series) {
      const SessionStatus& now = session->status();
      RunSample rs;
      rs.time = snap.time;
      rs.tip = snap.needle_tip;
      rs.force = snap.base_force;
      rs.needle_axis = snap.needle_base.linear().col(2);
      rs.depth = now.insertion_depth;
      rs.target = now.target;
      rs.tracked = now.assistance.valid;
      rs.tracked_distance = now.assistance.tip_target_distance;
      series.samples.push_back(rs);
    }
    constraint_not_converged += !snap.constraint_converged;
  }
  const double wall = std::chrono::duration<double>(Clock::now() - t0).count();
  if (o.record) {
    std::string error;
    if (!session->finish_recording(&error)) {
      std::cerr << "acus: " << error << "\n";
      return kExitFailure;
    }
  }
  const SessionStatus& st = session->status();
  const sim::Model& model = session->simulation().model();

  std::printf("scenario        %s (%s)\n", st.scenario_name.c_str(), o.scenario.c_str());
  std::printf("model           %ld nodes, %zu tetrahedra, %zu layers\n",
              static_cast<long>(model.mesh.nodes.cols()), model.mesh.tets.size(),
              model.layers.size());
  std::printf("simulated       %.3f s in %ld steps (%.3f s wall, real-time factor %.1f)\n",
              st.time, static_cast<long>(st.step), wall, wall > 0 ? st.time / wall : 0.0);
  std::printf("insertion depth %.2f mm (target depth %.2f mm)\n", units::to_mm(st.insertion_depth),
              units::to_mm(st.target_depth));
  if (st.assistance.valid) {
    std::printf("tip-target      %.2f mm (tracked), predicted miss %.2f mm\n",
                units::to_mm(st.assistance.tip_target_distance),
                units::to_mm(st.assistance.predicted_miss));
  }
  if (st.mode == DriveMode::Autonomous || st.mode == DriveMode::Assisted) {
    std::printf("assistant       %s, %s: %d suggestions executed; now: %s\n",
                st.assistant_method.c_str(),
                st.mode == DriveMode::Autonomous ? "autonomous" : "assisted",
                st.execution.executed,
                st.execution.what.empty() ? "idle" : st.execution.what.c_str());
  }
  std::cout.flush();
  print_score(st.score, std::cout);
  std::cout.flush();

  if (o.report) {
    nlohmann::json j;
    j["scenario"] = o.scenario;
    j["name"] = st.scenario_name;
    j["model"] = {{"nodes", model.mesh.nodes.cols()},
                  {"tetrahedra", model.mesh.tets.size()},
                  {"surface_triangles", model.surface.size()},
                  {"fixed_nodes", model.fixed_nodes.size()},
                  {"layers", model.layers.size()}};
    j["simulated_s"] = st.time;
    j["steps"] = st.step;
    j["wall_s"] = wall;
    j["real_time_factor"] = wall > 0 ? st.time / wall : 0.0;
    j["insertion_depth_mm"] = units::to_mm(st.insertion_depth);
    j["target_depth_mm"] = units::to_mm(st.target_depth);
    j["needle_tip_mm"] = vec_mm(session->snapshot().needle_tip);
    j["assistant"] = {{"method", st.assistant_method},
                      {"suggestions_executed", st.execution.executed},
                      {"log", [&] {
                         nlohmann::json lines = nlohmann::json::array();
                         for (const std::string& l : st.log) {
                           if (l.find(": executing: ") != std::string::npos ||
                               l.rfind("assistant: ", 0) == 0 ||
                               l.rfind("suggested entry", 0) == 0) {
                             lines.push_back(l);
                           }
                         }
                         return lines;
                       }()}};
    if (st.assistance.valid) {
      j["tracked_tip_target_distance_mm"] = units::to_mm(st.assistance.tip_target_distance);
      j["predicted_miss_mm"] = units::to_mm(st.assistance.predicted_miss);
    }
    nlohmann::json stages = nlohmann::json::object();
    for (const auto& [name, v] : stage_s) stages[name] = {{"median_ms", 1e3 * percentile(v, 0.5)}};
    j["timing"] = {{"step_median_ms", 1e3 * percentile(step_s, 0.5)},
                   {"step_p95_ms", 1e3 * percentile(step_s, 0.95)},
                   {"stages", stages}};
    nlohmann::json probes = nlohmann::json::array();
    const sim::State& state = session->simulation().state();
    for (const sim::Probe& p : model.probes) {
      const Eigen::Vector3d u = sim::probe_displacement(model.mesh, state, p);
      probes.push_back({{"name", p.name},
                        {"element", p.tet},
                        {"displacement_m", {u.x(), u.y(), u.z()}},
                        {"von_mises_pa", sim::probe_von_mises(state, p)}});
    }
    j["probes"] = probes;
    j["solver"] = {{"mode", model.solver.mode == sim::IntegrationMode::Static ? "static" : "dynamic"},
                   {"refactor", sim::refactor_policy_name(model.solver.tissue.refactor)},
                   {"paused", session->simulation().paused()},
                   {"problem", session->snapshot().problem},
                   {"retried_steps", session->simulation().retried_steps()}};
    j["score"] = score_json(st.score);
    if (st.teleop.enabled) {
      j["teleop"] = {{"robot", st.teleop.robot},
                     {"operator", st.teleop.operator_kind},
                     {"state", std::string(devices::to_string(st.teleop.state))},
                     {"ticks", st.teleop.ticks},
                     {"commands_applied", st.teleop.commands_applied},
                     {"clamped_commands", st.teleop.clamped_commands},
                     {"watchdog_trips", st.teleop.watchdog_trips},
                     {"joints", st.teleop.joints},
                     {"fault", st.teleop.fault}};
    }
    j["log"] = st.log;
    j["tip_trajectory"] = std::move(tip_trajectory);
    j["base_force"] = std::move(base_force);
    nlohmann::json events = nlohmann::json::array();
    for (const sim::SimEvent& e : session->snapshot().events) {
      nlohmann::json je = {{"t_s", e.t_s}, {"kind", e.kind}, {"depth_m", e.depth_m},
                           {"material_depth_m", e.material_depth_m}};
      if (e.layer >= 0) je["layer"] = e.layer_name;
      if (e.rupture) je["rupture"] = true;
      events.push_back(std::move(je));
    }
    j["events"] = std::move(events);
    j["constraints"] = {{"rows", session->snapshot().constraint_rows},
                        {"steps_not_converged", constraint_not_converged}};
    std::ofstream f(*o.report);
    if (!f) {
      std::cerr << "acus: " << *o.report << ": cannot write the report\n";
      return kExitBadInput;
    }
    f << j.dump(2) << "\n";
  }
  if (keep_series) {
    series.events = session->snapshot().events;
    // seed 004's radius estimates: only its assistant keeps them
    if (const auto* m = dynamic_cast<const guidance::moreira::MoreiraAssistant*>(session->assistant())) {
      series.curvature = m->curvature_history();
    }
    std::string error;
    std::vector<std::string> written;
    if ((o.csv && !write_run_csv(series, *o.csv, &written, &error)) ||
        (o.plots && !write_run_plots(series, *o.plots, &written, &error))) {
      std::cerr << "acus: run: " << error << "\n";
      return kExitBadInput;
    }
    for (const std::string& w : written) std::printf("wrote           %s\n", w.c_str());
  }
  if (o.screenshot) {
    std::string error;
    if (write_screenshot(*session, o.width, o.height, *o.screenshot, &error) != 0) {
      std::cerr << "acus: screenshot: " << error << "\n";
      return kExitFailure;
    }
  }
  if (session->simulation().paused()) {
    // the report and screenshot show the state the simulation stopped in
    std::cerr << "acus: " << o.scenario << ": " << session->simulation().last_report().problem
              << "\n";
    return kExitFailure;
  }
  return kExitOk;
}

int cmd_bench(const BenchOptions& o) {
  int code = 0;
  auto session = open_session(o.scenario, &code);
  if (!session) return code;
  std::vector<double> step_s, publish_s;
  std::map<std::string, std::vector<double>> stage_s;
  const double warmup = o.warmup > 0.0 ? o.warmup : session->scenario().bench_warmup;
  if (warmup > 0.0) session->run_until(warmup);  // e.g. insert the needle first
  if (session->simulation().paused()) {
    std::cerr << "acus: bench: " << o.scenario << ": " << session->snapshot().problem << "\n";
    return kExitFailure;
  }
  double rows = 0.0;
  for (int i = 0; i < o.steps; ++i) {
    const auto t0 = Clock::now();
    session->step();  // the simulation step, then publishing the snapshot and the devices
    const double total = std::chrono::duration<double>(Clock::now() - t0).count();
    step_s.push_back(session->snapshot().step_seconds);
    publish_s.push_back(total - session->snapshot().step_seconds);
    for (const auto& st : session->snapshot().stages) stage_s[st.name].push_back(st.seconds);
    rows += session->snapshot().constraint_rows / static_cast<double>(o.steps);
  }
  stage_s["publish"] = publish_s;
  // the compliance cache against every column recomputed with the tissue's current factor
  const double cc_error = session->simulation().compliance_error();
  auto summary = [](const std::vector<double>& v) {
    Stats s;
    s.min = *std::min_element(v.begin(), v.end());
    s.max = *std::max_element(v.begin(), v.end());
    for (double x : v) s.mean += x / static_cast<double>(v.size());
    s.median = percentile(v, 0.5);
    s.p99 = percentile(v, 0.99);
    return s;
  };
  const sim::Model& model = session->simulation().model();
  const long nodes = static_cast<long>(model.mesh.nodes.cols());
  const Stats total = summary(step_s);
  std::vector<double> frame_s;
  if (o.frames > 0) {
    std::string error;
    if (time_offscreen_frames(*session, o.width, o.height, o.frames, &frame_s, &error) != 0) {
      std::cerr << "acus: bench: " << error << "\n";
      return kExitFailure;
    }
    if (frame_s.size() > 1) frame_s.erase(frame_s.begin());  // the first frame uploads buffers
  }
  if (o.json) {
    nlohmann::json j;
    j["scenario"] = o.scenario;
    j["steps"] = o.steps;
    j["nodes"] = nodes;
    j["elements"] = model.mesh.tets.size();
    j["dofs"] = 3 * nodes;
    j["constraint_rows"] = rows;
    j["cc_relative_error"] = cc_error;
    j["warmup_s"] = warmup;
    j["threads"] = model.solver.tissue.threads;
    nlohmann::json stages = nlohmann::json::object();
    for (const auto& [name, v] : stage_s) {
      const Stats s = summary(v);
      stages[name] = {{"min_ms", 1e3 * s.min},
                      {"mean_ms", 1e3 * s.mean},
                      {"median_ms", 1e3 * s.median},
                      {"max_ms", 1e3 * s.max}};
    }
    j["stages"] = stages;
    j["total"] = {{"mean_ms", 1e3 * total.mean},
                  {"median_ms", 1e3 * total.median},
                  {"p99_ms", 1e3 * total.p99},
                  {"hz", total.mean > 0 ? 1.0 / total.mean : 0.0}};
    if (!frame_s.empty()) {
      const Stats f = summary(frame_s);
      j["frame"] = {{"width", o.width},         {"height", o.height},
                    {"frames", frame_s.size()}, {"min_ms", 1e3 * f.min},
                    {"mean_ms", 1e3 * f.mean},  {"median_ms", 1e3 * f.median},
                    {"max_ms", 1e3 * f.max}};
    }
    std::cout << j.dump(2) << "\n";
    return kExitOk;
  }
  std::printf("%s: %ld nodes, %zu elements, %ld DOF, %d steps, %d thread%s\n", o.scenario.c_str(),
              nodes, model.mesh.tets.size(), 3 * nodes, o.steps, model.solver.tissue.threads,
              model.solver.tissue.threads == 1 ? "" : "s");
  std::printf("constraint rows %.1f (mean), warm-up %.2f s, CC relative error %.2e\n", rows,
              warmup, cc_error);
  // seed 000's timing table: min, mean, max and share of the mean step; the tissue's
  // sub-stages of FM (assemble, factorise, solve) are indented
  std::printf("%-22s %10s %10s %10s %10s %7s\n", "stage [ms]", "min", "mean", "median", "max", "%");
  const char* order[] = {"FM", "assemble", "factorise", "solve", "CD", "CC", "SC", "correction"};
  std::vector<std::string> names;
  for (const char* n : order) {
    if (stage_s.count(n)) names.push_back(n);
  }
  for (const auto& [name, v] : stage_s) {
    if (std::find(names.begin(), names.end(), name) == names.end()) names.push_back(name);
  }
  for (const std::string& name : names) {
    const Stats s = summary(stage_s[name]);
    const bool sub = name == "assemble" || name == "factorise" || name == "solve";
    std::printf("%-22s %10.4f %10.4f %10.4f %10.4f %6.1f%%\n", (sub ? "  " + name : name).c_str(),
                1e3 * s.min, 1e3 * s.mean, 1e3 * s.median, 1e3 * s.max,
                total.mean > 0 ? 100.0 * s.mean / total.mean : 0.0);
  }
  std::printf("%-22s %10.4f %10.4f %10.4f %10.4f  (p99 %.4f ms, %.0f Hz)\n", "step (total)",
              1e3 * total.min, 1e3 * total.mean, 1e3 * total.median, 1e3 * total.max,
              1e3 * total.p99, total.mean > 0 ? 1.0 / total.mean : 0.0);
  if (!frame_s.empty()) {
    const Stats f = summary(frame_s);
    std::printf("%-22s %10.4f %10.4f %10.4f %10.4f  (%dx%d, %zu frames, offscreen)\n",
                "UI frame", 1e3 * f.min, 1e3 * f.mean, 1e3 * f.median, 1e3 * f.max, o.width,
                o.height, frame_s.size());
  }
  return kExitOk;
}

}  // namespace acus::app
