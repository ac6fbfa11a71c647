// The huge-mesh paths of the renderer (issue 5, "a huge mesh is drawn without stalling the
// UI"): the indexed section (render::SectionIndex, SectionCache) against the brute-force
// cut_section() on a jittered, deformed layered mesh cut by random planes, and the surface
// decimation (render::SurfaceDecimator) of a box against closed forms: its bounding box, its
// area, the range of a linear stress field, the triangle budget.

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <memory>
#include <random>

#include "render/decimate.h"
#include "render/section.h"
#include "sim/box_phantom.h"

namespace acus::render {
namespace {

// A layered box phantom as a snapshot: its tetrahedra, the boundary triangles (faces of one
// tetrahedron, outward) and the layer interfaces (faces between tetrahedra of two layers).
sim::Snapshot box(const sim::BoxPhantomParams& p) {
  const sim::TetMesh mesh = sim::make_box_phantom(p);
  sim::Snapshot s;
  for (Eigen::Index i = 0; i < mesh.nodes.cols(); ++i) {
    s.nodes.push_back(mesh.nodes.col(i).cast<float>());
  }
  auto topo = std::make_shared<sim::SurfaceTopology>();
  topo->tets = mesh.tets;
  topo->tet_layer = mesh.tet_layer;
  // every face with the tetrahedra on it
  std::map<std::array<int, 3>, std::vector<std::pair<size_t, std::array<int, 3>>>> faces;
  for (size_t e = 0; e < mesh.tets.size(); ++e) {
    const auto& t = mesh.tets[e];
    const int f[4][3] = {{t[1], t[2], t[3]}, {t[0], t[3], t[2]}, {t[0], t[1], t[3]},
                         {t[0], t[2], t[1]}};
    for (const auto& tri : f) {
      std::array<int, 3> key = {tri[0], tri[1], tri[2]};
      std::sort(key.begin(), key.end());
      faces[key].push_back({e, {tri[0], tri[1], tri[2]}});
    }
  }
  std::vector<std::array<int, 3>> interfaces;
  std::vector<int> interface_layer;
  for (const auto& [key, on] : faces) {
    if (on.size() == 1) {
      // outward for a positively oriented tetrahedron
      auto tri = on[0].second;
      const Eigen::Vector3f& a = s.nodes[static_cast<size_t>(tri[0])];
      const Eigen::Vector3f n = (s.nodes[static_cast<size_t>(tri[1])] - a)
                                    .cross(s.nodes[static_cast<size_t>(tri[2])] - a);
      Eigen::Vector3f c = Eigen::Vector3f::Zero();
      for (int v : mesh.tets[on[0].first]) c += 0.25f * s.nodes[static_cast<size_t>(v)];
      if (n.dot(a - c) < 0.0f) std::swap(tri[1], tri[2]);
      topo->triangles.push_back(tri);
      topo->triangle_layer.push_back(mesh.tet_layer[on[0].first]);
    } else if (mesh.tet_layer[on[0].first] != mesh.tet_layer[on[1].first]) {
      interfaces.push_back(on[0].second);
      interface_layer.push_back(mesh.tet_layer[on[0].first]);
    }
  }
  topo->boundary_triangles = static_cast<int>(topo->triangles.size());
  topo->triangles.insert(topo->triangles.end(), interfaces.begin(), interfaces.end());
  topo->triangle_layer.insert(topo->triangle_layer.end(), interface_layer.begin(),
                              interface_layer.end());
  topo->layer_names.assign(p.layer_thickness.size(), "layer");
  s.topology = topo;
  s.box_min = mesh.nodes.rowwise().minCoeff();
  s.box_max = mesh.nodes.rowwise().maxCoeff();
  return s;
}

sim::BoxPhantomParams two_layers(double element) {
  sim::BoxPhantomParams p;
  p.size = Eigen::Vector3d(0.06, 0.06, 0.05);
  p.layer_thickness = {0.02, 0.03};
  p.element_size = p.refined_size = p.depth_size = element;
  p.refine_radius = 0.0;
  return p;
}

void expect_same(const Section& a, const Section& b, const char* what) {
  ASSERT_EQ(a.polygons.size(), b.polygons.size()) << what;
  ASSERT_EQ(a.vertices.size(), b.vertices.size()) << what;
  for (size_t i = 0; i < a.polygons.size(); ++i) {
    ASSERT_EQ(a.polygons[i].tet, b.polygons[i].tet) << what << " polygon " << i;
    ASSERT_EQ(a.polygons[i].count, b.polygons[i].count) << what;
    ASSERT_EQ(a.polygons[i].first, b.polygons[i].first) << what;
    ASSERT_EQ(a.polygons[i].layer, b.polygons[i].layer) << what;
  }
  for (size_t i = 0; i < a.vertices.size(); ++i) {
    ASSERT_EQ(a.vertices[i].position, b.vertices[i].position) << what;
    ASSERT_EQ(a.vertices[i].von_mises, b.vertices[i].von_mises) << what;
  }
  auto same_segments = [&](const std::vector<SectionSegment>& x,
                           const std::vector<SectionSegment>& y, const char* kind) {
    ASSERT_EQ(x.size(), y.size()) << what << " " << kind;
    for (size_t i = 0; i < x.size(); ++i) {
      ASSERT_EQ(x[i].a, y[i].a) << what << " " << kind;
      ASSERT_EQ(x[i].b, y[i].b) << what << " " << kind;
    }
  };
  same_segments(a.outline, b.outline, "outline");
  same_segments(a.interfaces, b.interfaces, "interfaces");
  EXPECT_EQ(a.max_von_mises, b.max_von_mises) << what;
}

TEST(SectionIndex, EqualsTheBruteForceSectionOnADeformedRandomMesh) {
  sim::Snapshot s = box(two_layers(0.004));
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  // jitter the nodes (an irregular mesh) and give them stresses
  for (auto& x : s.nodes) x += 0.0012f * Eigen::Vector3f(u(rng), u(rng), u(rng));
  for (const auto& x : s.nodes) s.node_von_mises.push_back(1e4f * (1.0f + x.x() + u(rng)));
  SectionIndex index(s);
  ASSERT_TRUE(index.fits(s));
  const std::vector<Eigen::Vector3f> rest = s.nodes;
  int planes = 0;
  size_t candidates = 0, tets = 0;
  // displacements: none, small (within the margin), large enough to rebuild the index
  for (float amplitude : {0.0f, 0.001f, 0.002f, 0.008f}) {
    for (size_t i = 0; i < s.nodes.size(); ++i) {
      const Eigen::Vector3f& r = rest[i];
      s.nodes[i] = r + amplitude * Eigen::Vector3f(std::sin(90.0f * r.y()), std::cos(70.0f * r.x()),
                                                   std::sin(50.0f * (r.x() + r.z())));
    }
    for (int k = 0; k < 12; ++k) {
      Plane plane;
      plane.normal = Eigen::Vector3f(u(rng), u(rng), u(rng)).normalized();
      if (k % 4 == 0) plane.normal = Eigen::Vector3f::Unit(k / 4 % 3);  // grid planes too
      plane.point = Eigen::Vector3f(0.03f * u(rng), 0.03f * u(rng), -0.025f + 0.025f * u(rng));
      if (k % 4 == 0) plane.point = s.nodes[static_cast<size_t>(k * 37) % s.nodes.size()];  // through a node
      Section brute, indexed;
      cut_section(s, plane, brute);
      index.cut(s, plane, indexed);
      expect_same(brute, indexed, "indexed");
      ASSERT_GT(brute.polygons.size(), 0u);
      candidates += index.last_candidates();
      tets += s.topology->tets.size();
      ++planes;
    }
  }
  EXPECT_EQ(planes, 48);
  // the largest displacement (up to 8 sqrt(3) mm against 5% of the 98 mm diagonal) rebuilt
  // it; the others (up to 3.5 mm) were within the margin
  EXPECT_EQ(index.builds(), 2);
  // and the index examined a small part of the mesh
  EXPECT_LT(static_cast<double>(candidates), 0.4 * static_cast<double>(tets));
}

TEST(SectionCache, RecomputesOnlyWhenThePlaneOrTheSnapshotChanges) {
  sim::Snapshot s = box(two_layers(0.006));
  for (const auto& x : s.nodes) s.node_von_mises.push_back(1e3f * x.z());
  Plane plane;
  plane.point = Eigen::Vector3f(0.001f, 0.0f, 0.0f);
  SectionCache cache;
  Section brute;
  cut_section(s, plane, brute);
  expect_same(brute, cache.cut(s, plane), "first");
  EXPECT_TRUE(cache.recomputed());
  cache.cut(s, plane);
  EXPECT_FALSE(cache.recomputed());
  s.node_von_mises[3] += 1.0f;  // a new stress
  cut_section(s, plane, brute);
  expect_same(brute, cache.cut(s, plane), "stress");
  EXPECT_TRUE(cache.recomputed());
  s.nodes[5].x() += 1e-4f;  // a node moved
  cut_section(s, plane, brute);
  expect_same(brute, cache.cut(s, plane), "node");
  EXPECT_TRUE(cache.recomputed());
  plane.point.x() = 0.01f;  // another plane
  cut_section(s, plane, brute);
  expect_same(brute, cache.cut(s, plane), "plane");
  EXPECT_TRUE(cache.recomputed());
}

TEST(SurfaceDecimator, KeepsTheBoxItsAreaAndTheStressRangeWithinTheBudget) {
  // 2 mm elements: 31 x 31 x 26 nodes, about 10k surface and interface triangles
  sim::Snapshot s = box(two_layers(0.002));
  // a linear stress field sigma = a + b (z - z_min): its range on the box is [a, a + b * 50 mm]
  const float a = 1000.0f, b = 4e5f;  // [Pa], [Pa/m]
  for (const auto& x : s.nodes) s.node_von_mises.push_back(a + b * (x.z() + 0.05f));
  const size_t budget = 2000;
  ASSERT_GT(s.topology->triangles.size(), 3 * budget);
  SurfaceDecimator dec(s, budget);
  ASSERT_TRUE(dec.fits(s, budget));
  EXPECT_FALSE(dec.fits(s, budget + 1));
  sim::Snapshot d;
  dec.apply(s, d);
  ASSERT_TRUE(d.topology);
  EXPECT_LE(dec.triangles(), budget);
  EXPECT_GT(dec.triangles(), budget / 4);  // not decimated to nothing
  EXPECT_EQ(dec.original_triangles(), s.topology->triangles.size());
  // the bounding box: the block's corners are where three face planes meet
  Eigen::Vector3f lo = d.nodes[0], hi = d.nodes[0];
  for (const auto& x : d.nodes) {
    lo = lo.cwiseMin(x);
    hi = hi.cwiseMax(x);
  }
  EXPECT_LT((lo - Eigen::Vector3f(-0.03f, -0.03f, -0.05f)).norm(), 1e-6f);
  EXPECT_LT((hi - Eigen::Vector3f(0.03f, 0.03f, 0.0f)).norm(), 1e-6f);
  // the boundary's area: 2 (60 x 60 + 2 x 60 x 50) mm^2 = 19,200 mm^2; the interface at
  // 20 mm depth: 3,600 mm^2
  double boundary = 0.0, interface = 0.0;
  for (size_t t = 0; t < d.topology->triangles.size(); ++t) {
    const auto& tri = d.topology->triangles[t];
    const Eigen::Vector3f& p = d.nodes[static_cast<size_t>(tri[0])];
    const double area = 0.5 * static_cast<double>((d.nodes[static_cast<size_t>(tri[1])] - p)
                                                      .cross(d.nodes[static_cast<size_t>(tri[2])] - p)
                                                      .norm());
    (t < static_cast<size_t>(d.topology->boundary_triangles) ? boundary : interface) += area;
  }
  EXPECT_NEAR(boundary, 19200e-6, 0.02 * 19200e-6);
  EXPECT_NEAR(interface, 3600e-6, 0.05 * 3600e-6);
  // colour range: cell means of a linear field stay inside its range, and the top and bottom
  // cells are within one cell of the extremes
  ASSERT_EQ(d.node_von_mises.size(), d.nodes.size());
  const auto [mn, mx] = std::minmax_element(d.node_von_mises.begin(), d.node_von_mises.end());
  const float top = a + b * 0.05f;
  const float h = dec.cell_size();
  EXPECT_GT(h, 0.002f);
  EXPECT_GE(*mn, a - 1e-3f * a);
  EXPECT_LE(*mx, top + 1e-3f * top);
  EXPECT_LE(*mn, a + b * h);
  EXPECT_GE(*mx, top - b * h);
  // every layer and the boundary/interface split survive
  EXPECT_GT(d.topology->boundary_triangles, 0);
  EXPECT_LT(static_cast<size_t>(d.topology->boundary_triangles), d.topology->triangles.size());
}

TEST(SurfaceDecimator, ABudgetAboveTheSurfaceKeepsEveryTriangle) {
  sim::Snapshot s = box(two_layers(0.006));
  SurfaceDecimator dec(s, 1000000);
  sim::Snapshot d;
  dec.apply(s, d);
  // cells smaller than the elements: one node per cell, nothing collapses
  EXPECT_EQ(dec.triangles(), s.topology->triangles.size());
}

}  // namespace
}  // namespace acus::render
