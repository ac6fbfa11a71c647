#pragma once
// render::Section: the intersection of the deformed tetrahedral mesh with a plane, computed on
// the CPU: one convex polygon (triangle or quadrilateral) per cut tetrahedron, with the per-node
// von Mises stress interpolated linearly along the cut edges (exact for the piecewise-linear
// field that the node averages define), plus the traces of the layer interfaces and of the outer
// boundary on the plane. The 3D view draws it as the cut face; the slice views draw it in 2D.

#include <Eigen/Core>
#include <array>
#include <memory>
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

/// A bounding-volume hierarchy over a topology's tetrahedra and triangles, built once per mesh
/// on reference node positions (those of the snapshot it was built from), so that a cut visits
/// only the elements the plane can reach instead of every tetrahedron. The elements' reference
/// boxes are grown by the largest node displacement since the reference (computed per cut, one
/// pass over the nodes): a deformed element lies inside its grown box, so no cut element is
/// missed, and cut() gives exactly cut_section()'s section (the same polygons and segments in
/// the same order). When the nodes have moved by more than a twentieth of the mesh's size the
/// index rebuilds itself on the current positions.
class SectionIndex {
 public:
  /// Builds the index for `snapshot`'s topology at its nodes (O(n log n) in the elements).
  explicit SectionIndex(const sim::Snapshot& snapshot);
  /// The snapshot has the topology and node count the index was built for.
  bool fits(const sim::Snapshot& snapshot) const;
  /// cut_section(snapshot, plane, out) through the index; `snapshot` must fit().
  void cut(const sim::Snapshot& snapshot, const Plane& plane, Section& out);
  /// Tetrahedra the last cut() examined (for tests and benchmarks).
  size_t last_candidates() const { return last_candidates_; }
  /// How many times the index was built (1 + the rebuilds after large displacements).
  int builds() const { return builds_; }

 private:
  struct Node {
    Eigen::Vector3f lo, hi;  // box of the elements under the node, at the reference [m]
    int first = 0;           // leaf: elements order[first .. first + count); inner: children
    int count = 0;           // at first (left) and `right`; count = 0 marks an inner node
    int right = 0;
  };
  struct Tree {
    std::vector<Node> nodes;
    std::vector<int> order;  // element indices, grouped by leaf
  };
  void build(const sim::Snapshot& snapshot);
  template <size_t K>
  static Tree build_tree(const std::vector<std::array<int, K>>& elements,
                         const std::vector<Eigen::Vector3f>& nodes);
  static void query(const Tree& tree, const Plane& plane, float margin, std::vector<int>& out);

  std::shared_ptr<const sim::SurfaceTopology> topology_;
  std::vector<Eigen::Vector3f> reference_;  // node positions the boxes were computed at [m]
  float rebuild_distance_ = 0.0f;           // displacement that triggers a rebuild [m]
  Tree tets_, triangles_;
  std::vector<int> candidates_;  // scratch
  size_t last_candidates_ = 0;
  int builds_ = 0;
};

/// The section of the last snapshot and plane it was asked for, recomputed (through a shared
/// SectionIndex, or by brute force while that is being built) only when the plane, the topology, the node positions or the stresses change:
/// a paused or slow simulation costs the UI no cut per frame.
class SectionCache {
 public:
  /// The section of `snapshot` by `plane` (valid until the next call).
  const Section& cut(const sim::Snapshot& snapshot, const Plane& plane);
  /// Whether the last cut() computed the section (false: it reused the previous one).
  bool recomputed() const { return recomputed_; }

 private:
  std::shared_ptr<SectionIndex> index_;
  std::shared_ptr<const sim::SurfaceTopology> topology_;
  std::vector<Eigen::Vector3f> nodes_;
  std::vector<float> von_mises_;
  Plane plane_;
  bool valid_ = false;
  bool recomputed_ = false;
  Section section_;
};

/// The SectionIndex of `snapshot`'s mesh, shared by every SectionCache of the process (the 3D
/// view and the slice views cut the same mesh), built on the first call for a topology: with
/// `wait`, on the calling thread; without, on a worker thread, returning null until it is
/// ready (SectionCache then cuts by brute force, so the UI never waits for the build).
std::shared_ptr<SectionIndex> shared_section_index(const sim::Snapshot& snapshot, bool wait);

/// Area of a section's polygons [m^2] (for tests: a plane through a box gives its cross-section).
double section_area(const Section& section);

}  // namespace acus::render
