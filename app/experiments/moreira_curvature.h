#pragma once
// `acus experiment moreira-curvature` (issue 7 item 2, seed 004): one insertion of the
// Moreira et al. protocol on the truth world, exposed for the smoke test; the whole protocol
// (three cases, five runs) is run_moreira_curvature in experiments.h.

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "app/scenario.h"
#include "guidance/moreira_curvature.h"
#include "guidance/us_tip_detection.h"

namespace acus::app::experiments {

/// What one steered insertion produced.
struct MoreiraRun {
  double error = 0.0;          // |truth tip − target| when the insertion stopped [m]
  double lateral_error = 0.0;  // its part across the insertion axis [m]
  double stop_time = 0.0;      // [s]
  bool reached = false;        // stopped because the tracked tip reached the target depth
  bool diverged = false;       // the truth simulation paused (numerical failure): no result
  double obstacle_clearance = 0.0;  // min distance of the truth tip to the obstacle surface [m]
                                    // (+inf without an obstacle; < 0: it went through it)
  int decisions = 0;           // rotation decisions
  int fits_used = 0;           // online fits fused
  int stale_steps = 0;         // steps the assistance was stale (robot held)
  std::vector<Eigen::Vector3d> truth_path;    // truth tip, every step [m]
  std::vector<Eigen::Vector3d> planned_path;  // the method's planned path [m]
  std::vector<guidance::moreira::CurvatureRecord> curvature;  // the method's estimates
  std::vector<std::pair<double, double>> truth_radius;  // (depth, radius) fitted to the truth
                                                        // tip over each constant-roll block [m]
  Eigen::Vector3d target_at_stop = Eigen::Vector3d::Zero();  // [m]
  std::vector<std::string> warnings;
  std::optional<guidance::UsTipErrorStats> ultrasound;  // [moreira] tracker = "ultrasound": the
                                                        // tip detection's errors (issue 8)
};

/// The method's settings from a scenario with a [moreira] table (its layer map, period, …).
guidance::moreira::MoreiraParams moreira_params(const Scenario& s);

/// One insertion of the scenario, its random streams from `seed`. False with `error` set when
/// the scenario lacks [moreira] or the world cannot be built.
bool run_moreira_insertion(const Scenario& s, uint64_t seed, MoreiraRun& out, std::string* error);

}  // namespace acus::app::experiments
