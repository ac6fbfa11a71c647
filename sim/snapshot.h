#pragma once
// sim::Snapshot: the read-only copy of the world published once per step. Nothing outside sim/
// reads the simulation's state except through a Snapshot.

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "sim/core/pose.h"

namespace acus::sim {

/// Topology that never changes during a run; shared (immutable) between threads.
struct SurfaceTopology {
  std::vector<std::array<int, 3>> triangles;  // boundary triangles (node indices), outward,
                                              // then the inner layer interfaces
  int boundary_triangles = 0;                 // how many of `triangles` are on the boundary
  std::vector<int> triangle_layer;            // layer of each triangle's element
  std::vector<std::string> layer_names;       // layer names, top first
  std::vector<double> layer_top_depth;        // depth of each layer's shallowest node [m]
  std::vector<double> layer_bottom_depth;     // depth of each layer's deepest node [m]
  std::vector<std::array<int, 4>> tets;       // every tetrahedron (node indices), for cut
                                              // planes and slices; layer: tet_layer
  std::vector<int> tet_layer;                 // layer of each tetrahedron
};

/// Time spent in one named stage of the last step.
struct StageTime {
  const char* name = "";   // stage name, e.g. "FM"
  double seconds = 0.0;    // wall time [s]
};

/// Something that happened to the needle, with its time (issue 4 item 4).
struct SimEvent {
  double t_s = 0.0;        // simulated time [s]
  std::string kind;        // "contact", "puncture", "layer_exit", "contact_lost"
  int layer = -1;          // layer index (-1: none)
  std::string layer_name;  // layer name ("" when none)
  double depth_m = 0.0;    // tip depth below the rest entry surface [m]
  double material_depth_m = 0.0;  // rest depth of the tissue point where it happened [m]
  bool rupture = false;    // puncture: forced because the tissue under the tip failed (its
                           // elements would have inverted) before the puncture force
};

/// A copy of the world after one step.
struct Snapshot {
  double time = 0.0;                       // simulated time [s]
  int64_t step = 0;                        // step counter
  std::shared_ptr<const SurfaceTopology> topology;  // shared because it is immutable
  std::vector<Eigen::Vector3f> nodes;      // tissue node positions [m]
  std::vector<float> node_von_mises;       // per-node averaged von Mises stress [Pa]
  std::vector<Eigen::Vector3f> needle;     // needle polyline, base first [m]
  float needle_radius = 0.0f;              // outer radius [m]
  Pose needle_base = Pose::Identity();     // base pose
  Eigen::Vector3d needle_tip = Eigen::Vector3d::Zero();  // tip position [m]
  Eigen::Vector3d box_min = Eigen::Vector3d::Zero();     // rest bounding box [m]
  Eigen::Vector3d box_max = Eigen::Vector3d::Zero();     // [m]
  // needle-tissue interaction (issue 4); zero / empty while the needle is outside the tissue
  Eigen::Vector3d base_force = Eigen::Vector3d::Zero();   // what a force sensor at the needle
                                                          // base reads (force on the needle
                                                          // from tissue and obstacles) [N]
  Eigen::Vector3d base_torque = Eigen::Vector3d::Zero();  // the same, torque about the base [N m]
  double insertion_depth = 0.0;            // needle length inside the tissue [m]
  int tip_layer = -1;                      // layer the tip is in (-1: outside the tissue)
  bool tip_contact = false;                // tip pressing on a surface before puncture
  std::vector<Eigen::Vector3f> sliding_points;  // tissue-side positions of the sliding points [m]
  std::vector<SimEvent> events;            // every event since the start (or reset)
  int constraint_rows = 0;                 // rows of the last constraint problem
  int constraint_iterations = 0;           // PGS sweeps of the last step
  double constraint_residual = 0.0;        // PGS residual of the last step [m]
  bool constraint_converged = true;        // false: the last constraint solve hit its cap
  std::vector<StageTime> stages;           // per-stage timings of the last step
  bool paused = false;                     // a step failed at every retry; see `problem`
  std::string problem;                     // the last numerical problem, empty if none
  int cg_iterations = 0;                   // PCG iterations of the last tissue solve
  int halvings = 0;                        // time-step halvings the last step needed
  int64_t retried_steps = 0;               // steps that needed a halving since the start
  double tissue_residual = 0.0;            // relative residual of the last tissue solve
  double step_seconds = 0.0;               // wall time of the whole last step [s]
};

}  // namespace acus::sim
