#pragma once
// render::SurfaceDecimator: a triangle budget for the drawn tissue surface (issue 5, "a huge mesh
// is drawn without stalling the UI"). Vertex clustering after Lindstrom (2000, "Out-of-core
// simplification of large polygonal models"): the surface's nodes are binned into a uniform grid
// of cubic cells, every occupied cell becomes one vertex placed at the minimiser of its quadric
// error (the sum of squared distances to the planes of the triangles around it, so flat faces,
// edges and corners of the block stay where they are), clamped to the box of its nodes, and
// carrying the mean von Mises stress of its nodes; triangles whose corners fall into three
// distinct cells survive (with their layer), the others collapse. The cells are chosen once per
// mesh, from the positions it was built at, so the decimated surface does not flicker as the
// tissue deforms; only the cell vertices and stresses are recomputed per snapshot.

#include <cstddef>
#include <vector>

#include "sim/snapshot.h"

namespace acus::render {

class SurfaceDecimator {
 public:
  /// Chooses the grid for `snapshot`'s surface (topology->triangles at its nodes) so that at
  /// most `max_triangles` (>= 1) triangles remain: the cell starts at the size that leaves
  /// about max_triangles / 2 occupied cells for the surface's area and grows by 1.25 until the
  /// budget holds.
  SurfaceDecimator(const sim::Snapshot& snapshot, size_t max_triangles);
  /// The snapshot has the topology and node count it was built for, and the same budget.
  bool fits(const sim::Snapshot& snapshot, size_t max_triangles) const;
  /// The decimated surface of `snapshot` (which must fit()) as a snapshot of its own: nodes are
  /// the cell vertices, node_von_mises their mean stresses (when the snapshot has stresses),
  /// topology the surviving triangles (boundary first, then interfaces, with their layers and
  /// the original layer names; no tetrahedra). Other fields are not set.
  void apply(const sim::Snapshot& snapshot, sim::Snapshot& out) const;
  /// Triangles of the original surface and of the decimated one.
  size_t original_triangles() const { return original_; }
  size_t triangles() const { return topology_ ? topology_->triangles.size() : 0; }
  /// Edge of the grid's cells [m].
  float cell_size() const { return cell_; }

 private:
  std::shared_ptr<const sim::SurfaceTopology> source_;
  size_t nodes_ = 0;
  size_t budget_ = 0;
  size_t original_ = 0;
  float cell_ = 0.0f;
  std::vector<int> cell_of_node_;  // cell vertex of each surface node (-1: not on the surface)
  int cells_ = 0;
  std::shared_ptr<sim::SurfaceTopology> topology_;  // the decimated triangles
};

}  // namespace acus::render
