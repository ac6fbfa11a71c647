#include "guidance/moreira_curvature.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "sim/core/units.h"

namespace acus::guidance::moreira {

namespace {

constexpr double kPi = units::kPi;
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kStraightRadius = 1e6;  // [m]: beyond this an arc is treated as a line

double wrap_angle(double a) {
  a = std::fmod(a + kPi, 2.0 * kPi);
  if (a < 0.0) a += 2.0 * kPi;
  return a - kPi;
}

std::string mm_text(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f", units::to_mm(v));
  return buf;
}

// two unit vectors orthogonal to `axis` (unit) and to each other, deterministic
void lateral_basis(const Eigen::Vector3d& axis, Eigen::Vector3d& e1, Eigen::Vector3d& e2) {
  const Pose f = pose_from_z_axis(Eigen::Vector3d::Zero(), axis);
  e1 = f.linear().col(0);
  e2 = f.linear().col(1);
}

// Second derivatives of the cubic spline through (x_i, y_i) with y'(x_0) = 0 (clamped: the
// needle enters along its axis) and y''(x_n) = 0 (natural end): the standard tridiagonal system.
std::vector<double> spline_moments(const std::vector<double>& x, const std::vector<double>& y) {
  const size_t n = x.size();
  std::vector<double> m(n, 0.0);
  if (n < 2) return m;
  // unknowns M_0 … M_{n-2} (M_{n-1} = 0); Thomas algorithm
  const size_t k = n - 1;
  std::vector<double> a(k, 0.0), b(k, 0.0), c(k, 0.0), d(k, 0.0);
  auto h = [&](size_t i) { return x[i + 1] - x[i]; };
  b[0] = 2.0 * h(0);
  c[0] = h(0);
  d[0] = 6.0 * ((y[1] - y[0]) / h(0) - 0.0);
  for (size_t i = 1; i < k; ++i) {
    a[i] = h(i - 1);
    b[i] = 2.0 * (h(i - 1) + h(i));
    c[i] = h(i);
    d[i] = 6.0 * ((y[i + 1] - y[i]) / h(i) - (y[i] - y[i - 1]) / h(i - 1));
  }
  c[k - 1] = 0.0;  // M_{n-1} = 0 drops out of the last row
  for (size_t i = 1; i < k; ++i) {
    const double w = a[i] / b[i - 1];
    b[i] -= w * c[i - 1];
    d[i] -= w * d[i - 1];
  }
  m[k - 1] = d[k - 1] / b[k - 1];
  for (size_t i = k - 1; i-- > 0;) m[i] = (d[i] - c[i] * m[i + 1]) / b[i];
  return m;
}

// value, first and second derivative of the spline at t
Eigen::Vector3d spline_eval(const std::vector<double>& x, const std::vector<double>& y,
                            const std::vector<double>& m, double t) {
  size_t i = 0;
  while (i + 2 < x.size() && t > x[i + 1]) ++i;
  const double h = x[i + 1] - x[i];
  const double a = (x[i + 1] - t) / h, b = (t - x[i]) / h;
  const double v = a * y[i] + b * y[i + 1] + ((a * a * a - a) * m[i] + (b * b * b - b) * m[i + 1]) * h * h / 6.0;
  const double dv = (y[i + 1] - y[i]) / h + ((1.0 - 3.0 * a * a) * m[i] + (3.0 * b * b - 1.0) * m[i + 1]) * h / 6.0;
  const double ddv = a * m[i] + b * m[i + 1];
  return {v, dv, ddv};
}

// largest lateral offset a needle entering along the axis reaches at depth d with radius r
double reachable_offset(double d, double r) {
  if (!(r < kStraightRadius)) return 0.0;
  if (d >= r) return r;
  return r - std::sqrt(r * r - d * d);
}

}  // namespace

// -------------------------------------------------------------------------------------------
// [SECTION] model
// -------------------------------------------------------------------------------------------

double offline_radius(double e) {
  // eq. (4), seed 004: r [mm] = 17900·E^-0.49 + 25.98, E in Pa
  return units::mm(17900.0 * std::pow(e, -0.49) + 25.98);
}

Eigen::Vector3d incremental_motion(double step, double radius) {
  if (!(radius < kStraightRadius)) return {0.0, 0.0, step};
  // eq. (7), seed 004: forward motion r·sin(T·v_ins / r), T·v_ins = step
  const double forward = radius * std::sin(step / radius);
  // eq. (8), seed 004: lateral motion r − √(r² − forward²) towards the bevel
  const double lateral = radius - std::sqrt(radius * radius - forward * forward);
  return {lateral, 0.0, forward};
}

TipPose predict(const TipPose& tip, double alpha, double step, double radius) {
  // R(k) = R_tip(k)·R_x(α(k)) of seed 004 (the rotation is about the needle axis, Acus's z)
  const Eigen::Matrix3d r = tip.r * Eigen::AngleAxisd(alpha, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  TipPose out;
  // eq. (9), seed 004: p(k+1) = p(k) + R(k)·p_inc(k)
  out.p = tip.p + r * incremental_motion(step, radius);
  const double turn = radius < kStraightRadius ? step / radius : 0.0;
  out.r = r * Eigen::AngleAxisd(turn, Eigen::Vector3d::UnitY()).toRotationMatrix();
  return out;
}

// -------------------------------------------------------------------------------------------
// [SECTION] online fit
// -------------------------------------------------------------------------------------------

PlaneFit fit_plane(const std::vector<Eigen::Vector3d>& pts) {
  PlaneFit f;
  if (pts.size() < 3) return f;
  for (const auto& p : pts) f.centroid += p;
  f.centroid /= static_cast<double>(pts.size());
  Eigen::Matrix3d c = Eigen::Matrix3d::Zero();
  for (const auto& p : pts) c += (p - f.centroid) * (p - f.centroid).transpose();
  c /= static_cast<double>(pts.size());
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(c);  // ascending eigenvalues
  f.normal = es.eigenvectors().col(0);
  f.v = es.eigenvectors().col(1);
  f.u = es.eigenvectors().col(2);
  f.variances = {es.eigenvalues()[2], es.eigenvalues()[1], es.eigenvalues()[0]};
  f.ok = es.eigenvalues()[2] > 0.0;
  return f;
}

CircleFit fit_circle(const std::vector<Eigen::Vector2d>& pts) {
  CircleFit f;
  const size_t n = pts.size();
  if (n < 4) return f;
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const auto& p : pts) mean += p;
  mean /= static_cast<double>(n);
  double scale = 0.0;
  for (const auto& p : pts) scale += (p - mean).squaredNorm();
  scale = std::sqrt(scale / static_cast<double>(n));
  if (!(scale > 0.0)) return f;
  // Pratt's fit on centred, scaled points: minimise aᵀ M a subject to aᵀ N a = 1 for the circle
  // A(x² + y²) + Bx + Cy + D = 0, N the constraint B² + C² − 4AD (= 1/curvature² · (2A)² …)
  Eigen::Matrix4d m = Eigen::Matrix4d::Zero();
  for (const auto& p : pts) {
    const Eigen::Vector2d q = (p - mean) / scale;
    const Eigen::Vector4d z(q.squaredNorm(), q.x(), q.y(), 1.0);
    m += z * z.transpose();
  }
  m /= static_cast<double>(n);
  Eigen::Matrix4d n_inv = Eigen::Matrix4d::Zero();  // N⁻¹ of N = [0 0 0 -2; 0 1 0 0; 0 0 1 0; -2 0 0 0]
  n_inv(0, 3) = n_inv(3, 0) = -0.5;
  n_inv(1, 1) = n_inv(2, 2) = 1.0;
  const Eigen::EigenSolver<Eigen::Matrix4d> es(n_inv * m);
  int best = -1;
  double best_eta = kInf;
  for (int i = 0; i < 4; ++i) {
    const std::complex<double> eta = es.eigenvalues()[i];
    if (std::abs(eta.imag()) > 1e-9 * (1.0 + std::abs(eta.real()))) continue;
    const Eigen::Vector4d a = es.eigenvectors().col(i).real();
    const double constraint = a[1] * a[1] + a[2] * a[2] - 4.0 * a[0] * a[3];
    if (!(constraint > 0.0) || eta.real() < -1e-9) continue;
    if (eta.real() < best_eta) {
      best_eta = eta.real();
      best = i;
    }
  }
  if (best < 0) return f;
  Eigen::Vector4d a = es.eigenvectors().col(best).real();
  a /= std::sqrt(a[1] * a[1] + a[2] * a[2] - 4.0 * a[0] * a[3]);
  // curvature 2|A| in the scaled frame
  f.curvature = 2.0 * std::abs(a[0]) / scale;
  f.radius = f.curvature > 0.0 ? 1.0 / f.curvature : kInf;
  if (std::abs(a[0]) > 1e-12) {
    f.centre = mean + scale * Eigen::Vector2d(-a[1] / (2.0 * a[0]), -a[2] / (2.0 * a[0]));
  }
  // residuals: geometric distances to the circle (or the line when A = 0)
  std::vector<double> dist(n);
  for (size_t i = 0; i < n; ++i) {
    if (f.radius < kStraightRadius) {
      dist[i] = (pts[i] - f.centre).norm() - f.radius;
    } else {
      const Eigen::Vector2d q = (pts[i] - mean) / scale;
      dist[i] = scale * (a[1] * q.x() + a[2] * q.y() + a[3]);  // ‖(B, C)‖ = 1 when A = 0
    }
  }
  double ss = 0.0;
  for (double d : dist) ss += d * d;
  f.rms = std::sqrt(ss / static_cast<double>(n));
  // standard error of the curvature: for a shallow arc v = c0 + c1·u + (κ/2)·u² along the
  // set's principal axis u, var(κ) = 4 σ² [(XᵀX)⁻¹]₂₂ with X = [1 u u²] and σ² the residual
  // variance (n − 3 degrees of freedom)
  Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
  for (const auto& p : pts) cov += (p - mean) * (p - mean).transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es2(cov);
  const Eigen::Vector2d axis = es2.eigenvectors().col(1);
  Eigen::Matrix3d xtx = Eigen::Matrix3d::Zero();
  for (const auto& p : pts) {
    const double u = (p - mean).dot(axis);
    const Eigen::Vector3d row(1.0, u, u * u);
    xtx += row * row.transpose();
  }
  const double sigma2 = ss / static_cast<double>(n - 3);
  const Eigen::FullPivLU<Eigen::Matrix3d> lu(xtx);
  f.curvature_std = lu.isInvertible() ? 2.0 * std::sqrt(sigma2 * lu.inverse()(2, 2)) : kInf;
  f.ok = std::isfinite(f.curvature);
  return f;
}

ArcFit fit_arc(const std::vector<Eigen::Vector3d>& pts) {
  ArcFit a;
  a.plane = fit_plane(pts);
  if (!a.plane.ok) return a;
  std::vector<Eigen::Vector2d> q;
  q.reserve(pts.size());
  for (const auto& p : pts) {
    const Eigen::Vector3d d = p - a.plane.centroid;
    q.emplace_back(d.dot(a.plane.u), d.dot(a.plane.v));
  }
  a.circle = fit_circle(q);
  return a;
}

namespace {

// One step of the arc model with a signed curvature (eqs. 7-9, seed 004; κ > 0 bends towards
// the bevel, +x; κ = 0 is straight): roll by `alpha`, then insert `s` on the arc.
TipPose arc_step(const TipPose& t, double alpha, double s, double kappa) {
  const Eigen::Matrix3d r = t.r * Eigen::AngleAxisd(alpha, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const double turn = kappa * s;
  Eigen::Vector3d inc;
  if (std::abs(turn) < 1e-6) {
    inc = {0.5 * kappa * s * s, 0.0, s * (1.0 - turn * turn / 6.0)};  // series of the arc
  } else {
    inc = {(1.0 - std::cos(turn)) / kappa, 0.0, std::sin(turn) / kappa};
  }
  TipPose out;
  out.p = t.p + r * inc;
  out.r = r * Eigen::AngleAxisd(turn, Eigen::Vector3d::UnitY()).toRotationMatrix();
  return out;
}

// The model's positions at every pose for the unknowns θ = (p0, turn about x, turn about y,
// κ, c) (see fit_span), stacked into `out` (3 rows per pose).
constexpr int kSpanUnknowns = 7;
void span_model(const std::vector<TrackedPose>& poses, const Eigen::Matrix<double, kSpanUnknowns, 1>& th,
                Eigen::VectorXd& out) {
  TipPose t;
  t.p = th.head<3>();
  t.r = poses[0].r * Eigen::AngleAxisd(th[3], Eigen::Vector3d::UnitX()).toRotationMatrix() *
        Eigen::AngleAxisd(th[4], Eigen::Vector3d::UnitY()).toRotationMatrix();
  out.resize(3 * static_cast<Eigen::Index>(poses.size()));
  out.head<3>() = t.p;
  for (size_t i = 1; i < poses.size(); ++i) {
    const double alpha = wrap_angle(poses[i].roll - poses[i - 1].roll);
    const double s = th[6] * (poses[i].insertion - poses[i - 1].insertion);
    t = arc_step(t, alpha, s, th[5]);
    out.segment<3>(3 * static_cast<Eigen::Index>(i)) = t.p;
  }
}

}  // namespace

SpanFit fit_span(const std::vector<TrackedPose>& poses) {
  SpanFit f;
  const int n = static_cast<int>(poses.size());
  if (n < 8) return f;
  f.span = poses.back().insertion - poses.front().insertion;
  if (!(f.span > 1e-3)) return f;  // under a millimetre of insertion: nothing to fit
  using Vec = Eigen::Matrix<double, kSpanUnknowns, 1>;
  using Mat = Eigen::Matrix<double, kSpanUnknowns, kSpanUnknowns>;
  Eigen::VectorXd meas(3 * n);
  for (int i = 0; i < n; ++i) meas.segment<3>(3 * i) = poses[static_cast<size_t>(i)].p;
  Vec th = Vec::Zero();
  th.head<3>() = poses.front().p;
  // c from the advance along the first pose's axis per unit of insertion
  th[6] = std::clamp((poses.back().p - poses.front().p).dot(poses.front().r.col(2)) / f.span, 0.3, 1.5);
  // central-difference steps: 0.1 µm, 1 µrad, 1e-3 /m (a 1 km radius), 1e-6
  const Vec h = (Vec() << 1e-7, 1e-7, 1e-7, 1e-6, 1e-6, 1e-3, 1e-6).finished();
  Eigen::VectorXd model, plus, minus;
  auto cost = [&](const Vec& x) {
    span_model(poses, x, model);
    return (meas - model).squaredNorm();
  };
  Eigen::MatrixXd jac(3 * n, kSpanUnknowns);
  auto jacobian = [&](const Vec& x) {
    for (int k = 0; k < kSpanUnknowns; ++k) {
      Vec a = x, b = x;
      a[k] += h[k];
      b[k] -= h[k];
      span_model(poses, a, plus);
      span_model(poses, b, minus);
      jac.col(k) = (plus - minus) / (2.0 * h[k]);
    }
  };
  // Levenberg-Marquardt with Marquardt's diagonal scaling (the unknowns' units differ)
  double c = cost(th), lambda = 1e-3;
  bool converged = false;
  while (!converged && f.iterations < 50) {
    ++f.iterations;
    jacobian(th);
    span_model(poses, th, model);
    const Eigen::VectorXd res = meas - model;
    const Mat jtj = jac.transpose() * jac;
    const Vec g = jac.transpose() * res;
    bool improved = false;
    for (int tries = 0; tries < 10 && !improved; ++tries) {
      Mat a = jtj;
      a.diagonal() += lambda * jtj.diagonal().cwiseMax(1e-30);
      const Vec step = a.ldlt().solve(g);
      if (!step.allFinite()) break;
      const double c_new = cost(th + step);
      if (c_new < c) {
        const double gain = c - c_new;
        th += step;
        c = c_new;
        lambda = std::max(lambda / 3.0, 1e-9);
        improved = true;
        converged = gain <= 1e-12 * c + 1e-30;
      } else {
        lambda *= 4.0;
      }
    }
    if (!improved) break;  // no step lowers the cost: at the minimum (or stuck)
  }
  jacobian(th);
  const Mat jtj = jac.transpose() * jac;
  const Eigen::LDLT<Mat> ldlt(jtj);
  if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 0.0)) return f;
  const Mat cov = ldlt.solve(Mat::Identity());
  const double sigma2 = c / std::max(1, 3 * n - kSpanUnknowns);
  f.curvature = th[5];
  f.curvature_std = std::sqrt(std::max(0.0, sigma2 * cov(5, 5)));
  f.rms = std::sqrt(c / n);
  f.ok = th.allFinite() && std::isfinite(f.curvature_std);
  return f;
}

// -------------------------------------------------------------------------------------------
// [SECTION] fusion
// -------------------------------------------------------------------------------------------

IndirectKalman::IndirectKalman(double q, double r) : q_(q), r_(r) {
  // no prior knowledge of the error: start as uncertain as one measurement
  p_ = Eigen::Matrix2d::Identity() * r;
}

double IndirectKalman::update(double e) {
  // states [e, ė], random walk of the rate (discrete white-noise acceleration), unit step
  Eigen::Matrix2d f;
  f << 1.0, 1.0, 0.0, 1.0;
  const Eigen::Vector2d g(0.5, 1.0);
  x_ = f * x_;
  p_ = f * p_ * f.transpose() + q_ * g * g.transpose();
  // measurement z = r_on − r_off of the error itself (H = [1 0])
  const double s = p_(0, 0) + r_;
  k_ = p_.col(0) / s;
  x_ += k_ * (e - x_[0]);
  const Eigen::Matrix2d ikh = Eigen::Matrix2d::Identity() - k_ * Eigen::RowVector2d(1.0, 0.0);
  p_ = ikh * p_ * ikh.transpose() + r_ * k_ * k_.transpose();  // Joseph form
  ++n_;
  return x_[0];
}

Eigen::Vector2d steady_state_gain(double q, double r) {
  // Kalata's α-β filter for the discrete white-noise acceleration model, T = 1
  const double lambda = std::sqrt(q / r);
  const double rr = (4.0 + lambda - std::sqrt(8.0 * lambda + lambda * lambda)) / 4.0;
  const double alpha = 1.0 - rr * rr;
  const double beta = 2.0 * (2.0 - alpha) - 4.0 * std::sqrt(1.0 - alpha);
  return {alpha, beta};
}

// -------------------------------------------------------------------------------------------
// [SECTION] search
// -------------------------------------------------------------------------------------------

double golden_section(const std::function<double(double)>& f, double lo, double hi, double tol,
                      int* evaluations) {
  const double inv_phi = (std::sqrt(5.0) - 1.0) / 2.0;  // 1/φ
  double a = lo, b = hi;
  double c = b - inv_phi * (b - a), d = a + inv_phi * (b - a);
  double fc = f(c), fd = f(d);
  int n = 2;
  while (b - a > tol) {
    if (fc < fd) {
      b = d;
      d = c;
      fd = fc;
      c = b - inv_phi * (b - a);
      fc = f(c);
    } else {
      a = c;
      c = d;
      fc = fd;
      d = a + inv_phi * (b - a);
      fd = f(d);
    }
    ++n;
  }
  if (evaluations) *evaluations += n;
  return fc < fd ? c : d;
}

double minimise_angle(const std::function<double(double)>& f, int samples, double tol,
                      int* evaluations) {
  samples = std::max(samples, 3);
  const double step = 2.0 * kPi / samples;
  int best = 0;
  double best_f = kInf;
  for (int i = 0; i < samples; ++i) {
    const double v = f(-kPi + i * step);
    if (v < best_f) {
      best_f = v;
      best = i;
    }
  }
  if (evaluations) *evaluations += samples;
  const double centre = -kPi + best * step;
  const double a = golden_section(f, centre - step, centre + step, tol, evaluations);
  // keep the sample if the refinement (a local search) did not improve on it
  return wrap_angle(f(a) <= best_f ? a : centre);
}

double lookahead_cost(const TipPose& tip, double a1, double a2, double step, double radius,
                      const std::function<Eigen::Vector3d(const Eigen::Vector3d&)>& path_at) {
  const TipPose t1 = predict(tip, a1, step, radius);
  const TipPose t2 = predict(t1, a2, step, radius);
  // eq. (10), seed 004: J = ‖p̂(k+1) − p_path(k+1) + p̂(k+2) − p_path(k+2)‖
  return ((t1.p - path_at(t1.p)) + (t2.p - path_at(t2.p))).norm();
}

RotationPlan plan_rotations(const TipPose& tip, double step, double radius,
                            const std::function<Eigen::Vector3d(const Eigen::Vector3d&)>& path_at) {
  constexpr int kSamples = 12;
  constexpr double kTol = 1e-3;  // [rad]
  RotationPlan plan;
  auto best_second = [&](double a1, double* a2_out) {
    const double a2 = minimise_angle(
        [&](double a2v) { return lookahead_cost(tip, a1, a2v, step, radius, path_at); }, kSamples,
        kTol, &plan.evaluations);
    if (a2_out) *a2_out = a2;
    return lookahead_cost(tip, a1, a2, step, radius, path_at);
  };
  plan.alpha = minimise_angle([&](double a1) { return best_second(a1, nullptr); }, kSamples, kTol,
                              &plan.evaluations);
  plan.cost = best_second(plan.alpha, &plan.alpha_next);
  return plan;
}

// -------------------------------------------------------------------------------------------
// [SECTION] path
// -------------------------------------------------------------------------------------------

PlannedPath plan_path(const Eigen::Vector3d& entry, const Eigen::Vector3d& axis_in,
                      const Eigen::Vector3d& target, const std::vector<ObstacleSphere>& obstacles,
                      double clearance, double spacing, double min_radius) {
  PlannedPath out;
  const Eigen::Vector3d axis = axis_in.normalized();
  Eigen::Vector3d e1, e2;
  lateral_basis(axis, e1, e2);
  const double depth = (target - entry).dot(axis);
  if (!(depth > 0.0)) {
    out.reachable = false;
    out.warnings.push_back("target lies " + mm_text(-depth) +
                           " mm above the entry surface along the insertion axis: no path");
    out.points = {entry};
    out.depth = {0.0};
    out.planned_target = entry;
    return out;
  }
  Eigen::Vector2d target_lat((target - entry).dot(e1), (target - entry).dot(e2));
  // the target, pulled onto the reachable set when it is beyond it (best effort)
  const double reach_t = reachable_offset(depth, min_radius);
  if (target_lat.norm() > reach_t) {
    out.reachable = false;
    out.warnings.push_back(
        "target unreachable: its lateral offset " + mm_text(target_lat.norm()) + " mm exceeds the " +
        mm_text(reach_t) + " mm a needle of radius " + mm_text(min_radius) + " mm reaches at " +
        mm_text(depth) + " mm depth; planning to the nearest reachable point");
    target_lat *= reach_t / target_lat.norm();
  }
  std::vector<double> knots{0.0};
  std::vector<Eigen::Vector2d> lat{Eigen::Vector2d::Zero()};
  // one via point per obstacle that blocks the line from the entry to the target
  std::vector<std::pair<double, Eigen::Vector2d>> vias;
  for (const ObstacleSphere& o : obstacles) {
    const double d = (o.centre - entry).dot(axis);
    if (!(d > 0.0 && d < depth)) continue;
    const Eigen::Vector2d c((o.centre - entry).dot(e1), (o.centre - entry).dot(e2));
    const Eigen::Vector2d on_line = target_lat * (d / depth);
    Eigen::Vector2d away = on_line - c;
    const double keep = o.radius + clearance;
    if (away.norm() >= keep) continue;  // the straight line already clears it
    if (away.norm() < 1e-9) away = Eigen::Vector2d::UnitX();  // dead centre: pass on +e1
    Eigen::Vector2d via = c + away.normalized() * keep;
    const double reach = reachable_offset(d, min_radius);
    if (via.norm() > reach) {
      out.reachable = false;
      out.warnings.push_back("obstacle at " + mm_text(d) + " mm depth cannot be passed with " +
                             mm_text(clearance) + " mm clearance (needs a lateral offset of " +
                             mm_text(via.norm()) + " mm, reachable " + mm_text(reach) +
                             " mm); planning the closest pass");
      via *= reach / via.norm();
    }
    vias.emplace_back(d, via);
  }
  std::sort(vias.begin(), vias.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  for (const auto& [d, v] : vias) {
    if (d - knots.back() < spacing) continue;
    knots.push_back(d);
    lat.push_back(v);
  }
  knots.push_back(depth);
  lat.push_back(target_lat);
  std::vector<double> y1(knots.size()), y2(knots.size());
  for (size_t i = 0; i < knots.size(); ++i) {
    y1[i] = lat[i].x();
    y2[i] = lat[i].y();
  }
  const std::vector<double> m1 = spline_moments(knots, y1), m2 = spline_moments(knots, y2);
  const int n = std::max(1, static_cast<int>(std::ceil(depth / spacing)));
  for (int i = 0; i <= n; ++i) {
    const double d = depth * i / n;
    const Eigen::Vector3d s1 = spline_eval(knots, y1, m1, d), s2 = spline_eval(knots, y2, m2, d);
    out.points.push_back(entry + axis * d + e1 * s1[0] + e2 * s2[0]);
    out.depth.push_back(d);
    // curvature of the space curve (d, s1(d), s2(d))
    const Eigen::Vector3d r1(1.0, s1[1], s2[1]), r2(0.0, s1[2], s2[2]);
    out.max_curvature = std::max(out.max_curvature, r1.cross(r2).norm() / std::pow(r1.norm(), 3));
  }
  out.planned_target = out.points.back();
  if (min_radius < kStraightRadius && out.max_curvature * min_radius > 1.0) {
    out.warnings.push_back("planned path bends with radius " + mm_text(1.0 / out.max_curvature) +
                           " mm, tighter than the needle's " + mm_text(min_radius) +
                           " mm: it cannot be followed exactly");
  }
  for (const ObstacleSphere& o : obstacles) {
    double closest = kInf;
    for (const auto& p : out.points) closest = std::min(closest, (p - o.centre).norm() - o.radius);
    if (closest < 0.0) {
      out.warnings.push_back("planned path passes through an obstacle (" + mm_text(-closest) +
                             " mm inside)");
    }
  }
  return out;
}

Eigen::Vector3d path_point_at_depth(const PlannedPath& path, double d) {
  const size_t n = path.points.size();
  if (n == 1) return path.points[0];
  size_t i = 0;
  while (i + 2 < n && d > path.depth[i + 1]) ++i;
  const double t = (d - path.depth[i]) / (path.depth[i + 1] - path.depth[i]);
  return path.points[i] + t * (path.points[i + 1] - path.points[i]);
}

// -------------------------------------------------------------------------------------------
// [SECTION] the assistant
// -------------------------------------------------------------------------------------------

MoreiraAssistant::MoreiraAssistant(MoreiraParams p) : p_(std::move(p)), filter_(p_.kalman_q, p_.kalman_r) {}

double MoreiraAssistant::offline_radius_at(double d) const {
  if (d < 0.0 || p_.layers.empty()) return kInf;  // outside the tissue the needle is straight
  const ModelLayer* layer = &p_.layers.front();
  for (const ModelLayer& l : p_.layers) {
    if (l.top_depth <= d) layer = &l;
  }
  return offline_radius(layer->young_modulus);
}

void MoreiraAssistant::plan(const Measurements& m) {
  axis_ = m.insertion_direction.normalized();
  entry_ = m.entry_point;
  double min_radius = kInf;
  for (const ModelLayer& l : p_.layers) min_radius = std::min(min_radius, offline_radius(l.young_modulus));
  path_ = plan_path(entry_, axis_, m.target, m.obstacles, p_.clearance, p_.path_spacing, min_radius);
  planned_ = true;
}

TipPose MoreiraAssistant::tip_pose(const Sample& s, const Pose& base) const {
  // R_tip(k): the measured axis (5-DOF sensor) with the roll the robot knows: the base's x
  // axis (towards the bevel at zero roll) carried to the tip, orthogonal to the measured axis
  TipPose t;
  t.p = s.p;
  const Eigen::Vector3d z = s.d.normalized();
  Eigen::Vector3d x = base.linear().col(0);
  x = (x - z * z.dot(x)).normalized();
  t.r.col(0) = x;
  t.r.col(1) = z.cross(x);
  t.r.col(2) = z;
  return t;
}

void MoreiraAssistant::decide(const Measurements& m) {
  // the current tip pose is the newest measurement; the block's resampled poses feed the fit
  const Sample now{m.tip->time, m.tip->position, m.tip->direction};
  const double depth = (now.p - entry_).dot(axis_);
  CurvatureRecord rec;
  rec.time = m.time;
  rec.depth = depth;
  rec.r_offline = offline_radius_at(depth);
  rec.r_online = std::numeric_limits<double>::quiet_NaN();
  const bool across_blocks = p_.fit_blocks > 1;
  double fit_curvature = 0.0;  // across_blocks: the signed curvature of the fit [1/m]
  if (across_blocks) {
    // online estimate from the poses of the last fit_blocks blocks within the method's current
    // layer (its curvature differs from the last one's), rotations between them from the robot
    double layer_top = 0.0;
    for (const ModelLayer& l : p_.layers) {
      if (l.top_depth <= depth) layer_top = std::max(layer_top, l.top_depth);
    }
    span_.erase(span_.begin(), std::find_if(span_.begin(), span_.end(), [&](const TrackedPose& t) {
                  return (t.p - entry_).dot(axis_) >= layer_top;
                }));
    const SpanFit fit = fit_span(span_);
    if (fit.ok) {
      fit_curvature = fit.curvature;
      rec.r_online = fit.curvature > 0.0 ? 1.0 / fit.curvature : kInf;
      rec.online_used = p_.use_online && std::isfinite(rec.r_offline) &&
                        fit.curvature_std < p_.fit_gate / rec.r_offline;
    }
  } else if (static_cast<int>(samples_.size()) >= std::max(4, p_.window / 2)) {
    // the paper's: the last `window` poses of the block (no rotation inside it)
    const size_t first = samples_.size() > static_cast<size_t>(p_.window)
                             ? samples_.size() - static_cast<size_t>(p_.window)
                             : 0;
    std::vector<Eigen::Vector3d> pts;
    for (size_t i = first; i < samples_.size(); ++i) pts.push_back(samples_[i].p);
    const ArcFit fit = fit_arc(pts);
    if (fit.circle.ok && fit.circle.curvature > 0.0) {
      rec.r_online = fit.circle.radius;
      // gate on the offline curvature, not the fit's own: gating on the fit's own curvature
      // would let noise-made tight circles through and bias the radius low
      rec.online_used = p_.use_online && std::isfinite(rec.r_offline) &&
                        fit.circle.curvature_std < p_.fit_gate / rec.r_offline;
    }
  }
  if (!std::isfinite(rec.r_offline)) {
    rec.r_fused = rec.r_offline;
  } else if (across_blocks) {
    // fused as curvatures: a fit's curvature error is symmetric and unbiased, while its
    // radius's is not. A near-straight fit would be a radius of metres and drag the filter
    // there; as a curvature it is just a small number with its error.
    const double k_off = 1.0 / rec.r_offline;
    if (rec.online_used) filter_.update(fit_curvature - k_off);
    rec.r_fused = 1.0 / std::clamp(k_off + filter_.error(), 0.1 * k_off, 1.0 / units::mm(10.0));
  } else {
    // the paper's fusion of radii (Fig. 5, seed 004)
    if (rec.online_used) filter_.update(rec.r_online - rec.r_offline);
    rec.r_fused = std::max(filter_.fused(rec.r_offline), units::mm(10.0));
  }
  history_.push_back(rec);
  last_radius_ = rec.r_fused;
  // the rotation pair minimising eq. (10) over the next two steps of one period each
  const double step = p_.insertion_speed * p_.period;
  const TipPose tip = tip_pose(now, m.base_pose);
  auto path_at = [this](const Eigen::Vector3d& p) {
    return path_point_at_depth(path_, (p - entry_).dot(axis_));
  };
  last_plan_ = plan_rotations(tip, step, rec.r_fused, path_at);
  planned_roll_ = m.rotation + last_plan_.alpha;
  ++decisions_;
  // the predicted path: the two planned steps, then no more rotation
  predicted_.clear();
  predicted_.push_back(tip.p);
  TipPose t = tip;
  const double remaining = (m.target - tip.p).dot(axis_);
  const int n = std::clamp(static_cast<int>(std::ceil(remaining / p_.path_spacing)), 0, 1000);
  double travelled = 0.0;
  bool second = false;
  for (int i = 0; i < n; ++i) {
    double a = 0.0;
    if (i == 0) {
      a = last_plan_.alpha;
    } else if (!second && travelled >= step - 1e-12) {
      a = last_plan_.alpha_next;
      second = true;
    }
    t = predict(t, a, p_.path_spacing, rec.r_fused);
    travelled += p_.path_spacing;
    predicted_.push_back(t.p);
  }
}

Assistance MoreiraAssistant::update(const Measurements& m) {
  Assistance a;
  if (!planned_) plan(m);
  a.planned_path = path_.points;
  a.warnings = path_.warnings;
  if (!m.tip) {
    a.stale = true;
    a.warnings.push_back("no tip measurement yet: no steering");
    return a;
  }
  a.valid = true;
  const double remaining = (m.target - m.tip->position).dot(axis_);
  a.tip_target_distance = (m.target - m.tip->position).norm();
  a.remaining_depth = remaining;
  if (m.tip_age > p_.stale_after) {
    // a tracker dropout: do not steer blind; the next decision waits for a fresh pose
    a.stale = true;
    char buf[96];
    std::snprintf(buf, sizeof buf, "tracker dropout: no tip pose for %.0f ms; suggestion withheld",
                  m.tip_age * 1e3);
    a.warnings.push_back(buf);
    samples_.clear();
    span_.clear();
    next_decision_ = std::max(next_decision_, m.time);
    return a;
  }
  // resample the tracker at tracking_rate (zero-order hold of the newest sample), only while no
  // rotation is being carried out (the block must be planar)
  const bool rotating = std::abs(wrap_angle(planned_roll_ - m.rotation)) > units::deg(0.5);
  if (!rotating && m.tip->time > last_em_time_ &&
      m.time - last_sample_time_ >= 1.0 / p_.tracking_rate - 1e-9) {
    samples_.push_back({m.tip->time, m.tip->position, m.tip->direction});
    if (p_.fit_blocks > 1 && (m.tip->position - entry_).dot(axis_) > 0.0) {
      span_.push_back({m.tip->position, tip_pose(samples_.back(), m.base_pose).r, m.insertion, m.rotation});
      const size_t keep = static_cast<size_t>(p_.window * p_.fit_blocks);
      if (span_.size() > keep) span_.erase(span_.begin(), span_.end() - static_cast<std::ptrdiff_t>(keep));
    }
    last_sample_time_ = m.time;
    last_em_time_ = m.tip->time;
  }
  const double depth = (m.tip->position - entry_).dot(axis_);
  if (m.time >= next_decision_ && depth > 0.0 && remaining > 0.0 && !rotating) {
    decide(m);
    samples_.clear();
    next_decision_ = m.time + p_.period;
  }
  a.predicted_path = predicted_;
  if (!predicted_.empty()) {
    // lateral miss of the prediction at the target depth
    const Eigen::Vector3d& last = predicted_.back();
    const Eigen::Vector3d off = (last - m.target) - axis_ * (last - m.target).dot(axis_);
    a.predicted_miss = off.norm();
  }
  Suggestion& s = a.suggestion;
  s.any = true;
  s.rotation = wrap_angle(planned_roll_ - m.rotation);
  s.insertion = std::max(0.0, std::min(remaining, p_.insertion_speed * p_.period));
  char buf[128];
  std::snprintf(buf, sizeof buf, "rotate %.0f° then insert %.1f mm (r = %.0f mm)",
                units::to_deg(s.rotation), units::to_mm(s.insertion), units::to_mm(last_radius_));
  s.text = buf;
  if (remaining <= 0.0) {
    s.insertion = 0.0;
    s.text = "target depth reached: stop";
  }
  return a;
}

}  // namespace acus::guidance::moreira
