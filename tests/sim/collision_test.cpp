#include "sim/collision.h"

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <stdexcept>
#include <string>

#include "sim/box_phantom.h"
#include "sim/probe.h"
#include "sim/tet_mesh.h"

namespace acus::sim {
namespace {

using Vec3 = Eigen::Vector3d;

// a small uniform phantom: x in [-0.015, 0.015], y in [-0.015, 0.015], z in [-0.02, 0] (5 mm
// cells, 864 tetrahedra), so brute-force references stay fast
constexpr double kSx = 0.03, kSy = 0.03, kSz = 0.02;

TetMesh small_box() {
  BoxPhantomParams p;
  p.size = {kSx, kSy, kSz};
  p.layer_thickness = {kSz};
  p.element_size = p.refined_size = p.depth_size = 0.005;
  p.refine_radius = 0.0;
  return make_box_phantom(p);
}

Vec3 box_lo() { return {-kSx / 2, -kSy / 2, -kSz}; }
Vec3 box_hi() { return {kSx / 2, kSy / 2, 0.0}; }

// point of a surface hit from its triangle's nodes and weights
Vec3 from_bary(const Eigen::Matrix3Xd& x, const std::array<int, 3>& t, const Vec3& w) {
  return w[0] * x.col(t[0]) + w[1] * x.col(t[1]) + w[2] * x.col(t[2]);
}

Vec3 from_bary(const Eigen::Matrix3Xd& x, const std::array<int, 4>& t, const Eigen::Vector4d& w) {
  Vec3 p = Vec3::Zero();
  for (int k = 0; k < 4; ++k) p += w[k] * x.col(t[k]);
  return p;
}

// the reference point location: every element, LU barycentrics (sim/probe.h), the element whose
// smallest weight is largest
struct BruteLocate {
  int element = -1;
  double lowest = -std::numeric_limits<double>::infinity();
  Eigen::Vector4d w = Eigen::Vector4d::Zero();
};
BruteLocate brute_locate(const TetMesh& m, const Eigen::Matrix3Xd& x, const Vec3& p) {
  BruteLocate b;
  for (int e = 0; e < static_cast<int>(m.tets.size()); ++e) {
    const auto& t = m.tets[e];
    const Eigen::Vector4d w = barycentric(p, x.col(t[0]), x.col(t[1]), x.col(t[2]), x.col(t[3]));
    if (w.minCoeff() > b.lowest) b = {e, w.minCoeff(), w};
  }
  return b;
}

// ---------------------------------------------------------------------------------------------
// barycentrics

TEST(CollisionBarycentric, AgreesWithLuAndReproducesThePoint) {
  const TetMesh m = small_box();
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-0.2, 1.2);
  for (int i = 0; i < 200; ++i) {
    const auto& t = m.tets[(i * 37) % m.tets.size()];
    const Vec3 p = m.nodes.col(t[0]) + u(rng) * (m.nodes.col(t[1]) - m.nodes.col(t[0])) +
                   u(rng) * (m.nodes.col(t[2]) - m.nodes.col(t[0])) +
                   u(rng) * (m.nodes.col(t[3]) - m.nodes.col(t[0]));
    const Eigen::Vector4d w = tet_barycentric(m.nodes, t, p);
    const Eigen::Vector4d ref =
        barycentric(p, m.nodes.col(t[0]), m.nodes.col(t[1]), m.nodes.col(t[2]), m.nodes.col(t[3]));
    EXPECT_NEAR((w - ref).cwiseAbs().maxCoeff(), 0.0, 1e-12);
    EXPECT_NEAR(w.sum(), 1.0, 1e-14);
    EXPECT_NEAR((from_bary(m.nodes, t, w) - p).norm(), 0.0, 1e-16);
  }
  // the nodes themselves
  const auto& t = m.tets[0];
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector4d w = tet_barycentric(m.nodes, t, m.nodes.col(t[k]));
    EXPECT_NEAR((w - Eigen::Vector4d::Unit(k)).norm(), 0.0, 1e-14);
  }
}

// ---------------------------------------------------------------------------------------------
// SurfaceCollider

class CollisionSurface : public ::testing::Test {
 protected:
  TetMesh mesh = small_box();
  std::vector<SurfaceTriangle> surface = boundary_surface(mesh);
  SurfaceCollider collider{surface, mesh.nodes};

  // the hit's point from its triangle's nodes in positions x
  void expect_consistent(const SurfaceHit& h, const Eigen::Matrix3Xd& x) {
    ASSERT_GE(h.triangle, 0);
    ASSERT_LT(h.triangle, collider.size());
    const auto& t = collider.triangle(h.triangle);
    EXPECT_NEAR(h.bary.sum(), 1.0, 1e-14);
    EXPECT_GE(h.bary.minCoeff(), 0.0);
    EXPECT_NEAR((from_bary(x, t, h.bary) - h.point).norm(), 0.0, 1e-15);
    EXPECT_NEAR(h.normal.norm(), 1.0, 1e-14);
  }
};

TEST_F(CollisionSurface, VerticalSegmentHitsTheEntrySurface) {
  ASSERT_EQ(collider.size(), static_cast<int>(surface.size()));
  const Vec3 a(0.0031, -0.0047, 0.010), b(0.0031, -0.0047, -0.005);
  const auto h = collider.first_hit(a, b);
  ASSERT_TRUE(h);
  expect_consistent(*h, mesh.nodes);
  EXPECT_NEAR((h->point - Vec3(0.0031, -0.0047, 0.0)).norm(), 0.0, 1e-15);
  EXPECT_NEAR((h->normal - Vec3::UnitZ()).norm(), 0.0, 1e-14);
  EXPECT_NEAR(h->fraction, 0.010 / 0.015, 1e-14);
  EXPECT_NEAR(h->distance, 0.010, 1e-15);
}

TEST_F(CollisionSurface, ObliqueSegmentHitsAtTheMidpoint) {
  // crosses z = 0 halfway, at the mean of a and b
  const Vec3 a(0.001, 0.002, 0.01), b(0.0032, -0.0011, -0.01);
  const auto h = collider.first_hit(a, b);
  ASSERT_TRUE(h);
  expect_consistent(*h, mesh.nodes);
  EXPECT_NEAR(h->fraction, 0.5, 1e-14);
  EXPECT_NEAR((h->point - 0.5 * (a + b)).norm(), 0.0, 1e-15);
}

TEST_F(CollisionSurface, FirstOfTwoCrossingsAndLeavingThroughASide) {
  // from inside out through x = +sx/2 (outward normal +x)
  const Vec3 a(0.0, 0.0013, -0.0071), b(0.03, 0.0013, -0.0071);
  auto h = collider.first_hit(a, b);
  ASSERT_TRUE(h);
  expect_consistent(*h, mesh.nodes);
  EXPECT_NEAR(h->fraction, (kSx / 2) / 0.03, 1e-14);
  EXPECT_NEAR((h->point - Vec3(kSx / 2, 0.0013, -0.0071)).norm(), 0.0, 1e-15);
  EXPECT_NEAR((h->normal - Vec3::UnitX()).norm(), 0.0, 1e-14);
  // straight through along y: enters at y = -sy/2 (normal -y), the first of two crossings
  h = collider.first_hit(Vec3(0.0021, -0.03, -0.0093), Vec3(0.0021, 0.03, -0.0093));
  ASSERT_TRUE(h);
  EXPECT_NEAR(h->fraction, (0.03 - kSy / 2) / 0.06, 1e-14);
  EXPECT_NEAR((h->normal + Vec3::UnitY()).norm(), 0.0, 1e-14);
  // and backwards: the other face first
  h = collider.first_hit(Vec3(0.0021, 0.03, -0.0093), Vec3(0.0021, -0.03, -0.0093));
  ASSERT_TRUE(h);
  EXPECT_NEAR((h->normal - Vec3::UnitY()).norm(), 0.0, 1e-14);
}

TEST_F(CollisionSurface, SegmentsThatCrossNothing) {
  EXPECT_FALSE(collider.first_hit(Vec3(0, 0, 0.01), Vec3(0.002, 0.001, 0.001)));    // above
  EXPECT_FALSE(collider.first_hit(Vec3(0, 0, -0.01), Vec3(0.002, 0.001, -0.005)));  // inside
  EXPECT_FALSE(collider.first_hit(Vec3(0, 0, 0.01), Vec3(0, 0, 0.01)));             // zero length
  EXPECT_FALSE(collider.first_hit(Vec3(0.02, 0, 0.01), Vec3(0.02, 0, -0.03)));      // beside
}

TEST_F(CollisionSurface, ThroughANodeAndAnEdgeIsNotLost) {
  // grid nodes and cell edges of the top face lie on multiples of 5 mm
  for (const Vec3& xy : {Vec3(0.005, 0.005, 0), Vec3(0.005, 0.0021, 0), Vec3(0, 0, 0)}) {
    const auto h = collider.first_hit(xy + Vec3(0, 0, 0.01), xy - Vec3(0, 0, 0.01));
    ASSERT_TRUE(h) << xy.transpose();
    expect_consistent(*h, mesh.nodes);
    EXPECT_NEAR((h->point - xy).norm(), 0.0, 1e-15);
    EXPECT_NEAR(h->fraction, 0.5, 1e-14);
  }
}

TEST_F(CollisionSurface, ClosestPointAboveAndInside) {
  auto h = collider.closest(Vec3(0.003, 0.004, 0.002), 0.005);
  ASSERT_TRUE(h);
  expect_consistent(*h, mesh.nodes);
  EXPECT_NEAR((h->point - Vec3(0.003, 0.004, 0.0)).norm(), 0.0, 1e-15);
  EXPECT_NEAR(h->distance, 0.002, 1e-15);
  EXPECT_NEAR((h->normal - Vec3::UnitZ()).norm(), 0.0, 1e-14);
  EXPECT_FALSE(collider.closest(Vec3(0.003, 0.004, 0.002), 0.0015));
  // inside, 1 mm above the base: the base (normal -z) is nearest
  h = collider.closest(Vec3(0.0012, -0.0007, -0.019), 0.005);
  ASSERT_TRUE(h);
  EXPECT_NEAR((h->point - Vec3(0.0012, -0.0007, -kSz)).norm(), 0.0, 1e-15);
  EXPECT_NEAR((h->normal + Vec3::UnitZ()).norm(), 0.0, 1e-14);
  // outside beyond a corner: the corner itself, at the closed-form distance
  const Vec3 p = box_hi() + Vec3(0.001, 0.002, 0.002);
  h = collider.closest(p, 0.01);
  ASSERT_TRUE(h);
  EXPECT_NEAR((h->point - box_hi()).norm(), 0.0, 1e-15);
  EXPECT_NEAR(h->distance, 0.003, 1e-15);
}

TEST_F(CollisionSurface, RefitFollowsATranslationExactly) {
  // far beyond the first bounds, so the tree's quantisation range has to follow
  const Vec3 shift(0.37, -1.9, 3.2);
  const Eigen::Matrix3Xd moved = mesh.nodes.colwise() + shift;
  const Vec3 a(0.001, 0.002, 0.01), b(0.0032, -0.0011, -0.01);
  const auto before = collider.first_hit(a, b);
  const auto before_c = collider.closest(Vec3(0.0012, -0.0007, -0.019), 0.005);
  ASSERT_TRUE(before && before_c);
  collider.update(moved);
  EXPECT_FALSE(collider.first_hit(a, b));  // nothing left at the old place
  const auto after = collider.first_hit(a + shift, b + shift);
  ASSERT_TRUE(after);
  expect_consistent(*after, moved);
  EXPECT_EQ(after->triangle, before->triangle);
  EXPECT_NEAR(after->fraction, before->fraction, 1e-12);
  EXPECT_NEAR((after->point - (before->point + shift)).norm(), 0.0, 1e-12);
  EXPECT_NEAR((after->normal - before->normal).norm(), 0.0, 1e-12);
  const auto after_c = collider.closest(Vec3(0.0012, -0.0007, -0.019) + shift, 0.005);
  ASSERT_TRUE(after_c);
  EXPECT_NEAR((after_c->point - (before_c->point + shift)).norm(), 0.0, 1e-12);
  // and back
  collider.update(mesh.nodes);
  const auto back = collider.first_hit(a, b);
  ASSERT_TRUE(back);
  EXPECT_EQ(back->triangle, before->triangle);
}

TEST_F(CollisionSurface, RefitFollowsAStretch) {
  // x' = diag(1.2, 0.9, 1.5) x: the top stays at z = 0, the side x = sx/2 goes to 1.2 sx/2
  const Eigen::Matrix3Xd moved = Eigen::Vector3d(1.2, 0.9, 1.5).asDiagonal() * mesh.nodes;
  collider.update(moved);
  auto h = collider.first_hit(Vec3(0.0, 0.0013, -0.0071), Vec3(0.03, 0.0013, -0.0071));
  ASSERT_TRUE(h);
  expect_consistent(*h, moved);
  EXPECT_NEAR(h->point.x(), 1.2 * kSx / 2, 1e-15);
  h = collider.first_hit(Vec3(0.001, 0.001, -0.02), Vec3(0.001, 0.001, -0.04));
  ASSERT_TRUE(h);  // the base moved from -0.02 to -0.03
  EXPECT_NEAR(h->point.z(), -1.5 * kSz, 1e-15);
  EXPECT_NEAR((h->normal + Vec3::UnitZ()).norm(), 0.0, 1e-14);
}

// ---------------------------------------------------------------------------------------------
// ElementLocator

void expect_locate_matches_brute_force(const TetMesh& m, const Eigen::Matrix3Xd& x,
                                       const ElementLocator& loc, const Vec3& lo, const Vec3& hi,
                                       unsigned seed, int count) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int found = 0;
  for (int i = 0; i < count; ++i) {
    const Vec3 p = lo + Vec3(u(rng), u(rng), u(rng)).cwiseProduct(hi - lo);
    const BruteLocate ref = brute_locate(m, x, p);
    const auto hit = loc.locate(p);
    ASSERT_EQ(hit.has_value(), ref.lowest >= -1e-9) << i << ": " << p.transpose();
    if (!hit) continue;
    ++found;
    EXPECT_EQ(hit->element, ref.element) << i;
    EXPECT_NEAR((hit->bary - ref.w).cwiseAbs().maxCoeff(), 0.0, 1e-11);
    EXPECT_NEAR(hit->bary.sum(), 1.0, 1e-14);
    EXPECT_NEAR((from_bary(x, m.tets[hit->element], hit->bary) - p).norm(), 0.0, 1e-15);
  }
  // the sample box is larger than the mesh: both answers occur
  EXPECT_GT(found, count / 4);
  EXPECT_LT(found, count);
}

TEST(CollisionLocator, AgreesWithBruteForceAtRest) {
  const TetMesh m = small_box();
  const ElementLocator loc(m.tets, m.nodes);
  ASSERT_EQ(loc.size(), static_cast<int>(m.tets.size()));
  const Vec3 margin = Vec3::Constant(0.003);
  expect_locate_matches_brute_force(m, m.nodes, loc, box_lo() - margin, box_hi() + margin, 11,
                                    1500);
}

TEST(CollisionLocator, AgreesWithBruteForceAfterRefit) {
  const TetMesh m = small_box();
  ElementLocator loc(m.tets, m.nodes);
  // a rotation, a translation and a smooth bend (an indentation-like dip of the top)
  const Eigen::Matrix3d r = Eigen::AngleAxisd(0.4, Vec3(1, 2, 3).normalized()).toRotationMatrix();
  Eigen::Matrix3Xd x(3, m.nodes.cols());
  for (int i = 0; i < m.nodes.cols(); ++i) {
    Vec3 p = m.nodes.col(i);
    p.z() -= 0.002 * std::exp(-(p.x() * p.x() + p.y() * p.y()) / (2 * 0.005 * 0.005)) *
             (1.0 + p.z() / kSz);
    x.col(i) = r * p + Vec3(0.01, -0.02, 0.005);
  }
  loc.update(x);
  const Vec3 lo = x.rowwise().minCoeff(), hi = x.rowwise().maxCoeff();
  expect_locate_matches_brute_force(m, x, loc, lo, hi, 12, 1500);
}

TEST(CollisionLocator, OutsideAndOnTheBoundary) {
  const TetMesh m = small_box();
  const ElementLocator loc(m.tets, m.nodes);
  EXPECT_FALSE(loc.locate(Vec3(1.0, 0.0, 0.0)));
  EXPECT_FALSE(loc.locate(Vec3(0.0021, 0.0013, 1e-6)));        // just above the entry surface
  EXPECT_FALSE(loc.locate(Vec3(kSx / 2 + 1e-6, 0.0, -0.01)));  // just beside a side
  const auto top = loc.locate(Vec3(0.0021, 0.0013, 0.0));      // on it
  ASSERT_TRUE(top);
  EXPECT_GE(top->bary.minCoeff(), -1e-9);
  const auto corner = loc.locate(box_lo());
  ASSERT_TRUE(corner);
  EXPECT_NEAR((from_bary(m.nodes, m.tets[corner->element], corner->bary) - box_lo()).norm(), 0.0,
              1e-15);
}

TEST(CollisionLocator, NearestIsTheClosedFormBoxDistance) {
  const TetMesh m = small_box();
  const ElementLocator loc(m.tets, m.nodes);
  std::mt19937 rng(13);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const Vec3 margin = Vec3::Constant(0.004);
  const Vec3 lo = box_lo() - margin, hi = box_hi() + margin;
  for (int i = 0; i < 500; ++i) {
    const Vec3 p = lo + Vec3(u(rng), u(rng), u(rng)).cwiseProduct(hi - lo);
    // distance from p to the (convex) box, and the point of the box nearest to it
    const Vec3 q = p.cwiseMax(box_lo()).cwiseMin(box_hi());
    const double dist = (p - q).norm();
    const auto h = loc.nearest(p, 0.005);
    if (dist > 0.005) {
      EXPECT_FALSE(h) << i;
      continue;
    }
    ASSERT_TRUE(h) << i;
    EXPECT_NEAR(h->distance, dist, 1e-15) << i;
    EXPECT_GE(h->bary.minCoeff(), 0.0);
    EXPECT_NEAR(h->bary.sum(), 1.0, 1e-14);
    EXPECT_NEAR((from_bary(m.nodes, m.tets[h->element], h->bary) - q).norm(), 0.0, 1e-15) << i;
    if (dist == 0.0) {
      const auto in = loc.locate(p);
      ASSERT_TRUE(in);
      EXPECT_EQ(in->element, h->element);
    }
  }
  EXPECT_FALSE(loc.nearest(Vec3(0.0, 0.0, 0.01), 0.005));
}

// ---------------------------------------------------------------------------------------------
// ObstacleSet

struct TriMesh {
  Eigen::Matrix3Xd v;
  std::vector<std::array<int, 3>> t;
};

// axis-aligned cube of half-width h around c, two outward triangles per face
TriMesh cube(const Vec3& c, double h) {
  TriMesh m;
  m.v.resize(3, 8);
  for (int i = 0; i < 8; ++i)
    m.v.col(i) = c + h * Vec3(i & 1 ? 1 : -1, i & 2 ? 1 : -1, i & 4 ? 1 : -1);
  // each face as a quad (a, b, c, d), counter-clockwise seen from outside
  const int quads[6][4] = {{0, 4, 6, 2}, {1, 3, 7, 5}, {0, 1, 5, 4},
                           {2, 6, 7, 3}, {0, 2, 3, 1}, {4, 5, 7, 6}};
  for (const auto& q : quads) {
    m.t.push_back({q[0], q[1], q[2]});
    m.t.push_back({q[0], q[2], q[3]});
  }
  return m;
}

// icosahedron subdivided `levels` times, vertices on the sphere of radius r around c
TriMesh icosphere(const Vec3& c, double r, int levels) {
  const double g = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<Vec3> v = {{-1, g, 0},  {1, g, 0},  {-1, -g, 0}, {1, -g, 0}, {0, -1, g},  {0, 1, g},
                         {0, -1, -g}, {0, 1, -g}, {g, 0, -1},  {g, 0, 1},  {-g, 0, -1}, {-g, 0, 1}};
  std::vector<std::array<int, 3>> t = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                                       {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                                       {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                                       {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  for (auto& p : v) p.normalize();
  for (int l = 0; l < levels; ++l) {
    std::map<std::pair<int, int>, int> mid;
    auto midpoint = [&](int a, int b) {
      const auto key = std::minmax(a, b);
      const auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      v.push_back((v[a] + v[b]).normalized());
      return mid[key] = static_cast<int>(v.size()) - 1;
    };
    std::vector<std::array<int, 3>> next;
    for (const auto& f : t) {
      const int ab = midpoint(f[0], f[1]), bc = midpoint(f[1], f[2]), ca = midpoint(f[2], f[0]);
      next.push_back({f[0], ab, ca});
      next.push_back({f[1], bc, ab});
      next.push_back({f[2], ca, bc});
      next.push_back({ab, bc, ca});
    }
    t = std::move(next);
  }
  TriMesh m;
  m.v.resize(3, v.size());
  for (size_t i = 0; i < v.size(); ++i) m.v.col(i) = c + r * v[i];
  m.t = std::move(t);
  return m;
}

const Vec3 kCubeCentre(0.01, 0.02, -0.03);
constexpr double kHalf = 0.01;
const Vec3 kSphereCentre(-0.05, 0.0, -0.02);
constexpr double kRadius = 0.012;

class CollisionObstacles : public ::testing::Test {
 protected:
  void SetUp() override {
    const TriMesh c = cube(kCubeCentre, kHalf);
    const TriMesh s = icosphere(kSphereCentre, kRadius, 2);
    ASSERT_EQ(set.add("vertebra", c.v, c.t), 0);
    ASSERT_EQ(set.add("rib", s.v, s.t), 1);
  }
  ObstacleSet set;
};

TEST_F(CollisionObstacles, NamesAndCount) {
  EXPECT_EQ(set.size(), 2);
  EXPECT_EQ(set.name(0), "vertebra");
  EXPECT_EQ(set.name(1), "rib");
}

TEST_F(CollisionObstacles, SegmentHitsTheCubeFaceInTheRightPlace) {
  const Vec3 a = kCubeCentre + Vec3(-0.02, 0.003, 0.004);
  const Vec3 b = kCubeCentre + Vec3(0.02, 0.003, 0.004);
  auto h = set.first_hit(a, b);
  ASSERT_TRUE(h);
  EXPECT_EQ(h->obstacle, 0);
  EXPECT_NEAR(h->fraction, 0.25, 1e-14);
  EXPECT_NEAR((h->point - (kCubeCentre + Vec3(-kHalf, 0.003, 0.004))).norm(), 0.0, 1e-15);
  EXPECT_NEAR((h->normal + Vec3::UnitX()).norm(), 0.0, 1e-14);
  // oblique, from above: the slab entry is on the top face z = cz + h
  const Vec3 a2 = kCubeCentre + Vec3(0.001, -0.002, 0.03), d(0.002, 0.001, -0.04);
  h = set.first_hit(a2, a2 + d);
  ASSERT_TRUE(h);
  const double t = (0.03 - kHalf) / 0.04;
  EXPECT_NEAR(h->fraction, t, 1e-14);
  EXPECT_NEAR((h->point - (a2 + t * d)).norm(), 0.0, 1e-15);
  EXPECT_NEAR((h->normal - Vec3::UnitZ()).norm(), 0.0, 1e-14);
  // leaving from inside
  h = set.first_hit(kCubeCentre, kCubeCentre + Vec3(0, 0.03, 0));
  ASSERT_TRUE(h);
  EXPECT_NEAR(h->fraction, kHalf / 0.03, 1e-14);
  EXPECT_NEAR((h->normal - Vec3::UnitY()).norm(), 0.0, 1e-14);
  EXPECT_FALSE(set.first_hit(kCubeCentre + Vec3(0.02, 0.02, 0), kCubeCentre + Vec3(0.03, 0, 0)));
}

TEST_F(CollisionObstacles, SegmentThroughBothHitsTheNearerFirst) {
  // y = 0 misses the cube (y in [0.01, 0.03]) and meets the sphere where
  // (x - sx)^2 + 0.005^2 = r^2, up to the polyhedron's chord error (its facets lie inside)
  auto h = set.first_hit(Vec3(-0.1, 0.0, -0.025), Vec3(0.1, 0.0, -0.025));
  ASSERT_TRUE(h);
  EXPECT_EQ(h->obstacle, 1);
  const double x_sphere = kSphereCentre.x() - std::sqrt(kRadius * kRadius - 0.005 * 0.005);
  EXPECT_NEAR(h->point.x(), x_sphere, 0.03 * kRadius);
  EXPECT_GT(h->point.x(), x_sphere);
  // y = 0.011, z = -0.021 passes through both: from -x the sphere first, from +x the cube's
  // face x = cx + h
  const Vec3 a(-0.1, 0.011, -0.021), b(0.1, 0.011, -0.021);
  h = set.first_hit(a, b);
  ASSERT_TRUE(h);
  EXPECT_EQ(h->obstacle, 1);
  h = set.first_hit(b, a);
  ASSERT_TRUE(h);
  EXPECT_EQ(h->obstacle, 0);
  EXPECT_NEAR(h->point.x(), kCubeCentre.x() + kHalf, 1e-15);
  EXPECT_NEAR((h->normal - Vec3::UnitX()).norm(), 0.0, 1e-14);
}

TEST_F(CollisionObstacles, InsideAgreesWithTheClosedForms) {
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> u(-1.5, 1.5);
  int in_cube = 0, in_sphere = 0;
  // the subdivided icosahedron lies between its inscribed sphere and the sphere through its
  // vertices; 0.97 r is inside the first for 2 subdivisions (closest facet at ~0.98 r)
  for (int i = 0; i < 2000; ++i) {
    const Vec3 q(u(rng), u(rng), u(rng));
    int which = -2;
    {
      const Vec3 p = kCubeCentre + kHalf * q;
      const bool expect = q.cwiseAbs().maxCoeff() < 1.0;
      EXPECT_EQ(set.inside(p, &which), expect) << p.transpose();
      EXPECT_EQ(which, expect ? 0 : -1);
      in_cube += expect;
    }
    {
      const Vec3 p = kSphereCentre + kRadius * q;
      if (q.norm() > 0.97 && q.norm() < 1.0) continue;
      const bool expect = q.norm() <= 0.97;
      EXPECT_EQ(set.inside(p, &which), expect) << p.transpose();
      EXPECT_EQ(which, expect ? 1 : -1);
      in_sphere += expect;
    }
  }
  EXPECT_GT(in_cube, 100);
  EXPECT_GT(in_sphere, 100);
  // on the cube's grid of symmetry planes, where rays along axes would graze edges
  EXPECT_TRUE(set.inside(kCubeCentre));
  EXPECT_TRUE(set.inside(kCubeCentre + Vec3(0.005, 0.005, 0.005)));
  EXPECT_FALSE(set.inside(kCubeCentre + Vec3(0.0, 0.0, 2 * kHalf)));
}

TEST_F(CollisionObstacles, ClosestWithSignedDepthAndNormal) {
  // inside, 2 mm under the +x face
  auto h = set.closest(kCubeCentre + Vec3(0.008, 0.001, -0.002), 0.005);
  ASSERT_TRUE(h);
  EXPECT_EQ(h->obstacle, 0);
  EXPECT_NEAR(h->depth, 0.002, 1e-15);
  EXPECT_NEAR((h->point - (kCubeCentre + Vec3(kHalf, 0.001, -0.002))).norm(), 0.0, 1e-15);
  EXPECT_NEAR((h->normal - Vec3::UnitX()).norm(), 0.0, 1e-12);
  // outside beyond the edge x = +h, z = +h: the edge point, normal along (3, 0, 4) / 5
  h = set.closest(kCubeCentre + Vec3(0.013, 0.0005, 0.014), 0.01);
  ASSERT_TRUE(h);
  EXPECT_NEAR(h->depth, -0.005, 1e-15);
  EXPECT_NEAR((h->point - (kCubeCentre + Vec3(kHalf, 0.0005, kHalf))).norm(), 0.0, 1e-15);
  EXPECT_NEAR((h->normal - Vec3(0.6, 0.0, 0.8)).norm(), 0.0, 1e-12);
  // nothing that near
  EXPECT_FALSE(set.closest(kCubeCentre + Vec3(0.013, 0.0005, 0.014), 0.004));
  EXPECT_FALSE(set.closest(Vec3(0.5, 0.5, 0.5), 0.01));
  // near the sphere: depth within the chord error of r - |p - c|
  h = set.closest(kSphereCentre + Vec3(0.0, 0.0, 0.015), 0.01);
  ASSERT_TRUE(h);
  EXPECT_EQ(h->obstacle, 1);
  EXPECT_NEAR(h->depth, kRadius - 0.015, 0.03 * kRadius);
  EXPECT_GT(h->normal.z(), 0.95);
}

TEST(CollisionWindingNumber, ClosedFormsOfTheCube) {
  const TriMesh c = cube(kCubeCentre, kHalf);
  EXPECT_NEAR(winding_number(c.v, c.t, kCubeCentre), 1.0, 1e-14);
  EXPECT_NEAR(winding_number(c.v, c.t, kCubeCentre + Vec3(0.009, -0.004, 0.0093)), 1.0, 1e-13);
  EXPECT_NEAR(winding_number(c.v, c.t, kCubeCentre + Vec3(0.011, 0.0, 0.0)), 0.0, 1e-13);
  EXPECT_NEAR(winding_number(c.v, c.t, Vec3(1.0, 2.0, 3.0)), 0.0, 1e-13);
  // from the centre each face subtends a sixth of the sphere
  const std::vector<std::array<int, 3>> face(c.t.begin(), c.t.begin() + 2);
  EXPECT_NEAR(winding_number(c.v, face, kCubeCentre), 1.0 / 6.0, 1e-14);
  // reversed orientation counts negatively
  auto flipped = c.t;
  for (auto& t : flipped) std::swap(t[1], t[2]);
  EXPECT_NEAR(winding_number(c.v, flipped, kCubeCentre), -1.0, 1e-14);
}

std::string add_error(const TriMesh& m) {
  ObstacleSet s;
  try {
    s.add("femur", m.v, m.t);
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(s.size(), 0);
    return e.what();
  }
  return "";
}

void expect_contains(const std::string& what, const std::string& part) {
  EXPECT_NE(what.find(part), std::string::npos) << "'" << what << "' lacks '" << part << "'";
}

TEST(CollisionObstacleErrors, BadMeshesAreRefusedWithAReason) {
  const TriMesh good = cube(Vec3::Zero(), 0.01);
  EXPECT_EQ(add_error(good), "");

  TriMesh m;
  expect_contains(add_error(m), "obstacle 'femur': no vertices");
  m = good;
  m.t.clear();
  expect_contains(add_error(m), "no triangles");
  m = good;
  m.v(1, 3) = std::numeric_limits<double>::quiet_NaN();
  expect_contains(add_error(m), "vertex 3 is not finite");
  m = good;
  m.t[5][1] = 8;
  expect_contains(add_error(m), "triangle 5: vertex index 8 out of range [0, 8)");
  m = good;
  m.t[2] = {0, 1, 1};
  expect_contains(add_error(m), "triangle 2 (0, 1, 1) is degenerate");
  m = good;
  m.t.pop_back();  // a hole
  expect_contains(add_error(m), "not a closed, consistently oriented surface");
  m = good;
  std::swap(m.t[0][1], m.t[0][2]);  // one triangle flipped
  expect_contains(add_error(m), "not a closed, consistently oriented surface");
  m = good;
  for (auto& t : m.t) std::swap(t[1], t[2]);  // all flipped
  expect_contains(add_error(m), "inside-out");
}

#ifdef EIGEN_RUNTIME_NO_MALLOC
// Built only with -DEIGEN_RUNTIME_NO_MALLOC (for every translation unit) and assertions on:
// Eigen then asserts on any heap allocation while it is disallowed. The refits run every step.
TEST(CollisionRefit, UpdatesAndQueriesDoNotAllocate) {
  const TetMesh m = small_box();
  SurfaceCollider surface(boundary_surface(m), m.nodes);
  ElementLocator locator(m.tets, m.nodes);
  const Eigen::Matrix3Xd moved = m.nodes.colwise() + Vec3(0.001, 0.002, -0.003);
  Eigen::internal::set_is_malloc_allowed(false);
  surface.update(moved);
  locator.update(moved);
  const bool hit = surface.first_hit(Vec3(0, 0, 0.01), Vec3(0, 0, -0.01)).has_value();
  const bool in = locator.locate(Vec3(0.001, 0.001, -0.01)).has_value();
  Eigen::internal::set_is_malloc_allowed(true);
  EXPECT_TRUE(hit && in);
}
#endif

}  // namespace
}  // namespace acus::sim
