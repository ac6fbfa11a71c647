#pragma once
// Scenario files (TOML, assets/scenarios/*.toml) loaded into plain structs with SI units.
// Files speak mm, kPa, GPa, degrees (the unit is in the key name); these structs speak SI.
// The format is documented in assets/scenarios/README.md.

#include <Eigen/Core>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "devices/ct_scanner.h"
#include "devices/datagram_transport.h"
#include "devices/em_tracker.h"
#include "devices/force_sensor.h"
#include "devices/haptic_master.h"
#include "devices/ultrasound.h"
#include "devices/needle_driver.h"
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

/// Teleoperation ([teleop]): a master drives the slave robot that carries the needle base
/// (issue 6). Absent: the needle follows the scripted procedure.
struct TeleopParams {
  bool enabled = false;                    // a [teleop] table was given
  std::string operator_kind = "scripted";  // headless master: "scripted" (the GUI: virtual)
  std::string robot = "needle-driver";     // slave: "needle-driver" or "raven"
  double device_rate = 1000.0;             // device ticks per second [Hz]
  double motion_scale = 0.5;               // tool translation per master translation
  double rotation_scale = 1.0;             // tool rotation per master rotation
  double force_scale = 1.0;                // master force per slave force
  devices::MasterParams master;            // workspace and force limit of the master
  devices::ScriptedOperatorParams op;      // delay, speed, tremor; path from [[teleop.waypoints]]
  bool path_from_procedure = true;         // no waypoints: the path is derived from [procedure]
  devices::NeedleDriverParams needle_driver;  // joints of robot = "needle-driver" (guide_* keys)
  devices::LinkImpairment link;            // link_latency_ms, link_jitter_ms: the master-slave
                                           // link's one-way delay in each direction
};

/// [dorileo]: seed 001's steering protocol (app/experiments/dorileo_steering.cpp). The method's
/// own parameters before the model mismatch factors are applied.
struct DorileoProtocol {
  double tissue_stiffness = 490.0;         // Kt the method is given [N/m]
  double model_stiffness_factor = 1.3;     // mismatch: the method's Kt = this × tissue_stiffness
  double model_needle_modulus_factor = 0.9;  // mismatch: the method's needle E = this × the truth's
  double step = 0.03;                      // insertion step [m]
  double relaxation = 0.5;                 // pause after each step and after steering [s]
  double steer_time = 0.5;                 // duration of the lateral base motion [s]
  std::vector<double> target_depths;       // one steered insertion per depth [m]
  int unsteered_runs = 1;                  // reference insertions without assistance
  bool three_d = false;                    // "2d": the bevel plane; "3d": two fixed planes
  bool pivot_at_tip = true;                // "tip" (default, the paper's φ) or "entry": the point
                                           // the base turns about
  double roll = 0.0;                       // axial rotation of the needle (bevel) [rad]
  double max_steering_angle = 0.0872664626;  // [rad]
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
  int fit_blocks = 1;                   // blocks per online fit (1: the paper's one-block circle)
  double max_roll_speed = 12.566370614359172;  // axial rotation speed limit [rad/s] (720°/s)
  std::string tracker = "em";           // tip source: "em" ([devices.em_tracker]) or
                                        // "ultrasound" ([devices.ultrasound], tip detection)
};

/// [assistant]: which steering-assistance method the session runs and how the base is driven
/// at the start (issue 7; the GUI can change both).
struct AssistantSettings {
  std::string method = "straight-line";  // one of app/assistants.h's assistant_methods()
  std::string drive = "";                // "" (scripted demo, or teleop with [teleop]), "scripted",
                                         // "manual", "assisted", "autonomous"
  double model_stiffness_factor = 1.0;   // model mismatch: the method's tissue E (or Kt) is this
                                         // times the scenario's (model-based methods)
  double tissue_stiffness = 490.0;       // Kt of the deflection model (dorileo-steering) [N/m]
  double max_insertion_speed = 0.005;    // autonomous mode: limits of the executed motion [m/s]
  double max_lateral_speed = 0.002;      // [m/s]
  double max_rotation_speed = 3.14159265358979;  // [rad/s]
  double max_turn_speed = 0.17453292519943295;   // a turn of the base about a pivot [rad/s]
  double settle = -1.0;                  // autonomous: pause after each executed suggestion [s];
                                         // < 0: the method's own default
};

/// A whole scenario.
struct Scenario {
  std::string path;                 // the file it came from
  int max_fe_nodes = 50000;         // [simulation] max_nodes: a session refuses a larger mesh
                                    // (its FE set-up would take minutes; build_scenario_model)
  std::string name;                 // scenario.name
  std::string description;          // scenario.description
  sim::ModelParams model;           // phantom, layers, needle, solver, boundary
  ProcedureParams procedure;
  std::vector<Target> targets;
  devices::EmTrackerParams em_tracker;
  std::string igtl_tip_device = "NeedleTipToTracker";  // [devices.em_tracker] igtl_tip: the
                                    // TRANSFORM name an external tracker's tip arrives under
                                    // over OpenIGTLink ("" ignores it; app/igtl_session.h)
  devices::ForceSensorParams force_sensor;  // [devices.force_sensor]
  devices::CtScannerParams ct;      // [devices.ct] and each layer's `hu` (issue 8)
  devices::UltrasoundParams ultrasound;  // [devices.ultrasound] and each layer's
                                         // `echogenicity` (issue 8); the axis from [procedure]
  bool ultrasound_present = false;       // the file has [devices.ultrasound] (the OpenIGTLink
                                         // server streams its slice then)
  TeleopParams teleop;              // [teleop]
  AssistantSettings assistant;      // [assistant]
  std::string text;                 // the file's text (recordings carry it)
  std::optional<DorileoProtocol> dorileo;  // [dorileo], seed 001's protocol (optional)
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
