#include "guidance/ct_needle.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>

#include "guidance/ct_segmentation.h"

namespace acus::guidance {

namespace {

Eigen::Vector3d mean_of(const std::vector<Eigen::Vector3d>& pts) {
  Eigen::Vector3d m = Eigen::Vector3d::Zero();
  for (const auto& p : pts) m += p;
  return m / static_cast<double>(std::max<size_t>(1, pts.size()));
}

// Main direction (unit eigenvector of the largest eigenvalue of the covariance).
Eigen::Vector3d main_direction(const std::vector<Eigen::Vector3d>& pts, const Eigen::Vector3d& mean) {
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& p : pts) cov += (p - mean) * (p - mean).transpose();
  return Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(cov).eigenvectors().col(2);
}

double line_distance(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& d) {
  const Eigen::Vector3d w = p - a;
  return (w - w.dot(d) * d).norm();
}

}  // namespace

NeedleSegmentation segment_needle(const devices::CtVolume& v, const NeedleSegmentationParams& p) {
  NeedleSegmentation best;
  const std::vector<CtComponent> clouds = connected_components(v, p.threshold);
  best.clouds = static_cast<int>(clouds.size());
  const int nx = v.dims.x(), ny = v.dims.y();
  double best_std = std::numeric_limits<double>::infinity();
  const double rs = 0.5 * p.sphere_diameter;
  for (const CtComponent& c : clouds) {
    const int n = static_cast<int>(c.voxels.size());
    if (n < p.min_points || n > p.max_points) continue;  // size filter
    // the binary image as coordinates, scaled by the voxel size (F_c)
    std::vector<Eigen::Vector3d> pts;
    pts.reserve(c.voxels.size());
    for (int64_t idx : c.voxels) {
      pts.push_back(v.centre(static_cast<int>(idx % nx), static_cast<int>((idx / nx) % ny),
                             static_cast<int>(idx / (static_cast<int64_t>(nx) * ny))));
    }
    const Eigen::Vector3d centroid = mean_of(pts);
    // eq. (10), seed 003: r_line = N_in / N_all for the sphere at the centroid
    int inside = 0;
    for (const auto& q : pts) inside += (q - centroid).norm() <= rs;
    const double r_line = static_cast<double>(inside) / n;
    if (r_line > p.max_r_line) continue;
    ++best.lines;
    const Eigen::Vector3d dir = main_direction(pts, centroid);
    // the line from the first point along the main direction; std of the distances to it
    double sum = 0.0, sum2 = 0.0;
    for (const auto& q : pts) {
      const double d = line_distance(q, pts.front(), dir);
      sum += d;
      sum2 += d * d;
    }
    const double mean = sum / n;
    const double sd = std::sqrt(std::max(0.0, sum2 / n - mean * mean));
    if (sd < best_std) {
      best_std = sd;
      best.points = std::move(pts);
      best.direction = dir;
      best.centroid = centroid;
      best.line_std = sd;
      best.r_line = r_line;
    }
  }
  if (best.points.empty()) {
    best.error = "no needle found: " + std::to_string(best.clouds) + " clouds at or above " +
                 std::to_string(p.threshold) + " HU, none of " + std::to_string(p.min_points) +
                 " to " + std::to_string(p.max_points) + " voxels with r_line <= " +
                 std::to_string(p.max_r_line);
  }
  return best;
}

double tip_compensation(double bevel_length, double diameter) {
  // eq. (11), seed 003: L_c = sqrt(L_b^2 - D^2)
  return bevel_length > diameter ? std::sqrt(bevel_length * bevel_length - diameter * diameter) : 0.0;
}

NeedleFit fit_needle(const NeedleSegmentation& seg, const Eigen::Vector3d& towards_tip,
                     const NeedleFitParams& p) {
  NeedleFit fit;
  if (seg.points.size() < 2 || !(seg.direction.norm() > 0.5) || !(p.slice > 0.0)) {
    fit.error = "no segmented needle to fit";
    return fit;
  }
  const Eigen::Vector3d dir = seg.direction.dot(towards_tip) >= 0.0 ? seg.direction : -seg.direction;
  // 1 mm slices along the main direction from the far end; slice N (the tip's) is whatever is
  // left, usually shorter than a slice
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (const auto& q : seg.points) {
    const double t = (q - seg.centroid).dot(dir);
    lo = std::min(lo, t);
    hi = std::max(hi, t);
  }
  const int slices = std::max(1, static_cast<int>(std::ceil((hi - lo) / p.slice - 1e-9)));
  std::vector<Eigen::Vector3d> sum(slices, Eigen::Vector3d::Zero());
  std::vector<int> count(slices, 0);
  std::vector<std::vector<Eigen::Vector3d>> last_points(1);
  for (const auto& q : seg.points) {
    const double t = (q - seg.centroid).dot(dir) - lo;
    const int s = std::clamp(static_cast<int>(t / p.slice), 0, slices - 1);
    sum[s] += q;
    ++count[s];
    if (s == slices - 1) last_points[0].push_back(q);
  }
  for (int s = 0; s < slices; ++s) {
    if (count[s] > 0) fit.centroids.push_back(sum[s] / count[s]);
  }
  if (fit.centroids.size() < 2) {
    fit.error = "the needle is shorter than two slices";
    return fit;
  }
  // the fitted line: least squares through the centroids (with fit_length, only those near
  // the tip's end: a steered needle is curved, and a line through all of it misses the tip)
  std::vector<Eigen::Vector3d> used;
  for (const auto& c : fit.centroids) {
    if (!(p.fit_length > 0.0) || (c - fit.centroids.back()).dot(dir) >= -p.fit_length - 1e-12) {
      used.push_back(c);
    }
  }
  if (used.size() < 2) used.assign(fit.centroids.end() - 2, fit.centroids.end());
  const Eigen::Vector3d cm = mean_of(used);
  Eigen::Vector3d axis = main_direction(used, cm);
  if (axis.dot(dir) < 0.0) axis = -axis;
  fit.axis = axis;
  // slice compensation: the direction from centroid N-1 to N; the last slice's points
  // projected on it; the largest positive distance past centroid N
  const Eigen::Vector3d cN = fit.centroids.back(), cN1 = fit.centroids[fit.centroids.size() - 2];
  const Eigen::Vector3d centre_dir = (cN - cN1).normalized();
  double reach = 0.0;
  for (const auto& q : last_points[0]) reach = std::max(reach, (q - cN).dot(centre_dir));
  fit.slice_compensation = reach;
  // both compensations are laid along the fitted axis from centroid N's point on it: the
  // seed lays them along the N-1 -> N direction, but the part of the bevel left in slice N
  // pulls centroid N towards the bevel's side and tilts that direction (0.5-1 mm of lateral
  // error over the 2.2 mm of an 18G bevel here)
  const Eigen::Vector3d on_line = cm + (cN - cm).dot(axis) * axis;
  fit.end = on_line + reach * axis;
  fit.tip = fit.end + p.tip_compensation * axis;
  return fit;
}

}  // namespace acus::guidance
