#pragma once
// Segmentation of CT volumes (seed 003 section III-B): threshold, 3-D connected components,
// a volume filter and a sphericity check for the copper markers, and their centroids.
//
// The connected-component labelling is a union-find pass over the voxels above the threshold,
// written here: OpenCV's connectedComponents is 2-D only, and ITK's (libinsighttoolkit5-dev)
// would add a very large dependency and long template builds for this one pass.

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "devices/ct_scanner.h"

namespace acus::guidance {

/// One 26-connected region of voxels at or above a threshold.
struct CtComponent {
  std::vector<int64_t> voxels;     // linear voxel indices (CtVolume::index)
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();  // intensity-weighted (HU above the
                                                       // threshold's background) in F_c [m]
  double volume = 0.0;             // voxel count x voxel volume [m^3]
  Eigen::Vector3d moments = Eigen::Vector3d::Zero();   // eigenvalues of the point covariance,
                                                       // ascending [m^2]
};

/// Labels the voxels with hu >= threshold into 26-connected components, in order of their
/// first voxel. `background` is the level subtracted for the intensity weights [HU].
std::vector<CtComponent> connected_components(const devices::CtVolume& v, int threshold,
                                              double background = 0.0);

/// Marker segmentation settings (seed 003: 3 mm copper spheres, brighter than anything else).
struct MarkerSegmentationParams {
  int threshold = 14000;            // copper > steel > bone [HU]
  double diameter = 3e-3;           // nominal sphere diameter [m]
  double min_volume_ratio = 0.2;    // volume filter: keep components whose volume is within
  double max_volume_ratio = 2.0;    // these multiples of the nominal sphere's
  double min_sphericity = 0.6;      // shape check: smallest / largest second moment (1 for a
                                    // sphere, ~0 for a line or a plate)
};

/// A segmented marker.
struct SegmentedMarker {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();  // in F_c [m]
  double volume = 0.0;       // [m^3]
  double sphericity = 0.0;   // smallest / largest eigenvalue of the second moments [-]
};

/// Result of segment_markers().
struct MarkerSegmentation {
  std::vector<SegmentedMarker> markers;  // kept components, in labelling order
  int components = 0;                    // components above the threshold
  int rejected_volume = 0;               // removed by the volume filter (noise, large objects)
  int rejected_shape = 0;                // removed by the sphericity check
};

/// Threshold, connected components, volume filter, sphericity check, centroids (Fig. 6 of
/// seed 003).
MarkerSegmentation segment_markers(const devices::CtVolume& v, const MarkerSegmentationParams& p = {});

}  // namespace acus::guidance
