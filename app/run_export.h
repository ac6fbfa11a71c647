#pragma once
// Session data out (issue 8 item 7): the series of an `acus run` as CSV files and PNG plots
// (`acus run --csv DIR --plots DIR`), and a recorded session as CSV files (`acus replay FILE
// --csv DIR`). Files, columns and units are listed in README.md ("Session data out").

#include <Eigen/Core>
#include <string>
#include <vector>

#include "app/recording.h"
#include "guidance/moreira_curvature.h"
#include "sim/snapshot.h"

namespace acus::app {

/// One step of a run as the report records it.
struct RunSample {
  double time = 0.0;                                        // [s]
  Eigen::Vector3d tip = Eigen::Vector3d::Zero();            // needle tip (truth), world [m]
  Eigen::Vector3d force = Eigen::Vector3d::Zero();          // base force, world [N]
  Eigen::Vector3d needle_axis = -Eigen::Vector3d::UnitZ();  // the base's axis (unit)
  double depth = 0.0;  // insertion depth: tip beyond the entry point along the axis [m]
  Eigen::Vector3d target = Eigen::Vector3d::Zero();  // the target then [m]
  bool tracked = false;           // the assistant had a tracked tip-target distance
  double tracked_distance = 0.0;  // that distance [m]
};

/// Everything `acus run` exports.
struct RunSeries {
  std::string name;                                  // scenario name (plot titles)
  Eigen::Vector3d entry = Eigen::Vector3d::Zero();   // planned entry point [m]
  Eigen::Vector3d axis = -Eigen::Vector3d::UnitZ();  // planned insertion axis (unit)
  std::vector<RunSample> samples;                    // every step
  std::vector<sim::SimEvent> events;
  std::string assistant;  // the assistant's method
  // seed 004's curvature estimates (offline, online fit, fused radius), when the run's
  // assistant is moreira-curvature; empty otherwise
  std::vector<guidance::moreira::CurvatureRecord> curvature;
};

/// Makes `dir` (and its parents) if needed and checks that files can be written in it; false
/// and `error` ("OPTION DIR: reason") when not. `option` names the command-line option.
bool prepare_output_dir(const std::string& dir, const std::string& option, std::string* error);

/// Writes tip_trajectory.csv, base_force.csv, events.csv (and curvature.csv when the run has
/// curvature estimates) into `dir`; their paths go to `written`. False and `error` on failure.
bool write_run_csv(const RunSeries& run, const std::string& dir, std::vector<std::string>* written,
                   std::string* error);

/// Writes the run's PNG plots into `dir` (force_depth.png, force_time.png,
/// tip_target_time.png, tip_path.png, and curvature.png when the run has estimates).
bool write_run_plots(const RunSeries& run, const std::string& dir,
                     std::vector<std::string>* written, std::string* error);

/// Writes a recording's records as recording.csv (header and end record as key, value,
/// unit), steps.csv, ticks.csv and events.csv into `dir`.
bool write_recording_csv(const Recording& rec, const std::string& dir,
                         std::vector<std::string>* written, std::string* error);

}  // namespace acus::app
