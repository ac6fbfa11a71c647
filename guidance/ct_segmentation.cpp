#include "guidance/ct_segmentation.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <numeric>
#include <unordered_map>

namespace acus::guidance {

namespace {

// Disjoint sets over compact ids with path halving and union by size.
struct UnionFind {
  std::vector<int32_t> parent, size;
  int32_t add() {
    parent.push_back(static_cast<int32_t>(parent.size()));
    size.push_back(1);
    return parent.back();
  }
  int32_t find(int32_t a) {
    while (parent[a] != a) a = parent[a] = parent[parent[a]];
    return a;
  }
  void unite(int32_t a, int32_t b) {
    a = find(a);
    b = find(b);
    if (a == b) return;
    if (size[a] < size[b]) std::swap(a, b);
    parent[b] = a;
    size[a] += size[b];
  }
};

}  // namespace

std::vector<CtComponent> connected_components(const devices::CtVolume& v, int threshold,
                                              double background) {
  const int nx = v.dims.x(), ny = v.dims.y(), nz = v.dims.z();
  // id of each foreground voxel of the previous and the current z slice (-1: background)
  const size_t slice = static_cast<size_t>(nx) * ny;
  std::vector<int32_t> prev(slice, -1), cur(slice, -1);
  std::vector<int64_t> where;  // linear index of each id
  UnionFind uf;
  for (int k = 0; k < nz; ++k) {
    std::fill(cur.begin(), cur.end(), -1);
    for (int j = 0; j < ny; ++j) {
      for (int i = 0; i < nx; ++i) {
        const size_t idx = v.index(i, j, k);
        if (v.hu[idx] < threshold) continue;
        const int32_t id = uf.add();
        where.push_back(static_cast<int64_t>(idx));
        cur[i + static_cast<size_t>(nx) * j] = id;
        // the 13 neighbours already visited: 4 in this slice, 9 in the previous one
        for (int dk = -1; dk <= 0; ++dk) {
          const std::vector<int32_t>& s = dk == 0 ? cur : prev;
          if (dk == -1 && k == 0) continue;
          for (int dj = -1; dj <= 1; ++dj) {
            for (int di = -1; di <= 1; ++di) {
              if (dk == 0 && (dj > 0 || (dj == 0 && di >= 0))) continue;
              const int a = i + di, b = j + dj;
              if (a < 0 || b < 0 || a >= nx || b >= ny) continue;
              const int32_t other = s[a + static_cast<size_t>(nx) * b];
              if (other >= 0) uf.unite(id, other);
            }
          }
        }
      }
    }
    std::swap(prev, cur);
  }
  // gather: components in order of their first voxel
  std::unordered_map<int32_t, size_t> slot;
  std::vector<CtComponent> out;
  for (size_t id = 0; id < where.size(); ++id) {
    const int32_t root = uf.find(static_cast<int32_t>(id));
    auto [it, fresh] = slot.emplace(root, out.size());
    if (fresh) out.emplace_back();
    out[it->second].voxels.push_back(where[id]);
  }
  const double voxel_volume = v.spacing.prod();
  for (CtComponent& c : out) {
    c.volume = static_cast<double>(c.voxels.size()) * voxel_volume;
    double wsum = 0.0;
    Eigen::Vector3d mean = Eigen::Vector3d::Zero(), wmean = Eigen::Vector3d::Zero();
    std::vector<Eigen::Vector3d> pts;
    pts.reserve(c.voxels.size());
    for (int64_t idx : c.voxels) {
      const int i = static_cast<int>(idx % nx), j = static_cast<int>((idx / nx) % ny),
                k = static_cast<int>(idx / (static_cast<int64_t>(nx) * ny));
      const Eigen::Vector3d p = v.centre(i, j, k);
      const double w = std::max(0.0, v.hu[idx] - background);
      pts.push_back(p);
      mean += p;
      wmean += w * p;
      wsum += w;
    }
    mean /= static_cast<double>(pts.size());
    c.centroid = wsum > 0.0 ? Eigen::Vector3d(wmean / wsum) : mean;
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (const Eigen::Vector3d& p : pts) cov += (p - mean) * (p - mean).transpose();
    cov /= static_cast<double>(pts.size());
    // a voxel is a cube, not a point: add its own second moment h^2/12 per axis
    cov += (v.spacing.array().square() / 12.0).matrix().asDiagonal();
    c.moments = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(cov, Eigen::EigenvaluesOnly).eigenvalues();
  }
  return out;
}

MarkerSegmentation segment_markers(const devices::CtVolume& v, const MarkerSegmentationParams& p) {
  MarkerSegmentation out;
  const std::vector<CtComponent> comps = connected_components(v, p.threshold, 0.0);
  out.components = static_cast<int>(comps.size());
  const double nominal = 3.14159265358979323846 / 6.0 * std::pow(p.diameter, 3);
  for (const CtComponent& c : comps) {
    if (c.volume < p.min_volume_ratio * nominal || c.volume > p.max_volume_ratio * nominal) {
      ++out.rejected_volume;
      continue;
    }
    const double sphericity = c.moments[2] > 0.0 ? c.moments[0] / c.moments[2] : 0.0;
    if (sphericity < p.min_sphericity) {
      ++out.rejected_shape;
      continue;
    }
    out.markers.push_back({c.centroid, c.volume, sphericity});
  }
  return out;
}

}  // namespace acus::guidance
