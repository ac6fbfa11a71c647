// acus: the command line. `acus` alone is `acus gui assets/scenarios/default.toml`.
// Exit codes: 0 success, 1 runtime failure, 2 bad file or argument.

#include <CLI/CLI.hpp>
#include <filesystem>
#include <iostream>
#include <string>

#include "app/commands.h"
#include "app/ct_command.h"
#include "app/us_command.h"
#include "app/experiment.h"
#include "app/replay_commands.h"
#include "app/teleop_commands.h"

namespace {

constexpr const char* kDefaultScenario = "assets/scenarios/default.toml";

// Accepts an existing regular file; the scenario loader gives the detailed messages.
std::string existing_file(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return "file not found: " + path;
  return {};
}

}  // namespace

int main(int argc, char** argv) {
  using namespace acus::app;
  CLI::App cli{
      "Acus: real-time simulation of robot-assisted flexible-needle insertion into layered "
      "tissue.\nWith no subcommand, opens the GUI on " + std::string(kDefaultScenario) + "."};
  cli.require_subcommand(0, 1);
  cli.set_version_flag("--version", "acus 0.1.0");

  // the default scenario relative to the working directory, else to the source tree
  std::string gui_scenario = kDefaultScenario;
#ifdef ACUS_SOURCE_DIR
  if (!std::filesystem::exists(gui_scenario)) {
    gui_scenario = std::string(ACUS_SOURCE_DIR) + "/" + kDefaultScenario;
  }
#endif
  auto* gui = cli.add_subcommand("gui", "Open the desktop window on a scenario");
  gui->add_option("scenario", gui_scenario, "Scenario file (TOML)")
      ->check(CLI::Validator(existing_file, "FILE"));
  GuiIgtlOptions gui_igtl;
  gui->add_option("--igtl", gui_igtl.port,
                  "Start the OpenIGTLink server for 3D Slicer on this port at launch (18944 is "
                  "Slicer's default; Controls starts and stops it)")
      ->check(CLI::Range(0, 65535));
  gui->add_option("--igtl-bind", gui_igtl.bind, "Address the OpenIGTLink server listens on")
      ->capture_default_str();
  bool gui_ct = false;
  gui->add_flag("--ct", gui_ct,
                "Start a pre-operative CT scan at launch (the Imaging tab; the slice views show "
                "the CT once it is registered)");

  RunOptions run;
  auto* run_cmd = cli.add_subcommand("run", "Run a scenario headless and print a summary");
  run_cmd->add_option("scenario", run.scenario, "Scenario file (TOML)")
      ->required()
      ->check(CLI::Validator(existing_file, "FILE"));
  run_cmd->add_option("--seconds", run.seconds, "Simulated duration [s] (default: the whole procedure)")
      ->check(CLI::Range(0.0, 3600.0));
  run_cmd->add_option("--report", run.report, "Write a JSON report to this file");
  run_cmd->add_option("--screenshot", run.screenshot, "Write a PNG of the final state");
  run_cmd->add_option("--record", run.record,
                      "Record the session (master, slave, forces, steps) to this file for acus replay");
  run_cmd->add_option("--plots", run.plots,
                      "Write PNG plots of the run into this directory (force against depth and "
                      "time, tip-target distance, tip path, curvature estimates)");
  run_cmd->add_option("--csv", run.csv,
                      "Write the report's series as CSV into this directory (tip_trajectory, "
                      "base_force, events, curvature)");
  run_cmd->add_option("--igtl", run.igtl_port,
                      "Serve OpenIGTLink on this port (3D Slicer: OpenIGTLinkIF, client, "
                      "localhost:PORT): needle tip, base, target and EM references as TRANSFORM "
                      "(RAS, mm), STATUS, events as STRING; a TRANSFORM 'Target' moves the target. "
                      "The run is paced to real time")
      ->check(CLI::Range(0, 65535));
  run_cmd->add_option("--igtl-bind", run.igtl_bind, "Address the OpenIGTLink server listens on")
      ->capture_default_str();
  run_cmd->add_flag("--igtl-ct", run.igtl_ct,
                    "With --igtl: scan the scene with the simulated CT first and serve it as IMAGE 'CT'");
  run_cmd->add_option("--width", run.width, "Screenshot width [px]")->check(CLI::Range(64, 8192));
  run_cmd->add_option("--height", run.height, "Screenshot height [px]")->check(CLI::Range(64, 8192));

  ScreenshotOptions shot;
  auto* shot_cmd = cli.add_subcommand("screenshot", "Render the whole UI offscreen to a PNG");
  shot_cmd->add_option("scenario", shot.scenario, "Scenario file (TOML)")
      ->required()
      ->check(CLI::Validator(existing_file, "FILE"));
  shot_cmd->add_option("--out", shot.out, "Output PNG file")->required();
  shot_cmd->add_option("--width", shot.width, "Width [px]")->check(CLI::Range(64, 8192));
  shot_cmd->add_option("--height", shot.height, "Height [px]")->check(CLI::Range(64, 8192));
  shot_cmd->add_option("--view", shot.view, "Camera preset")
      ->check(CLI::IsMember({"front", "side", "top", "needle", "oblique"}));
  shot_cmd->add_option("--cut", shot.cut, "Cut plane through the needle axis")
      ->check(CLI::IsMember({"off", "auto", "sagittal", "axial", "facing"}));
  shot_cmd->add_option("--seconds", shot.seconds, "Simulated time before the picture [s]")
      ->check(CLI::Range(0.0, 3600.0));
  shot_cmd->add_flag("--device-thread", shot.device_thread,
                     "[teleop]: run as the window does (real-time pacing, the 1 kHz device "
                     "thread), print its period statistics, show the Devices tab");
  shot_cmd->add_flag("--ct", shot.ct,
                     "Scan the scene with the simulated CT ([devices.ct]) before the picture, "
                     "register it over the markers and show the CT slice views");

  MeshOptions mesh;
  auto* mesh_cmd = cli.add_subcommand(
      "mesh", "Write the scenario's mesh: .vtu with displacement, layer and von Mises, or .msh");
  mesh_cmd->add_option("scenario", mesh.scenario, "Scenario file (TOML)")
      ->required()
      ->check(CLI::Validator(existing_file, "FILE"));
  mesh_cmd->add_option("--out", mesh.out, "Output file (.vtu or .msh)")->required();
  mesh_cmd->add_option("--seconds", mesh.seconds, "Simulated time before writing [s]")
      ->check(CLI::Range(0.0, 3600.0));

  BenchOptions bench;
  auto* bench_cmd = cli.add_subcommand("bench", "Time the simulation step (median, p95 per stage)");
  bench_cmd->add_option("scenario", bench.scenario, "Scenario file (TOML)")
      ->required()
      ->check(CLI::Validator(existing_file, "FILE"));
  bench_cmd->add_option("--steps", bench.steps, "Number of steps")->check(CLI::Range(1, 1000000));
  bench_cmd->add_option("--warmup-seconds", bench.warmup,
                        "Simulated seconds run untimed before the timed steps (default: the "
                        "scenario's [bench] warmup_s, else 0)")
      ->check(CLI::Range(0.0, 3600.0));
  bench_cmd->add_flag("--json", bench.json, "Print JSON instead of a table");
  bench_cmd->add_option("--frames", bench.frames, "Also time N offscreen UI frames (OSMesa)")
      ->check(CLI::Range(0, 100000));
  bench_cmd->add_option("--width", bench.width, "Frame width [px]")->check(CLI::Range(64, 8192));
  bench_cmd->add_option("--height", bench.height, "Frame height [px]")->check(CLI::Range(64, 8192));

  // teleoperation ends (app/teleop_commands.h)
  auto add_link_options = [](CLI::App* c, TeleopRunOptions& r) {
    c->add_option("--seconds", r.seconds, "Run time [s]")->check(CLI::Range(0.1, 3600.0));
    c->add_option("--latency", r.latency_ms, "Injected latency of sent packets [ms]")->check(CLI::Range(0.0, 1000.0));
    c->add_option("--jitter", r.jitter_ms, "Injected jitter of sent packets [ms]")->check(CLI::Range(0.0, 1000.0));
    c->add_option("--loss", r.loss, "Injected loss probability of sent packets")->check(CLI::Range(0.0, 1.0));
    c->add_option("--seed", r.seed, "Seed of the impairments and the operator's tremor");
    c->add_flag("!--no-realtime", r.realtime, "Do not ask for SCHED_FIFO");
  };
  MasterOptions master;
  auto* master_cmd = cli.add_subcommand(
      "master", "Teleoperation master: the scripted operator on a simulated haptic master");
  master_cmd->add_option("--connect", master.connect, "Slave address HOST:PORT")->required();
  master_cmd->add_option("--mode", master.mode, "Command mode: absolute or increment");
  master_cmd->add_option("--travel", master.travel_mm, "Scripted insertion stroke at the master [mm]")
      ->check(CLI::Range(0.0, 65.0));
  add_link_options(master_cmd, master.run);
  SlaveOptions slave;
  auto* slave_cmd = cli.add_subcommand("slave", "Teleoperation slave: the simulated needle driver");
  slave_cmd->add_option("--listen", slave.listen, "Address to listen on HOST:PORT")->capture_default_str();
  slave_cmd->add_option("--scale", slave.scale, "Motion scaling master -> slave")->check(CLI::Range(0.01, 10.0));
  add_link_options(slave_cmd, slave.run);

  ExperimentOptions experiment;
  auto* exp_cmd = cli.add_subcommand(
      "experiment", "Run a steering method's paper protocol headless and compare with the paper");
  exp_cmd->add_option("name", experiment.name, "Experiment name (see --list)");
  exp_cmd->add_flag("--list", experiment.list, "List the experiments");
  exp_cmd->add_option("--runs", experiment.runs, "Runs per case (default: the protocol's)")
      ->check(CLI::Range(1, 10000));
  exp_cmd->add_option("--seed", experiment.seed, "Seed of every random stream")
      ->capture_default_str();
  exp_cmd->add_flag("--json", experiment.json, "Print JSON instead of a markdown table");
  exp_cmd->add_option("--out", experiment.out_dir, "Directory for the plots (PNG)");
  exp_cmd->add_option("--tracker", experiment.tracker,
                      "moreira-curvature: tip source, em or ultrasound (default: each case's [moreira] tracker)")
      ->check(CLI::IsMember({"em", "ultrasound"}));
  ReplayOptions replay;
  auto* replay_cmd = cli.add_subcommand(
      "replay", "Replay a recorded session into its scenario, check it is reproduced, print the score");
  replay_cmd->add_option("file", replay.file, "Recording (from acus run --record)")
      ->required()
      ->check(CLI::Validator(existing_file, "FILE"));
  replay_cmd->add_option("--scenario", replay.scenario,
                         "Replay into this scenario file instead of the recorded one")
      ->check(CLI::Validator(existing_file, "FILE"));
  replay_cmd->add_option("--report", replay.report, "Write a JSON report to this file");
  replay_cmd->add_option("--csv", replay.csv,
                         "Write the recording's records as CSV into this directory (recording, "
                         "steps, ticks, events), then replay");

  CtOptions ct;  // issue 8: simulated CT (app/ct_command.h)
  auto* ct_cmd = cli.add_subcommand("ct", "Scan the scenario with the simulated CT: NRRD or DICOM series");
  ct_cmd->add_option("scenario", ct.scenario, "Scenario file (TOML)")->required()->check(CLI::Validator(existing_file, "FILE"));
  ct_cmd->add_option("--out", ct.out, "scan.nrrd, or DIR/ for a DICOM series")->required();
  ct_cmd->add_option("--seconds", ct.seconds, "Simulated time before the scan [s]")->check(CLI::Range(0.0, 3600.0));
  ct_cmd->add_option("--voxel-mm", ct.voxel_mm, "Voxel edge [mm] (default: the scenario's, 0.46)");

  UsOptions us;  // issue 8: simulated ultrasound and tip detection (app/us_command.h)
  auto* us_cmd = cli.add_subcommand(
      "us", "Run the scenario with the simulated ultrasound probe: tip detection error and a B-mode PNG");
  us_cmd->add_option("scenario", us.scenario, "Scenario file (TOML)")->required()->check(CLI::Validator(existing_file, "FILE"));
  us_cmd->add_option("--seconds", us.seconds, "Simulated time [s]")->check(CLI::Range(0.0, 3600.0));
  us_cmd->add_option("--out", us.out, "PNG of the last frame with the detection drawn");

  try {
    cli.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return cli.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return cli.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return cli.exit(e);
  } catch (const CLI::ParseError& e) {
    std::cerr << "acus: " << e.what() << "\nRun 'acus --help' for usage.\n";
    return kExitBadInput;
  }

  if (*exp_cmd) {
    if (!experiment.list && experiment.name.empty()) {
      std::cerr << "acus experiment: give an experiment name or --list\n";
      return kExitBadInput;
    }
    return cmd_experiment(experiment);
  }
  if (*run_cmd) return cmd_run(run);
  if (*shot_cmd) return cmd_screenshot(shot);
  if (*bench_cmd) return cmd_bench(bench);
  if (*mesh_cmd) return cmd_mesh(mesh);
  if (*ct_cmd) return cmd_ct(ct);
  if (*us_cmd) return cmd_us(us);
  if (*master_cmd) return cmd_master(master);
  if (*slave_cmd) return cmd_slave(slave);
  if (*replay_cmd) return cmd_replay(replay);
  return cmd_gui(gui_scenario, gui_igtl, gui_ct);
}
