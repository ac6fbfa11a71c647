#pragma once
// sim::State: everything that changes during a simulation. Allocated once from the Model;
// copying a State is how a planner looks ahead.

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <vector>

#include "sim/core/pose.h"
#include "sim/model.h"
#include "sim/snapshot.h"
#include "sim/timoshenko_beam.h"

namespace acus::sim {

/// A material point of the tissue where a constraint acts: its load is spread over the nodes
/// within the interaction's load radius by a smooth kernel (a point load on linear tetrahedra
/// has no mesh-independent stiffness and inverts the elements around it), and its position is
/// the weighted node average plus a constant offset (the exact point at creation). It moves
/// with the tissue; its compliance columns are cached while the factor is unchanged.
struct TissuePoint {
  static constexpr int kMaxNodes = 48;
  long id = -1;                        // unique per simulation (cache key)
  int element = -1;                    // the element it lies in (its layer), -1: none
  int count = 0;                       // nodes used
  std::array<int, kMaxNodes> node{};   // node indices
  std::array<double, kMaxNodes> w{};   // weights, sum 1
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();  // point − Σ w x at creation [m]
};

/// The current position of a tissue point: Σ w_k x_{node_k} + offset [m].
inline Eigen::Vector3d tissue_point_position(const Eigen::Matrix3Xd& x, const TissuePoint& tp) {
  Eigen::Vector3d p = tp.offset;
  for (int k = 0; k < tp.count; ++k) p += tp.w[k] * x.col(tp.node[k]);
  return p;
}

/// Where the needle tip is with respect to the tissue.
enum class TipPhase : std::uint8_t {
  Outside,  // no contact
  Contact,  // pressing on the tissue surface, not yet punctured (one unilateral row)
  Inside,   // in the tissue, cutting (or pressing on the next layer's boundary)
};

/// A sliding point (seed 000): a tissue material point bound to the needle shaft laterally,
/// with axial friction; the needle point is the one at arc length `s` from the base.
struct SlidingPoint {
  TissuePoint point;
  double s = 0.0;               // needle arc length of the bound needle point [m]
  int layer = -1;               // layer of the element (friction law)
  Eigen::Vector3d force = Eigen::Vector3d::Zero();  // last force on the needle here [N]
};

/// The needle–tissue interaction state (issue 4).
struct InteractionState {
  TipPhase phase = TipPhase::Outside;
  TissuePoint anchor;           // Contact: the touched surface point; Inside: the material
                                // point the tip cuts from
  int anchor_layer = -1;        // layer of the anchor's element
  int anchor_triangle = -1;     // Contact: the surface triangle touched (Model::surface index)
  double anchor_advance = 0.0;  // axial advance of the tip past the anchor at the step's end [m]
  Eigen::Vector3d tip_force = Eigen::Vector3d::Zero();  // last force on the needle at the tip [N]
  std::vector<SlidingPoint> sliding;  // ordered by creation (base side first)
  std::vector<unsigned char> punctured;  // per layer: its boundary has been broken
  std::vector<SimEvent> events;          // since the start
  Eigen::Vector3d base_force = Eigen::Vector3d::Zero();   // on the needle from tissue [N]
  Eigen::Vector3d base_torque = Eigen::Vector3d::Zero();  // about the base [N m]
  Eigen::Vector3d last_tip = Eigen::Vector3d::Zero();     // tip at the end of the last step [m]
  long next_point_id = 0;
  bool on_obstacle = false;     // a rigid obstacle pushed on the needle in the last step
};

/// The mutable simulation state.
struct State {
  double time = 0.0;            // simulated time [s], set by step()
  int64_t step = 0;             // steps taken, set by step()
  Eigen::Matrix3Xd x;           // tissue node positions (3 x n) [m], set by step()
  Eigen::Matrix3Xd v;           // tissue node velocities (3 x n) [m/s], set by step()
  Eigen::Matrix3Xd f_ext;       // external nodal forces besides gravity (3 x n) [N], set by
                                // the caller (loads)
  Eigen::VectorXd tet_von_mises;  // von Mises stress per tetrahedron [Pa], set by step()
  Pose needle_base = Pose::Identity();  // needle base pose (z axis = shaft direction), set by step()
  BeamState needle;             // needle beam nodes, base first (beams + 1), set by step()
  InteractionState interaction;  // contact, sliding points, events
};

/// A state at rest: tissue at its rest positions, zero velocity and stress, needle straight.
State make_rest_state(const Model& model, const Pose& needle_base);

}  // namespace acus::sim
