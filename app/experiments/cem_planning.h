#pragma once
// `acus experiment cem-planning` (issue 7 item 4, seed 003): one case = plan with the CEM over
// the coarse, mismatched model, then track the plan in the truth world from EM tip samples.
// Exposed so that a test can run one small case (tests/app/cem_planning_experiment_test.cpp).

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "app/experiments/truth_world.h"
#include "app/scenario.h"
#include "devices/em_tracker.h"
#include "guidance/cem_planning.h"

namespace acus::app::experiments {

/// The planning model's scenario: the truth's with every E scaled by `stiffness_factor`, a
/// coarser mesh (element sizes multiplied by `mesh_factor`) and a longer time step (multiplied by
/// `time_factor`).
Scenario cem_planning_model_scenario(const Scenario& truth, double stiffness_factor,
                                     double mesh_factor, double time_factor);

/// The planning model of `acus experiment cem-planning` (and chang-workflow): every E × 0.8,
/// element sizes × 1.5 and the time step × 2 of the truth's.
Scenario cem_planning_default_model(const Scenario& truth);

/// The driver geometry of a scenario's procedure and needle.
guidance::DriverGeometry cem_driver_geometry(const Scenario& s);

/// One case's outcome.
struct CemCaseResult {
  bool ok = true;
  std::string problem;
  guidance::CemPlanResult plan;
  double targeting_error = 0.0;  // truth tip − target at the end [m]
  double em_error = 0.0;         // last EM tip sample − target [m]
  double min_clearance = 0.0;    // min distance of the truth needle to an obstacle's points
                                 // over the run [m] (inf without obstacles)
  bool hit_obstacle = false;     // a truth needle point entered an obstacle during the run
  int tracker_flips = 0;         // bevel switches the tracker made beyond the plan's
  int stale_updates = 0;
  std::vector<Eigen::Vector3d> executed;  // truth tip every step [m]
  std::vector<std::string> warnings;
};

/// The CEM planner and tracker for `target` on the planning model of `model` (the driver
/// geometry, speed and control period from `truth`); null with `error` set when the model cannot
/// be built. The plan is made by its plan() (or its first update).
std::unique_ptr<guidance::CemPlanningAssistant> make_cem_assistant(
    const Scenario& truth, const Scenario& model, const Eigen::Vector3d& target,
    const std::vector<guidance::PointObstacle>& obstacles, const guidance::CemSettings& settings,
    std::string* error);

/// Maps an EM tip sample from the tracker's frame into the planner's (the FE simulator's).
using EmTipMap = std::function<devices::EmSample(const devices::EmSample&)>;

/// Runs the tracker of `assistant` (planned already) on `world` from where it stands until it
/// reports done (or the time runs out): each step the newest EM tip sample, mapped by `map`
/// (identity when empty), is its feedback and `target` (the planner's frame) its goal. Fills
/// `out`'s executed path, flips, stale updates, obstacle clearance, `targeting_error` (truth
/// tip − `truth_target`) and `em_error` (last mapped sample − `target`); `last_em` gets the
/// last tip sample as measured (tracker frame). False with out.problem set when the world stops.
bool track_cem_plan(TruthWorld& world, guidance::CemPlanningAssistant& assistant,
                    const Eigen::Vector3d& target, const Eigen::Vector3d& truth_target,
                    const std::vector<guidance::PointObstacle>& obstacles,
                    double needle_outer_diameter, const EmTipMap& map, CemCaseResult& out,
                    std::optional<devices::EmSample>* last_em = nullptr);

/// Plans for `target` in the model and executes the plan with the tracker in the truth world
/// (EM noise from `seed`).
CemCaseResult run_cem_case(const Scenario& truth, const Scenario& model,
                           const Eigen::Vector3d& target,
                           const std::vector<guidance::PointObstacle>& obstacles,
                           const guidance::CemSettings& settings, uint64_t seed);

}  // namespace acus::app::experiments
