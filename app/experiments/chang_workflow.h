#pragma once
// `acus experiment chang-workflow` (issue 8 item 4, seed 003, Chang et al.): the seed's whole
// workflow for one target, every step through the simulated devices (EM tracker, CT, robot),
// never the truth: EM -> FE registration by the three-point frame (eqs. (6)-(9)) from averaged
// EM tip samples with the robot moving the tip; a pre-operative CT, marker segmentation and
// CT -> EM by ICP (eq. (12)'s RMS); the target picked in the CT mapped CT -> EM -> FE through
// the estimated registrations; the CEM planner on its coarse model and the EM-feedback tracker
// (app/experiments/cem_planning.h); a post-operative CT with the needle segmented and fitted
// (eq. (10), (11)). Exposed so that a test can run one small case
// (tests/app/chang_workflow_experiment_test.cpp).
//
// Frames (seed 003, Fig. 5): the tracker's (field generator's) frame, F_w (EM reference 0),
// F_c (the CT image), F_f (the FE simulator: origin at the entry point, x the insertion depth,
// y the guide's direction, z = x × y; Table I's (x, y)) and the simulator's own coordinates,
// which the robot's kinematics and the planner use: entry + x·axis + y·lateral + z·(axis ×
// lateral). A Pose T_a_b maps frame b's coordinates into frame a's.

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "app/experiment.h"
#include "app/scenario.h"
#include "devices/ct_scanner.h"
#include "guidance/cem_planning.h"
#include "guidance/ct_needle.h"
#include "guidance/ct_registration.h"
#include "sim/core/pose.h"

namespace acus::app::experiments {

/// The workflow's settings besides the scenario's devices (SI).
struct ChangSettings {
  guidance::CemSettings cem;         // the planner and tracker (guidance/cem_planning.h)
  int samples_per_point = 50;        // EM tip samples averaged per registration point (seed 003)
  double robot_speed = 0.01;         // tip speed of the registration moves [m/s]
  double settle_time = 0.2;          // wait after each move before sampling [s]
  double p1_offset = 8e-3;           // p1 and p2 this far before the entry on the axis [m]
  double p2_offset = 3e-3;           // (seed 003: 8 mm and 3 mm from F_f's origin)
  double p3_guide = 5e-3;            // the guide moves this far at p2 for p3 [m] (seed 003)
  double voxel_size = 0.0;           // CT voxel edge [m]; 0: the scenario's
  int needle_threshold = 800;        // needle segmentation threshold [HU]: below the bone
                                     // (1000 HU), as the seed's "low threshold" that keeps the
                                     // thin needle in one piece (the 0.5 mm wire's blurred
                                     // peak is ~2000 HU in air, ~3000 in gel)
  int needle_max_points = 20000;     // size filter: the bone layer (~10^5 voxels) goes
  double needle_fit_length = 5e-3;   // the tip's line through the last slices' centroids [m]
};

/// One target's outcome. The four figures are seed 003's Table I columns.
struct ChangCaseResult {
  bool ok = false;
  std::string stage;    // where it stopped when not ok: "registration", "pre-op CT",
                        // "planning", "insertion", "post-op CT"
  std::string problem;  // why
  // Table I's columns [m]
  double icp_rms = 0.0;      // eq. (12) of the CT -> EM ICP
  double ct_to_em = 0.0;     // post-op CT tip − last EM tip sample mapped into F_c
  double em_error = 0.0;     // last EM tip sample − target, in F_w
  double targeting = 0.0;    // post-op CT tip − target, in F_c
  // against the truth (diagnostics, not in the paper) [m]
  double ct_tip_error = 0.0;       // post-op CT tip − truth tip
  double truth_targeting = 0.0;    // truth tip − truth target
  double target_mapping_error = 0.0;  // the target through the estimated chain − truth target
  double em_frame_error = 0.0;     // |T_f_w estimated − truth| at the target (F_f) [m]
  int needle_clouds = 0;           // post-op CT: clouds at or above the needle threshold
  int needle_lines = 0;            // of which passed the size filter and r_line (eq. 10)
  int needle_points = 0;           // voxels of the cloud taken for the needle
  int needle_slices = 0;           // 1 mm slices of the fit
  int markers_found = 0;           // segmented in the pre-op CT
  int markers_expected = 0;        // in the holders' layouts
  // for the plots: points in F_f (through the estimated registrations) [m]
  Eigen::Vector3d target_f = Eigen::Vector3d::Zero();
  Eigen::Vector3d ct_tip_f = Eigen::Vector3d::Zero();
  Eigen::Vector3d em_tip_f = Eigen::Vector3d::Zero();
  // the planner
  guidance::CemPlanResult plan;
  int tracker_flips = 0;
  int stale_updates = 0;
  std::vector<std::string> warnings;
};

/// The seed's F_f in the simulator's coordinates (T_sim_f): origin at the entry point, x along
/// the insertion axis, y the guide's (lateral) direction, z = x × y.
Pose fe_frame(const guidance::DriverGeometry& g);

/// Runs the workflow for the target at `target` (truth world coordinates; the workflow sees it
/// only as picked in the pre-op CT: expressed in F_c). `truth` is the world (its [devices.ct]
/// the scanner, its [devices.em_tracker] the tracker), `model` the planner's scenario; EM and CT
/// noise from `seed`, the CT fault model's marker displacements from `holder_seed`.
/// Step 2's CT -> EM registration (Fig. 6, eq. (12), seed 003): ICP of the markers segmented
/// in the pre-op CT onto the holders' markers in F_w. `error` is what the case reports
/// ("CT -> EM registration: ..."; markers missing or extra, ICP that does not converge or
/// settles above its RMS limit), "" when the transform is usable.
struct ChangRegistration {
  guidance::IcpResult icp;
  std::string error;
};
ChangRegistration chang_register(const std::vector<Eigen::Vector3d>& ct_markers,
                                 const std::vector<Eigen::Vector3d>& em_markers);

/// Step 5: the needle in the post-op CT (eqs. (10), (11), seed 003): segmentation with the
/// settings' threshold and size filter, then the fit towards `towards_tip_c` (F_c) with the
/// tip compensation of a needle of `diameter` and `bevel_angle`. `error` is what the case
/// reports ("no needle found: ...", "needle fit: ..."), "" when `fit.tip` is the tip.
struct ChangNeedle {
  guidance::NeedleSegmentation segmentation;
  guidance::NeedleFit fit;
  std::string error;
};
ChangNeedle chang_find_needle(const devices::CtVolume& post_op, const ChangSettings& settings,
                              double diameter, double bevel_angle,
                              const Eigen::Vector3d& towards_tip_c);

ChangCaseResult run_chang_case(const Scenario& truth, const Scenario& model,
                               const Eigen::Vector3d& target, const ChangSettings& settings,
                               uint64_t seed, uint64_t holder_seed);

/// Table I side by side with the paper from `cases` (per target of `truth`, in order, one
/// result per run; missing or failed runs are named in the rows' notes and the warnings):
/// rows per target and column, the means, diagnostics against the truth, metrics and notes;
/// plots into `out_dir` unless it is empty. Returns "" or why a plot could not be written.
std::string chang_report(const Scenario& truth, const ChangSettings& settings,
                         const std::vector<std::vector<ChangCaseResult>>& cases,
                         const std::string& out_dir, ExperimentResult& result);

/// Closed form (small errors, isotropic Gaussian marker displacements of σ per coordinate on
/// one side, W markers, a 6-parameter rigid fit): the expected eq. (12) RMS,
/// sqrt(E[ER²]) = σ sqrt(3 − 6/W) (the residual sum of squares has 3W − 6 degrees of freedom).
double expected_icp_rms(double sigma, int markers);

}  // namespace acus::app::experiments
