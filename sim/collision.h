#pragma once
// Geometric queries of the CD (constraint definition) stage: where the needle crosses the
// deforming tissue surface, which element holds a point of the deformed mesh, and how the
// needle meets rigid obstacles (bone). Bullet's bounding-volume trees do the culling (kept out of
// this header); the exact tests (segment/triangle, point/triangle, barycentrics) are ours, in
// double precision. All lengths in metres.
//
// [SECTION] helpers          tet_barycentric, winding_number
// [SECTION] SurfaceCollider  the tissue boundary surface, refitted as nodes move
// [SECTION] ElementLocator   point location in the deformed tetrahedral mesh
// [SECTION] ObstacleSet      static closed triangle meshes

#include <Eigen/Core>
#include <array>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "sim/tet_mesh.h"

namespace acus::sim {

// ---------------------------------------------------------------------------------------------
// [SECTION] helpers

/// Barycentric weights (w0..w3, sum 1) of `p` in tetrahedron `tet` of positions `x` (3 x n) [m]:
/// p = sum_i w_i x_i, by Cramer's rule on the edge vectors; not finite for a zero-volume element.
Eigen::Vector4d tet_barycentric(const Eigen::Matrix3Xd& x, const std::array<int, 4>& tet,
                                const Eigen::Vector3d& p);

/// Generalised winding number of the triangles (counter-clockwise seen from outside) around `p`:
/// the sum of their solid angles seen from `p` over 4 pi. For a closed surface 1 inside, 0
/// outside, 1/2 on it; exact but O(triangles).
double winding_number(const Eigen::Matrix3Xd& vertices,
                      const std::vector<std::array<int, 3>>& triangles, const Eigen::Vector3d& p);

// ---------------------------------------------------------------------------------------------
// [SECTION] SurfaceCollider

/// A point on a triangle of the tissue surface.
struct SurfaceHit {
  int triangle = -1;                                  // index into the collider's triangles
  Eigen::Vector3d bary = Eigen::Vector3d::Zero();     // weights of the triangle's 3 nodes, sum 1
  Eigen::Vector3d point = Eigen::Vector3d::Zero();    // sum_k bary_k x_k [m]
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  // unit, outward: (x1-x0) x (x2-x0)
  double fraction = 0.0;  // first_hit: position along the segment, 0 at a, 1 at b [-];
                          // closest: 0
  double distance = 0.0;  // closest: |p - point| [m]; first_hit: |b - a| * fraction [m]
};

/// The deforming tissue boundary surface in a Bullet BVH (btBvhTriangleMeshShape) whose node
/// boxes are refitted, not rebuilt, when the nodes move. The tree's topology stays the one of
/// the first positions, so queries stay correct for any motion and get slower only when the
/// surface is scrambled far from it (nothing a tissue does).
class SurfaceCollider {
 public:
  /// Triangles are node indices into `x` (3 x n) [m], counter-clockwise seen from outside
  /// (as boundary_surface() gives them). Indices must be valid (asserted).
  SurfaceCollider(std::vector<std::array<int, 3>> triangles, const Eigen::Matrix3Xd& x);
  /// The same, from the model's surface (Model::surface).
  SurfaceCollider(const std::vector<SurfaceTriangle>& surface, const Eigen::Matrix3Xd& x);
  ~SurfaceCollider();
  SurfaceCollider(SurfaceCollider&&) noexcept;
  SurfaceCollider& operator=(SurfaceCollider&&) noexcept;

  /// Nodes moved: copies `x` (same size as at construction, asserted) and refits the tree's
  /// boxes bottom-up. Does not allocate.
  void update(const Eigen::Matrix3Xd& x);

  /// First crossing of the segment a -> b [m] with the surface, entering or leaving; nullopt
  /// when it crosses none (or a == b). A segment through an edge hits one of its triangles.
  std::optional<SurfaceHit> first_hit(const Eigen::Vector3d& a, const Eigen::Vector3d& b) const;

  /// Closest surface point to `p` [m] within `max_distance` [m]; nullopt when none is that near.
  std::optional<SurfaceHit> closest(const Eigen::Vector3d& p, double max_distance) const;

  /// Number of triangles.
  int size() const;
  /// Node indices of triangle `i`.
  const std::array<int, 3>& triangle(int i) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// ---------------------------------------------------------------------------------------------
// [SECTION] ElementLocator

/// An element of the tetrahedral mesh and a point in it.
struct ElementHit {
  int element = -1;                                // index into the tetrahedra
  Eigen::Vector4d bary = Eigen::Vector4d::Zero();  // weights of the 4 nodes, sum 1
  double distance = 0.0;  // nearest(): distance from the query to the element [m] (0 inside)
};

/// Point location in the deformed tetrahedral mesh: a binary tree of element bounding boxes,
/// split at median centroids of the first positions and refitted when the nodes move.
class ElementLocator {
 public:
  /// Elements are node indices into `x` (3 x n) [m]. Indices must be valid (asserted).
  ElementLocator(const std::vector<std::array<int, 4>>& tets, const Eigen::Matrix3Xd& x);
  ~ElementLocator();
  ElementLocator(ElementLocator&&) noexcept;
  ElementLocator& operator=(ElementLocator&&) noexcept;

  /// Nodes moved: copies `x` (same size as at construction, asserted) and refits the boxes.
  /// Does not allocate.
  void update(const Eigen::Matrix3Xd& x);

  /// The element containing `p` [m]: all weights >= -tolerance [-]. Where several qualify (on
  /// a shared face, or overlapping inverted elements) one with a non-negative smallest weight
  /// is returned, else the one whose smallest weight is largest. nullopt outside the mesh.
  std::optional<ElementHit> locate(const Eigen::Vector3d& p, double tolerance = 1e-9) const;

  /// The element closest to `p` within `max_distance` [m], with the weights of the closest
  /// point of that element (clamped onto it: all >= 0); `p` inside gives distance 0.
  std::optional<ElementHit> nearest(const Eigen::Vector3d& p, double max_distance) const;

  /// Number of elements.
  int size() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// ---------------------------------------------------------------------------------------------
// [SECTION] ObstacleSet

/// A point on an obstacle's surface.
struct ObstacleHit {
  int obstacle = -1;                                  // index returned by ObstacleSet::add
  int triangle = -1;                                  // triangle of that obstacle
  Eigen::Vector3d point = Eigen::Vector3d::Zero();    // on the surface [m]
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  // unit, outward
  double fraction = 0.0;  // first_hit: position along the segment, 0 at a, 1 at b [-]
  double depth = 0.0;     // closest: signed penetration of the query point [m], > 0 inside,
                          // < 0 outside (minus its distance); first_hit: 0
};

/// Rigid obstacles (bone) as static Bullet triangle meshes (btBvhTriangleMeshShape), each a
/// closed, outward-oriented surface.
class ObstacleSet {
 public:
  ObstacleSet();
  ~ObstacleSet();
  ObstacleSet(ObstacleSet&&) noexcept;
  ObstacleSet& operator=(ObstacleSet&&) noexcept;

  /// Adds an obstacle: `vertices` (3 x n) [m] and triangles counter-clockwise seen from outside.
  /// Returns its index. Throws std::invalid_argument naming the obstacle and the offending
  /// vertex, triangle or edge when the mesh is empty, has non-finite coordinates, indices out
  /// of range, degenerate triangles, is not closed (every edge in exactly two triangles, in
  /// opposite directions) or is inside-out (negative enclosed volume).
  int add(std::string name, const Eigen::Matrix3Xd& vertices,
          const std::vector<std::array<int, 3>>& triangles);

  /// Number of obstacles.
  int size() const;
  /// Name of obstacle `i`.
  const std::string& name(int i) const;

  /// First crossing of the segment a -> b [m] with any obstacle surface; nullopt when none.
  std::optional<ObstacleHit> first_hit(const Eigen::Vector3d& a, const Eigen::Vector3d& b) const;

  /// True when `p` [m] is inside an obstacle (ray parity through the BVH, with a winding-number
  /// fallback when the rays graze edges); `which` receives its index, or -1.
  bool inside(const Eigen::Vector3d& p, int* which = nullptr) const;

  /// The obstacle surface point nearest to `p` [m] within `max_distance` [m], with the outward
  /// normal and the signed depth of `p`. When several obstacles are that near, the one with the
  /// largest depth (the deepest penetrated, else the nearest). A point deeper inside than
  /// `max_distance` gives nullopt: use inside() for that.
  std::optional<ObstacleHit> closest(const Eigen::Vector3d& p, double max_distance) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace acus::sim
