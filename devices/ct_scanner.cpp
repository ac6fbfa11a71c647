#include "devices/ct_scanner.h"

#include <Eigen/LU>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <random>

namespace acus::devices {

namespace {

using Clock = std::chrono::steady_clock;

// Voxel index range [lo, hi] (inclusive) whose centres lie in the F_c box [a, b]; empty when
// lo > hi on any axis.
struct IndexBox {
  Eigen::Vector3i lo, hi;
  bool empty() const { return (lo.array() > hi.array()).any(); }
};

IndexBox index_box(const CtVolume& v, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  IndexBox box;
  for (int d = 0; d < 3; ++d) {
    const double lo = std::ceil((a[d] - v.origin[d]) / v.spacing[d]);
    const double hi = std::floor((b[d] - v.origin[d]) / v.spacing[d]);
    box.lo[d] = static_cast<int>(std::clamp(lo, 0.0, static_cast<double>(v.dims[d])));
    box.hi[d] = static_cast<int>(std::clamp(hi, -1.0, static_cast<double>(v.dims[d] - 1)));
  }
  return box;
}

// Distance from p to segment [a, b]; `t` gets the unclamped projection parameter.
double segment_distance(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                        const Eigen::Vector3d& b, double* t) {
  const Eigen::Vector3d ab = b - a;
  const double len2 = ab.squaredNorm();
  const double s = len2 > 0.0 ? (p - a).dot(ab) / len2 : 0.0;
  *t = s;
  return (p - (a + std::clamp(s, 0.0, 1.0) * ab)).norm();
}

// The needle as a union of cylinders of radius r along the polyline, round (ball) joints
// between segments and at the base, no material beyond the tip's plane, and a bevel: within
// `bevel` (the bevel's axial length D cot(angle)) of the tip plane only the part of the cross
// section on the bevel's side survives, from the full disc at the heel to the point at the
// tip, which lies on the wall on side `side` (the tip plane holds the simulation's tip point).
struct NeedleShape {
  std::vector<Eigen::Vector3d> pts;  // polyline in F_c, base first [m]
  double r = 0.0;                    // outer radius [m]
  double bevel = 0.0;                // axial length of the bevel [m] (0: a flat end)
  Eigen::Vector3d tangent = Eigen::Vector3d::UnitZ();  // tip direction (unit)
  Eigen::Vector3d side = Eigen::Vector3d::UnitX();     // towards the bevel's point, ⊥ tangent

  // Distance-like test: true when p is inside.
  bool inside(const Eigen::Vector3d& p) const {
    const size_t n = pts.size();
    const double s = (pts.back() - p).dot(tangent);  // distance behind the tip plane
    if (s < 0.0) return false;
    if (s < bevel && (p - pts.back()).dot(side) < r * (1.0 - 2.0 * s / bevel)) return false;
    for (size_t s = 0; s + 1 < n; ++s) {
      double t = 0.0;
      const double d = segment_distance(p, pts[s], pts[s + 1], &t);
      if (d > r) continue;
      if (s + 2 == n && t > 1.0) continue;  // beyond the flat tip
      return true;
    }
    return false;
  }
  // Distance from p to the axis polyline (for the coarse voxel classification).
  double axis_distance(const Eigen::Vector3d& p, bool* beyond_tip) const {
    double best = std::numeric_limits<double>::infinity();
    bool beyond = false;
    const size_t n = pts.size();
    for (size_t s = 0; s + 1 < n; ++s) {
      double t = 0.0;
      const double d = segment_distance(p, pts[s], pts[s + 1], &t);
      if (d < best) {
        best = d;
        beyond = s + 2 == n && t > 1.0;
      }
    }
    *beyond_tip = beyond;
    return best;
  }
};

// Blends `value` into voxel `v` of `out` with the fraction of the voxel that `inside` covers,
// estimated by n^3 sub-samples. Returns the covered fraction.
template <typename Inside>
double blend_partial(const CtVolume& vol, int i, int j, int k, int n, double value,
                     const Inside& inside, std::vector<float>& out) {
  const Eigen::Vector3d c = vol.centre(i, j, k);
  int hits = 0;
  for (int a = 0; a < n; ++a) {
    for (int b = 0; b < n; ++b) {
      for (int d = 0; d < n; ++d) {
        const Eigen::Vector3d off((a + 0.5) / n - 0.5, (b + 0.5) / n - 0.5, (d + 0.5) / n - 0.5);
        if (inside(c + off.cwiseProduct(vol.spacing))) ++hits;
      }
    }
  }
  const double f = static_cast<double>(hits) / (n * n * n);
  float& x = out[vol.index(i, j, k)];
  x = static_cast<float>((1.0 - f) * x + f * value);
  return f;
}

// Separable Gaussian blur of `data` (dims) with standard deviation sigma / spacing voxels per
// axis, kernel cut at 3 sigma, edges clamped.
void gaussian_blur(std::vector<float>& data, const Eigen::Vector3i& dims,
                   const Eigen::Vector3d& sigma_vox) {
  std::vector<float> line;
  for (int axis = 0; axis < 3; ++axis) {
    const double s = sigma_vox[axis];
    if (!(s > 0.0)) continue;
    const int half = std::max(1, static_cast<int>(std::ceil(3.0 * s)));
    std::vector<float> w(2 * half + 1);
    double sum = 0.0;
    for (int q = -half; q <= half; ++q) sum += w[q + half] = static_cast<float>(std::exp(-0.5 * q * q / (s * s)));
    for (float& x : w) x = static_cast<float>(x / sum);
    const int n = dims[axis];
    const size_t stride = axis == 0 ? 1 : axis == 1 ? static_cast<size_t>(dims.x())
                                                    : static_cast<size_t>(dims.x()) * dims.y();
    const int o1 = axis == 0 ? 1 : 0, o2 = axis == 2 ? 1 : 2;  // the two other axes
    line.resize(n);
    for (int b = 0; b < dims[o2]; ++b) {
      for (int a = 0; a < dims[o1]; ++a) {
        Eigen::Vector3i ijk = Eigen::Vector3i::Zero();
        ijk[o1] = a;
        ijk[o2] = b;
        const size_t base = static_cast<size_t>(ijk.x()) +
                            static_cast<size_t>(dims.x()) *
                                (static_cast<size_t>(ijk.y()) + static_cast<size_t>(dims.y()) * ijk.z());
        for (int q = 0; q < n; ++q) line[q] = data[base + q * stride];
        for (int q = 0; q < n; ++q) {
          float acc = 0.0f;
          for (int m = -half; m <= half; ++m) acc += w[m + half] * line[std::clamp(q + m, 0, n - 1)];
          data[base + q * stride] = acc;
        }
      }
    }
  }
}

}  // namespace

std::string check_volume(const CtVolume& v) {
  if ((v.dims.array() <= 0).any()) {
    return "dimensions must be positive, got " + std::to_string(v.dims.x()) + " x " +
           std::to_string(v.dims.y()) + " x " + std::to_string(v.dims.z());
  }
  for (int d = 0; d < 3; ++d) {
    if (!std::isfinite(v.spacing[d]) || !(v.spacing[d] > 0.0)) {
      return "spacing must be finite and positive, got " + std::to_string(v.spacing[d]) +
             " m on axis " + std::to_string(d);
    }
    if (!std::isfinite(v.origin[d])) return "origin must be finite (axis " + std::to_string(d) + ")";
  }
  const double count = static_cast<double>(v.dims.x()) * v.dims.y() * v.dims.z();
  if (count != static_cast<double>(v.hu.size())) {
    return "has " + std::to_string(v.hu.size()) + " values for " + std::to_string(v.dims.x()) +
           " x " + std::to_string(v.dims.y()) + " x " + std::to_string(v.dims.z()) + " voxels";
  }
  return {};
}

std::vector<Eigen::Vector3d> default_marker_layout() {
  // [mm] in the reference's frame; pairwise distances 8.1 to 16 mm
  const double mm = 1e-3;
  return {Eigen::Vector3d(12, 0, 2) * mm,  Eigen::Vector3d(20, -5, 2) * mm,
          Eigen::Vector3d(28, 1, 2) * mm,  Eigen::Vector3d(16, 6, 8) * mm,
          Eigen::Vector3d(25, -4, 10) * mm, Eigen::Vector3d(21, 4, 14) * mm};
}

std::vector<CtMarkerHolder> marker_holders(const std::vector<Pose>& references,
                                           const std::vector<Eigen::Vector3d>& layout) {
  std::vector<CtMarkerHolder> out;
  for (const Pose& r : references) {
    out.push_back({r, layout.empty() ? default_marker_layout() : layout});
  }
  return out;
}

double default_layer_hu(const sim::Material& m) {
  return m.rigid ? 1000.0 : 40.0;
}

CtScanner::CtScanner(CtScannerParams params) : params_(std::move(params)) {
  // the fault model: each marker displaced in its holder by an isotropic Gaussian, from a
  // stream of its own (the scan noise's seed does not move the markers)
  std::mt19937_64 rng(params_.marker_error_seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  for (const CtMarkerHolder& h : params_.holders) {
    std::vector<Eigen::Vector3d> real;
    for (const Eigen::Vector3d& m : h.markers) {
      Eigen::Vector3d d = Eigen::Vector3d::Zero();
      if (params_.marker_position_error > 0.0) {
        d = params_.marker_position_error * Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng));
      }
      real.push_back(m + d);
    }
    real_markers_.push_back(std::move(real));
  }
}

CtTruth CtScanner::truth(const sim::Snapshot& world) const {
  CtTruth t;
  const Pose to_ct = params_.frame.inverse();
  for (size_t h = 0; h < params_.holders.size(); ++h) {
    for (const Eigen::Vector3d& m : real_markers_[h]) {
      t.markers.push_back(to_ct * (params_.holders[h].reference * m));
    }
  }
  for (const Eigen::Vector3f& p : world.needle) t.needle.push_back(to_ct * p.cast<double>());
  t.needle_tip = to_ct * world.needle_tip;
  return t;
}

CtScan CtScanner::scan(const sim::Snapshot& world, const CtProgress& progress) const {
  const auto start = Clock::now();
  const CtScannerParams& p = params_;
  CtScan result;
  auto report = [&](double f, std::string_view stage) {
    if (progress) progress(f, stage);
  };
  if (!(p.voxel_size > 0.0) || !std::isfinite(p.voxel_size)) {
    result.error = "voxel size must be positive, got " + std::to_string(p.voxel_size) + " m";
    return result;
  }
  if (p.supersampling < 1) {
    result.error = "supersampling must be >= 1, got " + std::to_string(p.supersampling);
    return result;
  }
  const Pose to_ct = p.frame.inverse();
  const CtTruth truth = this->truth(world);
  const double marker_r = 0.5 * p.marker_diameter;

  // holders: boxes in their reference frame around the markers, plus a margin
  struct HolderBox {
    Pose to_ref;  // F_c -> reference frame
    Eigen::Vector3d lo, hi;  // in the reference frame [m]
  };
  std::vector<HolderBox> holder_boxes;
  for (size_t k = 0; k < p.holders.size(); ++k) {
    const CtMarkerHolder& h = p.holders[k];
    const std::vector<Eigen::Vector3d>& real = real_markers_[k];  // the spheres as printed
    if (real.empty()) continue;
    Eigen::Vector3d lo = real.front(), hi = real.front();
    for (const Eigen::Vector3d& m : real) {
      lo = lo.cwiseMin(m);
      hi = hi.cwiseMax(m);
    }
    const Eigen::Vector3d pad = Eigen::Vector3d::Constant(marker_r + p.holder_margin);
    holder_boxes.push_back({(to_ct * h.reference).inverse(), lo - pad, hi + pad});
  }

  // region of interest
  Eigen::Vector3d lo, hi;
  if (p.roi_min && p.roi_max) {
    lo = *p.roi_min;
    hi = *p.roi_max;
  } else {
    Eigen::AlignedBox3d box;
    for (int c = 0; c < 8; ++c) {
      const Eigen::Vector3d w((c & 1) ? world.box_max.x() : world.box_min.x(),
                              (c & 2) ? world.box_max.y() : world.box_min.y(),
                              (c & 4) ? world.box_max.z() : world.box_min.z());
      box.extend(to_ct * w);
    }
    for (const HolderBox& hb : holder_boxes) {
      const Pose from_ref = hb.to_ref.inverse();
      for (int c = 0; c < 8; ++c) {
        const Eigen::Vector3d q((c & 1) ? hb.hi.x() : hb.lo.x(), (c & 2) ? hb.hi.y() : hb.lo.y(),
                                (c & 4) ? hb.hi.z() : hb.lo.z());
        box.extend(from_ref * q);
      }
    }
    lo = (box.min().array() - p.margin).matrix();
    hi = (box.max().array() + p.margin).matrix();
    if (p.roi_min) lo = *p.roi_min;
    if (p.roi_max) hi = *p.roi_max;
  }
  if (!(lo.allFinite() && hi.allFinite()) || (hi.array() <= lo.array()).any()) {
    result.error = "region of interest is empty (its max must exceed its min on every axis)";
    return result;
  }
  CtVolume vol;
  vol.spacing = Eigen::Vector3d::Constant(p.voxel_size);
  for (int d = 0; d < 3; ++d) {
    const double n = std::floor((hi[d] - lo[d]) / p.voxel_size) + 1.0;
    if (n > 1e6) {
      result.error = "region of interest is too large for the voxel size";
      return result;
    }
    vol.dims[d] = static_cast<int>(n);
  }
  const double voxels = static_cast<double>(vol.dims.x()) * vol.dims.y() * vol.dims.z();
  if (voxels > static_cast<double>(p.max_voxels)) {
    result.error = "the scan would have " + std::to_string(static_cast<int64_t>(voxels)) +
                   " voxels, more than the limit of " + std::to_string(p.max_voxels) +
                   "; use larger voxels or a smaller region of interest";
    return result;
  }
  // centre the grid in the region of interest
  vol.origin = 0.5 * (lo + hi) - 0.5 * (vol.dims.cast<double>() - Eigen::Vector3d::Ones()) * p.voxel_size;
  std::vector<float> img(static_cast<size_t>(voxels), static_cast<float>(p.air_hu));
  report(0.0, "tissue");

  // tissue: per tetrahedron, the voxels of its bounding box whose centre has barycentric
  // coordinates >= 0 (a small tolerance closes the cracks between neighbours)
  if (world.topology) {
    const auto& tets = world.topology->tets;
    const auto& layer = world.topology->tet_layer;
    std::vector<Eigen::Vector3d> x(world.nodes.size());
    for (size_t n = 0; n < x.size(); ++n) x[n] = to_ct * world.nodes[n].cast<double>();
    std::vector<uint8_t> filled(img.size(), 0);
    const size_t chunk = std::max<size_t>(1, tets.size() / 50);
    for (size_t e = 0; e < tets.size(); ++e) {
      const auto& t = tets[e];
      const Eigen::Vector3d& a = x[t[0]];
      Eigen::Matrix3d m;
      m << x[t[1]] - a, x[t[2]] - a, x[t[3]] - a;
      Eigen::Matrix3d inv;
      bool invertible = false;
      m.computeInverseWithCheck(inv, invertible, 1e-30);
      if (!invertible) continue;
      const Eigen::Vector3d bl = a.cwiseMin(x[t[1]]).cwiseMin(x[t[2]]).cwiseMin(x[t[3]]);
      const Eigen::Vector3d bh = a.cwiseMax(x[t[1]]).cwiseMax(x[t[2]]).cwiseMax(x[t[3]]);
      const IndexBox ib = index_box(vol, bl, bh);
      if (ib.empty()) continue;
      const int lay = layer.empty() ? 0 : layer[e];
      const float value = static_cast<float>(
          lay < static_cast<int>(p.layer_hu.size()) ? p.layer_hu[lay] : 40.0);
      constexpr double eps = 1e-9;
      for (int k = ib.lo.z(); k <= ib.hi.z(); ++k) {
        for (int j = ib.lo.y(); j <= ib.hi.y(); ++j) {
          for (int i = ib.lo.x(); i <= ib.hi.x(); ++i) {
            const Eigen::Vector3d l = inv * (vol.centre(i, j, k) - a);  // barycentric 1..3
            if (l.x() < -eps || l.y() < -eps || l.z() < -eps || l.sum() > 1.0 + eps) continue;
            const size_t idx = vol.index(i, j, k);
            if (filled[idx]) continue;
            filled[idx] = 1;
            img[idx] = value;
            ++result.tissue_voxels;
          }
        }
      }
      if (e % chunk == 0) report(0.5 * e / tets.size(), "tissue");
    }
  }

  // printed holders (plastic blocks), then the copper markers in them
  report(0.5, "markers");
  const int ns = p.supersampling;
  const Eigen::Vector3d half_voxel = 0.5 * vol.spacing;
  for (const HolderBox& hb : holder_boxes) {
    const Pose from_ref = hb.to_ref.inverse();
    Eigen::AlignedBox3d box;
    for (int c = 0; c < 8; ++c) {
      box.extend(from_ref * Eigen::Vector3d((c & 1) ? hb.hi.x() : hb.lo.x(),
                                            (c & 2) ? hb.hi.y() : hb.lo.y(),
                                            (c & 4) ? hb.hi.z() : hb.lo.z()));
    }
    const IndexBox ib = index_box(vol, box.min(), box.max());
    if (ib.empty()) continue;
    for (int k = ib.lo.z(); k <= ib.hi.z(); ++k) {
      for (int j = ib.lo.y(); j <= ib.hi.y(); ++j) {
        for (int i = ib.lo.x(); i <= ib.hi.x(); ++i) {
          const Eigen::Vector3d q = hb.to_ref * vol.centre(i, j, k);
          if ((q.array() >= hb.lo.array()).all() && (q.array() <= hb.hi.array()).all()) {
            img[vol.index(i, j, k)] = static_cast<float>(p.holder_hu);
          }
        }
      }
    }
  }
  const double half_diag = half_voxel.norm();
  for (const Eigen::Vector3d& c : truth.markers) {
    const IndexBox ib = index_box(vol, c.array() - marker_r - half_diag, c.array() + marker_r + half_diag);
    if (ib.empty()) continue;
    auto inside = [&](const Eigen::Vector3d& q) { return (q - c).squaredNorm() <= marker_r * marker_r; };
    for (int k = ib.lo.z(); k <= ib.hi.z(); ++k) {
      for (int j = ib.lo.y(); j <= ib.hi.y(); ++j) {
        for (int i = ib.lo.x(); i <= ib.hi.x(); ++i) {
          const double d = (vol.centre(i, j, k) - c).norm();
          if (d >= marker_r + half_diag) continue;
          if (d <= marker_r - half_diag) {
            img[vol.index(i, j, k)] = static_cast<float>(p.marker_hu);
          } else if (blend_partial(vol, i, j, k, ns, p.marker_hu, inside, img) == 0.0) {
            continue;
          }
          ++result.marker_voxels;
        }
      }
    }
  }

  // the needle: voxels near the polyline, supersampled where the surface cuts them
  report(0.6, "needle");
  NeedleShape needle{truth.needle, world.needle_radius};
  if (needle.pts.size() >= 2 && needle.r > 0.0) {
    needle.tangent = (needle.pts.back() - needle.pts[needle.pts.size() - 2]).normalized();
    // the bevel's point: the base frame's +x (the tip frame's, for a needle that bends little),
    // made perpendicular to the tip tangent
    const Eigen::Vector3d x = to_ct.linear() * world.needle_base.linear().col(0);
    needle.side = (x - x.dot(needle.tangent) * needle.tangent).normalized();
    if (!needle.side.allFinite()) needle.side = needle.tangent.unitOrthogonal();
    if (p.needle_bevel_angle < 0.5 * 3.14159265358979323846) {
      needle.bevel = 2.0 * needle.r / std::tan(p.needle_bevel_angle);
    }
    std::vector<uint8_t> seen(img.size(), 0);
    for (size_t s = 0; s + 1 < needle.pts.size(); ++s) {
      const Eigen::Vector3d a = needle.pts[s], b = needle.pts[s + 1];
      const double pad = needle.r + half_diag;
      const IndexBox ib = index_box(vol, a.cwiseMin(b).array() - pad, a.cwiseMax(b).array() + pad);
      if (ib.empty()) continue;
      for (int k = ib.lo.z(); k <= ib.hi.z(); ++k) {
        for (int j = ib.lo.y(); j <= ib.hi.y(); ++j) {
          for (int i = ib.lo.x(); i <= ib.hi.x(); ++i) {
            const size_t idx = vol.index(i, j, k);
            if (seen[idx]) continue;
            const Eigen::Vector3d c = vol.centre(i, j, k);
            double t = 0.0;
            if (segment_distance(c, a, b, &t) >= pad) continue;  // not near this segment
            seen[idx] = 1;
            bool beyond = false;
            const double d = needle.axis_distance(c, &beyond);
            if (d <= needle.r - half_diag && !beyond) {
              // fully inside unless the tip or the bevel cuts the voxel
              if ((needle.pts.back() - c).dot(needle.tangent) >= needle.bevel + half_diag) {
                img[idx] = static_cast<float>(p.needle_hu);
                ++result.needle_voxels;
                continue;
              }
            }
            auto inside = [&](const Eigen::Vector3d& q) { return needle.inside(q); };
            if (blend_partial(vol, i, j, k, ns, p.needle_hu, inside, img) > 0.0) {
              ++result.needle_voxels;
            }
          }
        }
      }
    }
  }

  // the scanner's point-spread function, then noise
  if (p.psf_sigma > 0.0) {
    report(0.7, "blur");
    gaussian_blur(img, vol.dims, Eigen::Vector3d::Constant(p.psf_sigma).cwiseQuotient(vol.spacing));
  }
  report(0.85, "noise");
  std::mt19937_64 rng(p.seed);
  std::normal_distribution<float> gauss(0.0f, 1.0f);
  vol.hu.resize(img.size());
  const float sigma = static_cast<float>(p.noise_sigma);
  for (size_t n = 0; n < img.size(); ++n) {
    const float v = sigma > 0.0f ? img[n] + sigma * gauss(rng) : img[n];
    vol.hu[n] = static_cast<int16_t>(std::clamp(std::lround(v), -32768L, 32767L));
  }
  report(1.0, "done");
  result.volume = std::move(vol);
  result.seconds = std::chrono::duration<double>(Clock::now() - start).count();
  return result;
}

}  // namespace acus::devices
