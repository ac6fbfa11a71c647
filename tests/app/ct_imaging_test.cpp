// app/ct_imaging.h: the GUI's CT scan, registration chain and slice resampling. Checked
// against closed forms (trilinear interpolation reproduces linear fields, the window/level
// map), the scanner's true pose (the estimated chain against it), and the failure messages.

#include "app/ct_imaging.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <random>
#include <thread>

#include "app/scenario.h"
#include "app/session.h"

namespace acus::app {
namespace {

devices::CtVolume linear_volume(const Eigen::Vector3d& gradient, double offset) {
  devices::CtVolume v;
  v.dims = Eigen::Vector3i(12, 10, 8);
  v.spacing = Eigen::Vector3d(0.5e-3, 0.7e-3, 1.0e-3);
  v.origin = Eigen::Vector3d(-2e-3, 1e-3, -3e-3);
  v.hu.resize(static_cast<size_t>(v.dims.prod()));
  for (int k = 0; k < v.dims.z(); ++k) {
    for (int j = 0; j < v.dims.y(); ++j) {
      for (int i = 0; i < v.dims.x(); ++i) {
        v.hu[v.index(i, j, k)] = static_cast<int16_t>(std::lround(offset + gradient.dot(v.centre(i, j, k) - v.origin)));
      }
    }
  }
  return v;
}

TEST(CtImaging, TrilinearSamplingReproducesALinearField) {
  // whole HU per voxel step (2, -3, 5), so the stored int16 values are exact
  const Eigen::Vector3d gradient(2.0 / 0.5e-3, -3.0 / 0.7e-3, 5.0 / 1.0e-3);  // [HU/m]
  const devices::CtVolume v = linear_volume(gradient, 100.0);
  std::mt19937 rng(3);
  const Eigen::Vector3d lo = v.origin, hi = v.centre(v.dims.x() - 1, v.dims.y() - 1, v.dims.z() - 1);
  for (int n = 0; n < 200; ++n) {
    Eigen::Vector3d p;
    for (int d = 0; d < 3; ++d) {
      p[d] = std::uniform_real_distribution<double>(lo[d], hi[d] - 1e-9)(rng);
    }
    EXPECT_NEAR(sample_hu(v, p, -1000.0), 100.0 + gradient.dot(p - v.origin), 1e-6) << p.transpose();
  }
  // outside the grid: the given value
  EXPECT_EQ(sample_hu(v, lo - Eigen::Vector3d(1e-4, 0, 0), -777.0), -777.0);
  EXPECT_EQ(sample_hu(v, hi + Eigen::Vector3d(0, 0, 1e-4), -777.0), -777.0);
}

TEST(CtImaging, SliceGreyAppliesTheWindowAndLevel) {
  const devices::CtVolume v = linear_volume(Eigen::Vector3d::Zero(), 40.0);  // 40 HU everywhere
  SlicePlane plane = axis_plane(1, Eigen::Vector3d(0.5e-3, 4e-3, 0.0));
  // a picture inside the volume: x in [-1, 3] mm, z in [-2, 2] mm
  const auto grey = slice_grey(v, Pose::Identity(), plane, -1.5e-3, 2.5e-3, -2e-3, 2e-3, 8, 6, 40.0, 400.0);
  ASSERT_EQ(grey.size(), 48u);
  // 255 (40 - (40 - 200)) / 400 = 127.5 -> 128
  for (uint8_t g : grey) EXPECT_EQ(g, 128);
  // a level of 240 puts 40 HU at the bottom of the window: black; -160: white
  for (uint8_t g : slice_grey(v, Pose::Identity(), plane, -1.5e-3, 2.5e-3, -2e-3, 2e-3, 4, 4, 240.0, 400.0)) {
    EXPECT_EQ(g, 0);
  }
  for (uint8_t g : slice_grey(v, Pose::Identity(), plane, -1.5e-3, 2.5e-3, -2e-3, 2e-3, 4, 4, -160.0, 400.0)) {
    EXPECT_EQ(g, 255);
  }
  // the chain moves the picture: 50 mm away it samples air (outside), black
  Pose far = Pose::Identity();
  far.translation() = Eigen::Vector3d(0.05, 0, 0);
  for (uint8_t g : slice_grey(v, far, plane, -1.5e-3, 2.5e-3, -2e-3, 2e-3, 4, 4, 40.0, 400.0)) EXPECT_EQ(g, 0);
}

TEST(CtImaging, NeedlePlaneContainsTheAxisAndTheMeasuredTip) {
  const Eigen::Vector3d entry(1e-3, -2e-3, 0.0), dir(0, 0, -1);
  const Eigen::Vector3d bevel(0, 1, 0);
  // a straight needle: the plane of the axis and the bevel side
  SlicePlane p = needle_plane(entry, dir, Eigen::Vector3d(1e-3, -2e-3, -0.03), bevel);
  EXPECT_NEAR(p.right.dot(bevel), 1.0, 1e-12);
  EXPECT_NEAR(p.up.dot(-dir), 1.0, 1e-12);
  EXPECT_NEAR(p.normal.dot(dir), 0.0, 1e-12);
  // a bent one (3 mm off the line at 30 mm, towards -x, +y): the plane holds the tip
  const Eigen::Vector3d tip = entry + Eigen::Vector3d(-2.4e-3, 1.8e-3, -0.03);
  p = needle_plane(entry, dir, tip, bevel);
  EXPECT_NEAR(p.distance(tip), 0.0, 1e-12);
  EXPECT_NEAR(p.distance(entry + 0.05 * dir), 0.0, 1e-12);
  EXPECT_NEAR(p.right.dot(Eigen::Vector3d(-0.8, 0.6, 0.0)), 1.0, 1e-12);
  const Eigen::Vector2d q = p.to_plane(tip);
  EXPECT_NEAR(q.x(), 3e-3, 1e-12);
  EXPECT_NEAR(q.y(), -0.03, 1e-12);
  EXPECT_NEAR((p.to_world(q.x(), q.y()) - tip).norm(), 0.0, 1e-12);
  // no tip sample yet: the bevel side again
  EXPECT_NEAR(needle_plane(entry, dir, std::nullopt, bevel).right.dot(bevel), 1.0, 1e-12);
}

// The default scenario at 0.1 s (a few EM frames), scanned with 0.6 mm voxels (fast).
struct Scene {
  Scenario scenario;
  std::unique_ptr<Session> session;
};

Scene default_scene(double voxel = 0.6e-3) {
  const ScenarioLoad load = load_scenario(std::string(ACUS_SOURCE_DIR) + "/assets/scenarios/default.toml");
  EXPECT_TRUE(load.ok()) << load.error;
  Scene s;
  s.scenario = *load.scenario;
  s.scenario.ct.voxel_size = voxel;
  std::string error;
  s.session = Session::create(s.scenario, &error);
  EXPECT_TRUE(s.session) << error;
  s.session->run_until(0.1);
  return s;
}

TEST(CtImaging, RegistrationChainAgreesWithTheScannerPose) {
  Scene s = default_scene();
  // a CT frame that is neither the world nor aligned with it
  s.scenario.ct.frame = Pose::Identity();
  s.scenario.ct.frame.linear() = (Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ()) *
                                  Eigen::AngleAxisd(-0.1, Eigen::Vector3d::UnitX())).toRotationMatrix();
  s.scenario.ct.frame.translation() = Eigen::Vector3d(0.004, -0.007, 0.002);
  const std::vector<Pose> refs = measured_references(s.session->status().devices);
  ASSERT_EQ(refs.size(), 3u);
  const CtImage im = scan_and_register(s.session->snapshot(), s.scenario, refs, "test");
  ASSERT_TRUE(im.volume) << im.error;
  EXPECT_EQ(im.markers_expected, 18);
  EXPECT_EQ(im.markers_found, 18);
  ASSERT_TRUE(im.registered) << im.error;
  EXPECT_TRUE(im.error.empty()) << im.error;
  EXPECT_LT(im.icp_rms, 0.5e-3);
  // the estimated tracker -> CT map against the true one (the scanner's pose) over the
  // tissue: within a millimetre (reference noise 0.3 mm RMS, segmentation at 0.6 mm voxels)
  const Pose truth = s.scenario.ct.frame.inverse();
  for (const Eigen::Vector3d& p : {Eigen::Vector3d(0, 0, -0.04), Eigen::Vector3d(0.03, 0.03, 0),
                                  Eigen::Vector3d(-0.03, 0.02, -0.05)}) {
    EXPECT_LT((im.T_c_tracker * p - truth * p).norm(), 1e-3) << p.transpose();
  }
  // negative control: the identity (ignoring the scanner's pose) is far off
  EXPECT_GT((Eigen::Vector3d(0, 0, -0.04) - truth * Eigen::Vector3d(0, 0, -0.04)).norm(), 5e-3);
  // the target's CT number through the chain: soft tissue (40 HU, noise 20 HU)
  const double hu = sample_hu(*im.volume, im.T_c_tracker * s.scenario.targets.front().position, -1000.0);
  EXPECT_NEAR(hu, 40.0, 60.0);
}

TEST(CtImaging, MissingReferencesOrMarkersAreMessagesNotCrashes) {
  Scene s = default_scene(0.8e-3);
  // no reference poses: the scan is kept, without a registration
  CtImage im = scan_and_register(s.session->snapshot(), s.scenario, {}, "no refs");
  ASSERT_TRUE(im.volume);
  EXPECT_FALSE(im.registered);
  EXPECT_NE(im.error.find("0 of 3 EM reference poses"), std::string::npos) << im.error;
  // a region of interest that leaves out the third holder (at x -50, y +50 mm): 12 markers
  s.scenario.ct.roi_min = Eigen::Vector3d(-0.07, -0.07, -0.06);
  s.scenario.ct.roi_max = Eigen::Vector3d(0.09, 0.035, 0.02);
  im = scan_and_register(s.session->snapshot(), s.scenario,
                         measured_references(s.session->status().devices), "cut");
  ASSERT_TRUE(im.volume);
  EXPECT_EQ(im.markers_found, 12);
  EXPECT_FALSE(im.registered);
  EXPECT_NE(im.error.find("no registration"), std::string::npos) << im.error;
  // an empty region: no volume, and why
  s.scenario.ct.roi_max = Eigen::Vector3d(-0.08, 0.0, 0.0);
  im = scan_and_register(s.session->snapshot(), s.scenario, {}, "empty");
  EXPECT_FALSE(im.volume);
  EXPECT_NE(im.error.find("region of interest is empty"), std::string::npos) << im.error;
}

TEST(CtImaging, ScanJobDeliversTheSameScanOnItsThread) {
  Scene s = default_scene(0.8e-3);
  const std::vector<Pose> refs = measured_references(s.session->status().devices);
  const CtImage direct = scan_and_register(s.session->snapshot(), s.scenario, refs, "direct");
  CtScanJob job;
  ASSERT_TRUE(job.start(s.session->snapshot(), s.scenario, refs, "job"));
  EXPECT_FALSE(job.start(s.session->snapshot(), s.scenario, refs, "second"));  // one at a time
  // wait for it (not a timed assertion: the bound only keeps a broken job from hanging)
  for (int i = 0; i < 6000 && !job.poll(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  ASSERT_TRUE(job.image());
  EXPECT_FALSE(job.busy());
  const CtImage& im = *job.image();
  EXPECT_EQ(im.label, "job");
  ASSERT_TRUE(im.volume && direct.volume);
  EXPECT_EQ(im.volume->dims, direct.volume->dims);
  EXPECT_EQ(im.volume->hu, direct.volume->hu);  // same seed, same noise
  EXPECT_EQ(im.registered, direct.registered);
  EXPECT_DOUBLE_EQ(im.icp_rms, direct.icp_rms);
  // a second scan replaces the first
  ASSERT_TRUE(job.start(s.session->snapshot(), s.scenario, refs, "again"));
  for (int i = 0; i < 6000 && !job.poll(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  ASSERT_TRUE(job.image());
  EXPECT_EQ(job.image()->label, "again");
  // a job destroyed while scanning cancels and joins (this must return)
  {
    CtScanJob busy;
    ASSERT_TRUE(busy.start(s.session->snapshot(), s.scenario, refs, "cancelled"));
  }
}

}  // namespace
}  // namespace acus::app
