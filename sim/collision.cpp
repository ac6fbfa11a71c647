#include "sim/collision.h"

#include <btBulletCollisionCommon.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <map>
#include <numbers>
#include <numeric>
#include <sstream>
#include <stdexcept>
#include <utility>

namespace acus::sim {

namespace {

using Vec3 = Eigen::Vector3d;

// Bullet's quantised BVH widens the bounds it quantises into by a fixed margin of one length
// unit and stores 16-bit box coordinates. In metres that spreads 65535 steps over the mesh plus
// 2 m (31 um per step); in millimetres over the mesh plus 2 mm (about 1 um for a 6 cm block).
// So Bullet sees the meshes scaled to millimetres (btStridingMeshInterface::setScaling) and
// queries are scaled the same way; the exact tests below read our own positions in metres.
constexpr double kBulletScale = 1e3;

// weights slightly outside [0, 1] still count as a hit, so that a segment through a shared
// edge or vertex is not lost to round-off between the two triangles' tests
constexpr double kBaryTolerance = 1e-10;

btVector3 to_bt(const Vec3& v) {
  return btVector3(v.x() * kBulletScale, v.y() * kBulletScale, v.z() * kBulletScale);
}

// Calls f(triangle index) for every triangle Bullet's tree reports.
template <typename F>
class TriangleVisitor final : public btTriangleCallback {
 public:
  explicit TriangleVisitor(F f) : f_(std::move(f)) {}
  void processTriangle(btVector3*, int, int triangle_index) override { f_(triangle_index); }

 private:
  F f_;
};

// Crossing of segment a + t d (t in [0, 1]) with triangle (p0, p1, p2), from either side
// (Moller-Trumbore: Cramer's rule on a + t d = p0 + u (p1-p0) + v (p2-p0)). A segment parallel
// to the plane does not cross it.
struct SegmentCrossing {
  double t, u, v;
};
std::optional<SegmentCrossing> segment_triangle(const Vec3& a, const Vec3& d, const Vec3& p0,
                                                const Vec3& p1, const Vec3& p2) {
  const Vec3 e1 = p1 - p0;
  const Vec3 e2 = p2 - p0;
  const Vec3 q = d.cross(e2);
  const double det = e1.dot(q);  // = -d . (e1 x e2)
  // |det| / (|d| |e1 x e2|) is the cosine between segment and normal
  if (!(std::abs(det) > 1e-12 * d.norm() * e1.cross(e2).norm())) return std::nullopt;
  const double inv = 1.0 / det;
  const Vec3 s = a - p0;
  const double u = s.dot(q) * inv;
  if (u < -kBaryTolerance || u > 1.0 + kBaryTolerance) return std::nullopt;
  const Vec3 r = s.cross(e1);
  const double v = d.dot(r) * inv;
  if (v < -kBaryTolerance || u + v > 1.0 + kBaryTolerance) return std::nullopt;
  const double t = e2.dot(r) * inv;
  if (t < 0.0 || t > 1.0) return std::nullopt;
  return SegmentCrossing{t, u, v};
}

// Weights (w0, w1, w2) clamped into the triangle and renormalised (they leave it only by
// kBaryTolerance).
Vec3 clamp_bary(const Vec3& w) {
  const Vec3 c = w.cwiseMax(0.0);
  return c / c.sum();
}

// Weights of the point of triangle (a, b, c) closest to p: classify p against the Voronoi
// regions of the vertices, then of the edges, else it projects into the face.
Vec3 closest_on_triangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c) {
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0.0 && d2 <= 0.0) return {1, 0, 0};
  const Vec3 bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0.0 && d4 <= d3) return {0, 1, 0};
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) {
    const double v = d1 / (d1 - d3);
    return {1 - v, v, 0};
  }
  const Vec3 cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0.0 && d5 <= d6) return {0, 0, 1};
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) {
    const double w = d2 / (d2 - d6);
    return {1 - w, 0, w};
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    return {0, 1 - w, w};
  }
  const double denom = 1.0 / (va + vb + vc);
  const double v = vb * denom, w = vc * denom;
  return {1 - v - w, v, w};
}

// A Bullet quantised BVH over an indexed triangle mesh whose arrays (positions in metres,
// column-major 3 x n; int triples) belong to the caller and must outlive it.
struct BulletTriangleTree {
  btTriangleIndexVertexArray mesh;
  std::unique_ptr<btBvhTriangleMeshShape> shape;

  BulletTriangleTree(const Eigen::Matrix3Xd& x, const std::vector<std::array<int, 3>>& tris) {
    btIndexedMesh part;
    part.m_numTriangles = static_cast<int>(tris.size());
    part.m_triangleIndexBase = reinterpret_cast<const unsigned char*>(tris.data());
    part.m_triangleIndexStride = static_cast<int>(sizeof(std::array<int, 3>));
    part.m_numVertices = static_cast<int>(x.cols());
    part.m_vertexBase = reinterpret_cast<const unsigned char*>(x.data());
    part.m_vertexStride = static_cast<int>(3 * sizeof(double));
    part.m_vertexType = PHY_DOUBLE;  // btScalar is double (BT_USE_DOUBLE_PRECISION)
    mesh.addIndexedMesh(part, PHY_INTEGER);
    mesh.setScaling(btVector3(kBulletScale, kBulletScale, kBulletScale));
    // quantised: Bullet refits only the quantised tree (btOptimizedBvh::refit does nothing
    // for the other kind)
    shape = std::make_unique<btBvhTriangleMeshShape>(&mesh, true, true);
  }

  // positions changed in place: new quantisation bounds, then every node box bottom-up; the
  // shape's own local box (broadphase only, unused here) is not recomputed, which would cost
  // six passes over the triangles
  void refit(const Vec3& lo, const Vec3& hi) {
    shape->getOptimizedBvh()->refit(&mesh, to_bt(lo), to_bt(hi));
  }

  template <typename F>
  void segment(const Vec3& a, const Vec3& b, F f) const {
    TriangleVisitor<F> visitor(std::move(f));
    shape->performRaycast(&visitor, to_bt(a), to_bt(b));
  }

  template <typename F>
  void box(const Vec3& lo, const Vec3& hi, F f) const {
    TriangleVisitor<F> visitor(std::move(f));
    shape->processAllTriangles(&visitor, to_bt(lo), to_bt(hi));
  }
};

}  // namespace

// ---------------------------------------------------------------------------------------------
// [SECTION] helpers

Eigen::Vector4d tet_barycentric(const Eigen::Matrix3Xd& x, const std::array<int, 4>& tet,
                                const Eigen::Vector3d& p) {
  const Vec3 x0 = x.col(tet[0]);
  const Vec3 d1 = x.col(tet[1]) - x0, d2 = x.col(tet[2]) - x0, d3 = x.col(tet[3]) - x0;
  const Vec3 r = p - x0;
  // p - x0 = l1 d1 + l2 d2 + l3 d3; each l_k is a ratio of triple products (Cramer)
  const Vec3 c23 = d2.cross(d3);
  const double inv = 1.0 / d1.dot(c23);
  const double l1 = r.dot(c23) * inv;
  const double l2 = d1.dot(r.cross(d3)) * inv;
  const double l3 = d1.dot(d2.cross(r)) * inv;
  return {1.0 - l1 - l2 - l3, l1, l2, l3};
}

double winding_number(const Eigen::Matrix3Xd& vertices,
                      const std::vector<std::array<int, 3>>& triangles, const Eigen::Vector3d& p) {
  // each triangle's solid angle from tan(omega / 2) = a.(b x c) / (|a||b||c| + (a.b)|c| +
  // (a.c)|b| + (b.c)|a|) (Van Oosterom and Strackee), with a, b, c its corners relative to p
  double sum = 0.0;
  for (const auto& f : triangles) {
    const Vec3 a = vertices.col(f[0]) - p, b = vertices.col(f[1]) - p, c = vertices.col(f[2]) - p;
    const double la = a.norm(), lb = b.norm(), lc = c.norm();
    const double num = a.dot(b.cross(c));
    const double den = la * lb * lc + a.dot(b) * lc + a.dot(c) * lb + b.dot(c) * la;
    sum += 2.0 * std::atan2(num, den);
  }
  return sum / (4.0 * std::numbers::pi);
}

// ---------------------------------------------------------------------------------------------
// [SECTION] SurfaceCollider

struct SurfaceCollider::Impl {
  std::vector<std::array<int, 3>> tris;
  Eigen::Matrix3Xd x;      // node positions [m]; Bullet reads them in place
  std::vector<int> nodes;  // the nodes the triangles use, each once (for the bounds)
  std::unique_ptr<BulletTriangleTree> tree;

  Vec3 normal(int t) const {
    const auto& v = tris[t];
    return (x.col(v[1]) - x.col(v[0])).cross(x.col(v[2]) - x.col(v[0])).normalized();
  }

  std::pair<Vec3, Vec3> bounds() const {
    Vec3 lo = Vec3::Constant(std::numeric_limits<double>::infinity());
    Vec3 hi = -lo;
    for (int n : nodes) {
      lo = lo.cwiseMin(x.col(n));
      hi = hi.cwiseMax(x.col(n));
    }
    return {lo, hi};
  }
};

SurfaceCollider::SurfaceCollider(std::vector<std::array<int, 3>> triangles,
                                 const Eigen::Matrix3Xd& x)
    : impl_(std::make_unique<Impl>()) {
  assert(!triangles.empty());
  impl_->tris = std::move(triangles);
  impl_->x = x;
  for (const auto& t : impl_->tris)
    for (int n : t) {
      assert(n >= 0 && n < x.cols());
      impl_->nodes.push_back(n);
    }
  std::sort(impl_->nodes.begin(), impl_->nodes.end());
  impl_->nodes.erase(std::unique(impl_->nodes.begin(), impl_->nodes.end()), impl_->nodes.end());
  // asserted above; Bullet cannot build a tree of nothing, so queries then find nothing
  if (!impl_->tris.empty())
    impl_->tree = std::make_unique<BulletTriangleTree>(impl_->x, impl_->tris);
}

namespace {
std::vector<std::array<int, 3>> triangle_nodes(const std::vector<SurfaceTriangle>& surface) {
  std::vector<std::array<int, 3>> t;
  t.reserve(surface.size());
  for (const auto& s : surface) t.push_back(s.v);
  return t;
}
}  // namespace

SurfaceCollider::SurfaceCollider(const std::vector<SurfaceTriangle>& surface,
                                 const Eigen::Matrix3Xd& x)
    : SurfaceCollider(triangle_nodes(surface), x) {}

SurfaceCollider::~SurfaceCollider() = default;
SurfaceCollider::SurfaceCollider(SurfaceCollider&&) noexcept = default;
SurfaceCollider& SurfaceCollider::operator=(SurfaceCollider&&) noexcept = default;

void SurfaceCollider::update(const Eigen::Matrix3Xd& x) {
  assert(x.cols() == impl_->x.cols());
  impl_->x = x;  // same size: copies into the buffer Bullet points at
  if (!impl_->tree) return;
  const auto [lo, hi] = impl_->bounds();
  impl_->tree->refit(lo, hi);
}

std::optional<SurfaceHit> SurfaceCollider::first_hit(const Eigen::Vector3d& a,
                                                     const Eigen::Vector3d& b) const {
  const Impl& m = *impl_;
  const Vec3 d = b - a;
  if (d.squaredNorm() == 0.0 || !m.tree) return std::nullopt;
  std::optional<SurfaceHit> best;
  m.tree->segment(a, b, [&](int t) {
    const auto& v = m.tris[t];
    const auto c = segment_triangle(a, d, m.x.col(v[0]), m.x.col(v[1]), m.x.col(v[2]));
    if (!c || (best && c->t >= best->fraction)) return;
    SurfaceHit h;
    h.triangle = t;
    h.bary = clamp_bary(Vec3(1.0 - c->u - c->v, c->u, c->v));
    h.point = h.bary[0] * m.x.col(v[0]) + h.bary[1] * m.x.col(v[1]) + h.bary[2] * m.x.col(v[2]);
    h.normal = m.normal(t);
    h.fraction = c->t;
    h.distance = c->t * d.norm();
    best = h;
  });
  return best;
}

std::optional<SurfaceHit> SurfaceCollider::closest(const Eigen::Vector3d& p,
                                                   double max_distance) const {
  const Impl& m = *impl_;
  if (!(max_distance >= 0.0) || !m.tree) return std::nullopt;
  std::optional<SurfaceHit> best;
  double best_d2 = max_distance * max_distance;
  const Vec3 r = Vec3::Constant(max_distance);
  m.tree->box(p - r, p + r, [&](int t) {
    const auto& v = m.tris[t];
    const Vec3 w = closest_on_triangle(p, m.x.col(v[0]), m.x.col(v[1]), m.x.col(v[2]));
    const Vec3 q = w[0] * m.x.col(v[0]) + w[1] * m.x.col(v[1]) + w[2] * m.x.col(v[2]);
    const double d2 = (p - q).squaredNorm();
    if (d2 > best_d2 || (best && d2 == best_d2)) return;
    best_d2 = d2;
    SurfaceHit h;
    h.triangle = t;
    h.bary = w;
    h.point = q;
    h.normal = m.normal(t);
    h.fraction = 0.0;
    h.distance = std::sqrt(d2);
    best = h;
  });
  return best;
}

int SurfaceCollider::size() const { return static_cast<int>(impl_->tris.size()); }

const std::array<int, 3>& SurfaceCollider::triangle(int i) const { return impl_->tris[i]; }

// ---------------------------------------------------------------------------------------------
// [SECTION] ElementLocator
//
// Our own tree rather than Bullet's btDbvt: point location needs only boxes and a stack, and a
// flat array refits in one backward pass without Bullet's per-leaf reinsertion.

namespace {
constexpr int kLeafSize = 4;  // elements per leaf

struct BoxNode {
  Vec3 lo, hi;
  int first = 0;  // leaf: first slot in `order`; inner: index of the right child
  int count = 0;  // leaf: number of elements (> 0); inner: 0 (left child is the next node)
};
}  // namespace

struct ElementLocator::Impl {
  std::vector<std::array<int, 4>> tets;
  Eigen::Matrix3Xd x;          // node positions [m]
  std::vector<int> order;      // element indices, grouped by leaf
  std::vector<BoxNode> nodes;  // pre-order: a parent comes before its children
  double max_extent = 0.0;     // largest side of an element box [m], for the tolerance

  // builds the subtree over order[begin, end): split at the median centroid of the longest
  // axis of the centroids' box
  int build(int begin, int end, const Eigen::Matrix3Xd& centroids) {
    const int id = static_cast<int>(nodes.size());
    nodes.emplace_back();
    if (end - begin <= kLeafSize) {
      nodes[id].first = begin;
      nodes[id].count = end - begin;
      return id;
    }
    Vec3 lo = Vec3::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
    for (int i = begin; i < end; ++i) {
      lo = lo.cwiseMin(centroids.col(order[i]));
      hi = hi.cwiseMax(centroids.col(order[i]));
    }
    int axis = 0;
    (hi - lo).maxCoeff(&axis);
    const int mid = begin + (end - begin) / 2;
    std::nth_element(order.begin() + begin, order.begin() + mid, order.begin() + end,
                     [&](int a, int b) { return centroids(axis, a) < centroids(axis, b); });
    build(begin, mid, centroids);
    nodes[id].first = build(mid, end, centroids);
    return id;
  }

  void refit() {
    max_extent = 0.0;
    for (int i = static_cast<int>(nodes.size()) - 1; i >= 0; --i) {
      BoxNode& n = nodes[i];
      if (n.count > 0) {
        n.lo = Vec3::Constant(std::numeric_limits<double>::infinity());
        n.hi = -n.lo;
        for (int k = n.first; k < n.first + n.count; ++k) {
          const auto& t = tets[order[k]];
          Vec3 lo = x.col(t[0]), hi = lo;
          for (int j = 1; j < 4; ++j) {
            lo = lo.cwiseMin(x.col(t[j]));
            hi = hi.cwiseMax(x.col(t[j]));
          }
          max_extent = std::max(max_extent, (hi - lo).maxCoeff());
          n.lo = n.lo.cwiseMin(lo);
          n.hi = n.hi.cwiseMax(hi);
        }
      } else {
        const BoxNode& l = nodes[i + 1];
        const BoxNode& r = nodes[n.first];
        n.lo = l.lo.cwiseMin(r.lo);
        n.hi = l.hi.cwiseMax(r.hi);
      }
    }
  }

  // depth-first walk: descend(node) says whether to open a node, leaf(element) is called for
  // the elements of the opened leaves and returns true to stop the walk
  template <typename Descend, typename Leaf>
  void walk(Descend descend, Leaf leaf) const {
    if (nodes.empty()) return;  // no elements
    std::array<int, 64> stack;  // depth <= log2(n / kLeafSize) + 1, far below 64
    int top = 0;
    stack[top++] = 0;
    while (top > 0) {
      const BoxNode& n = nodes[stack[--top]];
      if (!descend(n)) continue;
      if (n.count > 0) {
        for (int k = n.first; k < n.first + n.count; ++k)
          if (leaf(order[k])) return;
      } else {
        assert(top + 2 <= static_cast<int>(stack.size()));
        stack[top++] = n.first;                                  // right
        stack[top++] = static_cast<int>(&n - nodes.data()) + 1;  // left, opened first
      }
    }
  }
};

ElementLocator::ElementLocator(const std::vector<std::array<int, 4>>& tets,
                               const Eigen::Matrix3Xd& x)
    : impl_(std::make_unique<Impl>()) {
  assert(!tets.empty());
  Impl& m = *impl_;
  m.tets = tets;
  m.x = x;
  Eigen::Matrix3Xd centroids(3, tets.size());
  for (size_t e = 0; e < tets.size(); ++e) {
    Vec3 c = Vec3::Zero();
    for (int n : tets[e]) {
      assert(n >= 0 && n < x.cols());
      c += x.col(n);
    }
    centroids.col(e) = 0.25 * c;
  }
  m.order.resize(tets.size());
  std::iota(m.order.begin(), m.order.end(), 0);
  if (tets.empty()) return;  // asserted above; queries then find nothing
  m.nodes.reserve(2 * tets.size() / kLeafSize + 2);
  m.build(0, static_cast<int>(tets.size()), centroids);
  m.refit();
}

ElementLocator::~ElementLocator() = default;
ElementLocator::ElementLocator(ElementLocator&&) noexcept = default;
ElementLocator& ElementLocator::operator=(ElementLocator&&) noexcept = default;

void ElementLocator::update(const Eigen::Matrix3Xd& x) {
  assert(x.cols() == impl_->x.cols());
  impl_->x = x;
  impl_->refit();
}

std::optional<ElementHit> ElementLocator::locate(const Eigen::Vector3d& p, double tolerance) const {
  const Impl& m = *impl_;
  // a weight of -tolerance puts p at most tolerance x (element height) outside the element
  const double margin = 2.0 * std::max(tolerance, 0.0) * m.max_extent;
  std::optional<ElementHit> best;
  double best_min = -tolerance;
  m.walk(
      [&](const BoxNode& n) {
        return (p.array() >= n.lo.array() - margin).all() &&
               (p.array() <= n.hi.array() + margin).all();
      },
      [&](int e) {
        const Eigen::Vector4d w = tet_barycentric(m.x, m.tets[e], p);
        if (!w.allFinite()) return false;  // a collapsed element holds no point
        const double lowest = w.minCoeff();
        if (lowest < best_min) return false;
        best_min = lowest;
        best = ElementHit{e, w, 0.0};
        return lowest >= 0.0;  // inside: no other element can be better in a valid mesh
      });
  return best;
}

std::optional<ElementHit> ElementLocator::nearest(const Eigen::Vector3d& p,
                                                  double max_distance) const {
  const Impl& m = *impl_;
  if (!(max_distance >= 0.0)) return std::nullopt;
  // inside the mesh the (cheaper) point location answers; the distance search below would
  // open every node within max_distance before it met the containing element
  if (auto in = locate(p, 0.0)) return in;
  std::optional<ElementHit> best;
  double best_d2 = max_distance * max_distance;
  // the four faces of a positive tetrahedron, each opposite node `k`
  static constexpr int kFace[4][3] = {{1, 2, 3}, {0, 2, 3}, {0, 1, 3}, {0, 1, 2}};
  m.walk(
      [&](const BoxNode& n) {
        const Vec3 gap = (n.lo - p).cwiseMax(p - n.hi).cwiseMax(0.0);
        return gap.squaredNorm() <= best_d2;
      },
      [&](int e) {
        const auto& t = m.tets[e];
        const Eigen::Vector4d w = tet_barycentric(m.x, t, p);
        if (!w.allFinite()) return false;
        if (w.minCoeff() >= 0.0) {
          best_d2 = 0.0;
          best = ElementHit{e, w, 0.0};
          return true;
        }
        // outside: the closest point lies on a face that p sees, i.e. one whose opposite
        // node has a negative weight
        for (int k = 0; k < 4; ++k) {
          if (w[k] >= 0.0) continue;
          const auto& f = kFace[k];
          const Vec3 a = m.x.col(t[f[0]]), b = m.x.col(t[f[1]]), c = m.x.col(t[f[2]]);
          const Vec3 fw = closest_on_triangle(p, a, b, c);
          const double d2 = (p - (fw[0] * a + fw[1] * b + fw[2] * c)).squaredNorm();
          if (d2 > best_d2 || (best && d2 == best_d2)) continue;
          best_d2 = d2;
          Eigen::Vector4d ew = Eigen::Vector4d::Zero();
          for (int j = 0; j < 3; ++j) ew[f[j]] = fw[j];
          best = ElementHit{e, ew, std::sqrt(d2)};
        }
        return false;
      });
  return best;
}

int ElementLocator::size() const { return static_cast<int>(impl_->tets.size()); }

// ---------------------------------------------------------------------------------------------
// [SECTION] ObstacleSet

namespace {

struct Obstacle {
  std::string name;
  Eigen::Matrix3Xd x;  // vertices [m]
  std::vector<std::array<int, 3>> tris;
  Vec3 lo, hi;  // bounding box [m]
  std::unique_ptr<BulletTriangleTree> tree;

  Vec3 normal(int t) const {
    const auto& v = tris[t];
    return (x.col(v[1]) - x.col(v[0])).cross(x.col(v[2]) - x.col(v[0])).normalized();
  }
};

[[noreturn]] void bad_mesh(const std::string& name, const std::string& what) {
  throw std::invalid_argument("obstacle '" + name + "': " + what);
}

// the checks add() promises, in the order a user would fix them
void check_obstacle(const std::string& name, const Eigen::Matrix3Xd& v,
                    const std::vector<std::array<int, 3>>& tris) {
  if (v.cols() == 0) bad_mesh(name, "no vertices");
  if (tris.empty()) bad_mesh(name, "no triangles");
  for (int i = 0; i < v.cols(); ++i)
    if (!v.col(i).allFinite()) bad_mesh(name, "vertex " + std::to_string(i) + " is not finite");
  const double diag = (v.rowwise().maxCoeff() - v.rowwise().minCoeff()).norm();
  // directed edge -> number of triangles using it; a closed, consistently oriented surface
  // uses each directed edge once and its reverse once
  std::map<std::pair<int, int>, int> edges;
  double volume6 = 0.0;
  for (size_t t = 0; t < tris.size(); ++t) {
    const auto& f = tris[t];
    for (int n : f)
      if (n < 0 || n >= v.cols()) {
        std::ostringstream s;
        s << "triangle " << t << ": vertex index " << n << " out of range [0, " << v.cols() << ")";
        bad_mesh(name, s.str());
      }
    const Vec3 a = v.col(f[0]), b = v.col(f[1]), c = v.col(f[2]);
    const double area2 = (b - a).cross(c - a).norm();
    if (!(area2 > 1e-12 * diag * diag)) {
      std::ostringstream s;
      s << "triangle " << t << " (" << f[0] << ", " << f[1] << ", " << f[2]
        << ") is degenerate (area " << 0.5 * area2 << " m^2)";
      bad_mesh(name, s.str());
    }
    volume6 += a.dot(b.cross(c));  // divergence theorem: 6 V = sum a . (b x c)
    for (int k = 0; k < 3; ++k) ++edges[{f[k], f[(k + 1) % 3]}];
  }
  for (const auto& [e, n] : edges) {
    const auto back = edges.find({e.second, e.first});
    const int opposite = back == edges.end() ? 0 : back->second;
    if (n != 1 || opposite != 1) {
      std::ostringstream s;
      s << "not a closed, consistently oriented surface: edge (" << e.first << ", " << e.second
        << ") is used " << n << " time(s) in this direction and " << opposite
        << " time(s) reversed (want 1 and 1)";
      bad_mesh(name, s.str());
    }
  }
  if (!(volume6 > 0.0)) {
    std::ostringstream s;
    s << "inside-out: enclosed volume " << volume6 / 6.0
      << " m^3 <= 0 (triangles must be counter-clockwise seen from outside)";
    bad_mesh(name, s.str());
  }
}

// Parity of the crossings of a ray from p: odd inside. A ray through an edge or vertex, or
// grazing a face, can miscount, so such a ray is discarded and the next direction tried; when
// all are ambiguous (p on the surface, or an unlucky mesh) the winding number decides.
bool inside_obstacle(const Obstacle& o, const Vec3& p) {
  if ((p.array() < o.lo.array()).any() || (p.array() > o.hi.array()).any()) return false;
  // directions of no special alignment with axis-aligned or symmetric meshes
  static const std::array<Vec3, 3> kDirs = {Vec3(0.5377, 0.3112, 0.7837).normalized(),
                                            Vec3(-0.6211, 0.7113, -0.3290).normalized(),
                                            Vec3(0.2447, -0.8836, 0.3991).normalized()};
  const double length = 2.0 * (o.hi - o.lo).norm();  // from inside the box to beyond it
  constexpr double kEdgeGuard = 1e-7;  // weights this close to an edge make the ray ambiguous
  for (const Vec3& dir : kDirs) {
    const Vec3 d = length * dir;
    int crossings = 0;
    bool ambiguous = false;
    o.tree->segment(p, p + d, [&](int t) {
      if (ambiguous) return;
      const auto& f = o.tris[t];
      const Vec3 a = o.x.col(f[0]), b = o.x.col(f[1]), c = o.x.col(f[2]);
      const Vec3 n = (b - a).cross(c - a);
      const double cosine = n.dot(dir) / n.norm();
      // a ray in the plane of a face misses it (segment_triangle rejects parallel
      // segments) but crosses its edges, where the neighbours' hits trip the edge guard
      const auto hit = segment_triangle(p, d, a, b, c);
      if (!hit) return;
      const double w0 = 1.0 - hit->u - hit->v;
      if (std::min({hit->u, hit->v, w0}) < kEdgeGuard || std::abs(cosine) < 1e-6 ||
          hit->t < 1e-12) {
        ambiguous = true;
        return;
      }
      ++crossings;
    });
    if (!ambiguous) return crossings % 2 == 1;
  }
  return winding_number(o.x, o.tris, p) > 0.5;
}

}  // namespace

struct ObstacleSet::Impl {
  std::vector<std::unique_ptr<Obstacle>> obstacles;  // stable addresses: Bullet points in
};

ObstacleSet::ObstacleSet() : impl_(std::make_unique<Impl>()) {}
ObstacleSet::~ObstacleSet() = default;
ObstacleSet::ObstacleSet(ObstacleSet&&) noexcept = default;
ObstacleSet& ObstacleSet::operator=(ObstacleSet&&) noexcept = default;

int ObstacleSet::add(std::string name, const Eigen::Matrix3Xd& vertices,
                     const std::vector<std::array<int, 3>>& triangles) {
  check_obstacle(name, vertices, triangles);
  auto o = std::make_unique<Obstacle>();
  o->name = std::move(name);
  o->x = vertices;
  o->tris = triangles;
  o->lo = vertices.rowwise().minCoeff();
  o->hi = vertices.rowwise().maxCoeff();
  o->tree = std::make_unique<BulletTriangleTree>(o->x, o->tris);
  impl_->obstacles.push_back(std::move(o));
  return static_cast<int>(impl_->obstacles.size()) - 1;
}

int ObstacleSet::size() const { return static_cast<int>(impl_->obstacles.size()); }

const std::string& ObstacleSet::name(int i) const { return impl_->obstacles[i]->name; }

std::optional<ObstacleHit> ObstacleSet::first_hit(const Eigen::Vector3d& a,
                                                  const Eigen::Vector3d& b) const {
  const Vec3 d = b - a;
  if (d.squaredNorm() == 0.0) return std::nullopt;
  const Vec3 slo = a.cwiseMin(b), shi = a.cwiseMax(b);
  std::optional<ObstacleHit> best;
  for (int i = 0; i < size(); ++i) {
    const Obstacle& o = *impl_->obstacles[i];
    if ((shi.array() < o.lo.array()).any() || (slo.array() > o.hi.array()).any()) continue;
    o.tree->segment(a, b, [&](int t) {
      const auto& f = o.tris[t];
      const auto c = segment_triangle(a, d, o.x.col(f[0]), o.x.col(f[1]), o.x.col(f[2]));
      if (!c || (best && c->t >= best->fraction)) return;
      const Vec3 w = clamp_bary(Vec3(1.0 - c->u - c->v, c->u, c->v));
      ObstacleHit h;
      h.obstacle = i;
      h.triangle = t;
      h.point = w[0] * o.x.col(f[0]) + w[1] * o.x.col(f[1]) + w[2] * o.x.col(f[2]);
      h.normal = o.normal(t);
      h.fraction = c->t;
      h.depth = 0.0;
      best = h;
    });
  }
  return best;
}

bool ObstacleSet::inside(const Eigen::Vector3d& p, int* which) const {
  for (int i = 0; i < size(); ++i)
    if (inside_obstacle(*impl_->obstacles[i], p)) {
      if (which) *which = i;
      return true;
    }
  if (which) *which = -1;
  return false;
}

std::optional<ObstacleHit> ObstacleSet::closest(const Eigen::Vector3d& p,
                                                double max_distance) const {
  if (!(max_distance >= 0.0)) return std::nullopt;
  std::optional<ObstacleHit> best;
  const Vec3 r = Vec3::Constant(max_distance);
  for (int i = 0; i < size(); ++i) {
    const Obstacle& o = *impl_->obstacles[i];
    const Vec3 gap = (o.lo - p).cwiseMax(p - o.hi).cwiseMax(0.0);
    if (gap.squaredNorm() > max_distance * max_distance) continue;
    int tri = -1;
    Vec3 q = Vec3::Zero();
    double best_d2 = max_distance * max_distance;
    o.tree->box(p - r, p + r, [&](int t) {
      const auto& f = o.tris[t];
      const Vec3 w = closest_on_triangle(p, o.x.col(f[0]), o.x.col(f[1]), o.x.col(f[2]));
      const Vec3 c = w[0] * o.x.col(f[0]) + w[1] * o.x.col(f[1]) + w[2] * o.x.col(f[2]);
      const double d2 = (p - c).squaredNorm();
      if (d2 > best_d2 || (tri >= 0 && d2 == best_d2)) return;
      best_d2 = d2;
      tri = t;
      q = c;
    });
    if (tri < 0) continue;
    const double dist = std::sqrt(best_d2);
    const bool in = inside_obstacle(o, p);
    const double depth = in ? dist : -dist;
    if (best && depth <= best->depth) continue;
    ObstacleHit h;
    h.obstacle = i;
    h.triangle = tri;
    h.point = q;
    // off the surface the direction between p and its closest point is the outward normal of
    // the distance field (the face normal on a face, a blend at edges and vertices); on the
    // surface only the face normal is defined
    const double scale = (o.hi - o.lo).norm();
    h.normal = dist > 1e-12 * scale ? Vec3((in ? q - p : p - q) / dist) : o.normal(tri);
    h.fraction = 0.0;
    h.depth = depth;
    best = h;
  }
  return best;
}

}  // namespace acus::sim
