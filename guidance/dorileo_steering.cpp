#include "guidance/dorileo_steering.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>

namespace acus::guidance {

namespace {

constexpr double kPi = 3.14159265358979323846;

std::string fmt(const char* f, double a, double b = 0.0, double c = 0.0) {
  char buf[160];
  std::snprintf(buf, sizeof(buf), f, a, b, c);
  return buf;
}

}  // namespace

// -------------------------------------------------------------------------------------------
// [SECTION] the model's equations
// -------------------------------------------------------------------------------------------

double needle_second_moment(double outer_diameter, double inner_diameter) {
  // eq. (2), seed 001: I = π/64 (d_out⁴ − d_inn⁴)
  const double d4 = std::pow(outer_diameter, 4) - std::pow(inner_diameter, 4);
  return kPi / 64.0 * d4;
}

double needle_stiffness(double young_modulus, double second_moment, double length) {
  // eq. (1), seed 001: Kn = 3EI/L³
  return 3.0 * young_modulus * second_moment / (length * length * length);
}

double predicted_deflection(double kt, double kn, double dy, double h) {
  // eq. (7), seed 001: δx̂_{i+1} = Kt δy_{i+1} H_i / (Kt + Kn)
  return kt * dy * h / (kt + kn);
}

double adapted_h(double kt, double kn, double dx, double dy) {
  // eq. (8), seed 001: H_i = (Kt + Kn) δx_i / (Kt δy_i)
  return (kt + kn) * dx / (kt * dy);
}

std::optional<PlanePoint> line_at_depth(const PlanePoint& a, const PlanePoint& b, double y) {
  const double dy = b.y() - a.y();
  if (std::abs(dy) < 1e-12) return std::nullopt;
  const double s = (y - b.y()) / dy;
  return PlanePoint(b.x() + s * (b.x() - a.x()), y);
}

std::optional<PlanePoint> predict_tip(const PlanePoint& a, const PlanePoint& b, double y,
                                      double kt, double kn, double h) {
  // eq. (3), seed 001: N̂_{i+1} = L_i + [δx̂_{i+1}, 0], L_i on the line at the next depth
  const std::optional<PlanePoint> l = line_at_depth(a, b, y);
  if (!l) return std::nullopt;
  return PlanePoint(l->x() + predicted_deflection(kt, kn, y - b.y(), h), y);
}

double suggested_entry_x(const PlanePoint& target, double kt, double kn, double h) {
  // inverse of eqs. (3), (7) for N_0 = E on the vertical axis (Fig. 6.I, seed 001):
  // N̂_F = E + [Δx̂, Δy] = T  =>  x_E = T_x − Kt Δy H / (Kt + Kn), Δy = T_y − E_y
  return target.x() - predicted_deflection(kt, kn, target.y(), h);
}

std::optional<double> steering_angle(const PlanePoint& base, const PlanePoint& tip,
                                     const PlanePoint& target, double kt, double kn, double h) {
  // seed 001 §2.2: φ_i = ‖L_{F_i} − L_{F_{i−1}}‖ / Δy_i, signed here, with L_{F_{i−1}} the
  // current axis (B_{i−1} N_i) at the target depth and L_{F_i} = T_i − [Δx̂_i, 0]
  const double dy = target.y() - tip.y();
  if (!(dy > 0.0)) return std::nullopt;
  const std::optional<PlanePoint> c = line_at_depth(base, tip, target.y());
  if (!c) return std::nullopt;
  const double desired = target.x() - predicted_deflection(kt, kn, dy, h);
  return (desired - c->x()) / dy;
}

// -------------------------------------------------------------------------------------------
// [SECTION] DeflectionPlane
// -------------------------------------------------------------------------------------------

void DeflectionPlane::reset(const PlanePoint& base, double h0) {
  nodes_.assign(1, PlanePoint::Zero());
  bases_.clear();
  h_.assign(1, h0);
  step_base_ = base;
}

std::pair<PlanePoint, PlanePoint> DeflectionPlane::reference(ReferenceLine ref) const {
  const size_t n = nodes_.size();
  if (ref == ReferenceLine::Link && n >= 2) return {nodes_[n - 2], nodes_[n - 1]};
  return {step_base_, nodes_[n - 1]};
}

double DeflectionPlane::add_node(const PlanePoint& tip, double kt, double kn, ReferenceLine ref) {
  const auto [a, b] = reference(ref);
  const double dy = tip.y() - b.y();
  double dx = 0.0;
  // the measured deflection δx_i: from L_{i−1} (the reference line at the new depth) to N_i
  if (const std::optional<PlanePoint> l = line_at_depth(a, b, tip.y())) dx = tip.x() - l->x();
  bases_.push_back(step_base_);
  nodes_.push_back(tip);
  // eq. (8), seed 001 (kept when the step is too short to measure a deflection over)
  h_.push_back(std::abs(dy) > 1e-4 ? adapted_h(kt, kn, dx, dy) : h_.back());
  return dx;
}

// -------------------------------------------------------------------------------------------
// [SECTION] DorileoSteering
// -------------------------------------------------------------------------------------------

PlanePoint DorileoSteering::to_plane(const Eigen::Vector3d& w, int k) const {
  const Eigen::Vector3d d = w - entry_;
  return PlanePoint(d.dot(lateral_[k]), d.dot(axis_));
}

Eigen::Vector3d DorileoSteering::effective_base(const Eigen::Vector3d& b) const {
  // the base the tip's path behaves as if it had: the lateral part of the base's motion since
  // the node, scaled by the steering efficacy (b itself for the paper's k = 1)
  Eigen::Vector3d moved = b - base_at_node_;
  moved -= moved.dot(axis_) * axis_;
  return b + (p_.steering_efficacy - 1.0) * moved;
}

void DorileoSteering::init(const Measurements& m) {
  entry_ = m.entry_point;
  axis_ = m.insertion_direction.normalized();
  // the bevel plane: the base's x axis (the side the bevel bends towards) off the axis
  Eigen::Vector3d u = p_.image_lateral.norm() > 0.0 ? p_.image_lateral
                                                    : Eigen::Vector3d(m.base_pose.linear().col(0));
  u -= u.dot(axis_) * axis_;
  if (u.norm() < 1e-6) {
    u = axis_.unitOrthogonal();
  }
  lateral_[0] = u.normalized();
  lateral_[1] = axis_.cross(lateral_[0]).normalized();
  const Eigen::Vector3d b = m.base_pose.translation();
  plane_[0].reset(to_plane(b, 0), p_.h0);
  plane_[1].reset(to_plane(b, 1), p_.h0_second);
  last_base_ = m.base_pose;
  still_since_ = m.time;
  base_depth_at_node_ = (b - entry_).dot(axis_);
  base_at_node_ = b;
  step_base_frozen_ = false;
  const double length = std::max(1e-3, (m.tip->position - b).dot(axis_));
  kn_ = needle_stiffness(p_.needle_young_modulus,
                         needle_second_moment(p_.needle_outer_diameter, p_.needle_inner_diameter),
                         length);
  initialised_ = true;
}

Assistance DorileoSteering::update(const Measurements& m) {
  Assistance a;
  if (!m.tip) {
    a.warnings.push_back("no tip measurement yet");
    return a;
  }
  // (re)start on the first measurement, and when the plan's entry point changes before the
  // insertion began (the suggested entry was accepted)
  if (!initialised_ || (measured_nodes() == 0 && (m.entry_point - entry_).norm() > 1e-9)) init(m);
  a.valid = true;

  // pause detection from the robot's own base reading
  const Pose& base = m.base_pose;
  const Eigen::Vector3d b = base.translation();
  const double turned = Eigen::AngleAxisd(base.linear().transpose() * last_base_.linear()).angle();
  if ((b - last_base_.translation()).norm() > 1e-6 || turned > 1e-6) {
    still_since_ = m.time;
    sum_.setZero();
    samples_ = 0;
  }
  last_base_ = base;
  // the step in progress starts from the base as it is at the end of the pause (after steering)
  const double base_depth = (b - entry_).dot(axis_);
  if (measured_nodes() == 0) base_at_node_ = b;  // before the insertion: positioning, not steering
  if (!step_base_frozen_) {
    if (base_depth - base_depth_at_node_ > 1e-3) {
      step_base_frozen_ = true;
    } else {
      const Eigen::Vector3d be = effective_base(b);
      for (int k = 0; k < 2; ++k) plane_[k].set_step_base(to_plane(be, k));
    }
  }

  // a tracker dropout: do not steer on an old tip
  if (m.tip_age > p_.stale_after) {
    a.stale = true;
    a.warnings.push_back(fmt("tracker dropout: the tip was last measured %.0f ms ago (limit %.0f "
                             "ms); steering withheld",
                             1e3 * m.tip_age, 1e3 * p_.stale_after));
    sum_.setZero();
    samples_ = 0;
  } else if (m.tip_fresh && m.time - still_since_ >= p_.settle_time) {
    if (samples_ == 0) first_sample_time_ = m.tip->time;
    sum_ += m.tip->position;
    ++samples_;
    const Eigen::Vector3d mean = sum_ / samples_;
    const double depth = (mean - entry_).dot(axis_);
    const double last_depth = plane_[0].nodes().back().y();
    const double spacing = std::max(0.25 * p_.step, 2e-3);
    if (m.tip->time - first_sample_time_ >= p_.averaging_time && depth > last_depth + spacing) {
      // a new node N_i: adapt H in each plane (eq. (8), seed 001), with Kn of the current free
      // length L = L_out + L_in projected on the axis (eq. (1))
      const double kt = p_.tissue_stiffness;
      // (in 2-D the second plane keeps its geometry; its H is not used)
      for (int k = 0; k < 2; ++k) plane_[k].add_node(to_plane(mean, k), kt, kn_, p_.reference);
      const double length = std::max(1e-3, (mean - b).dot(axis_));
      kn_ = needle_stiffness(
          p_.needle_young_modulus,
          needle_second_moment(p_.needle_outer_diameter, p_.needle_inner_diameter), length);
      base_depth_at_node_ = base_depth;
      base_at_node_ = b;
      step_base_frozen_ = false;
      sum_.setZero();
      samples_ = 0;
    }
  }

  const Eigen::Vector3d tip = m.tip->position;
  a.tip_target_distance = (m.target - tip).norm();
  a.remaining_depth = (m.target - tip).dot(axis_);
  fill_prediction(m, a);
  if (a.stale) a.suggestion = Suggestion{};
  return a;
}

void DorileoSteering::fill_prediction(const Measurements& m, Assistance& a) const {
  const double kt = p_.tissue_stiffness;
  const int planes = p_.three_d ? 2 : 1;
  const Eigen::Vector3d b = effective_base(m.base_pose.translation());
  const PlanePoint t0 = to_plane(m.target, 0);

  if (measured_nodes() == 0) {
    // preoperative entry-point suggestion (Fig. 6.I): invert eqs. (3), (7) in each plane
    Eigen::Vector3d e = entry_;
    for (int k = 0; k < 2; ++k) {
      const PlanePoint t = to_plane(m.target, k);
      const bool model = k < planes;
      e += lateral_[k] * (model ? suggested_entry_x(t, kt, kn_, plane_[k].h()) : t.x());
    }
    a.suggested_entry = e;
  }

  const PlanePoint n0 = plane_[0].nodes().back();
  const double dy = t0.y() - n0.y();
  if (!(dy > 1e-4)) {
    a.predicted_path.push_back(m.tip->position);
    if (dy < -1e-3) a.warnings.push_back("the tip is past the target depth");
    a.suggestion.text = "at the target depth: stop";
    return;
  }

  // per plane: the current axis (B, N_i) at the target depth (L_F), the predicted final tip
  // N̂_F = L_F + [Δx̂, 0] (eqs. (3), (7)), and the steering angle φ (§2.2)
  double phi[2] = {0.0, 0.0}, miss[2] = {0.0, 0.0}, lf[2] = {0.0, 0.0}, dxf[2] = {0.0, 0.0};
  PlanePoint nodes[2], bases[2];
  for (int k = 0; k < 2; ++k) {
    nodes[k] = plane_[k].nodes().back();
    bases[k] = to_plane(b, k);
    const PlanePoint t = to_plane(m.target, k);
    const std::optional<PlanePoint> c = line_at_depth(bases[k], nodes[k], t.y());
    lf[k] = c ? c->x() : nodes[k].x();
    if (k >= planes) continue;
    dxf[k] = predicted_deflection(kt, kn_, dy, plane_[k].h());
    miss[k] = lf[k] + dxf[k] - t.x();
    phi[k] = steering_angle(bases[k], nodes[k], t, kt, kn_, plane_[k].h()).value_or(0.0);
  }
  a.predicted_miss = std::hypot(miss[0], miss[1]);

  // predicted path from N_i to the target depth: the axis line plus eq. (7)'s deflection
  const int n = std::max(1, static_cast<int>(std::ceil(dy / p_.path_step)));
  for (int j = 0; j <= n; ++j) {
    const double s = static_cast<double>(j) / n;
    Eigen::Vector3d w = entry_ + axis_ * (n0.y() + s * dy);
    for (int k = 0; k < 2; ++k) {
      const double x = nodes[k].x() + s * (lf[k] - nodes[k].x()) + s * dxf[k];
      w += lateral_[k] * x;
    }
    a.predicted_path.push_back(w);
  }

  // the next step: about `step` long, the remaining depth split evenly
  const int steps_left = std::max(1, static_cast<int>(std::lround(dy / p_.step)));
  const double next = dy / steps_left;
  Suggestion& s = a.suggestion;
  s.insertion = next;
  s.any = true;
  s.settle = p_.settle_time + p_.averaging_time + 0.1;
  if (measured_nodes() == 0) {
    // no steering at i = 0 (φ_0 = 0): the entry point is the correction
    s.text = fmt("place the tip at the suggested entry, then insert %.1f mm", next * 1e3);
    return;
  }
  double mag = std::hypot(phi[0], phi[1]);
  if (mag > p_.max_steering_angle) {
    a.warnings.push_back(fmt("target unreachable in one steering step: it needs %.2f deg, more "
                             "than the %.2f deg limit; suggesting the limit (best effort, "
                             "predicted miss %.1f mm)",
                             mag * 180.0 / kPi, p_.max_steering_angle * 180.0 / kPi,
                             1e3 * a.predicted_miss * (1.0 - p_.max_steering_angle / mag)));
    const double f = p_.max_steering_angle / mag;
    phi[0] *= f;
    phi[1] *= f;
    mag = p_.max_steering_angle;
  }
  if (mag < p_.angle_tolerance) {
    s.text = fmt("on course (predicted miss %.2f mm): insert %.1f mm", a.predicted_miss * 1e3,
                 next * 1e3);
    return;
  }
  // the base moves laterally so that the axis pivots about N_i by φ: at the base's depth the
  // line through N_i and the moved L_F is shifted by φ·(B_y − N_y) (B is above the tip); with
  // a steering efficacy k < 1 (extension) the base turns by φ/k
  const double gain = 1.0 / p_.steering_efficacy;
  phi[0] *= gain;
  phi[1] *= gain;
  mag *= gain;
  if (mag > p_.max_steering_angle) {
    a.warnings.push_back(fmt("steering clipped to the %.2f deg limit (the efficacy %.2f asks "
                             "for %.2f deg)",
                             p_.max_steering_angle * 180.0 / kPi, p_.steering_efficacy,
                             mag * 180.0 / kPi));
    const double f = p_.max_steering_angle / mag;
    phi[0] *= f;
    phi[1] *= f;
    mag = p_.max_steering_angle;
  }
  Eigen::Vector3d shift = Eigen::Vector3d::Zero(), turn_axis = Eigen::Vector3d::Zero();
  for (int k = 0; k < planes; ++k) {
    shift += lateral_[k] * (phi[k] * (bases[k].y() - nodes[k].y()));
    // rotation by φ about axis × lateral turns the axis's far end towards +lateral
    turn_axis += axis_.cross(lateral_[k]) * phi[k];
  }
  s.base_translation = shift;
  s.lateral_angle = mag;
  s.lateral_axis = turn_axis.normalized();
  // the pivot of the lateral motion is the tip N_i at rest (seed 001, §2.2: the axis turns about
  // N_i), and the next node needs the needle at rest again
  if (m.tip) s.pivot = m.tip->position;
  s.text = fmt("steer %.2f deg (move the base %.1f mm laterally), then insert %.1f mm",
               mag * 180.0 / kPi, shift.norm() * 1e3, next * 1e3);
}

}  // namespace acus::guidance
