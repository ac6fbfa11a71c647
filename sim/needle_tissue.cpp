#include "sim/needle_tissue.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <string>
#include <unordered_map>
#include <vector>

#include <Eigen/LU>

#include "sim/collision.h"
#include "sim/fork_join.h"
#include "sim/tissue_solver.h"

namespace acus::sim {

namespace {

using Clock = std::chrono::steady_clock;

double since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

bool finite_pose(const Pose& p) { return p.matrix().allFinite(); }

// two unit vectors completing `t` (unit) to an orthonormal frame, deterministically
void lateral_basis(const Eigen::Vector3d& t, Eigen::Vector3d& e1, Eigen::Vector3d& e2) {
  const Eigen::Vector3d ref =
      std::abs(t.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  e1 = (ref - t * t.dot(ref)).normalized();
  e2 = t.cross(e1);
}

// rotation vector of R (unit quaternion log), [rad]
Eigen::Vector3d rotation_vector(const Eigen::Matrix3d& r) {
  const Eigen::AngleAxisd aa(r);
  return aa.angle() * aa.axis();
}

enum class Kind { Contact, Tip, Sliding, Obstacle };

// one constraint point and its rows
struct CPoint {
  Kind kind = Kind::Tip;
  int sliding = -1;                   // index into InteractionState::sliding
  TissuePoint tp;
  double s = 0.0;                     // needle arc length [m]
  BeamPoint bp;                       // needle point at s (free positions)
  Eigen::Vector3d pt = Eigen::Vector3d::Zero();  // tissue point (free) [m]
  int rows = 0, row0 = 0;
  Eigen::Matrix3d e = Eigen::Matrix3d::Zero();   // row directions (columns)
  const Eigen::MatrixXd* xt = nullptr;           // tissue columns A⁻¹ N_p (free x 3)
};

}  // namespace

// needle nodes closer than this to a rigid obstacle get a contact row [m]
constexpr double kObstacleMargin = 1e-3;

// one stale point's tissue columns are recomputed with the newest factor every this many steps
constexpr int kRefreshEvery = 4;

double tip_depth(const Model& model, const Eigen::Vector3d& tip) {
  return model.box_max.z() - tip.z();
}

// -------------------------------------------------------------------------------------------
// HapticForce

bool HapticForce::set(const HapticProblem& p) {
  valid_ = false;
  const int m = p.rows_count();
  if (m == 0) {
    solver_ = ConstraintSolver();
    return true;
  }
  if (solver_.capacity() < m) solver_.reserve(std::max(m, 2 * solver_.capacity()));
  const ConstraintSolveReport r = solver_.set_problem(p.W, p.delta_free, p.rows, p.lambda,
                                                      p.settings);
  if (!r.ok) return false;
  g_ = p.G;
  dir_ = p.direction;
  arm_ = p.arm;
  free0_ = p.delta_free;
  free_.resize(m);
  base_ = p.base;
  valid_ = true;
  return true;
}

Vec6d HapticForce::wrench(const Pose& base, int sweeps) {
  Vec6d w = Vec6d::Zero();
  if (!valid_ || !finite_pose(base)) return w;
  Vec6d twist;
  twist.head<3>() = base.translation() - base_.translation();
  twist.tail<3>() = rotation_vector(base.linear() * base_.linear().transpose());
  free_.noalias() = free0_;
  free_.noalias() += g_ * twist;
  if (!solver_.set_free_violation(0, free_)) return w;
  solver_.resolve(sweeps);
  const auto lambda = solver_.lambda();
  for (int r = 0; r < solver_.rows(); ++r) {
    const Eigen::Vector3d f = dir_.col(r) * lambda[r];
    w.head<3>() += f;
    w.tail<3>() += arm_.col(r).cross(f);
  }
  return w;
}

// -------------------------------------------------------------------------------------------
// NeedleTissue

struct NeedleTissue::Impl {
  const Model& model;
  TimoshenkoBeam beam;
  Eigen::VectorXd gravity;           // needle gravity loads
  SurfaceCollider surface;
  ElementLocator locator;
  ObstacleSet obstacles;                       // rigid layers' surfaces, fixed in space
  std::vector<int> obstacle_layer;             // layer of each obstacle
  std::vector<std::array<int, 3>> tri_local;  // per surface triangle: local indices in its tet
  std::vector<double> friction_bound;          // per layer: F_f of one sliding point [N]
  std::vector<LayerInteraction> inter;         // per layer: the interaction law in use

  // this step
  std::vector<CPoint> pts;
  ConstraintRows rows;
  Eigen::MatrixXd W, hn, xn;          // W; needle rhs / solutions (dofs x m)
  Eigen::MatrixXd wn;                 // the needle's part of W
  Eigen::VectorXd dfree, lambda, delta, applied;  // applied: the forces FM already had
  Eigen::VectorXd needle_loads;                    // gravity + predicted forces
  std::vector<Eigen::Vector3d> df;                 // correct(): per point its force change
  PgsSettings pgs;
  InteractionReport rep;
  HapticProblem haptic;
  double length = 0.0;

  // tissue compliance cache: material point id → A_F⁻¹ N_p, valid for factor `cache_serial`
  std::unordered_map<long, Eigen::MatrixXd> cache;
  std::unordered_map<long, int> cache_used;  // step stamp of last use
  std::unordered_map<long, long> cache_serial_of;  // factor serial each entry was made with
  int stamp = 0;

  explicit Impl(const Model& m)
      : model(m),
        beam([&] {
          BeamParams p = beam_params_from_needle(m.needle, m.needle.density);
          p.rayleigh_mass = m.interaction.needle_damping;
          return p;
        }()),
        surface(m.surface, m.mesh.nodes),
        locator(m.mesh.tets, m.mesh.nodes) {
    gravity = beam.gravity_loads(m.solver.gravity);
    // each rigid layer's boundary (from its own elements) is an obstacle; its nodes are fixed
    for (size_t l = 0; l < m.layers.size(); ++l) {
      if (!m.layers[l].rigid) continue;
      TetMesh part;
      part.nodes = m.mesh.nodes;
      for (size_t e = 0; e < m.mesh.tets.size(); ++e) {
        if (m.mesh.tet_layer[e] == static_cast<int>(l)) {
          part.tets.push_back(m.mesh.tets[e]);
          part.tet_layer.push_back(0);
        }
      }
      if (part.tets.empty()) continue;
      std::vector<std::array<int, 3>> tris;
      for (const SurfaceTriangle& t : boundary_surface(part)) tris.push_back(t.v);
      obstacles.add(m.layers[l].name, m.mesh.nodes, tris);
      obstacle_layer.push_back(static_cast<int>(l));
    }
    length = m.needle.length;
    tri_local.resize(m.surface.size());
    for (size_t i = 0; i < m.surface.size(); ++i) {
      const auto& tet = m.mesh.tets[m.surface[i].tet];
      for (int j = 0; j < 3; ++j) {
        tri_local[i][j] = static_cast<int>(std::find(tet.begin(), tet.end(), m.surface[i].v[j]) -
                                           tet.begin());
      }
    }
    for (const Material& mat : m.layers) {
      inter.push_back(layer_interaction_of(mat));
      friction_bound.push_back(mat.friction * m.interaction.constraint_distance);
    }
    pgs.tolerance = m.interaction.pgs_tolerance;
    pgs.max_iterations = m.interaction.pgs_max_iterations;
  }

  Eigen::Vector3d point_position(const Eigen::Matrix3Xd& x, const TissuePoint& tp) const {
    return tissue_point_position(x, tp);
  }

  // A_F⁻¹ N_p: the tissue's response to a unit force at tp along x, y, z (free DOFs x 3)
  static Eigen::MatrixXd point_columns(TissueSolver& tissue, const TissuePoint& tp) {
    Eigen::MatrixXd x = Eigen::MatrixXd::Zero(tissue.free_dofs(), 3);
    for (int k = 0; k < tp.count; ++k) {
      const int d = tissue.node_dof(tp.node[k]);
      if (d < 0) continue;
      for (int c = 0; c < 3; ++c) x(d + c, c) = tp.w[k];
    }
    tissue.factor_solve_columns(x);
    return x;
  }

  // W += the tissue part e_rᵀ (N_pᵀ X_q) e_c for every pair of points with a tissue side;
  // cols(i) gives point i's columns
  // (the points p in two halves on the step's two cores: each writes only its own rows of W)
  template <class Columns>
  void add_tissue_part(TissueSolver& tissue, Eigen::MatrixXd& w, Columns cols) const {
    const int np = static_cast<int>(pts.size());
    tissue.fork_join().run(2, [&](int h) {
      for (int i = np * h / 2; i < np * (h + 1) / 2; ++i) add_tissue_rows(tissue, w, cols, pts[i]);
    });
  }

  template <class Columns>
  void add_tissue_rows(TissueSolver& tissue, Eigen::MatrixXd& w, Columns& cols,
                       const CPoint& p) const {
    if (p.tp.count == 0) return;  // a rigid obstacle: no tissue side
    int dof[TissuePoint::kMaxNodes];
    for (int k = 0; k < p.tp.count; ++k) dof[k] = tissue.node_dof(p.tp.node[k]);
    for (size_t j = 0; j < pts.size(); ++j) {
      const CPoint& q = pts[j];
      if (q.tp.count == 0) continue;
      const Eigen::MatrixXd& xq = cols(j);
      Eigen::Matrix3d c = Eigen::Matrix3d::Zero();
      for (int k = 0; k < p.tp.count; ++k) {
        if (dof[k] >= 0) c += p.tp.w[k] * xq.block<3, 3>(dof[k], 0);
      }
      w.block(p.row0, q.row0, p.rows, q.rows) +=
          p.e.leftCols(p.rows).transpose() * c * q.e.leftCols(q.rows);
    }
  }

  // the tissue point at p (in `element`, positions x): the nodes within the load radius,
  // weights (1 − r²/a²)², the closest kTissueNodes; the element's own nodes by barycentric
  // weights when none is that close
  TissuePoint make_point(InteractionState& is, const Eigen::Matrix3Xd& x, int element,
                         const Eigen::Vector4d& bary, double a) const {
    TissuePoint tp;
    tp.element = element;
    tp.id = is.next_point_id++;
    const auto& tet = model.mesh.tets[element];
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    for (int k = 0; k < 4; ++k) p += bary[k] * x.col(tet[k]);
    std::vector<std::pair<double, int>>& near = scratch_near;
    near.clear();
    if (a > 0.0) {
      for (int i = 0; i < x.cols(); ++i) {
        const double r2 = (x.col(i) - p).squaredNorm();
        if (r2 < a * a) near.emplace_back(r2, i);
      }
    }
    if (near.size() < 4) {
      tp.count = 4;
      for (int k = 0; k < 4; ++k) {
        tp.node[k] = tet[k];
        tp.w[k] = bary[k];
      }
    } else {
      const size_t keep = std::min<size_t>(near.size(), TissuePoint::kMaxNodes);
      std::partial_sort(near.begin(), near.begin() + keep, near.end());
      double sum = 0.0;
      tp.count = static_cast<int>(keep);
      for (size_t k = 0; k < keep; ++k) {
        const double q = 1.0 - near[k].first / (a * a);
        tp.node[k] = near[k].second;
        tp.w[k] = q * q;
        sum += tp.w[k];
      }
      for (int k = 0; k < tp.count; ++k) tp.w[k] /= sum;
    }
    tp.offset.setZero();
    tp.offset = p - point_position(x, tp);
    return tp;
  }
  mutable std::vector<std::pair<double, int>> scratch_near;

  // depth of a tissue point in the rest configuration, below the top surface [m]
  double rest_depth(const TissuePoint& tp) const {
    if (tp.count == 0) return 0.0;
    return model.box_max.z() - point_position(model.mesh.nodes, tp).z();
  }

  // the cutting direction at the tip: the tip tangent, turned towards the bevel (tip frame +x,
  // the side of the bevel's point) by the steering angle
  Eigen::Vector3d cutting_direction(const BeamPoint& tip, int layer) const {
    const Eigen::Vector3d t = tip.tangent;
    const double phi = std::min(model.interaction.bevel_steering * bevel_turn(layer), 0.5);
    if (phi == 0.0) return t;
    Eigen::Vector3d b = tip.frame * Eigen::Vector3d::UnitX();
    b = (b - t * t.dot(b)).normalized();
    return (std::cos(phi) * t + std::sin(phi) * b).normalized();
  }

  // Turn of the cutting direction for a unit steering gain [rad], from a beam on an elastic
  // (Winkler) foundation: the tissue presses on the bevel face with a pressure ∝ E_t, whose
  // lateral resultant is F = E_t A_b with A_b = π (r_o² − r_i²) cot α (the face's area times the
  // cosine of its tilt); a semi-infinite beam of stiffness EI on a foundation of modulus
  // k ≈ E_t turns at its loaded end by θ = 2 F β² / k with β = (k / 4EI)^¼ (Hetényi), so
  // θ = A_b √(E_t / EI): stiffer tissue and thinner needles steer more. The gain
  // (InteractionParams::bevel_steering) absorbs the constants and is calibrated against
  // seed 004's radii (tests/sim/needle_bevel_test.cpp).
  double bevel_turn(int layer) const {
    const NeedleParams& n = model.needle;
    const double ro = 0.5 * n.outer_diameter, ri = 0.5 * n.inner_diameter;
    const double area = 3.14159265358979323846 * (ro * ro - ri * ri) / std::tan(n.bevel_angle);
    const double ei = n.young_modulus * beam.section().second_moment;
    const double et = layer >= 0 ? model.layers[layer].young_modulus : 0.0;
    return area * std::sqrt(et / ei);
  }

  void add_rows(CPoint& p, const Eigen::Vector3d& dir_axial, Kind kind, int layer,
                const InteractionState& is) {
    p.row0 = rows.size();
    if (kind == Kind::Obstacle) {
      p.rows = 1;
      p.e.col(0) = dir_axial;  // the obstacle's outward normal
      rows.add_unilateral();
      return;
    }
    if (kind == Kind::Contact) {
      // normal (unilateral) and two Coulomb friction rows bounded by μ times the normal force
      Eigen::Vector3d e1, e2;
      lateral_basis(dir_axial, e1, e2);
      p.rows = 3;
      p.e.col(0) = dir_axial;
      p.e.col(1) = e1;
      p.e.col(2) = e2;
      const int n = rows.add_unilateral();
      rows.add_friction(model.interaction.contact_friction, {n});
      rows.add_friction(model.interaction.contact_friction, {n});
      return;
    }
    Eigen::Vector3d e1, e2;
    lateral_basis(dir_axial, e1, e2);
    p.rows = 3;
    p.e.col(0) = e1;
    p.e.col(1) = e2;
    p.e.col(2) = dir_axial;
    rows.add_bilateral();
    rows.add_bilateral();
    if (kind == Kind::Tip) {
      const Material& mat = model.layers[layer];
      const LayerInteraction& li = inter[layer];
      const double f = mat.rigid                ? std::numeric_limits<double>::infinity()
                       : is.punctured[layer] ? li.cutting_force
                                             : li.puncture_force;
      rows.add_bounded(-f, 0.0);
    } else {
      const double f = friction_bound[layer];
      rows.add_bounded(-f, f);
    }
  }
};

bool NeedleTissue::rupture(State& s) const {
  const Impl& m = *impl_;
  InteractionState& is = s.interaction;
  const bool pressing = is.phase == TipPhase::Contact ||
                        (is.phase == TipPhase::Inside && is.anchor_layer >= 0 &&
                         !is.punctured[is.anchor_layer]);
  if (!pressing || m.model.layers[is.anchor_layer].rigid) return false;
  const Eigen::Vector3d tip = s.needle.x.col(s.needle.x.cols() - 1);
  is.events.push_back({s.time, "puncture", is.anchor_layer, m.model.layers[is.anchor_layer].name,
                       tip_depth(m.model, tip), m.rest_depth(is.anchor), true});
  is.punctured[is.anchor_layer] = 1;
  is.phase = TipPhase::Inside;
  is.anchor_advance = 0.0;
  is.tip_force.setZero();
  return true;
}

LayerInteraction layer_interaction_of(const Material& m) {
  return {m.puncture_force, m.cutting_force, m.friction};
}

std::string check_layer_interaction(const Model& model, int k, const LayerInteraction& li) {
  const int n = static_cast<int>(model.layers.size());
  if (k < 0 || k >= n) {
    return "layer interaction: layer index " + std::to_string(k) + " out of range (the model has " +
           std::to_string(n) + " layers)";
  }
  const Material& mat = model.layers[k];
  const std::string who = "layer interaction of layer " + std::to_string(k) + " (" + mat.name + ")";
  if (mat.rigid) return who + ": a rigid layer has no interaction law to change";
  const std::pair<const char*, double> fields[] = {{"puncture_force [N]", li.puncture_force},
                                                   {"cutting_force [N]", li.cutting_force},
                                                   {"friction [N/m]", li.friction}};
  for (const auto& [name, v] : fields) {
    if (!std::isfinite(v) || v < 0.0) {
      char buf[64];
      std::snprintf(buf, sizeof buf, "%g", v);
      return who + ": " + name + " must be finite and >= 0, got " + buf;
    }
  }
  return {};
}

NeedleTissue::NeedleTissue(const Model& model) : impl_(std::make_unique<Impl>(model)) {}

bool NeedleTissue::set_layer_interaction(int k, const LayerInteraction& li, std::string* error) {
  Impl& m = *impl_;
  const std::string why = check_layer_interaction(m.model, k, li);
  if (!why.empty()) {
    if (error) *error = why;
    return false;
  }
  m.inter[k] = li;
  // every sliding point's axial row reads its layer's bound when CD builds it: the points made
  // before the change slip at the new bound from the next step
  m.friction_bound[k] = li.friction * m.model.interaction.constraint_distance;
  return true;
}

const LayerInteraction& NeedleTissue::layer_interaction(int k) const { return impl_->inter.at(k); }
NeedleTissue::~NeedleTissue() = default;

const InteractionReport& NeedleTissue::report() const { return impl_->rep; }
const HapticProblem& NeedleTissue::haptic_problem() const { return impl_->haptic; }
const TimoshenkoBeam& NeedleTissue::beam() const { return impl_->beam; }
const Eigen::MatrixXd& NeedleTissue::compliance_matrix() const { return impl_->W; }

void NeedleTissue::reset(State& s, const Pose& base) const {
  const Impl& m = *impl_;
  s.needle = make_straight_beam_state(m.beam.params(), base);
  s.needle_base = base;
  s.interaction = InteractionState{};
  s.interaction.punctured.assign(m.model.layers.size(), 0);
  s.interaction.last_tip = s.needle.x.col(s.needle.x.cols() - 1);
}

void NeedleTissue::apply_predicted_forces(State& s) {
  Impl& m = *impl_;
  const InteractionState& is = s.interaction;
  m.needle_loads = m.gravity;
  if (s.f_ext.cols() != s.x.cols()) s.f_ext.resize(3, s.x.cols());
  s.f_ext.setZero();
  auto add = [&](const TissuePoint& tp, double arc, const Eigen::Vector3d& f) {
    if (tp.count == 0 || f.isZero(0.0)) return;
    for (int k = 0; k < tp.count; ++k) s.f_ext.col(tp.node[k]) -= tp.w[k] * f;
    const BeamPoint bp = m.beam.point_at(s.needle, arc);
    m.needle_loads.segment<12>(6 * bp.node) += bp.jacobian.transpose() * f;
  };
  if (is.phase != TipPhase::Outside) add(is.anchor, m.length, is.tip_force);
  for (const SlidingPoint& sp : is.sliding) add(sp.point, sp.s, sp.force);
}

bool NeedleTissue::free_motion(State& s, const Pose& base, double h) {
  Impl& m = *impl_;
  const auto t0 = Clock::now();
  m.rep = InteractionReport{};
  if (m.needle_loads.size() != m.gravity.size()) m.needle_loads = m.gravity;
  // the needle first follows its base rigidly (a predictor: a base step of an element's
  // length would otherwise crush the first element), then the implicit step finds its elastic
  // motion; the rigid part is added to the velocities afterwards
  const Pose old_base = m.beam.base_pose(s.needle);
  const Pose delta = base * old_base.inverse();
  const Eigen::Quaterniond dq(delta.linear());
  const Eigen::Vector3d dtheta = rotation_vector(delta.linear());
  const Eigen::Matrix3Xd before = s.needle.x;
  for (int i = 0; i < s.needle.x.cols(); ++i) {
    s.needle.x.col(i) = delta * Eigen::Vector3d(s.needle.x.col(i));
    s.needle.q[i] = (dq * s.needle.q[i]).normalized();
  }
  m.beam.set_base_pose(s.needle, base, 0.0);
  s.needle_base = base;
  const BeamSolveReport r = m.beam.dynamic_step(s.needle, m.needle_loads, h);
  if (r.ok && h > 0.0) {
    for (int i = 0; i < s.needle.x.cols(); ++i) {
      s.needle.v.col(i) += (delta * Eigen::Vector3d(before.col(i)) - before.col(i)) / h;
      s.needle.w.col(i) += dtheta / h;
    }
  }
  m.rep.needle_fm_seconds = since(t0);
  if (!r.ok) {
    m.rep.ok = false;
    m.rep.problem = "needle free motion: " + r.problem;
    return false;
  }
  return true;
}

void NeedleTissue::define(State& s) {
  Impl& m = *impl_;
  const auto t0 = Clock::now();
  InteractionState& is = s.interaction;
  if (is.punctured.size() != m.model.layers.size()) is.punctured.assign(m.model.layers.size(), 0);
  m.pts.clear();
  m.rows.clear();
  const BeamPoint tip = m.beam.point_at(s.needle, m.length);

  // the tip touching the surface: the segment swept since the last step, a little beyond
  if (is.phase == TipPhase::Outside) {
    // nothing to do while the swept segment is clear of the tissue's bounding box
    const Eigen::Vector3d lo = s.x.rowwise().minCoeff(), hi = s.x.rowwise().maxCoeff();
    const Eigen::Vector3d seg_lo = is.last_tip.cwiseMin(tip.position).array() - 1e-3;
    const Eigen::Vector3d seg_hi = is.last_tip.cwiseMax(tip.position).array() + 1e-3;
    const bool near = (seg_lo.array() <= hi.array()).all() && (seg_hi.array() >= lo.array()).all();
    // only the entry detection waits for the tip to come near: a tip that left through the far
    // side is outside with the shaft still in the tissue, and its sliding points (below) must
    // keep holding it (skipping them left their predicted loads on the needle unbalanced in
    // the free motion, and the needle flew off)
    if (near) {
      m.surface.update(s.x);
      const Eigen::Vector3d a = is.last_tip - 1e-4 * tip.tangent;
      const Eigen::Vector3d b = tip.position + 1e-5 * tip.tangent;
      const std::optional<SurfaceHit> hit = m.surface.first_hit(a, b);
      std::optional<ElementHit> in;
      if (!hit) {
        // already inside without crossing the surface this step (started inside, or came back
        // into its own track): cutting along the existing path
        m.locator.update(s.x);
        in = m.locator.locate(tip.position, 1e-9);
      }
      if (in) {
        is.phase = TipPhase::Inside;
        is.anchor = m.make_point(is, s.x, in->element, in->bary, m.model.interaction.load_radius);
        is.anchor_layer = m.model.mesh.tet_layer[in->element];
        is.anchor_triangle = -1;
        is.anchor_advance = 0.0;
        is.tip_force.setZero();
        is.punctured[is.anchor_layer] = 1;
      } else if (hit && hit->normal.dot(tip.tangent) < 0.0) {
        const SurfaceTriangle& st = m.model.surface[hit->triangle];
        Eigen::Vector4d bary = Eigen::Vector4d::Zero();
        for (int j = 0; j < 3; ++j) bary[m.tri_local[hit->triangle][j]] = hit->bary[j];
        is.phase = TipPhase::Contact;
        is.anchor = m.make_point(is, s.x, st.tet, bary, m.model.interaction.contact_radius);
        is.anchor_layer = m.model.mesh.tet_layer[st.tet];
        is.anchor_triangle = hit->triangle;
        is.anchor_advance = 0.0;
        is.tip_force.setZero();
        is.events.push_back({s.time + m.model.solver.time_step, "contact", is.anchor_layer,
                             m.model.layers[is.anchor_layer].name, tip_depth(m.model, tip.position),
                             m.rest_depth(is.anchor), false});
      }
    }
  }

  // tip point
  if (is.phase == TipPhase::Contact) {
    CPoint p;
    p.kind = Kind::Contact;
    p.tp = is.anchor;
    p.s = m.length;
    p.bp = tip;
    p.pt = m.point_position(s.x, p.tp);
    const auto& v = m.model.surface[is.anchor_triangle].v;
    const Eigen::Vector3d n =
        (s.x.col(v[1]) - s.x.col(v[0])).cross(s.x.col(v[2]) - s.x.col(v[0])).normalized();
    m.add_rows(p, n, Kind::Contact, is.anchor_layer, is);
    m.pts.push_back(p);
  } else if (is.phase == TipPhase::Inside) {
    CPoint p;
    p.kind = Kind::Tip;
    p.tp = is.anchor;
    p.s = m.length;
    p.bp = tip;
    p.pt = m.point_position(s.x, p.tp);
    m.add_rows(p, m.cutting_direction(tip, is.anchor_layer), Kind::Tip, is.anchor_layer, is);
    m.pts.push_back(p);
  }

  // sliding points along the shaft
  for (size_t i = 0; i < is.sliding.size(); ++i) {
    const SlidingPoint& sp = is.sliding[i];
    CPoint p;
    p.kind = Kind::Sliding;
    p.sliding = static_cast<int>(i);
    p.tp = sp.point;
    p.s = sp.s;
    p.bp = m.beam.point_at(s.needle, sp.s);
    p.pt = m.point_position(s.x, p.tp);
    m.add_rows(p, p.bp.tangent, Kind::Sliding, sp.layer, is);
    m.pts.push_back(p);
  }

  // rigid obstacles: a unilateral row at every needle node near one (the tip is the last node)
  if (m.obstacles.size() > 0) {
    const int nn = static_cast<int>(s.needle.x.cols());
    for (int i = 1; i < nn; ++i) {
      const double arc = m.length * i / (nn - 1);
      const Eigen::Vector3d x = s.needle.x.col(i);
      const std::optional<ObstacleHit> hit = m.obstacles.closest(x, kObstacleMargin);
      if (!hit) continue;
      CPoint p;
      p.kind = Kind::Obstacle;
      p.s = arc;
      p.bp = m.beam.point_at(s.needle, arc);
      p.pt = hit->point;
      m.add_rows(p, hit->normal, Kind::Obstacle, -1, is);
      m.pts.push_back(p);
    }
  }

  // free violations and the warm start
  const int nr = m.rows.size();
  m.dfree.resize(nr);
  m.applied.resize(nr);
  for (const CPoint& p : m.pts) {
    const Eigen::Vector3d gap = p.bp.position - p.pt;
    for (int r = 0; r < p.rows; ++r) m.dfree[p.row0 + r] = p.e.col(r).dot(gap);
    // the force the free motion already had here, in this step's row directions (3
    // orthonormal rows per point)
    const Eigen::Vector3d f = p.kind == Kind::Sliding    ? is.sliding[p.sliding].force
                              : p.kind == Kind::Obstacle ? Eigen::Vector3d::Zero()
                                                         : is.tip_force;
    m.applied.segment(p.row0, p.rows) = p.e.leftCols(p.rows).transpose() * f;
    if (p.kind == Kind::Tip) m.dfree[p.row0 + 2] -= is.anchor_advance;  // this step's advance
  }
  m.lambda = m.applied;  // warm start
  m.rep.rows = nr;
  m.rep.points = static_cast<int>(m.pts.size());
  m.rep.cd_seconds = since(t0);
}

bool NeedleTissue::compliance(TissueSolver& tissue) {
  Impl& m = *impl_;
  const auto t0 = Clock::now();
  const int nr = m.rows.size();
  m.W.setZero(nr, nr);
  if (nr == 0) {
    m.rep.cc_seconds = since(t0);
    return true;
  }
  // needle: X_n = A_n⁻¹ J_pᵀ e_r, W_n = H_n X_n (base clamped: its DOF ignored)
  const int nd = m.beam.dofs();
  m.hn.setZero(nd, nr);
  for (const CPoint& p : m.pts) {
    const int d0 = 6 * p.bp.node;
    for (int r = 0; r < p.rows; ++r) {
      m.hn.block(d0, p.row0 + r, 12, 1) = p.bp.jacobian.transpose() * p.e.col(r);
    }
  }
  m.xn = m.hn;
  m.beam.solve_columns_in_place(m.xn);
  m.W.noalias() = m.hn.transpose() * m.xn;

  // tissue: cached A_F⁻¹ N_p per material point
  const long serial = tissue.factor_serial();
  if (serial == 0) {
    m.rep.ok = false;
    m.rep.problem = "compliance: the tissue has no factor";
    return false;
  }
  ++m.stamp;
  // Columns of a point are reused across factor changes (the asynchronous factor changes every
  // few steps while a point's columns change only with the tissue's slowly varying stiffness);
  // new points get the current factor's, and one stale point is refreshed every kRefreshEvery
  // steps,
  // so W mixes factors a few steps apart (symmetrised below). The cost of a full refresh
  // (3 solves per point) is what this avoids; see the README's performance section.
  int refreshed = 0;
  for (CPoint& p : m.pts) {
    if (p.tp.count == 0) continue;  // a rigid obstacle: no tissue side
    auto it = m.cache.find(p.tp.id);
    const bool stale = it != m.cache.end() && m.cache_serial_of[p.tp.id] != serial;
    if (stale && refreshed == 0 && m.stamp % kRefreshEvery == 0) {
      m.cache.erase(it);
      it = m.cache.end();
      ++refreshed;
    }
    if (it == m.cache.end()) {
      Eigen::MatrixXd x = Impl::point_columns(tissue, p.tp);
      it = m.cache.emplace(p.tp.id, std::move(x)).first;
      m.cache_serial_of[p.tp.id] = serial;
      ++m.rep.tissue_columns;
    }
    m.cache_used[p.tp.id] = m.stamp;
    p.xt = &it->second;
  }
  m.wn = m.W;  // the needle's part
  // W_t(r, c) = e_rᵀ (N_pᵀ X_q) e_c
  m.add_tissue_part(tissue, m.W, [&](size_t j) -> const Eigen::MatrixXd& { return *m.pts[j].xt; });
  // columns from different factors: keep W symmetric
  m.W = 0.5 * (m.W + m.W.transpose()).eval();
  // forget the columns of points that are gone
  for (auto it = m.cache_used.begin(); it != m.cache_used.end();) {
    if (it->second != m.stamp) {
      m.cache.erase(it->first);
      m.cache_serial_of.erase(it->first);
      it = m.cache_used.erase(it);
    } else {
      ++it;
    }
  }
  m.rep.cc_seconds = since(t0);
  return true;
}

TipJacobian NeedleTissue::tip_jacobian(const State& s) const {
  const Impl& m = *impl_;
  TipJacobian out;
  const BeamPoint tip = m.beam.point_at(s.needle, m.length);
  out.tip = tip.position;
  out.direction = tip.tangent;
  const Eigen::Vector3d arm = tip.position - s.needle_base.translation();
  // rigid part: the free motion moves the whole needle with the base
  for (int i = 0; i < 3; ++i) {
    const Eigen::Vector3d a = Eigen::Vector3d::Unit(i);
    out.J.block<3, 1>(0, i) = a;                                  // δp = δt
    out.J.block<3, 1>(0, 3 + i) = a.cross(arm);                   // δp = δθ × (p − b)
    out.J.block<3, 1>(3, 3 + i) = a.cross(tip.tangent);           // δd = δθ × d
  }
  const HapticProblem& hp = m.haptic;
  const int nr = hp.rows_count();
  if (nr == 0) {
    out.ok = true;  // no constraint: the needle moves rigidly
    return out;
  }
  if (m.xn.cols() != nr || hp.G.rows() != nr) {
    out.problem = "tip Jacobian: the last step's problem is incomplete";
    return out;
  }
  // the needle's compliance at the tip: rows of X_n for the last node's DOFs
  const int nd = m.beam.dofs();
  const Eigen::MatrixXd c_pos = m.xn.middleRows(nd - 6, 3);
  const Eigen::MatrixXd c_rot = m.xn.middleRows(nd - 3, 3);
  // A base rotation turns the needle's configuration but not its loads (gravity and the
  // predicted constraint forces are fixed in the world): the free motion then adds the elastic
  // response A_n⁻¹ (−δθ × f) to the rigid one, per node for forces and moments
  Eigen::MatrixXd rot_free = Eigen::MatrixXd::Zero(nd, 3);
  if (m.needle_loads.size() == nd) {
    for (int a = 0; a < 3; ++a) {
      const Eigen::Vector3d axis = Eigen::Vector3d::Unit(a);
      for (int n = 0; n < nd / 6; ++n) {
        rot_free.block<3, 1>(6 * n, a) =
            -axis.cross(Eigen::Vector3d(m.needle_loads.segment<3>(6 * n)));
        rot_free.block<3, 1>(6 * n + 3, a) =
            -axis.cross(Eigen::Vector3d(m.needle_loads.segment<3>(6 * n + 3)));
      }
    }
    m.beam.solve_columns_in_place(rot_free);
  }
  // The re-solve for a small base motion keeps the step's active set (which rows are free and
  // which sit at a bound): it is then linear, and exact as long as no row changes state. Free
  // rows obey (W̃ Δλ)_F = −Δδ_free,F with W̃ = W + εI (the PGS regularisation); rows at a
  // constant bound keep their force; friction rows at their bound follow ±μ ΔN of their normals.
  const ConstraintRows& rows = hp.rows;
  const Eigen::VectorXd& l0 = hp.lambda;
  auto normal_norm = [&](int i) {
    double n2 = 0.0;
    for (int k = 0; k < rows.normal_count[i]; ++k) {
      const double v = l0[rows.normal_rows[rows.normal_first[i] + k]];
      n2 += v * v;
    }
    return std::sqrt(n2);
  };
  auto at = [](double v, double b) { return std::abs(v - b) <= 1e-12 * std::max(1.0, std::abs(b)); };
  std::vector<int> free_index(nr, -1);
  std::vector<int> free_rows;
  std::vector<double> clamp_sign(nr, 0.0);  // friction rows at a bound: ±1
  for (int i = 0; i < nr; ++i) {
    bool free = true;
    switch (rows.kind[i]) {
      case RowKind::Bilateral:
        break;
      case RowKind::Unilateral:
        free = l0[i] > 0.0;
        break;
      case RowKind::Bounded:
        free = !at(l0[i], rows.lo[i]) && !at(l0[i], rows.hi[i]);
        break;
      case RowKind::Friction: {
        const double n = rows.normal_count[i] > 0 ? normal_norm(i) : 0.0;
        const double lo = rows.lo[i] - rows.mu[i] * n, hi = rows.hi[i] + rows.mu[i] * n;
        if (at(l0[i], lo) || at(l0[i], hi)) {
          free = false;
          if (rows.normal_count[i] > 0 && n > 0.0) clamp_sign[i] = at(l0[i], hi) ? 1.0 : -1.0;
        }
        break;
      }
    }
    if (free) {
      free_index[i] = static_cast<int>(free_rows.size());
      free_rows.push_back(i);
    }
  }
  const int nf = static_cast<int>(free_rows.size());
  // Δλ = P Δλ_F: identity on free rows, the friction coupling on clamped friction rows
  Eigen::MatrixXd P = Eigen::MatrixXd::Zero(nr, nf);
  for (int k = 0; k < nf; ++k) P(free_rows[k], k) = 1.0;
  for (int i = 0; i < nr; ++i) {
    if (clamp_sign[i] == 0.0) continue;
    const double n = normal_norm(i);
    for (int k = 0; k < rows.normal_count[i]; ++k) {
      const int j = rows.normal_rows[rows.normal_first[i] + k];
      // ∂N/∂λ_j = λ_j / N; a normal row that is itself clamped does not move
      if (free_index[j] >= 0) P(i, free_index[j]) += clamp_sign[i] * rows.mu[i] * l0[j] / n;
    }
  }
  // the perturbations' free violations: G e_i (plus the rotated loads' term) per DOF
  Eigen::Matrix<double, Eigen::Dynamic, 6> ddfree(nr, 6);
  ddfree = hp.G;
  ddfree.rightCols<3>() += m.hn.transpose() * rot_free;
  for (int i = 3; i < 6; ++i) {
    const auto extra = rot_free.col(i - 3);
    out.J.block<3, 1>(0, i) += extra.segment<3>(nd - 6);
    const Eigen::Vector3d dw = extra.segment<3>(nd - 3);
    out.J.block<3, 1>(3, i) += dw.cross(tip.tangent);
  }
  Eigen::MatrixXd dl = Eigen::MatrixXd::Zero(nr, 6);  // Δλ per unit motion of each DOF
  if (nf > 0) {
    Eigen::MatrixXd a(nf, nf);
    Eigen::MatrixXd wp = hp.W * P;  // nr x nf
    for (int r = 0; r < nf; ++r) a.row(r) = wp.row(free_rows[r]);
    a.diagonal().array() += hp.settings.regularisation;
    Eigen::MatrixXd rhs(nf, 6);
    for (int r = 0; r < nf; ++r) rhs.row(r) = -ddfree.row(free_rows[r]);
    const Eigen::PartialPivLU<Eigen::MatrixXd> lu(a);
    dl = P * lu.solve(rhs);
    if (!dl.allFinite()) {
      out.problem = "tip Jacobian: the constraint problem's free rows are singular";
      return out;
    }
  }
  out.solves = 6;
  out.free_rows = nf;
  for (int i = 0; i < 6; ++i) {
    out.J.block<3, 1>(0, i) += c_pos * dl.col(i);
    const Eigen::Vector3d dw = c_rot * dl.col(i);  // rotation of the tip node per unit motion
    out.J.block<3, 1>(3, i) += dw.cross(tip.tangent);
  }
  out.ok = true;
  return out;
}

double NeedleTissue::compliance_error(TissueSolver& tissue) const {
  const Impl& m = *impl_;
  const int nr = m.rows.size();
  if (nr == 0 || m.wn.rows() != nr) return 0.0;
  std::vector<Eigen::MatrixXd> fresh;
  fresh.reserve(m.pts.size());
  for (const CPoint& p : m.pts) {
    fresh.push_back(p.tp.count > 0 ? Impl::point_columns(tissue, p.tp) : Eigen::MatrixXd());
  }
  Eigen::MatrixXd exact = m.wn;
  m.add_tissue_part(tissue, exact, [&](size_t j) -> const Eigen::MatrixXd& { return fresh[j]; });
  return (m.W - exact).norm() / exact.norm();
}

bool NeedleTissue::solve() {
  Impl& m = *impl_;
  const auto t0 = Clock::now();
  const int nr = m.rows.size();
  m.delta.resize(nr);
  if (nr == 0) {
    m.rep.sc_seconds = since(t0);
    return true;
  }
  // a compliance of 1e-3 of the mean diagonal in series with every row: neighbouring sliding
  // points share most of their load patch, their rows are nearly redundant, and Gauss–Seidel
  // crawls along the redundant direction without it (see sim/constraint_solver.h); the rows
  // then yield by ε λ, micrometres at these forces
  m.pgs.regularisation = 1e-3 * m.W.diagonal().mean();
  // δ = δ_free + W (λ − λ_applied): the free motion already had λ_applied
  m.dfree.noalias() -= m.W * m.applied;
  const ConstraintSolveReport r = solve_pgs(m.W, m.dfree, m.rows, m.pgs, m.lambda, m.delta);
  m.rep.iterations = r.iterations;
  m.rep.residual = r.residual;
  m.rep.converged = r.converged;
  if (!r.ok) {
    m.rep.ok = false;
    m.rep.problem = "constraint solve: " + r.problem;
    m.lambda.setZero();
  }
  m.rep.sc_seconds = since(t0);
  return r.ok;
}

void NeedleTissue::correct(State& s, TissueSolver& tissue, double h) {
  Impl& m = *impl_;
  const auto t0 = Clock::now();
  InteractionState& is = s.interaction;
  const int nr = m.rows.size();
  const double t_end = s.time + h;
  is.base_force.setZero();
  is.base_torque.setZero();
  if (nr > 0) {
    // needle: Δq = X_n (λ − λ_applied)
    const Eigen::VectorXd dlambda = m.lambda - m.applied;
    const Eigen::VectorXd dq = m.xn * dlambda;
    m.beam.apply_increment(s.needle, dq, h);
    // tissue: Δx = Σ_p X_p (−f_p), the DOFs in two halves on the step's two cores (each DOF's
    // sum over the points in the same order: the same bits as on one core)
    const int nf = tissue.free_dofs();
    Eigen::VectorXd dx = Eigen::VectorXd::Zero(nf);
    m.df.resize(m.pts.size());
    for (size_t i = 0; i < m.pts.size(); ++i) {
      const CPoint& p = m.pts[i];
      const Eigen::Vector3d f = p.e.leftCols(p.rows) * m.lambda.segment(p.row0, p.rows);
      m.df[i] = p.e.leftCols(p.rows) * dlambda.segment(p.row0, p.rows);
      is.base_force += f;
      is.base_torque += (p.bp.position - s.needle_base.translation()).cross(f);
    }
    tissue.fork_join().run(2, [&](int h) {
      const int r0 = nf * h / 2, len = nf * (h + 1) / 2 - r0;
      for (size_t i = 0; i < m.pts.size(); ++i) {
        const CPoint& p = m.pts[i];
        if (p.xt) dx.segment(r0, len).noalias() -= p.xt->middleRows(r0, len) * m.df[i];
      }
    });
    for (int i = 0; i < s.x.cols(); ++i) {
      const int d = tissue.node_dof(i);
      if (d < 0) continue;
      s.x.col(i) += dx.segment<3>(d);
      s.v.col(i) += dx.segment<3>(d) / h;
    }
    // the problem for the haptic loop
    HapticProblem& hp = m.haptic;
    hp.W = m.W;
    hp.delta_free = m.dfree;
    hp.rows = m.rows;
    hp.lambda = m.lambda;
    hp.settings = m.pgs;
    hp.base = s.needle_base;
    hp.G.resize(nr, 6);
    hp.direction.resize(3, nr);
    hp.arm.resize(3, nr);
    for (const CPoint& p : m.pts) {
      const Eigen::Vector3d arm = p.bp.position - s.needle_base.translation();
      for (int r = 0; r < p.rows; ++r) {
        const int row = p.row0 + r;
        const Eigen::Vector3d e = p.e.col(r);
        hp.direction.col(row) = e;
        hp.arm.col(row) = arm;
        hp.G.block<1, 3>(row, 0) = e.transpose();
        hp.G.block<1, 3>(row, 3) = arm.cross(e).transpose();
      }
    }
  } else {
    m.haptic = HapticProblem{};
  }

  // events and the next step's points, at the corrected positions
  const BeamPoint tip = m.beam.point_at(s.needle, m.length);
  const double depth = tip_depth(m.model, tip.position);
  auto event = [&](const char* kind, int layer) {
    is.events.push_back({t_end, kind, layer,
                         layer >= 0 ? m.model.layers[layer].name : std::string(), depth,
                         m.rest_depth(is.anchor), false});
  };
  bool just_punctured = false;  // the anchor stays the entry point for this step
  bool on_obstacle = false;
  for (const CPoint& p : m.pts) {
    if (p.kind == Kind::Obstacle) {
      on_obstacle |= m.lambda[p.row0] > 0.0;
    } else if (p.kind == Kind::Sliding) {
      is.sliding[p.sliding].force = p.e * m.lambda.segment<3>(p.row0);
    } else if (p.kind == Kind::Contact) {
      is.tip_force = p.e * m.lambda.segment<3>(p.row0);
      const LayerInteraction& li = m.inter[is.anchor_layer];
      // the tip's push along the shaft breaks the boundary (the deformed surface's normal
      // tilts, so the normal row alone does not carry all of it)
      if (-tip.tangent.dot(is.tip_force) > li.puncture_force) {
        // the boundary breaks: the tip is in; the first sliding point is the entry point
        is.phase = TipPhase::Inside;
        just_punctured = true;
        is.punctured[is.anchor_layer] = 1;
        is.anchor_advance = 0.0;
        is.tip_force.setZero();
        event("puncture", is.anchor_layer);
      } else if (m.lambda[p.row0] <= 0.0 && m.delta[p.row0] > 1e-4) {
        is.phase = TipPhase::Outside;
        event("contact_lost", is.anchor_layer);
      }
    } else {
      is.tip_force = p.e * m.lambda.segment<3>(p.row0);
      const LayerInteraction& li = m.inter[is.anchor_layer];
      if (!is.punctured[is.anchor_layer] &&
          -m.lambda[p.row0 + 2] >= li.puncture_force * (1.0 - 1e-6)) {
        is.punctured[is.anchor_layer] = 1;
        // the boundary gave way: the resistance drops to the cutting force
        is.tip_force = p.e * Eigen::Vector3d(m.lambda[p.row0], m.lambda[p.row0 + 1],
                                             -li.cutting_force);
        event("puncture", is.anchor_layer);
      }
      is.anchor_advance = p.e.col(2).dot(tip.position - m.point_position(s.x, is.anchor));
    }
  }

  if (is.phase == TipPhase::Inside && !just_punctured) {
    m.locator.update(s.x);
    std::optional<ElementHit> at = m.locator.locate(tip.position, 1e-9);
    // on the surface (just punctured, or leaving): still in while within a millimetre of the
    // mesh (the tip's point is a load patch's average, not exactly on the deformed surface)
    if (!at) at = m.locator.nearest(tip.position, 1e-3);
    if (!at) {
      // the tip left the mesh (withdrawn through the entry, or out through a side)
      event("layer_exit", is.anchor_layer);
      is.phase = TipPhase::Outside;
      is.anchor = TissuePoint{};
      is.anchor_layer = -1;
      is.tip_force.setZero();
    } else {
      // a renewed anchor leaves the old one behind: it becomes a sliding point when it is a
      // constraint distance beyond the last one (or is the first), so sliding points are
      // never the tip's own point (two identical rows would make W singular)
      auto promote = [&] {
        double s_max = -1e300;
        for (const SlidingPoint& sp : is.sliding) s_max = std::max(s_max, sp.s);
        const double s_old = m.length - is.anchor_advance;
        if (is.sliding.empty() || s_old - s_max >= m.model.interaction.constraint_distance) {
          SlidingPoint sp;
          sp.point = is.anchor;
          sp.s = std::clamp(s_old, 0.0, m.length);
          sp.layer = is.anchor_layer;
          // it takes over the tip's lateral load (prediction); the tip keeps its axial one
          const Eigen::Vector3d t = tip.tangent;
          sp.force = is.tip_force - t * t.dot(is.tip_force);
          is.tip_force = t * t.dot(is.tip_force);
          is.sliding.push_back(sp);
        }
      };
      const int layer = m.model.mesh.tet_layer[at->element];
      if (m.model.layers[layer].rigid) {
        // at a rigid obstacle's surface: its contact rows hold the needle; the tip keeps its
        // point in the soft tissue
      } else if (layer != is.anchor_layer) {
        event("layer_exit", is.anchor_layer);
        promote();
        is.anchor = m.make_point(is, s.x, at->element, at->bary, m.model.interaction.load_radius);
        is.anchor_layer = layer;
        is.anchor_advance = 0.0;
        is.tip_force.setZero();
        if (!is.punctured[layer]) event("contact", layer);
      } else if (std::abs(is.anchor_advance) > m.model.interaction.tip_anchor_distance) {
        promote();
        is.anchor = m.make_point(is, s.x, at->element, at->bary, m.model.interaction.load_radius);
        is.anchor_advance = 0.0;
        
      }
    }
  }

  if (on_obstacle && !is.on_obstacle) event("obstacle_contact", -1);
  is.on_obstacle = on_obstacle;

  // sliding points: follow the slip (re-projection onto the shaft), release those ahead of a
  // retracting tip (issue 4 item 3g)
  for (SlidingPoint& sp : is.sliding) {
    const Eigen::Vector3d pt = m.point_position(s.x, sp.point);
    for (int k = 0; k < 2; ++k) {  // closest needle point (two projection updates)
      const BeamPoint bp = m.beam.point_at(s.needle, sp.s);
      sp.s += bp.tangent.dot(pt - bp.position);
    }
  }
  is.sliding.erase(std::remove_if(is.sliding.begin(), is.sliding.end(),
                                  [&](const SlidingPoint& sp) { return sp.s > m.length; }),
                   is.sliding.end());
  is.last_tip = tip.position;
  m.rep.correction_seconds = since(t0);
}

}  // namespace acus::sim
