#include "guidance/ct_registration.h"

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <cmath>
#include <limits>

namespace acus::guidance {

namespace {

Eigen::Vector3d mean_of(const std::vector<Eigen::Vector3d>& pts) {
  Eigen::Vector3d m = Eigen::Vector3d::Zero();
  for (const auto& p : pts) m += p;
  return pts.empty() ? m : Eigen::Vector3d(m / static_cast<double>(pts.size()));
}

// Principal axes of a cloud as the columns of a proper rotation (eigenvectors of the
// covariance, descending eigenvalues, third = first x second).
Eigen::Matrix3d principal_axes(const std::vector<Eigen::Vector3d>& pts) {
  const Eigen::Vector3d m = mean_of(pts);
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& p : pts) cov += (p - m) * (p - m).transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
  Eigen::Matrix3d r;
  r.col(0) = es.eigenvectors().col(2);
  r.col(1) = es.eigenvectors().col(1);
  r.col(2) = r.col(0).cross(r.col(1));
  return r;
}

// Nearest target point of each transformed source point (brute force: tens of markers).
std::vector<int> nearest(const std::vector<Eigen::Vector3d>& source,
                         const std::vector<Eigen::Vector3d>& target, const Pose& T) {
  std::vector<int> match(source.size(), 0);
  for (size_t i = 0; i < source.size(); ++i) {
    const Eigen::Vector3d q = T * source[i];
    double best = std::numeric_limits<double>::infinity();
    for (size_t j = 0; j < target.size(); ++j) {
      const double d = (target[j] - q).squaredNorm();
      if (d < best) {
        best = d;
        match[i] = static_cast<int>(j);
      }
    }
  }
  return match;
}

IcpResult run_icp(const std::vector<Eigen::Vector3d>& source,
                  const std::vector<Eigen::Vector3d>& target, const Pose& initial,
                  const IcpParams& params) {
  IcpResult r;
  r.transform = initial;
  double last = std::numeric_limits<double>::infinity();
  std::vector<Eigen::Vector3d> matched(source.size());
  for (r.iterations = 1; r.iterations <= params.max_iterations; ++r.iterations) {
    r.match = nearest(source, target, r.transform);
    for (size_t i = 0; i < source.size(); ++i) matched[i] = target[r.match[i]];
    const std::optional<Pose> fit = fit_rigid(source, matched);
    if (!fit) {
      r.error = "the matched points are degenerate (collinear)";
      return r;
    }
    r.transform = *fit;
    r.match = nearest(source, target, r.transform);
    r.rms = registration_rms(source, target, r.match, r.transform);
    if (std::abs(last - r.rms) < params.tolerance) {
      r.converged = true;
      break;
    }
    last = r.rms;
  }
  r.iterations = std::min(r.iterations, params.max_iterations);
  return r;
}

}  // namespace

std::optional<Pose> fit_rigid(const std::vector<Eigen::Vector3d>& source,
                              const std::vector<Eigen::Vector3d>& target) {
  if (source.size() != target.size() || source.size() < 3) return std::nullopt;
  const Eigen::Vector3d ms = mean_of(source), mt = mean_of(target);
  Eigen::Matrix3d h = Eigen::Matrix3d::Zero();  // cross-covariance sum (s - ms)(t - mt)^T
  double spread = 0.0;
  for (size_t i = 0; i < source.size(); ++i) {
    h += (source[i] - ms) * (target[i] - mt).transpose();
    spread += (source[i] - ms).squaredNorm();
  }
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(h, Eigen::ComputeFullU | Eigen::ComputeFullV);
  // collinear (or coincident) points leave the rotation about their line undetermined
  if (!(svd.singularValues()[1] > 1e-12 * std::max(spread, 1e-300))) return std::nullopt;
  // R = V diag(1, 1, det(V U^T)) U^T: the proper rotation nearest to V U^T (Kabsch)
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  d(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1.0 : 1.0;
  Pose T = Pose::Identity();
  T.linear() = svd.matrixV() * d * svd.matrixU().transpose();
  T.translation() = mt - T.linear() * ms;
  return T;
}

double registration_rms(const std::vector<Eigen::Vector3d>& source,
                        const std::vector<Eigen::Vector3d>& target, const std::vector<int>& match,
                        const Pose& T) {
  // eq. (12), seed 003: ER = sqrt(1/W sum_i |p_i - q_i|^2), p_i = T^-1 target[match[i]]
  if (source.empty()) return 0.0;
  const Pose inv = T.inverse();
  double sum = 0.0;
  for (size_t i = 0; i < source.size(); ++i) sum += (inv * target[match[i]] - source[i]).squaredNorm();
  return std::sqrt(sum / static_cast<double>(source.size()));
}

IcpResult icp(const std::vector<Eigen::Vector3d>& source, const std::vector<Eigen::Vector3d>& target,
              const Pose& initial, const IcpParams& params) {
  IcpResult best;
  if (source.size() < 3 || target.size() < 3) {
    best.error = "ICP needs at least 3 points on each side, got " + std::to_string(source.size()) +
                 " and " + std::to_string(target.size());
    return best;
  }
  for (const auto* set : {&source, &target}) {
    for (const auto& p : *set) {
      if (!p.allFinite()) {
        best.error = "ICP got a point that is not finite";
        return best;
      }
    }
  }
  // starts: the given pose, the same rotation with the centroids aligned, and optionally the
  // principal-axis alignments
  std::vector<Pose> starts{initial, initial};
  starts[1].translation() = mean_of(target) - initial.linear() * mean_of(source);
  if (params.try_principal_axes) {
    // align the principal axes of the two clouds; the axes' signs are ambiguous: the four
    // proper sign combinations
    const Eigen::Matrix3d rs = principal_axes(source), rt = principal_axes(target);
    const Eigen::Vector3d ms = mean_of(source), mt = mean_of(target);
    for (const Eigen::Vector3d& flip : {Eigen::Vector3d(1, 1, 1), Eigen::Vector3d(-1, -1, 1),
                                       Eigen::Vector3d(-1, 1, -1), Eigen::Vector3d(1, -1, -1)}) {
      Pose T = Pose::Identity();
      T.linear() = rt * flip.asDiagonal() * rs.transpose();
      T.translation() = mt - T.linear() * ms;
      starts.push_back(T);
    }
  }
  bool have = false;
  for (const Pose& s : starts) {
    IcpResult r = run_icp(source, target, s, params);
    if (!r.error.empty()) {
      if (!have) best = r;
      continue;
    }
    if (!have || r.rms < best.rms) {
      best = r;
      have = true;
    }
  }
  if (!have) return best;
  if (!best.converged) {
    best.error = "ICP did not converge in " + std::to_string(params.max_iterations) + " iterations";
  } else if (best.rms > params.max_rms) {
    best.converged = false;
    best.error = "ICP settled at an RMS error of " + std::to_string(best.rms * 1e3) +
                 " mm, above the limit of " + std::to_string(params.max_rms * 1e3) + " mm";
  }
  return best;
}

IcpResult register_ct_to_em(const std::vector<Eigen::Vector3d>& ct_markers,
                            const std::vector<Eigen::Vector3d>& em_markers,
                            const IcpParams& params) {
  if (ct_markers.size() != em_markers.size()) {
    IcpResult r;
    const bool missing = ct_markers.size() < em_markers.size();
    r.error = "the CT shows " + std::to_string(ct_markers.size()) + " markers but the holders have " +
              std::to_string(em_markers.size()) + (missing ? ": markers are missing" : ": extra objects passed the marker filters") +
              " (check the threshold, the region of interest and the holders)";
    return r;
  }
  return icp(ct_markers, em_markers, Pose::Identity(), params);
}

std::vector<Eigen::Vector3d> markers_in_reference0(
    const std::vector<Pose>& reference_poses,
    const std::vector<std::vector<Eigen::Vector3d>>& layouts) {
  std::vector<Eigen::Vector3d> out;
  if (reference_poses.empty()) return out;
  const Pose w_from_tracker = reference_poses.front().inverse();
  for (size_t h = 0; h < layouts.size() && h < reference_poses.size(); ++h) {
    for (const Eigen::Vector3d& m : layouts[h]) out.push_back(w_from_tracker * (reference_poses[h] * m));
  }
  return out;
}

Eigen::Vector3d average(const std::vector<Eigen::Vector3d>& samples) { return mean_of(samples); }

Pose average_pose(const std::vector<Pose>& poses) {
  Pose out = Pose::Identity();
  if (poses.empty()) return out;
  Eigen::Matrix3d r = Eigen::Matrix3d::Zero();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  for (const Pose& p : poses) {
    r += p.linear();
    t += p.translation();
  }
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(r, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  d(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
  out.linear() = svd.matrixU() * d * svd.matrixV().transpose();
  out.translation() = t / static_cast<double>(poses.size());
  return out;
}

FrameRegistration three_point_frame(const Eigen::Vector3d& p0, const Eigen::Vector3d& p1,
                                    const Eigen::Vector3d& p2, const Eigen::Vector3d& p3,
                                    double min_length) {
  FrameRegistration r;
  const Eigen::Vector3d d12 = p2 - p1, d23 = p3 - p2;
  if (!(d12.norm() >= min_length)) {
    r.error = "p1 and p2 are too close to give the x axis (" + std::to_string(d12.norm() * 1e3) + " mm)";
    return r;
  }
  const Eigen::Vector3d x = d12 / d12.norm();  // eq. (6), seed 003
  if (!(d23.norm() >= min_length) || !((d23 - d23.dot(x) * x).norm() >= min_length)) {
    r.error = "p3 is not far enough across the x axis from p2 to give the z axis";
    return r;
  }
  // eq. (7), seed 003: z = x × (p3 - p2)/|p3 - p2|, normalised here (the guide's motion is only
  // nearly perpendicular to x, so the cross product is a little shorter than 1)
  const Eigen::Vector3d z = x.cross(d23 / d23.norm()).normalized();
  // eq. (8), seed 003, prints y = x × z, which makes [x y z] a reflection (det = -1); y = z × x
  // completes the right-handed frame the transform of eq. (9) needs
  const Eigen::Vector3d y = z.cross(x);
  // eq. (9), seed 003: T_w^f = [x y z p0; 0 0 0 1]^-1
  Pose f_in_w = Pose::Identity();
  f_in_w.linear().col(0) = x;
  f_in_w.linear().col(1) = y;
  f_in_w.linear().col(2) = z;
  f_in_w.translation() = p0;
  r.T_f_w = f_in_w.inverse();
  return r;
}

}  // namespace acus::guidance
