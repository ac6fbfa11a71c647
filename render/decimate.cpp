#include "render/decimate.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <cassert>
#include <cmath>
#include <cstdint>
#include <unordered_map>
#include <unordered_set>

namespace acus::render {

namespace {

struct TriangleKey {
  std::array<int, 3> cells;  // sorted
  int layer;
  bool boundary;
  bool operator==(const TriangleKey&) const = default;
};
struct TriangleKeyHash {
  size_t operator()(const TriangleKey& k) const {
    uint64_t h = 1469598103934665603ull;
    for (int c : k.cells) h = (h ^ static_cast<uint64_t>(static_cast<uint32_t>(c))) * 1099511628211ull;
    h = (h ^ static_cast<uint64_t>(static_cast<uint32_t>(k.layer))) * 1099511628211ull;
    return static_cast<size_t>(h ^ (k.boundary ? 0x9e3779b97f4a7c15ull : 0ull));
  }
};

}  // namespace

SurfaceDecimator::SurfaceDecimator(const sim::Snapshot& s, size_t max_triangles)
    : source_(s.topology), nodes_(s.nodes.size()), budget_(std::max<size_t>(max_triangles, 1)) {
  if (!source_) return;
  const sim::SurfaceTopology& topo = *source_;
  original_ = topo.triangles.size();
  // the surface's nodes, their box and the surface's area
  std::vector<char> on_surface(nodes_, 0);
  double area = 0.0;
  for (const auto& t : topo.triangles) {
    for (int v : t) on_surface[static_cast<size_t>(v)] = 1;
    const Eigen::Vector3f& a = s.nodes[static_cast<size_t>(t[0])];
    area += 0.5 * static_cast<double>((s.nodes[static_cast<size_t>(t[1])] - a)
                                          .cross(s.nodes[static_cast<size_t>(t[2])] - a)
                                          .norm());
  }
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(INFINITY), hi = -lo;
  for (size_t i = 0; i < nodes_; ++i) {
    if (!on_surface[i]) continue;
    lo = lo.cwiseMin(s.nodes[i]);
    hi = hi.cwiseMax(s.nodes[i]);
  }
  if (!(lo.x() <= hi.x())) return;
  float h = static_cast<float>(std::sqrt(2.0 * area / static_cast<double>(budget_)));
  if (!(h > 0.0f)) h = std::max((hi - lo).maxCoeff(), 1e-6f);
  for (int attempt = 0; attempt < 64; ++attempt, h *= 1.25f) {
    std::unordered_map<uint64_t, int> cell_index;
    cell_of_node_.assign(nodes_, -1);
    for (size_t i = 0; i < nodes_; ++i) {
      if (!on_surface[i]) continue;
      const Eigen::Vector3f g = (s.nodes[i] - lo) / h;
      const auto ix = static_cast<uint64_t>(std::floor(g.x()));
      const auto iy = static_cast<uint64_t>(std::floor(g.y()));
      const auto iz = static_cast<uint64_t>(std::floor(g.z()));
      const uint64_t key = (ix << 42) | (iy << 21) | iz;
      const auto [it, added] = cell_index.try_emplace(key, static_cast<int>(cell_index.size()));
      cell_of_node_[i] = it->second;
    }
    cells_ = static_cast<int>(cell_index.size());
    auto topology = std::make_shared<sim::SurfaceTopology>();
    topology->layer_names = topo.layer_names;
    topology->layer_top_depth = topo.layer_top_depth;
    topology->layer_bottom_depth = topo.layer_bottom_depth;
    std::unordered_set<TriangleKey, TriangleKeyHash> seen;
    for (size_t t = 0; t < topo.triangles.size(); ++t) {
      const auto& tri = topo.triangles[t];
      const std::array<int, 3> c = {cell_of_node_[static_cast<size_t>(tri[0])],
                                    cell_of_node_[static_cast<size_t>(tri[1])],
                                    cell_of_node_[static_cast<size_t>(tri[2])]};
      if (c[0] == c[1] || c[1] == c[2] || c[0] == c[2]) continue;  // collapsed
      TriangleKey key{c, t < topo.triangle_layer.size() ? topo.triangle_layer[t] : 0,
                      t < static_cast<size_t>(topo.boundary_triangles)};
      std::sort(key.cells.begin(), key.cells.end());
      if (!seen.insert(key).second) continue;  // folded onto one already kept
      topology->triangles.push_back(c);        // the first one's orientation
      topology->triangle_layer.push_back(key.layer);
      if (key.boundary) ++topology->boundary_triangles;
    }
    cell_ = h;
    topology_ = std::move(topology);
    if (topology_->triangles.size() <= budget_) break;
  }
}

bool SurfaceDecimator::fits(const sim::Snapshot& s, size_t max_triangles) const {
  return s.topology == source_ && s.nodes.size() == nodes_ &&
         std::max<size_t>(max_triangles, 1) == budget_;
}

void SurfaceDecimator::apply(const sim::Snapshot& s, sim::Snapshot& out) const {
  assert(fits(s, budget_));
  out.topology = topology_;
  out.nodes.assign(static_cast<size_t>(cells_), Eigen::Vector3f::Zero());
  const bool stress = s.node_von_mises.size() == s.nodes.size();
  out.node_von_mises.assign(stress ? static_cast<size_t>(cells_) : 0, 0.0f);
  if (!source_ || cells_ == 0) return;
  const auto n = static_cast<size_t>(cells_);
  // per cell: the nodes' sum, box and stress, and the quadric sum_t w n n^T, sum_t w n (n . p)
  std::vector<Eigen::Vector3d> sum(n, Eigen::Vector3d::Zero());
  std::vector<int> count(n, 0);
  std::vector<Eigen::Vector3f> lo(n, Eigen::Vector3f::Constant(INFINITY)), hi(n, -lo[0]);
  std::vector<double> vm(n, 0.0);
  for (size_t i = 0; i < s.nodes.size(); ++i) {
    const int c = cell_of_node_[i];
    if (c < 0) continue;
    const auto k = static_cast<size_t>(c);
    sum[k] += s.nodes[i].cast<double>();
    ++count[k];
    lo[k] = lo[k].cwiseMin(s.nodes[i]);
    hi[k] = hi[k].cwiseMax(s.nodes[i]);
    if (stress) vm[k] += s.node_von_mises[i];
  }
  std::vector<Eigen::Matrix3d> A(n, Eigen::Matrix3d::Zero());
  std::vector<Eigen::Vector3d> b(n, Eigen::Vector3d::Zero());
  for (const auto& tri : source_->triangles) {
    const Eigen::Vector3d p0 = s.nodes[static_cast<size_t>(tri[0])].cast<double>();
    const Eigen::Vector3d cross = (s.nodes[static_cast<size_t>(tri[1])].cast<double>() - p0)
                                      .cross(s.nodes[static_cast<size_t>(tri[2])].cast<double>() - p0);
    const double twice_area = cross.norm();
    if (!(twice_area > 0.0)) continue;
    const Eigen::Vector3d normal = cross / twice_area;
    const Eigen::Matrix3d q = 0.5 * twice_area * normal * normal.transpose();
    const Eigen::Vector3d r = 0.5 * twice_area * normal * normal.dot(p0);
    for (int v : tri) {
      const auto k = static_cast<size_t>(cell_of_node_[static_cast<size_t>(v)]);
      A[k] += q;
      b[k] += r;
    }
  }
  for (size_t k = 0; k < n; ++k) {
    const Eigen::Vector3d mean = sum[k] / std::max(count[k], 1);
    // minimiser of x^T A x - 2 b^T x nearest the mean: the pseudo-inverse over the directions
    // the quadric constrains (eigenvalues above 1e-3 of the largest)
    Eigen::Vector3d x = mean;
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(A[k]);
    const Eigen::Vector3d lambda = eig.eigenvalues();
    const double top = lambda.maxCoeff();
    if (top > 0.0) {
      const Eigen::Vector3d residual = eig.eigenvectors().transpose() * (b[k] - A[k] * mean);
      for (int j = 0; j < 3; ++j) {
        if (lambda[j] > 1e-3 * top) x += eig.eigenvectors().col(j) * (residual[j] / lambda[j]);
      }
    }
    out.nodes[k] = x.cast<float>().cwiseMax(lo[k]).cwiseMin(hi[k]);
    if (stress) out.node_von_mises[k] = static_cast<float>(vm[k] / std::max(count[k], 1));
  }
}

}  // namespace acus::render
