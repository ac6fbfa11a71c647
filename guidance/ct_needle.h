#pragma once
// Needle segmentation and fitting in CT (seed 003 section III-C, Figs. 8 and 9): a low
// threshold, 3-D connected components as point clouds, a size filter, the line test r_line
// of eq. (10) with a 5 mm sphere, the PCA direction and the standard deviation of the points'
// distances to a line; then 1 mm slices along that direction, their centroids as the fitted
// line's data, the slice compensation of the last (short) slice, and the tip compensation
// L_c = sqrt(L_b^2 - D^2) of eq. (11) for the bevel the threshold loses.

#include <Eigen/Core>
#include <string>
#include <vector>

#include "devices/ct_scanner.h"

namespace acus::guidance {

/// Needle segmentation settings.
struct NeedleSegmentationParams {
  int threshold = 8000;            // "low": below the markers' 14000 HU, above bone; high
                                   // enough that the bevel drops out as eq. (11) assumes
                                   // (at 3000 HU about 1.2 of its 2.2 mm stay) [HU]
  int min_points = 20;             // clouds with fewer voxels are noise
  int max_points = 200000;         // size filter: larger clouds (bone at a low threshold) go
  double sphere_diameter = 5e-3;   // the line test's sphere (seed 003: 5 mm) [m]
  double max_r_line = 0.4;         // eq. (10): clouds with r_line above this are not lines
};

/// Result of segment_needle().
struct NeedleSegmentation {
  std::vector<Eigen::Vector3d> points;  // the needle's voxel centres in F_c [m]
  Eigen::Vector3d direction = Eigen::Vector3d::Zero();  // PCA main direction (unit)
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();   // [m]
  double line_std = 0.0;   // std of the points' distances to the line [m]
  double r_line = 0.0;     // eq. (10) of the kept cloud
  int clouds = 0;          // connected clouds above the threshold
  int lines = 0;           // clouds that passed the size filter and the line test
  std::string error;       // "" when a needle was found
};

/// Threshold, clouds, size filter, r_line (eq. 10), PCA, line standard deviation; keeps the
/// cloud with the smallest standard deviation.
NeedleSegmentation segment_needle(const devices::CtVolume& v, const NeedleSegmentationParams& p = {});

/// Needle fitting settings.
struct NeedleFitParams {
  double slice = 1e-3;          // slice thickness along the main direction [m]
  double tip_compensation = 0;  // L_c of eq. (11) [m]; see tip_compensation()
  double fit_length = 0;        // the line is fitted through the centroids within this
                                // distance (along the main direction) of the last one: the
                                // tip's end of a bent needle [m]; 0: all of them
};

/// Eq. (11) of seed 003: L_c = sqrt(L_b^2 - D^2), L_b the bevel's (slanted) length and D the
/// diameter [m]; 0 when L_b <= D.
double tip_compensation(double bevel_length, double diameter);

/// Result of fit_needle().
struct NeedleFit {
  std::vector<Eigen::Vector3d> centroids;  // slice centroids, from the far end to the tip [m]
  Eigen::Vector3d axis = Eigen::Vector3d::Zero();  // fitted line direction towards the tip
  Eigen::Vector3d end = Eigen::Vector3d::Zero();   // after the slice compensation [m]
  Eigen::Vector3d tip = Eigen::Vector3d::Zero();   // after the tip compensation [m]
  double slice_compensation = 0.0;  // how far the last slice's points reach past its centroid [m]
  std::string error;
};

/// Fits the segmented needle: slices of `slice` along its direction (oriented along
/// `towards_tip`, the known insertion direction in F_c), the slice centroids, the line through
/// them (least squares), the slice compensation (the last slice's points projected on the
/// direction from centroid N-1 to N; the largest distance past centroid N), then the tip
/// compensation along the same direction.
NeedleFit fit_needle(const NeedleSegmentation& seg, const Eigen::Vector3d& towards_tip,
                     const NeedleFitParams& p = {});

}  // namespace acus::guidance
