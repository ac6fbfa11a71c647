// render::cut_section against closed forms: the cross-section area of a cube cut by planes in
// several orientations, and a linear stress field interpolated exactly on the cut.

#include "render/section.h"

#include <gtest/gtest.h>

#include <cmath>
#include <memory>

namespace acus::render {
namespace {

// A cube [0, 1]^3 split into 6 tetrahedra around its main diagonal (0 -> 7), with node stress
// f(p) = 1 + 2x + 3y + 4z and the cube's 12 boundary triangles.
sim::Snapshot cube() {
  sim::Snapshot s;
  for (int k = 0; k < 8; ++k) {
    s.nodes.emplace_back(static_cast<float>(k & 1), static_cast<float>((k >> 1) & 1),
                         static_cast<float>((k >> 2) & 1));
  }
  for (const auto& p : s.nodes) s.node_von_mises.push_back(1 + 2 * p.x() + 3 * p.y() + 4 * p.z());
  auto topo = std::make_shared<sim::SurfaceTopology>();
  // the six paths from 0 to 7 along the axes, one tetrahedron each
  const int paths[6][2] = {{1, 3}, {1, 5}, {2, 3}, {2, 6}, {4, 5}, {4, 6}};
  for (const auto& p : paths) topo->tets.push_back({0, p[0], p[1], 7});
  topo->tet_layer.assign(6, 0);
  // boundary: two triangles per face
  const int faces[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                           {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& f : faces) {
    topo->triangles.push_back({f[0], f[1], f[2]});
    topo->triangles.push_back({f[0], f[2], f[3]});
  }
  topo->boundary_triangles = static_cast<int>(topo->triangles.size());
  topo->triangle_layer.assign(topo->triangles.size(), 0);
  s.topology = topo;
  return s;
}

TEST(Section, AxisPlaneThroughACubeHasUnitArea) {
  const sim::Snapshot s = cube();
  Section sec;
  for (int axis = 0; axis < 3; ++axis) {
    for (float at : {0.1f, 0.5f, 0.77f}) {
      Plane plane;
      plane.normal = Eigen::Vector3f::Unit(axis);
      plane.point = at * Eigen::Vector3f::Ones();
      cut_section(s, plane, sec);
      EXPECT_NEAR(section_area(sec), 1.0, 1e-5) << "axis " << axis << " at " << at;
      // the outline is the square's perimeter
      double perimeter = 0.0;
      for (const auto& seg : sec.outline) perimeter += (seg.b - seg.a).norm();
      EXPECT_NEAR(perimeter, 4.0, 1e-5);
      EXPECT_TRUE(sec.interfaces.empty());
    }
  }
}

TEST(Section, DiagonalPlaneGivesTheHexagonArea) {
  // x + y + z = 1.5 cuts the unit cube in a regular hexagon of side sqrt(2)/2:
  // area = 3 sqrt(3)/2 * side^2 = 3 sqrt(3)/4
  const sim::Snapshot s = cube();
  Section sec;
  Plane plane{Eigen::Vector3f(0.5f, 0.5f, 0.5f), Eigen::Vector3f::Ones().normalized()};
  cut_section(s, plane, sec);
  EXPECT_NEAR(section_area(sec), 3.0 * std::sqrt(3.0) / 4.0, 1e-5);
  // x + y + z = 0.5 cuts the corner triangle with legs 0.5: area sqrt(3)/2 * 0.5^2
  plane.point = Eigen::Vector3f(0.5f, 0.0f, 0.0f);
  cut_section(s, plane, sec);
  EXPECT_NEAR(section_area(sec), std::sqrt(3.0) / 8.0, 1e-5);
}

TEST(Section, LinearStressIsInterpolatedExactlyAndPolygonsFaceTheNormal) {
  const sim::Snapshot s = cube();
  Section sec;
  const Plane plane{Eigen::Vector3f(0.3f, 0.4f, 0.6f),
                    Eigen::Vector3f(0.2f, -0.5f, 1.0f).normalized()};
  cut_section(s, plane, sec);
  ASSERT_FALSE(sec.polygons.empty());
  float largest = 0.0f;
  for (const auto& v : sec.vertices) {
    EXPECT_NEAR(plane.distance(v.position), 0.0f, 1e-6f);
    const Eigen::Vector3f& p = v.position;
    EXPECT_NEAR(v.von_mises, 1 + 2 * p.x() + 3 * p.y() + 4 * p.z(), 1e-5f);
    largest = std::max(largest, v.von_mises);
  }
  EXPECT_FLOAT_EQ(sec.max_von_mises, largest);
  for (const auto& poly : sec.polygons) {
    ASSERT_TRUE(poly.count == 3 || poly.count == 4);
    const Eigen::Vector3f& a = sec.vertices[static_cast<size_t>(poly.first)].position;
    const Eigen::Vector3f& b = sec.vertices[static_cast<size_t>(poly.first + 1)].position;
    const Eigen::Vector3f& c = sec.vertices[static_cast<size_t>(poly.first + 2)].position;
    EXPECT_GE((b - a).cross(c - a).dot(plane.normal), 0.0f);
  }
}

TEST(Section, PlaneThroughMeshFacesCutsOneSideOnly) {
  // the plane x = 0.5 does not contain faces of this mesh, but x = 0 does (the cube's own
  // face): nodes on the plane count as positive, so nothing is cut twice and the area is that
  // of the face or nothing
  const sim::Snapshot s = cube();
  Section sec;
  Plane plane{Eigen::Vector3f::Zero(), Eigen::Vector3f::UnitX()};
  cut_section(s, plane, sec);
  EXPECT_NEAR(section_area(sec), 0.0, 1e-9);
  plane.normal = -Eigen::Vector3f::UnitX();  // now the cube is on the negative side
  cut_section(s, plane, sec);
  EXPECT_NEAR(section_area(sec), 1.0, 1e-5);
}

TEST(Section, NoTopologyGivesAnEmptySection) {
  sim::Snapshot s;
  Section sec;
  sec.polygons.push_back({});
  cut_section(s, Plane{}, sec);
  EXPECT_TRUE(sec.polygons.empty());
  EXPECT_TRUE(sec.vertices.empty());
}

}  // namespace
}  // namespace acus::render
