#pragma once
// Simulated CT scanner (issue 8 item 1; seed 003 section III): voxelises the scene of one
// snapshot into a volume of Hounsfield units, as the seed's cone-beam CT (Loop-X, voxels of
// 0.46 mm) images the phantom: tissue layers with their own intensity, rigid layers (bone),
// 3 mm copper markers in three printed holders each fixed next to an EM reference, and the
// steel needle. Small objects (needle, markers) get partial-volume intensities by
// supersampling the voxels they cut; a Gaussian point-spread function and Gaussian noise with
// a seed follow. The scan costs what it costs (no real-time budget); a progress callback
// reports how far it is.
//
// Frames: the scanner has its own image frame F_c (a pose in the world, `CtScannerParams::
// frame`); the volume's axes are F_c's axes. Voxel (i, j, k) has its centre at
// origin + (i, j, k) * spacing in F_c.

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "sim/core/pose.h"
#include "sim/model.h"
#include "sim/snapshot.h"

namespace acus::devices {

/// A scalar volume of CT numbers on a regular grid (x fastest, then y, then z).
struct CtVolume {
  Eigen::Vector3i dims = Eigen::Vector3i::Zero();  // voxels along F_c's x, y, z
  Eigen::Vector3d spacing = Eigen::Vector3d::Constant(0.46e-3);  // voxel size per axis [m]
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();  // centre of voxel (0, 0, 0) in F_c [m]
  std::vector<int16_t> hu;                           // CT numbers [HU], dims.prod() values

  /// Linear index of voxel (i, j, k).
  size_t index(int i, int j, int k) const {
    return static_cast<size_t>(i) +
           static_cast<size_t>(dims.x()) *
               (static_cast<size_t>(j) + static_cast<size_t>(dims.y()) * static_cast<size_t>(k));
  }
  /// Centre of voxel (i, j, k) in F_c [m].
  Eigen::Vector3d centre(int i, int j, int k) const {
    return origin + Eigen::Vector3d(i, j, k).cwiseProduct(spacing);
  }
  int16_t at(int i, int j, int k) const { return hu[index(i, j, k)]; }
};

/// Checks a volume from outside (a file): positive dimensions, finite positive spacing, finite
/// origin, as many values as voxels. Returns "" or what is wrong.
std::string check_volume(const CtVolume& v);

/// A printed marker holder: copper spheres fixed in the frame of one EM reference sensor.
struct CtMarkerHolder {
  Pose reference = Pose::Identity();    // world pose of the EM reference it is fixed to
  std::vector<Eigen::Vector3d> markers;  // sphere centres in the reference's frame [m]
};

/// The default marker layout of one holder (seed 003: six markers per printed part, their
/// coordinates known in the reference's frame from the CAD model): six points in the
/// reference's frame, 12 to 28 mm beside it, no two closer than 6 mm, and no symmetry that
/// would let a rigid motion map the set onto itself [m].
std::vector<Eigen::Vector3d> default_marker_layout();

/// One holder per EM reference pose, each with `layout` (default_marker_layout() if empty).
std::vector<CtMarkerHolder> marker_holders(const std::vector<Pose>& references,
                                           const std::vector<Eigen::Vector3d>& layout = {});

/// The default CT number of a layer: 40 HU for soft tissue (gelatin and muscle lie at 20–60),
/// 1000 HU for a rigid layer (a bone model, near cortical bone). A scenario's `hu` key wins.
double default_layer_hu(const sim::Material& m);

/// Scanner settings (SI units; HU for intensities).
struct CtScannerParams {
  double voxel_size = 0.46e-3;          // isotropic voxel edge [m] (seed 003's cone-beam CT)
  Pose frame = Pose::Identity();        // world pose of the image frame F_c
  std::optional<Eigen::Vector3d> roi_min;  // region of interest in F_c [m]; absent: the
  std::optional<Eigen::Vector3d> roi_max;  // tissue's rest box and the holders, plus `margin`
  double margin = 5e-3;                 // around the automatic region of interest [m]
  std::vector<double> layer_hu;         // CT number of each tissue layer [HU]; missing: 40
                                        // (scenarios: default_layer_hu or the layer's `hu`)
  double air_hu = -1000.0;              // [HU]
  double needle_hu = 12000.0;           // stainless steel, extended CT scale [HU]
  double needle_bevel_angle = 0.5236;   // bevel angle of the needle's tip [rad] (30°; the
                                        // scenario's needle); >= 90°: a flat end
  double marker_hu = 20000.0;           // copper (denser than steel: the brightest object) [HU]
  double holder_hu = 150.0;             // printed plastic (PLA) [HU]
  double marker_diameter = 3e-3;        // copper spheres [m] (seed 003)
  double holder_margin = 3e-3;          // printed block around a holder's markers [m]
  std::vector<CtMarkerHolder> holders;  // printed holders with their markers
  int supersampling = 4;                // sub-samples per axis in voxels that a needle or
                                        // marker surface cuts (partial volume)
  double psf_sigma = 0.3e-3;            // Gaussian point-spread function, std [m]; 0: none
  double noise_sigma = 20.0;            // Gaussian noise per voxel, std [HU]
  uint64_t seed = 1;                    // noise seed (deterministic)
  // fault model (default off): the markers' real positions differ from the holders' CAD
  // layout (`holders[h].markers`, what the registration knows), as printing and fitting the
  // copper spheres leaves them (seed 003's ICP error of 1.02 mm has this source)
  double marker_position_error = 0.0;   // std of each marker's displacement in its holder,
                                        // per coordinate of the holder's frame [m]
  uint64_t marker_error_seed = 1;       // seed of the displacements: a property of the
                                        // printed holders, not of a scan (same seed, same
                                        // holders whatever the noise seed)
  int64_t max_voxels = 400'000'000;     // refuse larger scans (memory: 2 bytes per voxel)
};

/// Called during a scan with the fraction done in [0, 1] and the stage's name.
using CtProgress = std::function<void(double fraction, std::string_view stage)>;

/// The result of a scan: a volume, or why there is none.
struct CtScan {
  std::optional<CtVolume> volume;
  std::string error;          // e.g. "region of interest is empty"
  double seconds = 0.0;       // wall time of the scan [s]
  int64_t tissue_voxels = 0;  // voxels whose centre lies in a tetrahedron
  int64_t needle_voxels = 0;  // voxels the needle covers at least partly
  int64_t marker_voxels = 0;  // voxels a marker covers at least partly
};

/// Ground truth of the scene in F_c, for tests and for errors against the truth.
struct CtTruth {
  std::vector<Eigen::Vector3d> markers;  // real marker centres in F_c [m] (with the fault
                                         // model's displacements), holder by holder
  Eigen::Vector3d needle_tip = Eigen::Vector3d::Zero();  // in F_c [m]
  std::vector<Eigen::Vector3d> needle;   // needle polyline in F_c [m], base first
};

/// Voxelises snapshots.
class CtScanner {
 public:
  explicit CtScanner(CtScannerParams params);

  /// Scans the scene of `world`: tissue (deformed tetrahedra), holders, markers, needle.
  CtScan scan(const sim::Snapshot& world, const CtProgress& progress = {}) const;

  /// The truth of what scan(world) images, in F_c.
  CtTruth truth(const sim::Snapshot& world) const;

  const CtScannerParams& params() const { return params_; }

  /// The real marker centres of every holder in its reference's frame: the CAD layout plus the
  /// fault model's displacements (marker_position_error, drawn once from marker_error_seed) [m].
  const std::vector<std::vector<Eigen::Vector3d>>& real_markers() const { return real_markers_; }

 private:
  CtScannerParams params_;
  std::vector<std::vector<Eigen::Vector3d>> real_markers_;  // per holder, reference frame [m]
};

}  // namespace acus::devices
