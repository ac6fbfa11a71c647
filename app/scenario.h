#pragma once
// Scenario files (TOML, assets/scenarios/*.toml) loaded into plain structs with SI units.
// Files speak mm, kPa, GPa, degrees (the unit is in the key name); these structs speak SI.
// The format is documented in assets/scenarios/README.md.

#include <Eigen/Core>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "devices/em_tracker.h"
#include "sim/model.h"

namespace acus::app {

/// How the needle is driven in the default (scripted) procedure.
struct ProcedureParams {
  Eigen::Vector3d entry_point{0.0, 0.0, 0.0};   // where the needle enters the tissue [m]
  Eigen::Vector3d direction{0.0, 0.0, -1.0};    // insertion direction (unit)
  double standoff = 0.01;                       // tip distance above the entry at t = 0 [m]
  double insertion_speed = 0.005;               // [m/s]
  double insertion_depth = 0.04;                // depth beyond the entry where it stops [m]
};

/// A named target point.
struct Target {
  std::string name = "T";
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  // [m]
};

/// [moreira]: settings of seed 004's experiment (app/experiments/moreira_curvature.cpp): the
/// method's own layer map (model mismatch), the obstacle, the target's motion, the steering.
struct MoreiraSettings {
  bool present = false;                 // the table is in the file
  std::vector<double> model_layer_top;  // depth of each model layer's top [m] (first 0)
  std::vector<double> model_young_modulus;  // the method's modulus of each [Pa]
  std::optional<Eigen::Vector3d> obstacle;  // obstacle sphere centre [m]
  double obstacle_radius = 0.0;         // [m]
  double clearance = 0.002;             // kept from the obstacle's surface [m]
  double target_amplitude = 0.0;        // target motion along the insertion axis [m]
  double target_frequency = 0.0;        // [Hz]: depth = depth0 + A sin(2π f t)
  double period = 1.2;                  // steering period [s]
  double tracking_rate = 25.0;          // tip resampling rate [Hz]
  int window = 30;                      // tip poses per online fit
  double kalman_q = 0.01, kalman_r = 0.1;
  double fit_gate = 0.5;                // fits with curvature std above this fraction are not fused
  double max_roll_speed = 12.566370614359172;  // axial rotation speed limit [rad/s] (720°/s)
};

/// A whole scenario.
struct Scenario {
  std::string path;                 // the file it came from
  std::string name;                 // scenario.name
  std::string description;          // scenario.description
  sim::ModelParams model;           // phantom, layers, needle, solver, boundary
  ProcedureParams procedure;
  std::vector<Target> targets;
  devices::EmTrackerParams em_tracker;
  MoreiraSettings moreira;          // [moreira] (seed 004 experiment)
  double bench_warmup = 0.0;        // [bench] warmup_s: untimed simulated seconds of acus bench
  std::vector<int> probe_lines;     // line of each [[probes]] entry, for build-time messages
  std::vector<int> prescribed_lines;  // line of each [[phantom.prescribed]] entry
};

/// Result of loading: a scenario, or one message "file:line: key ... expected ..., got ...".
struct ScenarioLoad {
  std::optional<Scenario> scenario;
  std::string error;
  bool ok() const { return scenario.has_value(); }
};

/// Reads and validates a scenario file.
ScenarioLoad load_scenario(const std::string& path);

/// Parses and validates scenario text; `path` names it in messages and resolves relative files.
ScenarioLoad parse_scenario(std::string_view text, const std::string& path);

}  // namespace acus::app
