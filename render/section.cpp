#include "render/section.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cassert>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <atomic>
#include <chrono>
#include <mutex>
#include <thread>

namespace acus::render {

namespace {

// The point where the edge (a, b) with signed distances da, db of opposite signs meets the
// plane, with the stress interpolated at the same parameter.
SectionVertex edge_point(const Eigen::Vector3f& a, const Eigen::Vector3f& b, float da, float db,
                         float sa, float sb) {
  const float w = da / (da - db);  // da and db differ in sign, so the divisor is not zero
  return {a + w * (b - a), sa + w * (sb - sa)};
}

// Appends the segment where the triangle (a, b, c) crosses the plane, if it does.
void trace_triangle(const std::array<int, 3>& tri, const std::vector<Eigen::Vector3f>& nodes,
                    const std::vector<float>& d, std::vector<SectionSegment>& out) {
  Eigen::Vector3f p[2];
  int n = 0;
  for (int k = 0; k < 3 && n < 2; ++k) {
    const int i = tri[static_cast<size_t>(k)];
    const int j = tri[static_cast<size_t>((k + 1) % 3)];
    const bool si = d[static_cast<size_t>(i)] >= 0.0f;
    const bool sj = d[static_cast<size_t>(j)] >= 0.0f;
    if (si == sj) continue;
    const float di = d[static_cast<size_t>(i)];
    const float dj = d[static_cast<size_t>(j)];
    const float w = di / (di - dj);
    p[n++] = nodes[static_cast<size_t>(i)] +
             w * (nodes[static_cast<size_t>(j)] - nodes[static_cast<size_t>(i)]);
  }
  if (n == 2) out.push_back({p[0], p[1]});
}

// Clears `out` and fills `d` with the signed distances of every node from the plane (a node is
// shared by ~20 tetrahedra, so once per node).
void begin_section(const sim::Snapshot& s, const Plane& plane, Section& out, std::vector<float>& d) {
  out.vertices.clear();
  out.polygons.clear();
  out.interfaces.clear();
  out.outline.clear();
  out.max_von_mises = 0.0f;
  d.resize(s.nodes.size());
  for (size_t i = 0; i < s.nodes.size(); ++i) d[i] = plane.distance(s.nodes[i]);
}

// Appends the polygon of tetrahedron `e` to `out` if the plane cuts it.
void cut_tet(const sim::Snapshot& s, const Plane& plane, const std::vector<float>& d, size_t e,
             Section& out) {
  const sim::SurfaceTopology& topo = *s.topology;
  const size_t n = s.nodes.size();
  const bool stress = s.node_von_mises.size() == n;
  auto vm = [&](int i) { return stress ? s.node_von_mises[static_cast<size_t>(i)] : 0.0f; };
  const std::array<int, 4>& t = topo.tets[e];
  int pos[4], neg[4];
  int np = 0, nn = 0;
  for (int k = 0; k < 4; ++k) {
    assert(t[static_cast<size_t>(k)] >= 0 && static_cast<size_t>(t[static_cast<size_t>(k)]) < n);
    if (d[static_cast<size_t>(t[static_cast<size_t>(k)])] >= 0.0f) {
      pos[np++] = t[static_cast<size_t>(k)];
    } else {
      neg[nn++] = t[static_cast<size_t>(k)];
    }
  }
  if (np == 0 || nn == 0) return;
  auto point = [&](int a, int b) {
    return edge_point(s.nodes[static_cast<size_t>(a)], s.nodes[static_cast<size_t>(b)],
                      d[static_cast<size_t>(a)], d[static_cast<size_t>(b)], vm(a), vm(b));
  };
  SectionPolygon poly;
  poly.first = static_cast<int>(out.vertices.size());
  poly.layer = e < topo.tet_layer.size() ? topo.tet_layer[e] : 0;
  poly.tet = static_cast<int>(e);
  if (np == 1 || nn == 1) {
    // one node alone on its side: a triangle on the three edges leaving it
    const int lone = np == 1 ? pos[0] : neg[0];
    const int* others = np == 1 ? neg : pos;
    for (int k = 0; k < 3; ++k) out.vertices.push_back(point(lone, others[k]));
    poly.count = 3;
  } else {
    // two and two: the quadrilateral on the four crossing edges, in cyclic order
    out.vertices.push_back(point(pos[0], neg[0]));
    out.vertices.push_back(point(pos[0], neg[1]));
    out.vertices.push_back(point(pos[1], neg[1]));
    out.vertices.push_back(point(pos[1], neg[0]));
    poly.count = 4;
  }
  // counter-clockwise about the normal
  const Eigen::Vector3f& a = out.vertices[static_cast<size_t>(poly.first)].position;
  const Eigen::Vector3f& b = out.vertices[static_cast<size_t>(poly.first + 1)].position;
  const Eigen::Vector3f& c = out.vertices[static_cast<size_t>(poly.first + 2)].position;
  if ((b - a).cross(c - a).dot(plane.normal) < 0.0f) {
    std::reverse(out.vertices.begin() + poly.first, out.vertices.begin() + poly.first + poly.count);
  }
  for (int k = 0; k < poly.count; ++k) {
    out.max_von_mises =
        std::max(out.max_von_mises, out.vertices[static_cast<size_t>(poly.first + k)].von_mises);
  }
  out.polygons.push_back(poly);
}

void trace(const sim::Snapshot& s, const std::vector<float>& d, size_t t, Section& out) {
  const sim::SurfaceTopology& topo = *s.topology;
  trace_triangle(topo.triangles[t], s.nodes, d,
                 t < static_cast<size_t>(topo.boundary_triangles) ? out.outline : out.interfaces);
}

// The box of an element's nodes.
template <size_t K>
void element_box(const std::array<int, K>& e, const std::vector<Eigen::Vector3f>& nodes,
                 Eigen::Vector3f& lo, Eigen::Vector3f& hi) {
  lo = hi = nodes[static_cast<size_t>(e[0])];
  for (size_t k = 1; k < K; ++k) {
    lo = lo.cwiseMin(nodes[static_cast<size_t>(e[k])]);
    hi = hi.cwiseMax(nodes[static_cast<size_t>(e[k])]);
  }
}

constexpr int kLeafSize = 16;

}  // namespace

void cut_section(const sim::Snapshot& s, const Plane& plane, Section& out) {
  thread_local std::vector<float> d;
  begin_section(s, plane, out, d);
  if (!s.topology || s.topology->tets.empty()) return;
  for (size_t e = 0; e < s.topology->tets.size(); ++e) cut_tet(s, plane, d, e, out);
  for (size_t t = 0; t < s.topology->triangles.size(); ++t) trace(s, d, t, out);
}

// ---------------------------------------------------------------------------------------------
// SectionIndex

SectionIndex::SectionIndex(const sim::Snapshot& snapshot) { build(snapshot); }

bool SectionIndex::fits(const sim::Snapshot& s) const {
  return s.topology == topology_ && s.nodes.size() == reference_.size();
}

template <size_t K>
SectionIndex::Tree SectionIndex::build_tree(const std::vector<std::array<int, K>>& elements,
                                            const std::vector<Eigen::Vector3f>& nodes) {
  Tree tree;
  const size_t m = elements.size();
  tree.order.resize(m);
  std::vector<Eigen::Vector3f> lo(m), hi(m), centre(m);
  for (size_t e = 0; e < m; ++e) {
    tree.order[e] = static_cast<int>(e);
    element_box(elements[e], nodes, lo[e], hi[e]);
    centre[e] = 0.5f * (lo[e] + hi[e]);
  }
  if (m == 0) return tree;
  tree.nodes.reserve(2 * (m / kLeafSize + 1));
  // depth-first: a node's range of `order` is split at the median centre along the widest
  // axis of the centres until kLeafSize elements remain
  struct Job {
    int node, first, count;
  };
  std::vector<Job> stack;
  tree.nodes.emplace_back();
  stack.push_back({0, 0, static_cast<int>(m)});
  while (!stack.empty()) {
    const Job job = stack.back();
    stack.pop_back();
    Eigen::Vector3f blo = lo[static_cast<size_t>(tree.order[static_cast<size_t>(job.first)])];
    Eigen::Vector3f bhi = hi[static_cast<size_t>(tree.order[static_cast<size_t>(job.first)])];
    Eigen::Vector3f clo = centre[static_cast<size_t>(tree.order[static_cast<size_t>(job.first)])];
    Eigen::Vector3f chi = clo;
    for (int i = job.first; i < job.first + job.count; ++i) {
      const auto e = static_cast<size_t>(tree.order[static_cast<size_t>(i)]);
      blo = blo.cwiseMin(lo[e]);
      bhi = bhi.cwiseMax(hi[e]);
      clo = clo.cwiseMin(centre[e]);
      chi = chi.cwiseMax(centre[e]);
    }
    Node& node = tree.nodes[static_cast<size_t>(job.node)];
    node.lo = blo;
    node.hi = bhi;
    int axis = 0;
    (chi - clo).maxCoeff(&axis);
    if (job.count <= kLeafSize || chi[axis] <= clo[axis]) {
      node.first = job.first;
      node.count = job.count;
      continue;
    }
    const int half = job.count / 2;
    auto begin = tree.order.begin() + job.first;
    std::nth_element(begin, begin + half, begin + job.count, [&](int a, int b) {
      return centre[static_cast<size_t>(a)][axis] < centre[static_cast<size_t>(b)][axis];
    });
    const int left = static_cast<int>(tree.nodes.size());
    tree.nodes.emplace_back();
    tree.nodes.emplace_back();
    tree.nodes[static_cast<size_t>(job.node)].first = left;
    tree.nodes[static_cast<size_t>(job.node)].count = 0;
    tree.nodes[static_cast<size_t>(job.node)].right = left + 1;
    stack.push_back({left + 1, job.first + half, job.count - half});
    stack.push_back({left, job.first, half});
  }
  return tree;
}

void SectionIndex::build(const sim::Snapshot& s) {
  topology_ = s.topology;
  reference_ = s.nodes;
  tets_ = {};
  triangles_ = {};
  ++builds_;
  if (!topology_ || reference_.empty()) return;
  tets_ = build_tree(topology_->tets, reference_);
  triangles_ = build_tree(topology_->triangles, reference_);
  if (!tets_.nodes.empty()) {
    rebuild_distance_ = 0.05f * (tets_.nodes[0].hi - tets_.nodes[0].lo).norm();
  } else if (!triangles_.nodes.empty()) {
    rebuild_distance_ = 0.05f * (triangles_.nodes[0].hi - triangles_.nodes[0].lo).norm();
  }
}

void SectionIndex::query(const Tree& tree, const Plane& plane, float margin,
                         std::vector<int>& out) {
  out.clear();
  if (tree.nodes.empty()) return;
  const Eigen::Vector3f abs_normal = plane.normal.cwiseAbs();
  thread_local std::vector<int> stack;
  stack.clear();
  stack.push_back(0);
  while (!stack.empty()) {
    const Node& node = tree.nodes[static_cast<size_t>(stack.back())];
    stack.pop_back();
    // the plane reaches the grown box when the centre's distance is within the half-extent
    // along the normal plus the margin
    const Eigen::Vector3f centre = 0.5f * (node.lo + node.hi);
    const float reach = 0.5f * abs_normal.dot(node.hi - node.lo) + margin;
    if (std::abs(plane.distance(centre)) > reach) continue;
    if (node.count > 0) {
      out.insert(out.end(), tree.order.begin() + node.first,
                 tree.order.begin() + node.first + node.count);
    } else {
      stack.push_back(node.right);
      stack.push_back(node.first);
    }
  }
  // ascending, so the section lists its polygons in cut_section()'s order: through a bit set
  // over the elements (cheaper than sorting the candidates; the scan skips empty words)
  thread_local std::vector<uint64_t> bits;
  bits.assign(tree.order.size() / 64 + 1, 0);
  for (int e : out) bits[static_cast<size_t>(e) >> 6] |= uint64_t{1} << (e & 63);
  out.clear();
  for (size_t w = 0; w < bits.size(); ++w) {
    for (uint64_t word = bits[w]; word != 0; word &= word - 1) {
      out.push_back(static_cast<int>(64 * w) + std::countr_zero(word));
    }
  }
}

void SectionIndex::cut(const sim::Snapshot& s, const Plane& plane, Section& out) {
  assert(fits(s));
  // the largest displacement since the reference bounds how far an element left its box
  float moved2 = 0.0f;
  for (size_t i = 0; i < s.nodes.size(); ++i) {
    moved2 = std::max(moved2, (s.nodes[i] - reference_[i]).squaredNorm());
  }
  if (std::sqrt(moved2) > rebuild_distance_) {
    build(s);
    moved2 = 0.0f;
  }
  // grown a little more for rounding (the boxes and distances are in float)
  const float margin = std::sqrt(moved2) * (1.0f + 1e-5f) + 1e-4f * rebuild_distance_;
  thread_local std::vector<float> d;
  begin_section(s, plane, out, d);
  last_candidates_ = 0;
  if (!s.topology || s.topology->tets.empty()) return;
  query(tets_, plane, margin, candidates_);
  last_candidates_ = candidates_.size();
  for (int e : candidates_) cut_tet(s, plane, d, static_cast<size_t>(e), out);
  query(triangles_, plane, margin, candidates_);
  for (int t : candidates_) trace(s, d, static_cast<size_t>(t), out);
}

// ---------------------------------------------------------------------------------------------
// SectionCache

namespace {
// One index being built or built, for one topology.
struct IndexJob {
  std::shared_ptr<const sim::SurfaceTopology> topology;
  size_t nodes = 0;
  std::atomic<bool> ready{false};
  std::shared_ptr<SectionIndex> index;  // set before `ready`
};
}  // namespace

std::shared_ptr<SectionIndex> shared_section_index(const sim::Snapshot& s, bool wait) {
  static std::mutex mutex;
  static std::shared_ptr<IndexJob> job;
  std::shared_ptr<IndexJob> current;
  {
    std::lock_guard<std::mutex> lock(mutex);
    if (!job || job->topology != s.topology || job->nodes != s.nodes.size()) {
      job = std::make_shared<IndexJob>();
      job->topology = s.topology;
      job->nodes = s.nodes.size();
      if (wait) {
        job->index = std::make_shared<SectionIndex>(s);
        job->ready = true;
      } else {
        // on a worker thread (a second or more for millions of tetrahedra), from a copy of the
        // nodes; nothing waits for it (a newer mesh simply replaces the job)
        sim::Snapshot copy;
        copy.topology = s.topology;
        copy.nodes = s.nodes;
        std::thread([j = job, c = std::move(copy)] {
          j->index = std::make_shared<SectionIndex>(c);
          j->ready = true;
        }).detach();
      }
    }
    current = job;
  }
  if (current->ready) return current->index;
  if (!wait) return nullptr;
  while (!current->ready) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  return current->index;
}

namespace {
template <class T>
bool same(const std::vector<T>& a, const std::vector<T>& b) {
  return a.size() == b.size() &&
         (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0);
}
}  // namespace

const Section& SectionCache::cut(const sim::Snapshot& s, const Plane& plane) {
  recomputed_ = false;
  if (valid_ && s.topology == topology_ && plane.point == plane_.point &&
      plane.normal == plane_.normal && same(s.nodes, nodes_) &&
      same(s.node_von_mises, von_mises_)) {
    return section_;
  }
  recomputed_ = true;
  valid_ = true;
  topology_ = s.topology;
  nodes_ = s.nodes;
  von_mises_ = s.node_von_mises;
  plane_ = plane;
  if (!s.topology || s.topology->tets.empty()) {
    cut_section(s, plane, section_);  // empty, cleared
    return section_;
  }
  if (!index_ || !index_->fits(s)) index_ = shared_section_index(s, /*wait=*/false);
  if (index_) {
    index_->cut(s, plane, section_);
  } else {
    cut_section(s, plane, section_);  // while the index is being built
  }
  return section_;
}

double section_area(const Section& section) {
  double area = 0.0;
  for (const SectionPolygon& p : section.polygons) {
    const Eigen::Vector3f& o = section.vertices[static_cast<size_t>(p.first)].position;
    for (int k = 1; k + 1 < p.count; ++k) {
      const Eigen::Vector3f& b = section.vertices[static_cast<size_t>(p.first + k)].position;
      const Eigen::Vector3f& c = section.vertices[static_cast<size_t>(p.first + k + 1)].position;
      area += 0.5 * static_cast<double>((b - o).cross(c - o).norm());
    }
  }
  return area;
}

}  // namespace acus::render
