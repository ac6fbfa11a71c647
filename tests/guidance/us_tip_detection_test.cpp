// Tip detection in the simulated ultrasound (issue 8 item 2; seed 004: median filter,
// threshold, erosion, dilation): the error on noisy images with fixed seeds, and "not found"
// when the needle leaves the plane.

#include "guidance/us_tip_detection.h"

#include <gtest/gtest.h>

#include <cmath>
#include <memory>

#include "sim/box_phantom.h"

namespace acus::guidance {
namespace {

constexpr double kMm = 1e-3;

// A homogeneous box phantom 20 x 20 x 10 mm (x, y in [-10, 10] mm, z in [-10, 0] mm) with a
// straight needle of radius 0.25 mm whose tip is at (x0, y0, tip_z), leaning by `tilt` towards
// +x (the needle comes down from z = +5 mm).
sim::Snapshot scene(double x0, double y0, double tip_z, double tilt) {
  sim::BoxPhantomParams bp;
  bp.size = Eigen::Vector3d(20, 20, 10) * kMm;
  bp.layer_thickness = {10 * kMm};
  bp.element_size = 4 * kMm;
  bp.refined_size = 4 * kMm;
  bp.refine_radius = 2 * kMm;
  bp.depth_size = 4 * kMm;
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
  const Eigen::Vector3d up(-std::sin(tilt), 0.0, std::cos(tilt));
  const double length = 5 * kMm - tip_z;
  for (int i = 0; i <= 20; ++i)
    s.needle.push_back((tip + up * length * (1.0 - i / 20.0)).cast<float>());
  s.needle_tip = s.needle.back().cast<double>();
  s.needle_radius = 0.25e-3f;
  return s;
}

devices::UltrasoundParams probe_params() {
  devices::UltrasoundParams p;  // the defaults: speckle, noise, comet tail, attenuation
  p.width = 20 * kMm;
  p.depth = 20 * kMm;
  p.seed = 11;
  p.placement_noise = 0.0;  // the detector's error alone (the probe robot's is tested apart)
  return p;
}

TEST(UsTipDetection, FindsTheTipOnNoisyImagesWithinTheBound) {
  // 40 frames, the tip at different places in the plane, a needle leaning by 0 to 6 degrees.
  // The bound: the in-plane centroid is within a pixel (0.1 mm) of the crossing (threshold and
  // opening of a blob symmetric about it, the comet tail cut off by the head rule; speckle
  // above threshold is removed by the median and the opening), and the out-of-plane step adds
  // lag × tan(tilt) = 0.5 mm × tan 6° = 0.05 mm: |error| < 0.1 √2 + 0.05 ≈ 0.2 mm.
  devices::UltrasoundProbe probe(probe_params());
  UsTipErrorStats stats;
  for (int i = 0; i < 40; ++i) {
    const double x0 = (-6.0 + 0.31 * i) * kMm, y0 = (5.0 - 0.27 * i) * kMm;
    const double tilt = (i % 7) * 1.0 * 3.14159265358979 / 180.0;
    const sim::Snapshot s = scene(x0, y0, (-3.0 - 0.1 * i) * kMm, tilt);
    const devices::UltrasoundFrame f = probe.render(s);
    const UsTipDetection d = detect_us_tip(f);
    ASSERT_EQ(d.status, UsTipStatus::kFound) << "frame " << i;
    EXPECT_EQ(d.area > 0, true);
    stats.add(d, s.needle_tip);
    EXPECT_LT((d.tip - s.needle_tip).norm(), 0.2 * kMm) << "frame " << i;
  }
  EXPECT_EQ(stats.found, 40);
  EXPECT_LT(stats.mean(), 0.12 * kMm);
  EXPECT_LT(stats.max, 0.2 * kMm);
  std::printf("detection error over 40 frames: mean %.3f mm, std %.3f mm, max %.3f mm\n",
              stats.mean() / kMm, stats.stddev() / kMm, stats.max / kMm);
}

TEST(UsTipDetection, WithoutTheHeadRuleTheCometTailPullsTheCentroidDeeper) {
  devices::UltrasoundProbe probe(probe_params());
  const sim::Snapshot s = scene(1 * kMm, 0, -5 * kMm, 0.0);
  const devices::UltrasoundFrame f = probe.render(s);
  UsTipDetectionParams whole;
  whole.needle_diameter = 0.0;
  const UsTipDetection head = detect_us_tip(f), all = detect_us_tip(f, whole);
  ASSERT_EQ(head.status, UsTipStatus::kFound);
  ASSERT_EQ(all.status, UsTipStatus::kFound);
  // the first reverberation (half the needle's echo, still above threshold) lies one diameter
  // (5 pixels) below: the whole blob's centroid is deeper than the head's
  std::printf("rows: crossing %.2f, head centroid %.2f, whole blob %.2f\n",
              f.truth.crossing_pixel.y(), head.pixel.y(), all.pixel.y());
  EXPECT_GT(all.pixel.y() - head.pixel.y(), 0.5);
  EXPECT_LT(std::abs(head.pixel.y() - f.truth.crossing_pixel.y()),
            std::abs(all.pixel.y() - f.truth.crossing_pixel.y()));
  EXPECT_NEAR(head.pixel.y(), f.truth.crossing_pixel.y(), 1.0);
  EXPECT_NEAR(head.pixel.x(), f.truth.crossing_pixel.x(), 1.0);
}

TEST(UsTipDetection, NotFoundWhenTheNeedleIsOutOfThePlaneOrTheField) {
  devices::UltrasoundParams p = probe_params();
  p.follow_tip = false;
  p.plane_position = 6 * kMm;  // z = -6 mm, the tip at -4 mm: 2 mm ahead of it
  devices::UltrasoundProbe fixed(p);
  const devices::UltrasoundFrame f = fixed.render(scene(0, 0, -4 * kMm, 0.0));
  EXPECT_FALSE(f.truth.needle_crosses);
  EXPECT_EQ(detect_us_tip(f).status, UsTipStatus::kNotFound);
  // the tip reaching the plane: found again
  const devices::UltrasoundFrame g = fixed.render(scene(0, 0, -7 * kMm, 0.0));
  EXPECT_EQ(detect_us_tip(g).status, UsTipStatus::kFound);
  // following, but the needle outside the 8 mm wide field of view (x = 6 mm)
  devices::UltrasoundParams narrow = probe_params();
  narrow.width = 8 * kMm;
  devices::UltrasoundProbe probe(narrow);
  const devices::UltrasoundFrame h = probe.render(scene(6 * kMm, 0, -5 * kMm, 0.0));
  EXPECT_FALSE(h.truth.needle_crosses);
  EXPECT_EQ(detect_us_tip(h).status, UsTipStatus::kNotFound);
  // following, but the tip still above the phantom (no acoustic coupling in air)
  const devices::UltrasoundFrame a = probe.render(scene(0, 0, 2 * kMm, 0.0));
  EXPECT_EQ(detect_us_tip(a).status, UsTipStatus::kNotFound);
  UsTipErrorStats stats;
  stats.add(detect_us_tip(h), Eigen::Vector3d::Zero());
  EXPECT_EQ(stats.not_found, 1);
  EXPECT_EQ(stats.found, 0);
}

}  // namespace
}  // namespace acus::guidance
