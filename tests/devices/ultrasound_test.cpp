// The simulated ultrasound probe (issue 8 item 2): image geometry against a hand computation,
// speckle statistics against the Rayleigh model, the depth attenuation's closed form, the
// per-layer echogenicity, and a plane that leaves the needle.

#include "devices/ultrasound.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <memory>
#include <vector>

#include "sim/box_phantom.h"

namespace acus::devices {
namespace {

constexpr double kMm = 1e-3;
constexpr double kPi = 3.14159265358979323846;

// A two-layer box phantom 20 x 20 x 10 mm (x, y in [-10, 10] mm, z in [-10, 0] mm), the layers
// 5 mm each, at rest, with a straight vertical needle of radius 0.25 mm at (x0, y0) whose tip is
// at depth `tip_z` (the needle comes down from z = +5 mm); `tilt` leans it towards +x [rad].
sim::Snapshot scene(double x0, double y0, double tip_z, double tilt = 0.0) {
  sim::BoxPhantomParams bp;
  bp.size = Eigen::Vector3d(20, 20, 10) * kMm;
  bp.layer_thickness = {5 * kMm, 5 * kMm};
  bp.element_size = 4 * kMm;
  bp.refined_size = 2 * kMm;
  bp.refine_radius = 2 * kMm;
  bp.depth_size = 2.5 * kMm;
  const sim::TetMesh mesh = sim::make_box_phantom(bp);
  auto topo = std::make_shared<sim::SurfaceTopology>();
  topo->tets = mesh.tets;
  topo->tet_layer = mesh.tet_layer;
  sim::Snapshot s;
  s.topology = topo;
  for (int n = 0; n < mesh.nodes.cols(); ++n) s.nodes.push_back(mesh.nodes.col(n).cast<float>());
  s.box_min = Eigen::Vector3d(-10, -10, -10) * kMm;
  s.box_max = Eigen::Vector3d(10, 10, 0) * kMm;
  const Eigen::Vector3d tip(x0, y0, tip_z);
  const Eigen::Vector3d up(-std::sin(tilt), 0.0, std::cos(tilt));  // from the tip to the base
  const double length = 5 * kMm - tip_z;
  for (int i = 0; i <= 20; ++i) {
    s.needle.push_back((tip + up * length * (1.0 - i / 20.0)).cast<float>());
  }
  s.needle_tip = s.needle.back().cast<double>();
  s.needle_radius = 0.25e-3f;
  return s;
}

// 20 x 20 mm image of 0.1 mm pixels; the probe on the phantom's y = -10 mm face looking at +y.
UltrasoundParams ideal_params() {
  UltrasoundParams p;
  p.width = 20 * kMm;
  p.depth = 20 * kMm;
  p.speckle = false;
  p.noise = 0.0;
  p.attenuation = 0.0;
  p.reverberations = 0;
  p.placement_noise = 0.0;
  p.layer_echogenicity = {0.1, 0.32};
  return p;
}

TEST(Ultrasound, ANeedleAtAKnownPositionAppearsAtTheHandComputedPixel) {
  const double x0 = 1.23 * kMm, y0 = -2.34 * kMm;
  UltrasoundProbe probe(ideal_params());
  const UltrasoundFrame f = probe.render(scene(x0, y0, -6 * kMm));
  ASSERT_EQ(f.image.cols, 200);
  ASSERT_EQ(f.image.rows, 200);
  // by hand: b = +y, n = -z, u = b x n = -x; the face is on the y = -10 mm face (standoff
  // 10 mm), the plane 0.5 mm behind the tip (z = -5.5 mm). Lateral -x0 → col =
  // (-1.23 + 10) / 0.1 - 0.5 = 87.2; depth y0 + 10 mm = 7.66 mm → row = 76.6 - 0.5 = 76.1.
  // (tolerances: the snapshot's needle is single precision, ~1e-9 m here)
  EXPECT_LT((f.probe.translation() - Eigen::Vector3d(0, -10, -5.5) * kMm).norm(), 1e-8);
  ASSERT_TRUE(f.truth.needle_crosses);
  EXPECT_NEAR(f.truth.crossing_pixel.x(), 87.2, 1e-4);
  EXPECT_NEAR(f.truth.crossing_pixel.y(), 76.1, 1e-4);
  EXPECT_NEAR(world_to_pixel(f, Eigen::Vector3d(x0, y0, -3 * kMm)).x(), 87.2, 1e-4);
  EXPECT_LT(
      (pixel_to_world(f, Eigen::Vector2d(87.2, 76.1)) - Eigen::Vector3d(x0, y0, -5.5 * kMm)).norm(),
      1e-8);
  // the image: the brightness-weighted centroid of the pixels above the tissue's level (layer
  // 2 at 0.32 → 82 gray) lies within a pixel of the hand-computed one
  double sw = 0.0, sc = 0.0, sr = 0.0;
  for (int r = 0; r < f.image.rows; ++r) {
    for (int c = 0; c < f.image.cols; ++c) {
      const double w = f.image.at(c, r) - 82.0;
      if (w <= 10.0) continue;
      sw += w;
      sc += w * c;
      sr += w * r;
    }
  }
  ASSERT_GT(sw, 0.0);
  EXPECT_NEAR(sc / sw, 87.2, 1.0);
  EXPECT_NEAR(sr / sw, 76.1, 1.0);
  EXPECT_EQ(f.image.at(87, 76), 255);  // the needle saturates (echogenicity 2)
  // outside the tissue (deeper than the y = +10 mm face: rows from 200) there is nothing; the
  // lower layer's echogenicity fills the rest: 0.32 × 255 = 81.6 → 82 (no speckle, no noise)
  EXPECT_EQ(f.image.at(10, 10), 82);
}

TEST(Ultrasound, EachLayerHasItsEchogenicityAndDepthAttenuatesAsTheModelSays) {
  UltrasoundParams p = ideal_params();
  p.follow_tip = false;
  p.plane_position = 2.5 * kMm;  // z = -2.5 mm: the upper layer
  p.attenuation = 3.0;           // dB / cm
  UltrasoundProbe probe(p);
  const UltrasoundFrame f = probe.render(scene(8 * kMm, 8 * kMm, -1 * kMm));
  // closed form: gray(row) = round(255 × 0.1 × 10^(−3 × d[cm] / 20)), d = (row + 0.5) × 0.01 cm
  int mismatches = 0;
  for (int r = 0; r < 190; ++r) {
    const double want = 255.0 * 0.1 * std::pow(10.0, -3.0 * (r + 0.5) * 0.01 / 20.0);
    mismatches += std::abs(f.image.at(50, r) - want) > 0.5 + 1e-9;
  }
  EXPECT_EQ(mismatches, 0);
  // beyond the phantom's far face (depth > 20 mm would be rows >= 200): a wider image
  p.depth = 25 * kMm;
  UltrasoundProbe deep(p);
  const UltrasoundFrame g = deep.render(scene(8 * kMm, 8 * kMm, -1 * kMm));
  EXPECT_EQ(g.image.at(50, 220), 0);
  EXPECT_FALSE(g.truth.needle_crosses);  // the needle's tip is above the plane
}

TEST(Ultrasound, SpeckleOfAHomogeneousRegionIsRayleighWithUnitMeanTimesTheEchogenicity) {
  UltrasoundParams p = ideal_params();
  p.speckle = true;
  p.layer_echogenicity = {0.3, 0.3};
  p.seed = 7;
  UltrasoundProbe probe(p);
  // needle outside the field (x = 9.9 mm lies in the first 2 columns, left out below)
  const UltrasoundFrame f = probe.render(scene(9.9 * kMm, 9.9 * kMm, -6 * kMm));
  double s = 0.0, s2 = 0.0;
  int below = 0, n = 0;
  const double mean_model = 255.0 * 0.3;
  for (int r = 10; r < 190; ++r) {
    for (int c = 10; c < 190; ++c) {
      const double v = f.image.at(c, r);
      s += v;
      s2 += v * v;
      below += v < mean_model;
      ++n;
    }
  }
  const double mean = s / n, sd = std::sqrt(s2 / n - mean * mean);
  // Rayleigh of unit mean: std √(4/π − 1) = 0.5227, P(S < 1) = 1 − exp(−π/4) = 0.5441; with
  // the PSF (2 × 1 pixels) about 1000 independent cells in 180², so the mean is known to
  // ~2 % (1σ) and the tolerances are about 3σ
  EXPECT_NEAR(mean / mean_model, 1.0, 0.05);
  EXPECT_NEAR(sd / mean, std::sqrt(4.0 / kPi - 1.0), 0.03);
  EXPECT_NEAR(static_cast<double>(below) / n, 1.0 - std::exp(-kPi / 4.0), 0.03);
  // the same seed gives the same image; the next frame another speckle realisation
  UltrasoundProbe again(p);
  EXPECT_EQ(again.render(scene(9.9 * kMm, 9.9 * kMm, -6 * kMm)).image.gray, f.image.gray);
  EXPECT_NE(probe.render(scene(9.9 * kMm, 9.9 * kMm, -6 * kMm)).image.gray, f.image.gray);
}

TEST(Ultrasound, FramesComeAtTheFrameRateAndAPlaneAheadOfTheTipShowsNoNeedle) {
  UltrasoundParams p = ideal_params();
  UltrasoundProbe probe(p);
  sim::Snapshot s = scene(0, 0, -6 * kMm);
  int frames = 0;
  for (int i = 0; i <= 100; ++i) {  // 1 s at 100 Hz → 25 frames at 25 Hz (t = 0 ... 0.96 s)
    s.time = 0.01 * i;
    frames += probe.sample(s).has_value();
  }
  EXPECT_EQ(frames, 26);  // instants 0, 0.04, ..., 1.00
  // the plane 2 mm ahead of the tip (4.7 σ of the 1 mm slice): nothing of the needle
  p.follow_tip = false;
  p.plane_position = 8 * kMm;
  UltrasoundProbe fixed(p);
  const UltrasoundFrame f = fixed.render(s);
  EXPECT_FALSE(f.truth.needle_crosses);
  int bright = 0;
  for (uint8_t v : f.image.gray) bright += v > 100;
  EXPECT_EQ(bright, 0);
  EXPECT_EQ(check_ultrasound(p), "");  // these settings pass...
  p.beam_direction = p.axis;           // ...this does not
  EXPECT_NE(check_ultrasound(p).find("parallel"), std::string::npos);
}

TEST(Ultrasound, ThePlacementErrorAlongTheAxisHasTheConfiguredStandardDeviation) {
  UltrasoundParams p = ideal_params();
  p.width = p.depth = 1 * kMm;  // 10 x 10 pixels: only the pose matters here
  p.placement_noise = 0.3 * kMm;
  UltrasoundProbe probe(p);
  const sim::Snapshot s = scene(0, 0, -6 * kMm);
  const double nominal = -5.5 * kMm;  // the plane 0.5 mm behind the tip
  double sum = 0.0, sum2 = 0.0;
  const int n = 2000;
  for (int i = 0; i < n; ++i) {
    const double e = probe.render(s).probe.translation().z() - nominal;
    sum += e;
    sum2 += e * e;
  }
  // Gaussian: the sample mean within 3 σ/√n = 0.02 mm of 0, the sample std within ~5 %
  EXPECT_NEAR(sum / n, 0.0, 0.02 * kMm);
  EXPECT_NEAR(std::sqrt(sum2 / n) / (0.3 * kMm), 1.0, 0.05);
}

}  // namespace
}  // namespace acus::devices
