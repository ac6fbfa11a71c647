#pragma once
// render::Section: the intersection of the deformed tetrahedral mesh with a plane, computed on
// the CPU: one convex polygon (triangle or quadrilateral) per cut tetrahedron, with the per-node
// von Mises stress interpolated linearly along the cut edges (exact for the piecewise-linear
// field that the node averages define), plus the traces of the layer interfaces and of the outer
// boundary on the plane. The 3D view draws it as the cut face; the slice views draw it in 2D.

#include <Eigen/Core>
#include <vector>

#include "sim/snapshot.h"

namespace acus::render {

/// An oriented plane: the points p with normal.dot(p - point) = 0.
struct Plane {
  Eigen::Vector3f point = Eigen::Vector3f::Zero();   // a point of the plane [m]
  Eigen::Vector3f normal = Eigen::Vector3f::UnitX();  // unit normal
  /// Signed distance of `p` from the plane, positive on the normal's side [m].
  float distance(const Eigen::Vector3f& p) const { return normal.dot(p - point); }
};

/// A point of a section.
struct SectionVertex {
  Eigen::Vector3f position = Eigen::Vector3f::Zero();  // on the plane [m]
  float von_mises = 0.0f;                              // interpolated stress [Pa]
};

/// One cut tetrahedron: `count` (3 or 4) consecutive vertices from `first`, in order around
/// the polygon (counter-clockwise seen from the normal's side).
struct SectionPolygon {
  int first = 0;
  int count = 0;
  int layer = 0;  // layer of the tetrahedron
  int tet = 0;    // index of the tetrahedron
};

/// A straight piece of a curve traced on the plane.
struct SectionSegment {
  Eigen::Vector3f a = Eigen::Vector3f::Zero();  // [m]
  Eigen::Vector3f b = Eigen::Vector3f::Zero();  // [m]
};

/// Everything a plane cuts out of a snapshot's tissue.
struct Section {
  std::vector<SectionVertex> vertices;
  std::vector<SectionPolygon> polygons;
  std::vector<SectionSegment> interfaces;  // traces of the inner layer interfaces
  std::vector<SectionSegment> outline;     // trace of the outer boundary surface
  float max_von_mises = 0.0f;              // largest vertex stress on the section [Pa]
};

/// Cuts the snapshot's deformed mesh (topology->tets at `nodes`) with `plane` into `out`
/// (cleared first; its storage is reused). Nodes exactly on the plane count as on its positive
/// side, so a tetrahedron touching the plane with a face or an edge yields no polygon. Without
/// a topology or tetrahedra the section is empty.
void cut_section(const sim::Snapshot& snapshot, const Plane& plane, Section& out);

/// Area of a section's polygons [m^2] (for tests: a plane through a box gives its cross-section).
double section_area(const Section& section);

}  // namespace acus::render
