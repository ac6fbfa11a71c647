#pragma once
// CT in the GUI (issue 8 items 3 and 5, issue 5 item 2): a scan of one snapshot with the
// simulated CT (devices/ct_scanner.h) on a worker thread, the registration that seed 003
// (section III-B) does with it, and the resampling of the volume on the slice planes.
//
// Registration chain (seed 003, Fig. 5): the EM tracker measures in its own frame (the world
// of the simulation here); F_w is EM reference 0's frame; F_c the CT image. The markers are
// segmented in the scan (F_c), their positions in F_w come from the measured reference poses
// and each holder's layout, ICP gives T_w_c with the RMS of eq. (12). Then
//   T_c_tracker = T_w_c^-1 * T_tracker_ref0^-1
// maps any point the devices report (EM tip samples, the robot's base, the planned entry and
// target) into the CT frame: the *estimated* chain, never the scanner's true pose, so the
// registration error shows on the slices as it does in seed 001's Fig. 9. The slice views
// draw in "registered tracker" coordinates: a picture point q shows the CT at T_c_tracker * q.

#include <Eigen/Core>
#include <atomic>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "app/scenario.h"
#include "app/session.h"
#include "devices/ct_scanner.h"
#include "sim/core/pose.h"
#include "sim/snapshot.h"

namespace acus::app {

/// A finished scan with its registration.
struct CtImage {
  std::shared_ptr<const devices::CtVolume> volume;  // null: the scan failed (see error)
  std::string label;          // "pre-op, t = 0.00 s" or "t = 3.20 s"
  double scene_time = 0.0;    // simulated time of the scanned snapshot [s]
  double seconds = 0.0;       // wall time of the scan, segmentation and ICP [s]
  int markers_found = 0;      // segmented markers
  int markers_expected = 0;   // markers of the holders (from the scenario's layouts)
  bool registered = false;    // ICP converged: the fields below are valid
  Pose T_w_c = Pose::Identity();          // CT -> F_w (ICP, seed 003)
  Pose T_c_tracker = Pose::Identity();    // tracker (world) -> CT, the estimated chain
  double icp_rms = 0.0;       // eq. (12), seed 003 [m]
  int icp_iterations = 0;
  std::string error;          // why there is no volume or no registration ("" when fine)
  Pose scanner_frame = Pose::Identity();  // the scanner's true pose (debug overlay only)
};

/// Scans `scene`, segments the markers and registers CT -> EM over them. `references` are the
/// measured poses of the EM reference sensors (tracker frame), one per holder of the
/// scenario's `[devices.ct]`; empty or too few: the scan is kept without a registration and
/// `error` says why. `progress` as CtScanner::scan's (it may throw to cancel).
CtImage scan_and_register(const sim::Snapshot& scene, const Scenario& scenario,
                          const std::vector<Pose>& references, const std::string& label,
                          const devices::CtProgress& progress = {});

/// The EM reference poses measured so far (tracker frame), in order, up to the first never
/// measured: what scan_and_register() registers against.
std::vector<Pose> measured_references(const DevicesView& devices);

/// Runs scan_and_register() on a worker thread; the UI polls it. A new scan replaces the
/// old one when it finishes; a scan running when the object is destroyed is cancelled.
class CtScanJob {
 public:
  CtScanJob() = default;
  ~CtScanJob();
  CtScanJob(const CtScanJob&) = delete;
  CtScanJob& operator=(const CtScanJob&) = delete;

  /// Starts a scan of a copy of `scene`; false (nothing started) while one is running.
  bool start(const sim::Snapshot& scene, const Scenario& scenario,
             const std::vector<Pose>& references, const std::string& label);
  /// Asks the running scan to stop (it ends at its next progress report).
  void cancel() { cancel_ = true; }
  bool busy() const { return busy_; }
  /// Fraction done in [0, 1] and the stage's name, while busy.
  double progress() const { return progress_; }
  std::string stage() const;
  /// Takes a finished scan (UI thread); true when one arrived since the last call. A
  /// cancelled scan yields nothing.
  bool poll();
  /// The newest finished scan (after poll()); null before the first.
  const std::shared_ptr<const CtImage>& image() const { return image_; }

 private:
  void join();
  std::thread worker_;
  std::atomic<bool> busy_{false};
  std::atomic<bool> cancel_{false};
  std::atomic<double> progress_{0.0};
  mutable std::mutex mutex_;   // guards stage_ and done_
  std::string stage_;
  std::shared_ptr<const CtImage> done_;
  std::shared_ptr<const CtImage> image_;
};

/// A slice plane in tracker (world) coordinates: points origin + x right + y up [m];
/// `normal` is right x up or its opposite (the side the off-plane distances count from).
struct SlicePlane {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  Eigen::Vector3d right = Eigen::Vector3d::UnitX();
  Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  Eigen::Vector3d normal = Eigen::Vector3d::UnitY();
  /// Picture coordinates (x right, y up) of a point, and the point of picture coordinates.
  Eigen::Vector2d to_plane(const Eigen::Vector3d& p) const {
    return {(p - origin).dot(right), (p - origin).dot(up)};
  }
  Eigen::Vector3d to_world(double x, double y) const { return origin + x * right + y * up; }
  double distance(const Eigen::Vector3d& p) const { return (p - origin).dot(normal); }
};

/// The axial (normal_axis 1: the plane y = centre_y, x to the right) or sagittal (0: x =
/// centre_x, y to the right) plane through `centre`, z up.
SlicePlane axis_plane(int normal_axis, const Eigen::Vector3d& centre);

/// The plane along the needle: through the entry point `entry`, containing the insertion
/// direction `direction` and the measured tip `tip` (the needle's axis from the entry to the
/// tip); when the tip is within 1 mm of the insertion line (a straight needle) the plane of
/// the direction and the base's x axis `bevel_side` (towards the bevel: the plane a bevel tip
/// bends in). Up is -direction (depth downwards), right across it.
SlicePlane needle_plane(const Eigen::Vector3d& entry, const Eigen::Vector3d& direction,
                        const std::optional<Eigen::Vector3d>& tip, const Eigen::Vector3d& bevel_side);

/// The CT number at a point of F_c by trilinear interpolation [HU]; `outside` beyond the grid.
double sample_hu(const devices::CtVolume& v, const Eigen::Vector3d& p_c, double outside);

/// Grey levels (0-255, row 0 at the top) of a width x height picture of `plane` covering x in
/// [x0, x1] and y in [y0, y1] (pixel centres), the CT seen through `T_c_tracker`, with the
/// window/level map grey = 255 (hu - (level - window/2)) / window clamped [HU].
std::vector<uint8_t> slice_grey(const devices::CtVolume& v, const Pose& T_c_tracker,
                                const SlicePlane& plane, double x0, double x1, double y0,
                                double y1, int width, int height, double level, double window);

}  // namespace acus::app
