#pragma once
// Needle tip detection in 2-D ultrasound images perpendicular to the needle (issue 8 item 2;
// seed 004, "Ultrasound-based needle tracking": median filtering, thresholding, erosion and
// dilation, at 25 Hz). With OpenCV: median blur → binary threshold → erosion → dilation (an
// opening: it removes speckle blobs smaller than the structuring element and restores the
// needle's) → connected components → the largest blob. Its centroid is the needle's
// cross-section; because the comet tail (reverberation) only extends the blob away from the
// probe, the centroid is taken over the blob's head: the pixels within one needle diameter of
// its shallowest row. The in-plane point goes to the world through the probe pose, and the tip
// is that point moved `lag` along the plane's normal (the probe sits that far behind the tip).

#include <Eigen/Core>
#include <cstdint>
#include <deque>
#include <memory>
#include <optional>
#include <string>

#include "devices/em_tracker.h"
#include "devices/ultrasound.h"

namespace acus::guidance {

/// Detector settings.
struct UsTipDetectionParams {
  int median_kernel = 5;            // median filter aperture [pixels], odd, >= 3
  double threshold = 150.0;         // gray level above which a pixel is needle (after the median)
  int erosion = 3;                  // square structuring element of the erosion [pixels], >= 1
  int dilation = 3;                 // and of the dilation [pixels], >= 1
  int min_area = 4;                 // smallest blob taken for the needle [pixels]
  double needle_diameter = 0.5e-3;  // head of the blob used for the centroid [m]; 0: the whole
                                    // blob (no comet-tail compensation)
};

/// Why a frame gave no tip.
enum class UsTipStatus : uint8_t {
  kFound,
  kNotFound,  // no blob above threshold (needle out of the plane or out of the field of view)
};

/// "FOUND" or "NOT_FOUND".
const char* to_string(UsTipStatus s);

/// One detection.
struct UsTipDetection {
  double time = 0.0;  // frame time [s]
  UsTipStatus status = UsTipStatus::kNotFound;
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();     // centroid (col, row), continuous
  Eigen::Vector3d in_plane = Eigen::Vector3d::Zero();  // that point in the world [m]
  Eigen::Vector3d tip = Eigen::Vector3d::Zero();       // estimated tip, world [m]
  int area = 0;                                        // pixels of the largest blob
  int blobs = 0;                                       // blobs found (before the size filter)
};

/// Detects the needle tip in one frame (uses only the image and the probe's pose and lag).
UsTipDetection detect_us_tip(const devices::UltrasoundFrame& frame,
                             const UsTipDetectionParams& params = {});

/// Detection errors against the simulation's truth over many frames [m].
struct UsTipErrorStats {
  int frames = 0;                                      // frames seen
  int found = 0;                                       // frames with a detection
  int not_found = 0;                                   // frames without
  double sum = 0.0, sum_sq = 0.0, max = 0.0;           // of the 3-D error |tip − truth| [m]
  Eigen::Vector3d axis_sum = Eigen::Vector3d::Zero();  // of |error| per world axis [m]

  /// Adds a frame's detection.
  void add(const UsTipDetection& d, const Eigen::Vector3d& truth_tip);
  double mean() const { return found > 0 ? sum / found : 0.0; }
  /// Population standard deviation of the 3-D error.
  double stddev() const;
  Eigen::Vector3d axis_mean() const {
    return found > 0 ? Eigen::Vector3d(axis_sum / found) : Eigen::Vector3d::Zero();
  }
};

/// Turns detections into tip poses, the form the EM tracker gives (devices::EmSample), so that a
/// method can take its tip from the ultrasound. The image gives no direction: it is the
/// principal axis of the last `window` detected tips (a least-squares line, oriented along the
/// insertion axis) once they span `min_span` along the axis, else the insertion axis.
class UsTipTracker {
 public:
  explicit UsTipTracker(int window = 15, double min_span = 1e-3)
      : window_(window), min_span_(min_span) {}

  /// The tip pose of a detection (nullopt when it found nothing); `axis`: insertion axis (unit).
  std::optional<devices::EmSample> update(const UsTipDetection& d, const Eigen::Vector3d& axis);

 private:
  int window_;
  double min_span_;                     // [m]
  std::deque<Eigen::Vector3d> recent_;  // last detected tips, oldest first [m]
};

/// A method's tip from the simulated ultrasound (issue 8; seed 004's tip tracking): the probe's
/// frames at its rate (simulated time), the tip detected in each (detect_us_tip), its direction
/// from the recent detections (UsTipTracker), and the detection errors against the truth. Until
/// the first detection (the needle outside the tissue is not imaged) the tip is the robot's
/// kinematic one: base × (0, 0, needle length), a straight needle along the base's z axis.
/// After it, a frame without a detection gives no new sample (the method sees the tip age
/// grow, as at an EM dropout). Used by the experiments' truth world and by the app's session.
class UsTipSource {
 public:
  UsTipSource(const devices::UltrasoundParams& probe, const UsTipDetectionParams& detection);
  ~UsTipSource();
  UsTipSource(UsTipSource&&) noexcept;
  UsTipSource& operator=(UsTipSource&&) noexcept;

  /// After each step: a tip sample when a frame was due and gave one (or the kinematic tip
  /// before the first detection), else nullopt. `base`: the robot's needle base pose;
  /// `needle_length` [m]; `axis`: the insertion axis (unit).
  std::optional<devices::EmSample> sample(const sim::Snapshot& snap, const Pose& base,
                                          double needle_length, const Eigen::Vector3d& axis);
  /// The detection errors against the truth so far.
  const UsTipErrorStats& errors() const { return errors_; }
  /// True once the needle has been detected in a frame.
  bool seen() const { return seen_; }

 private:
  std::unique_ptr<devices::UltrasoundProbe> probe_;
  UsTipDetectionParams detection_;
  UsTipTracker tracker_;
  UsTipErrorStats errors_;
  bool seen_ = false;
};

}  // namespace acus::guidance
