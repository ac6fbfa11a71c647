#pragma once
// `acus experiment dorileo-steering` (issue 7.1, seed 001): the pieces the command and its tests
// share. One case = one scenario file with a [dorileo] table (assets/scenarios/
// experiment-dorileo-*.toml): a surface compression test (the tissue stiffness the truth phantom
// shows), unsteered reference insertions (the "linear reference", which also give the method
// its preoperative H0), then steered insertions at the table's target depths.

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "app/experiment.h"
#include "app/scenario.h"
#include "guidance/dorileo_steering.h"

namespace acus::app::experiments {

/// One insertion of a case, scored against the truth.
struct DorileoInsertion {
  bool steered = false;
  double target_depth = 0.0;                  // [m]
  Eigen::Vector3d entry = Eigen::Vector3d::Zero();  // where the tip entered (planned or
                                                    // suggested) [m]
  std::vector<Eigen::Vector2d> path;          // truth tip in the first image plane: (lateral
                                              // from the target, depth) [m]
  double plane_error = 0.0;                   // |lateral error| in the first image plane at
                                              // the target depth [m]
  double error_3d = 0.0;                      // eq. (9), seed 001: both planes [m]
  std::vector<double> h[2];                   // H_0, H_1, ... per plane
  double final_lateral = 0.0;                 // EM-measured final tip, plane 0 lateral from the
                                              // entry [m]
  double final_depth = 0.0;                   // and its depth [m]
  double test_turn_depth = 0.0;               // depth of the lateral manipulation test's turn [m]
  std::vector<double> steering_angles;        // applied φ per pause [rad]
  std::vector<double> step_prediction_errors; // |N̂_{i+1} − N_{i+1}| (eq. (3)) in plane 0 [m]
  std::vector<std::string> warnings;          // the assistant's warnings (each once)
  bool ok = false;                            // reached the target depth
  std::string problem;                        // why not
};

/// Everything one case gives.
struct DorileoCaseReport {
  std::string name;
  double surface_stiffness = 0.0;             // truth phantom's Kt from the compression test
                                              // [N/m] (the mapping of the paper's Kt)
  guidance::DorileoParams method;             // the method's parameters (after mismatch, H0)
  std::vector<DorileoInsertion> unsteered, steered;
  // Acus extension (not in seed 001): the steering efficacy from a lateral manipulation test
  // (the first reference repeated with a turn at its first pause, measured by the tracker) and
  // the steered insertions again with the method scaling its turns by it
  double steering_efficacy = 1.0;
  std::vector<DorileoInsertion> steered_efficacy;
};

/// Runs one case from `scenario_file` (needs a [dorileo] table): the compression test, up to
/// `unsteered_runs` references and up to `steered_runs` steered insertions (the first depths
/// of the table); with `with_efficacy` also the lateral manipulation test and the steered
/// insertions again with the measured steering efficacy (an Acus extension). Returns 0, or
/// 1 / 2 with `error` set.
int run_dorileo_case(const std::string& scenario_file, int steered_runs, int unsteered_runs,
                     uint64_t seed, DorileoCaseReport& report, std::string* error,
                     bool with_efficacy = false);

/// The tissue stiffness of a surface compression test in the truth world (seed 001 §3.1: an
/// axial compression at the surface with the base force sensor, once, before the insertions):
/// the least-squares slope of the measured axial force over the base travel while the tip
/// presses the surface [N/m].
double surface_stiffness_test(const Scenario& s, uint64_t seed, std::string* error);

}  // namespace acus::app::experiments
