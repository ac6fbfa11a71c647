#include "devices/em_tracker.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <vector>

namespace acus::devices {
namespace {

sim::Snapshot snapshot_at(double t) {
  sim::Snapshot s;
  s.time = t;
  s.needle = {Eigen::Vector3f(0, 0, 0.1f), Eigen::Vector3f(0, 0, 0.0f)};
  return s;
}

TEST(EmTracker, SamplesAtItsRateFromAFasterWorld) {
  EmTrackerParams p;
  p.rate = 40.0;
  EmTracker t(p);
  int samples = 0;
  // 1 s of a 1 kHz world: exactly 40 samples (t = 0, 0.025, ..., 0.975)
  for (int i = 0; i < 1000; ++i) samples += t.sample(snapshot_at(i * 1e-3)).has_value();
  EXPECT_EQ(samples, 40);
}

TEST(EmTracker, NoiseHasTheConfiguredSpreadAndNoBias) {
  EmTrackerParams p;
  p.rate = 1000.0;
  p.position_noise = 2e-4;
  p.direction_noise = 0.0;
  p.seed = 42;
  EmTracker t(p);
  std::vector<double> dx;
  for (int i = 0; i < 20000; ++i) {
    auto s = t.sample(snapshot_at(i * 1e-3));
    ASSERT_TRUE(s);
    dx.push_back(s->position.x());
    EXPECT_NEAR(s->direction.z(), -1.0, 1e-12);  // the tip points down
  }
  double mean = 0, var = 0;
  for (double v : dx) mean += v / dx.size();
  for (double v : dx) var += (v - mean) * (v - mean) / (dx.size() - 1);
  // standard error of the mean 2e-4/sqrt(2e4) = 1.4e-6; of the std about 0.5%
  EXPECT_NEAR(mean, 0.0, 6e-6);
  EXPECT_NEAR(std::sqrt(var), 2e-4, 2e-4 * 0.03);
}

TEST(EmTracker, SameSeedSameSamples) {
  EmTrackerParams p;
  p.seed = 7;
  EmTracker a(p), b(p);
  for (int i = 0; i < 100; ++i) {
    auto sa = a.sample(snapshot_at(i * 0.025));
    auto sb = b.sample(snapshot_at(i * 0.025));
    ASSERT_TRUE(sa && sb);
    EXPECT_EQ(sa->position, sb->position);
    EXPECT_EQ(sa->direction, sb->direction);
  }
}

TEST(EmTracker, DirectionNoiseTiltsByTheConfiguredAngle) {
  EmTrackerParams p;
  p.rate = 1000.0;
  p.position_noise = 0.0;
  p.direction_noise = 0.01;  // rad
  EmTracker t(p);
  double sum_sq = 0;
  const int n = 10000;
  for (int i = 0; i < n; ++i) {
    auto s = t.sample(snapshot_at(i * 1e-3));
    ASSERT_TRUE(s);
    EXPECT_NEAR(s->direction.norm(), 1.0, 1e-12);
    const double angle = std::acos(std::clamp(-s->direction.z(), -1.0, 1.0));
    sum_sq += angle * angle / n;
  }
  EXPECT_NEAR(std::sqrt(sum_sq), 0.01, 0.01 * 0.05);
}

TEST(EmTracker, DefaultNoiseIsAboutThreeTenthsOfAMillimetreRms) {
  EmTrackerParams p;
  p.rate = 1000.0;
  EmTracker t(p);
  double tip_sq = 0.0, ref_sq = 0.0;
  int n = 0, refs = 0;
  for (int i = 0; i < 10000; ++i) {
    auto f = t.sample_frame(snapshot_at(i * 1e-3));
    ASSERT_TRUE(f);
    ASSERT_EQ(f->tip_status, ToolStatus::kOk);
    tip_sq += f->tip.position.squaredNorm();
    ++n;
    ASSERT_EQ(f->references.size(), 3u);
    for (size_t r = 0; r < 3; ++r) {
      ASSERT_EQ(f->references[r].status, ToolStatus::kOk);
      ref_sq += (f->references[r].pose.translation() - p.references[r].translation()).squaredNorm();
      ++refs;
    }
  }
  // the RMS of a 3-D error with σ = 0.3/√3 mm per coordinate: 0.3 mm (relative error ~0.4%)
  EXPECT_NEAR(std::sqrt(tip_sq / n), 0.3e-3, 0.3e-3 * 0.03);
  EXPECT_NEAR(std::sqrt(ref_sq / refs), 0.3e-3, 0.3e-3 * 0.03);
}

TEST(EmTracker, ReferencesAreSixDofWithTheConfiguredOrientationNoise) {
  EmTrackerParams p;
  p.rate = 1000.0;
  p.reference_orientation_noise = 0.004;  // per rotation-vector component [rad]
  Pose tilted = Pose::Identity();
  tilted.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).matrix();
  tilted.translation() = Eigen::Vector3d(0.02, -0.03, -0.01);
  p.references = {tilted};
  EmTracker t(p);
  double angle_sq = 0.0;
  Eigen::Vector3d mean_rv = Eigen::Vector3d::Zero();
  const int n = 10000;
  for (int i = 0; i < n; ++i) {
    auto f = t.sample_frame(snapshot_at(i * 1e-3));
    ASSERT_TRUE(f);
    ASSERT_EQ(f->references.size(), 1u);
    const Eigen::Matrix3d d = f->references[0].pose.linear() * tilted.linear().transpose();
    EXPECT_NEAR((f->references[0].pose.linear().transpose() * f->references[0].pose.linear() -
                 Eigen::Matrix3d::Identity()).norm(), 0.0, 1e-12) << "a rotation";
    const Eigen::AngleAxisd aa(d);
    angle_sq += aa.angle() * aa.angle() / n;
    mean_rv += aa.angle() * aa.axis() / n;
  }
  // |rotation vector|² has mean 3σ²
  EXPECT_NEAR(std::sqrt(angle_sq), 0.004 * std::sqrt(3.0), 0.004 * std::sqrt(3.0) * 0.03);
  EXPECT_LT(mean_rv.norm(), 4.0 * 0.004 * std::sqrt(3.0 / n));
}

TEST(EmTracker, DropoutsHappenAtTheConfiguredRatePerToolAndLeaveTheNoiseAlone) {
  EmTrackerParams p;
  p.rate = 1000.0;
  p.dropout_probability = 0.2;
  p.seed = 5;
  EmTrackerParams clean = p;
  clean.dropout_probability = 0.0;
  EmTracker t(p), ref(clean), again(p);
  const int n = 20000;
  std::vector<int> missing(4, 0);
  int tip_samples = 0, both_missing = 0;
  for (int i = 0; i < n; ++i) {
    const sim::Snapshot w = snapshot_at(i * 1e-3);
    auto f = t.sample_frame(w);
    auto g = ref.sample_frame(w);
    auto h = again.sample_frame(w);
    ASSERT_TRUE(f && g && h);
    missing[0] += f->tip_status == ToolStatus::kMissing;
    for (int r = 0; r < 3; ++r) missing[r + 1] += f->references[r].status == ToolStatus::kMissing;
    both_missing += f->tip_status == ToolStatus::kMissing &&
                    f->references[0].status == ToolStatus::kMissing;
    // the same seed gives the same dropouts; dropouts do not change the noise
    EXPECT_EQ(f->tip_status, h->tip_status);
    EXPECT_EQ(f->tip.position, g->tip.position);
    EXPECT_EQ(f->references[2].pose.translation(), g->references[2].pose.translation());
  }
  // binomial counts, within 5 standard deviations √(p(1−p)/n) (0.28% for p = 0.2: seed 5 puts
  // one reference 4.2 of them low, a fluctuation that does not shrink the rate over 2e6 draws)
  auto tol = [&](double q) { return 5.0 * std::sqrt(q * (1.0 - q) / n); };
  for (int k = 0; k < 4; ++k) EXPECT_NEAR(missing[k] / double(n), 0.2, tol(0.2)) << k;
  EXPECT_NEAR(both_missing / double(n), 0.04, tol(0.04)) << "independent tools";
  // sample() gives the tip only when it was tracked
  EmTracker u(p);
  for (int i = 0; i < n; ++i) tip_samples += u.sample(snapshot_at(i * 1e-3)).has_value();
  EXPECT_EQ(tip_samples, n - missing[0]);
}

TEST(EmTracker, SensorsOutsideTheMeasurementVolumeAreReportedSo) {
  EmTrackerParams p;
  Pose far = Pose::Identity();
  far.translation() = Eigen::Vector3d(0.4, 0.0, 0.0);  // beyond the 500 mm cube
  p.references = {p.references[0], far};
  EmTracker t(p);
  auto f = t.sample_frame(snapshot_at(0.0));
  ASSERT_TRUE(f);
  EXPECT_EQ(f->tip_status, ToolStatus::kOk);
  EXPECT_EQ(f->references[0].status, ToolStatus::kOk);
  EXPECT_EQ(f->references[1].status, ToolStatus::kOutOfVolume);
  EXPECT_STREQ(to_string(f->references[1].status), "OUT_OF_VOLUME");
  // the tip leaves the volume: no tip sample, the frame says why
  sim::Snapshot w = snapshot_at(0.025);
  w.needle = {Eigen::Vector3f(0, 0, 0.5f), Eigen::Vector3f(0, 0, 0.3f)};
  auto g = t.sample_frame(w);
  ASSERT_TRUE(g);
  EXPECT_EQ(g->tip_status, ToolStatus::kOutOfVolume);
  EXPECT_TRUE(t.sample(snapshot_at(0.05)).has_value()) << "back in the volume: tracked";
  w.time = 0.075;
  EXPECT_FALSE(t.sample(w).has_value());
  EXPECT_EQ(g->time, 0.025) << "time-stamped";
}

}  // namespace
}  // namespace acus::devices
