#pragma once
// Adaptive needle deflection model and lateral steering of Dorileô, Zemiti, Krut, Poignet,
// "CT/MR-compatible physical human-robotized needle interactions: from modeling to
// percutaneous steering", Mechatronics 2022 (seed 001).
//
// [SECTION] index
//   the model's equations   eqs. (1), (2), (3), (7), (8), the steering angle of §2.2
//   DeflectionPlane         the iterative model in one image plane (nodes N_i, H_i)
//   DorileoSteering         the Assistant: entry-point suggestion, steering suggestion,
//                           predicted path, staleness; 2-D (one plane) or 3-D (two planes, eq. 9)
//
// Geometry. An image plane holds the insertion axis (the paper's y, depth below the planned
// entry point E) and one lateral axis (the paper's x). The 2-D mode uses the plane of the bevel
// (the needle base's x axis projected off the insertion axis: the bevel bends the needle
// there); the 3-D mode adds the plane of the second lateral axis, axis × bevel (the paper's
// axial and sagittal CT planes), and runs the same model in each.
//
// Procedure (seed 001 §3.1): the needle is inserted in steps of about 30 mm; during each pause
// (tissue relaxation) the tip is measured, H is adapted from the measured deflection (eq. 8),
// and the base is moved laterally by the steering angle φ that puts the predicted final tip
// N̂_F on the target. The assistant detects a pause from the robot's base pose reading (no
// motion for `settle_time`) and measures the node N_i as the mean of the fresh EM tip samples
// over `averaging_time` (the paper clicks the tip once on a video image).
//
// Only measurements are used: the EM tip samples, the robot's base pose reading, the planned
// entry, axis and target. The model's parameters (Kt, the needle's E and diameters) are the
// method's own and may differ from the simulated world's.

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "guidance/assistant.h"

namespace acus::guidance {

// -------------------------------------------------------------------------------------------
// [SECTION] the model's equations (plain functions, SI units)
// -------------------------------------------------------------------------------------------

/// Second moment of area of a hollow needle, I = π/64 (d_out⁴ − d_in⁴) [m⁴]; eq. (2), seed 001.
double needle_second_moment(double outer_diameter, double inner_diameter);

/// Lateral needle stiffness Kn = 3EI/L³ [N/m] for a free length L [m]; eq. (1), seed 001.
double needle_stiffness(double young_modulus, double second_moment, double length);

/// Predicted deflection over a depth increment dy [m]: δx̂ = Kt·δy·H / (Kt + Kn) [m];
/// eq. (7), seed 001.
double predicted_deflection(double kt, double kn, double dy, double h);

/// The adaptive parameter from a measured deflection dx over the increment dy:
/// H = (Kt + Kn)·δx / (Kt·δy); eq. (8), seed 001. dy must be nonzero.
double adapted_h(double kt, double kn, double dx, double dy);

/// A point in an image plane: x lateral, y depth below the planned entry point [m].
using PlanePoint = Eigen::Vector2d;

/// The point of the line (a, b) at depth y (the paper's L_i: the line's intersection with the
/// horizontal line at that depth); nullopt when the line is (nearly) horizontal.
std::optional<PlanePoint> line_at_depth(const PlanePoint& a, const PlanePoint& b, double y);

/// The predicted tip at depth y: N̂ = L + [δx̂, 0] with L the point of the line (a, b) at y and
/// δx̂ from eq. (7) with δy = y − b.y; eq. (3) with eq. (7), seed 001. nullopt when the line is
/// horizontal.
std::optional<PlanePoint> predict_tip(const PlanePoint& a, const PlanePoint& b, double y,
                                      double kt, double kn, double h);

/// Lateral coordinate of the entry point that puts N̂_F on the target when the needle enters
/// along the insertion axis without steering: x_E = T_x − Kt·Δy·H/(Kt + Kn) with Δy = T_y
/// (the inverse of eqs. (3), (7); Fig. 6.I, seed 001).
double suggested_entry_x(const PlanePoint& target, double kt, double kn, double h);

/// The steering angle φ = (x_D − x_C)/Δy [rad] of seed 001 §2.2: C is the point of the
/// current axis line (base, tip) at the target depth (L_F before steering), D = T − [Δx̂, 0]
/// the point it must move to (L_F after steering) so that N̂_F = T, Δx̂ from eq. (7) over the
/// remaining depth Δy = T_y − N_y. Positive φ turns the far end of the axis towards +x about
/// the tip. nullopt when the target is not below the tip or the axis is horizontal.
std::optional<double> steering_angle(const PlanePoint& base, const PlanePoint& tip,
                                     const PlanePoint& target, double kt, double kn, double h);

// -------------------------------------------------------------------------------------------
// [SECTION] DeflectionPlane
// -------------------------------------------------------------------------------------------

/// Which line a step's deflection is measured from (eq. (8)) and predicted from (eq. (3)).
enum class ReferenceLine {
  Base,  // the needle axis (B, N_{i-1}) as it was when the step began (after any steering):
         // the paper's (B_0 N_0) for the first step and its (B_i N_i) for steering
  Link,  // the last link (N_{i-2}, N_{i-1}) as in the paper's unsteered Fig. 1 ((B_0 N_0) for
         // the first step)
};

/// The iterative model in one image plane: the measured nodes N_0..N_i (N_0 = E), the base
/// each step started from, and the adapted H.
class DeflectionPlane {
 public:
  /// Starts at the entry point (0, 0) with the base at `base` and the preoperative H0.
  void reset(const PlanePoint& base, double h0);

  /// Records the measured tip N_i of a new pause: measures the deflection from the reference
  /// line at its depth and adapts H by eq. (8), seed 001. `kt`, `kn` are the model's current
  /// stiffnesses. Returns the measured deflection δx_i [m].
  double add_node(const PlanePoint& tip, double kt, double kn, ReferenceLine ref);

  /// Sets the base the next step starts from (after steering) [m].
  void set_step_base(const PlanePoint& base) { step_base_ = base; }

  /// The reference line of the next step: (a, b) with b the last node.
  std::pair<PlanePoint, PlanePoint> reference(ReferenceLine ref) const;

  const std::vector<PlanePoint>& nodes() const { return nodes_; }
  const std::vector<double>& h_history() const { return h_; }
  double h() const { return h_.back(); }
  const PlanePoint& step_base() const { return step_base_; }

 private:
  std::vector<PlanePoint> nodes_{PlanePoint::Zero()};   // N_0 = E, N_1, ... [m]
  std::vector<PlanePoint> bases_;                       // base each step started from [m]
  std::vector<double> h_{0.0};                          // H_0, H_1, ...
  PlanePoint step_base_ = PlanePoint::Zero();           // base of the step in progress [m]
};

// -------------------------------------------------------------------------------------------
// [SECTION] DorileoSteering (the Assistant)
// -------------------------------------------------------------------------------------------

/// The method's own parameters (SI); they may differ from the simulated world's.
struct DorileoParams {
  double tissue_stiffness = 490.0;           // Kt [N/m] (seed 001: 490 homogeneous, 130
                                             // multi-layer, from a surface compression test)
  double needle_young_modulus = 193e9;       // E [Pa] (stainless steel)
  double needle_outer_diameter = 1.27e-3;    // d_out [m] (18G)
  double needle_inner_diameter = 0.838e-3;   // d_inn [m]
  double h0 = 0.0;                           // preoperative H in the bevel plane (seed 001:
                                             // from preliminary experiments)
  double h0_second = 0.0;                    // preoperative H in the second plane (3-D)
  double step = 0.03;                        // planned insertion step [m] (seed 001: ~30 mm)
  bool three_d = false;                      // false: the bevel plane only; true: both planes
  Eigen::Vector3d image_lateral = Eigen::Vector3d::Zero();  // nonzero: the first image plane's
                                             // lateral axis (e.g. the scanner's axial plane);
                                             // zero: the bevel direction
  ReferenceLine reference = ReferenceLine::Base;
  double settle_time = 0.3;                  // base still this long: the needle is at rest [s]
  double averaging_time = 0.25;              // tip samples averaged into a node [s]
  double stale_after = 0.2;                  // tip older than this: assistance stale [s]
  double max_steering_angle = 0.0872664626;  // larger φ is clipped with a warning [rad] (5°)
  double angle_tolerance = 0.00087266;       // smaller φ: no steering suggested [rad] (0.05°)
  double path_step = 0.002;                  // spacing of predicted path points [m]
  double steering_efficacy = 1.0;            // fraction of a base turn about N_i that the tip's
                                             // path follows (1: the paper's rigid pivot). An
                                             // Acus extension, not in seed 001: with k < 1 the
                                             // base turns by φ/k and the axis the model uses
                                             // turns by k times the base's turn; measured by a
                                             // lateral manipulation test (cf. seed 001 Fig. 5)
};

/// The seed-001 steering assistant.
class DorileoSteering final : public Assistant {
 public:
  explicit DorileoSteering(const DorileoParams& p = {}) : p_(p) {}
  const char* name() const override { return "dorileo"; }
  Assistance update(const Measurements& m) override;

  /// Number of nodes measured so far (N_1, N_2, ...; N_0 = E not counted).
  int measured_nodes() const { return static_cast<int>(plane_[0].nodes().size()) - 1; }
  /// The model in plane k (0: bevel plane, 1: second plane, used in 3-D).
  const DeflectionPlane& plane(int k) const { return plane_[k]; }
  /// The lateral axes of the planes in the world (unit) [-]; zero before the first update.
  const Eigen::Vector3d& lateral_axis(int k) const { return lateral_[k]; }
  /// Kn of the last node's free length [N/m] (eq. (1)).
  double needle_stiffness_now() const { return kn_; }
  const DorileoParams& params() const { return p_; }

 private:
  void init(const Measurements& m);
  PlanePoint to_plane(const Eigen::Vector3d& w, int k) const;
  void fill_prediction(const Measurements& m, Assistance& a) const;
  Eigen::Vector3d effective_base(const Eigen::Vector3d& b) const;

  DorileoParams p_;
  bool initialised_ = false;
  Eigen::Vector3d entry_ = Eigen::Vector3d::Zero();   // planned entry E (plane origin) [m]
  Eigen::Vector3d axis_ = -Eigen::Vector3d::UnitZ();  // insertion axis (plane y) [-]
  Eigen::Vector3d lateral_[2] = {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
  DeflectionPlane plane_[2];
  double kn_ = 0.0;                                   // current Kn [N/m]
  // pause detection and node averaging
  Pose last_base_ = Pose::Identity();
  double still_since_ = 0.0;                          // time the base stopped moving [s]
  Eigen::Vector3d sum_ = Eigen::Vector3d::Zero();     // sum of tip samples at rest [m]
  int samples_ = 0;
  double first_sample_time_ = 0.0;
  double base_depth_at_node_ = 0.0;                   // base depth when the node was taken [m]
  Eigen::Vector3d base_at_node_ = Eigen::Vector3d::Zero();  // base when the node was taken [m]
  bool step_base_frozen_ = true;                      // the step in progress has begun
};

}  // namespace acus::guidance
