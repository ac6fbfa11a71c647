#pragma once
// Simulated 2-D B-mode ultrasound probe (issue 8 item 2; seed 004, "Ultrasound-based needle
// tracking": a transducer placed perpendicular to the needle images its cross-section and is
// moved along the insertion axis to keep the tip in the image, at 25 Hz).
//
// Geometry. The image plane is perpendicular to the insertion axis n (the scenario's
// [procedure] direction, not the bending tip's tangent: a needle at a few degrees to the axis is
// cut a little obliquely, as in the seed). The probe's face lies on a line parallel to n at
// `standoff` from the axis, on the side opposite the beam direction b (⊥ n): the beam looks at
// the axis through the tissue, as the seed's transducer does through the phantom's side. Image
// frame F_u: origin at the face's centre, x = lateral u = n × b, y = beam b (image depth),
// z = n. Pixel (col, row) has its centre at lateral (col + 0.5) p − width / 2 and depth
// (row + 0.5) p for pixel size p.
//
// Following the tip. With `follow_tip` (default) the plane sits `lag` (0.5 mm) behind the true
// tip along n at every frame: it cuts the full shaft just behind the bevel, so the needle's
// cross-section is a whole disc, and a detector adds `lag` along n to its in-plane point (the
// seed's robot moves the transducer with the insertion velocity corrected by the tip's
// velocity; its positioning error along n is `placement_noise`, Gaussian per frame, which the
// tracker does not know: the out-of-plane error comes from it and from the needle's tilt).
// Without `follow_tip` the plane stays at `plane_position` along the axis from
// `axis_origin`. The needle leaves the image when the plane is more than a few slice
// thicknesses ahead of the tip (nothing crosses it), or when the needle crosses the plane
// outside the field of view; a detector then finds nothing.
//
// Image formation, per frame (amplitudes are fractions of the display's full scale, 8-bit gray
// = 255 × amplitude, clipped):
//   tissue   E_layer × S × a(d): E_layer the echogenicity of the tissue layer under the pixel
//            (per-layer key, 0 outside the tissue), S fully developed speckle: the magnitude of
//            a seeded circular complex Gaussian field low-passed by the PSF (Gaussian, axial and
//            lateral standard deviations), scaled to unit mean — so S is Rayleigh distributed with
//            mean 1 and standard deviation √(4/π − 1) ≈ 0.523 whatever the PSF; a(d) the
//            residual round-trip attenuation after time-gain compensation,
//            10^(−attenuation × d / 20) with d the image depth;
//   needle   a specular reflector, seen only where it lies in tissue (no coupling through air):
//            the needle's cross-section (discs of its radius around the
//            points where its axis crosses the elevation beam, weighted by the Gaussian
//            elevation profile of FWHM `slice_thickness`), blurred by the PSF, × E_needle × a(d),
//            plus `reverberations` copies each one needle diameter deeper and `reverberation_
//            decay` times fainter (the comet tail);
//   noise    additive Gaussian electronic noise of `noise` gray levels.

#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <random>
#include <vector>

#include "sim/core/pose.h"
#include "sim/model.h"
#include "sim/snapshot.h"

namespace acus::devices {

/// The default echogenicity of a layer: 0.2 for soft tissue (gelatin with 1 % silica, seed 004),
/// 0.6 for a rigid layer (bone reflects strongly). A scenario's `echogenicity` key wins.
double default_layer_echogenicity(const sim::Material& m);

/// Probe and image settings (SI units; amplitudes as fractions of full scale).
struct UltrasoundParams {
  double rate = 25.0;          // frame rate [Hz] (seed 004)
  double pixel_size = 0.1e-3;  // square pixel edge [m]
  double width = 40e-3;        // lateral field of view [m] (a 40 mm linear array)
  double depth = 40e-3;        // imaging depth [m]
  Eigen::Vector3d axis_origin = Eigen::Vector3d::Zero();      // a point of the insertion axis
                                                              // (the entry point) [m]
  Eigen::Vector3d axis = -Eigen::Vector3d::UnitZ();           // insertion axis n (unit)
  Eigen::Vector3d beam_direction = Eigen::Vector3d::UnitY();  // b, made ⊥ n (unit)
  std::optional<double> standoff;   // face-to-axis distance [m]; absent: the tissue's rest box
                                    // face on the −b side (the probe touches the phantom)
  bool follow_tip = true;           // the plane follows the tip (else it stays at plane_position)
  double lag = 0.5e-3;              // plane this far behind the tip along n when following [m]
  double plane_position = 0.0;      // plane position along n from axis_origin, not following [m]
  double placement_noise = 0.2e-3;  // the probe robot's positioning error along n, standard
                                    // deviation per frame, unknown to the tracker [m]
  double slice_thickness = 1.0e-3;  // elevational beam width, FWHM [m]
  double psf_axial = 0.1e-3;        // PSF standard deviation along the beam [m]
  double psf_lateral = 0.2e-3;      // PSF standard deviation across the beam [m]
  std::vector<double> layer_echogenicity;  // per tissue layer (missing: 0.2)
  double needle_echogenicity = 2.0;        // the needle's echo (saturates the display)
  int reverberations = 4;                  // comet-tail copies below the needle
  double reverberation_decay = 0.5;        // amplitude ratio of successive copies
  double attenuation = 1.0;                // residual round-trip attenuation [dB/cm of depth]
  bool speckle = true;                     // false: tissue is E × a(d) without speckle
  double noise = 2.0;  // additive Gaussian noise, standard deviation [gray levels]
  uint64_t seed = 1;   // speckle and noise seed (deterministic)
};

/// Checks settings (from outside); returns "" or what is wrong, naming the field.
std::string check_ultrasound(const UltrasoundParams& p);

/// An 8-bit gray image, row-major (row 0 at the probe's face).
struct UltrasoundImage {
  int cols = 0, rows = 0;
  double pixel_size = 0.1e-3;  // [m]
  std::vector<uint8_t> gray;   // rows × cols
  uint8_t at(int col, int row) const { return gray[static_cast<size_t>(row) * cols + col]; }
};

/// What the simulation knew when the frame was made (for errors against the truth).
struct UltrasoundTruth {
  Eigen::Vector3d tip = Eigen::Vector3d::Zero();  // true tip, world [m]
  bool needle_crosses = false;  // the needle's axis crosses the image plane inside the image
  Eigen::Vector2d crossing_pixel = Eigen::Vector2d::Zero();  // (col, row) of that point,
                                                             // continuous (centre of pixel 0: 0)
  Eigen::Vector3d crossing = Eigen::Vector3d::Zero();        // that point, world [m]
};

/// One time-stamped frame.
struct UltrasoundFrame {
  double time = 0.0;                // acquisition time [s]
  Pose probe = Pose::Identity();    // world pose of the image frame F_u
  double lag = 0.0;                 // the plane's distance behind the tip when following [m],
                                    // else 0 (what the tracker's robot knows)
  double width = 0.0, depth = 0.0;  // field of view [m]
  UltrasoundImage image;
  UltrasoundTruth truth;
};

/// Image point (lateral, depth) in F_u [m] of a continuous pixel position (col, row).
Eigen::Vector2d pixel_to_image(const UltrasoundFrame& f, const Eigen::Vector2d& pixel);
/// World point of a continuous pixel position (in the image plane).
Eigen::Vector3d pixel_to_world(const UltrasoundFrame& f, const Eigen::Vector2d& pixel);
/// Continuous pixel position of a world point projected on the image plane.
Eigen::Vector2d world_to_pixel(const UltrasoundFrame& f, const Eigen::Vector3d& p);

/// The probe: renders frames from snapshots and samples them at its frame rate.
class UltrasoundProbe {
 public:
  explicit UltrasoundProbe(const UltrasoundParams& params);

  /// The world pose of F_u for `world` (where the probe is for this snapshot).
  Pose probe_pose(const sim::Snapshot& world) const;

  /// Renders the frame of `world` now (advances the noise streams).
  UltrasoundFrame render(const sim::Snapshot& world);

  /// Renders a frame when a frame instant has passed since the last one, else nullopt (also
  /// when the snapshot has no needle).
  std::optional<UltrasoundFrame> sample(const sim::Snapshot& world);

  const UltrasoundParams& params() const { return params_; }

 private:
  UltrasoundParams params_;
  std::mt19937_64 rng_;                               // speckle and noise (one draw per frame)
  std::mt19937_64 placement_rng_;                     // placement errors
  std::normal_distribution<double> gauss_{0.0, 1.0};  // with placement_rng_ only
  double next_time_ = 0.0;
};

}  // namespace acus::devices
