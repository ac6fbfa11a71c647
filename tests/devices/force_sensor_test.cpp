// Force/torque sensor (issue 6 item 5): noise, bias drift and saturation against closed forms.
#include "devices/force_sensor.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

namespace acus::devices {
namespace {

// a needle pointing down (sensor z = world −z) with a known wrench on it
sim::Snapshot world(const Eigen::Vector3d& f, const Eigen::Vector3d& t, double time = 0.0) {
  sim::Snapshot s;
  s.time = time;
  s.needle_base = pose_from_z_axis(Eigen::Vector3d(0.0, 0.0, 0.1), -Eigen::Vector3d::UnitZ());
  s.base_force = f;
  s.base_torque = t;
  return s;
}

ForceSensorParams quiet() {
  ForceSensorParams p;
  p.force_noise = p.torque_noise = 0.0;
  p.force_drift = p.torque_drift = 0.0;
  return p;
}

struct Stats {
  double mean = 0.0, var = 0.0;
};
Stats stats(const std::vector<double>& v) {
  Stats s;
  for (double x : v) s.mean += x / v.size();
  for (double x : v) s.var += (x - s.mean) * (x - s.mean) / (v.size() - 1);
  return s;
}

TEST(ForceSensor, SamplesAtOneKilohertzOnItsOwnClockAndReportsTheSensorFrame) {
  ForceSensor fs(quiet());
  const sim::Snapshot w = world({0.1, 0.2, 0.3}, {1e-3, 2e-3, 3e-3}, 0.01);
  int n = 0;
  for (int i = 0; i < 1000; ++i) {
    const double now = 0.25 + i * 1e-3;
    auto s = fs.sample(w, now);
    ASSERT_TRUE(s) << i;
    EXPECT_NEAR(s->time, now, 1e-12);
    EXPECT_EQ(s->world_time, 0.01);
    EXPECT_FALSE(fs.sample(w, now + 0.2e-3)) << "one sample per instant";
    // the sensor frame: world = R · reading
    EXPECT_LT((s->frame.linear() * s->force - w.base_force).norm(), 1e-12);
    EXPECT_LT((s->frame.linear() * s->torque - w.base_torque).norm(), 1e-12);
    ++n;
  }
  EXPECT_EQ(n, 1000);
  EXPECT_EQ(fs.samples(), 1000u);
}

TEST(ForceSensor, NoiseHasTheConfiguredSpreadAndNoBias) {
  ForceSensorParams p = quiet();
  p.force_noise = 0.01;
  p.torque_noise = 5e-5;
  p.seed = 42;
  ForceSensor fs(p);
  const sim::Snapshot w = world({0.5, -0.2, 1.0}, {0.01, 0.0, -0.02});
  const Eigen::Vector3d f0 = w.needle_base.linear().transpose() * w.base_force;
  const Eigen::Vector3d t0 = w.needle_base.linear().transpose() * w.base_torque;
  const int n = 20000;
  std::vector<std::vector<double>> f(3), t(3);
  for (int i = 0; i < n; ++i) {
    auto s = fs.sample(w, i * 1e-3);
    ASSERT_TRUE(s);
    for (int a = 0; a < 3; ++a) {
      f[a].push_back(s->force[a] - f0[a]);
      t[a].push_back(s->torque[a] - t0[a]);
    }
  }
  for (int a = 0; a < 3; ++a) {
    // standard error of the mean σ/√n; of the standard deviation σ/√(2n) = 0.5%
    const Stats sf = stats(f[a]), st = stats(t[a]);
    EXPECT_NEAR(sf.mean, 0.0, 4.0 * 0.01 / std::sqrt(n)) << a;
    EXPECT_NEAR(std::sqrt(sf.var), 0.01, 0.01 * 0.03) << a;
    EXPECT_NEAR(st.mean, 0.0, 4.0 * 5e-5 / std::sqrt(n)) << a;
    EXPECT_NEAR(std::sqrt(st.var), 5e-5, 5e-5 * 0.03) << a;
  }
  // independent axes: the sample correlation of x and z is ~ 1/√n
  double c = 0.0;
  for (int i = 0; i < n; ++i) c += f[0][i] * f[2][i] / (n * 0.01 * 0.01);
  EXPECT_LT(std::abs(c), 4.0 / std::sqrt(n));
}

TEST(ForceSensor, SameSeedSameReadings) {
  ForceSensorParams p;
  p.seed = 7;
  ForceSensor a(p), b(p);
  const sim::Snapshot w = world({0.1, 0.0, 0.4}, {0.0, 0.0, 0.0});
  for (int i = 0; i < 200; ++i) {
    auto sa = a.sample(w, i * 1e-3), sb = b.sample(w, i * 1e-3);
    ASSERT_TRUE(sa && sb);
    EXPECT_EQ(sa->force, sb->force);
    EXPECT_EQ(sa->torque, sb->torque);
  }
}

// with no drift noise an initial bias decays as b_0 · exp(−t/τ), exactly
TEST(ForceSensor, InitialBiasDecaysWithTheCorrelationTime) {
  ForceSensorParams p = quiet();
  p.drift_time = 0.5;
  p.initial_force_bias = Eigen::Vector3d(0.2, -0.1, 0.05);
  p.initial_torque_bias = Eigen::Vector3d(1e-3, 0.0, -2e-3);
  ForceSensor fs(p);
  const sim::Snapshot w = world(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  for (int i = 0; i <= 2000; i += 7) {  // skipped instants too: the transition is exact
    auto s = fs.sample(w, i * 1e-3);
    ASSERT_TRUE(s);
    const double decay = std::exp(-i * 1e-3 / p.drift_time);
    EXPECT_LT((s->force - decay * p.initial_force_bias).norm(), 1e-12) << i;
    EXPECT_LT((s->torque - decay * p.initial_torque_bias).norm(), 1e-12) << i;
  }
}

// from b_0 = 0: Var b(t) = σ_b² (1 − exp(−2t/τ)), over many sensors (seeds), whether the
// instants are sampled one by one or skipped
TEST(ForceSensor, DriftVarianceGrowsAsTheGaussMarkovClosedForm) {
  ForceSensorParams p = quiet();
  p.force_drift = 0.02;
  p.torque_drift = 1e-4;
  p.drift_time = 1.0;
  const sim::Snapshot w = world(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  const int sensors = 2000;
  for (const bool every_instant : {true, false}) {
    std::vector<double> fx, tz;
    for (int k = 0; k < sensors; ++k) {
      p.seed = 1000 + k;
      ForceSensor fs(p);
      if (every_instant) {
        for (int i = 0; i < 300; ++i) fs.sample(w, i * 1e-3);
      }
      auto s = fs.sample(w, 0.3);
      ASSERT_TRUE(s);
      fx.push_back(s->force.x());
      tz.push_back(s->torque.z());
    }
    const double expected = 1.0 - std::exp(-2.0 * 0.3 / p.drift_time);  // × σ_b²
    // the sample variance's relative standard error is √(2/N) = 3.2%
    const Stats sf = stats(fx), st = stats(tz);
    EXPECT_NEAR(sf.var / (0.02 * 0.02 * expected), 1.0, 0.12) << every_instant;
    EXPECT_NEAR(st.var / (1e-4 * 1e-4 * expected), 1.0, 0.12) << every_instant;
    EXPECT_NEAR(sf.mean, 0.0, 4.0 * 0.02 * std::sqrt(expected / sensors)) << every_instant;
  }
}

// one long run: stationary standard deviation σ_b and correlation exp(−lag/τ)
TEST(ForceSensor, DriftIsStationaryWithTheConfiguredCorrelation) {
  ForceSensorParams p = quiet();
  p.force_drift = 0.02;
  p.drift_time = 0.05;  // 50 samples
  p.seed = 3;
  ForceSensor fs(p);
  const sim::Snapshot w = world(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  std::vector<double> b;
  const int n = 1000000;  // 20000 correlation times
  for (int i = 0; i < n; ++i) b.push_back(fs.sample(w, i * 1e-3)->force.y());
  b.erase(b.begin(), b.begin() + 1000);  // from b_0 = 0: 20 τ to become stationary
  const Stats s = stats(b);
  EXPECT_NEAR(std::sqrt(s.var), 0.02, 0.02 * 0.06);
  auto corr = [&](int lag) {
    double c = 0.0;
    for (size_t i = 0; i + lag < b.size(); ++i) c += (b[i] - s.mean) * (b[i + lag] - s.mean);
    return c / ((b.size() - lag) * s.var);
  };
  EXPECT_NEAR(corr(1), std::exp(-1.0 / 50.0), 0.005);
  EXPECT_NEAR(corr(50), std::exp(-1.0), 0.05);
  EXPECT_NEAR(corr(100), std::exp(-2.0), 0.05);
}

TEST(ForceSensor, ReadingsBeyondTheRangeSaturateAndAreFlagged) {
  ForceSensorParams p = quiet();
  p.force_range = 12.0;
  p.torque_range = 0.12;
  ForceSensor fs(p);
  // the sensor frame is the base frame (x, y, z) → world (x', y', −z) for this pose; use an
  // identity pose to read the axes directly
  sim::Snapshot w = world({20.0, -15.0, 5.0}, {0.05, -0.3, 0.2});
  w.needle_base = Pose::Identity();
  auto s = fs.sample(w, 0.0);
  ASSERT_TRUE(s);
  EXPECT_TRUE(s->saturated);
  EXPECT_EQ(s->force, Eigen::Vector3d(12.0, -12.0, 5.0));
  EXPECT_EQ(s->torque, Eigen::Vector3d(0.05, -0.12, 0.12));
  w.base_force = Eigen::Vector3d(11.9, -11.9, 0.0);
  w.base_torque = Eigen::Vector3d::Zero();
  s = fs.sample(w, 1e-3);
  ASSERT_TRUE(s);
  EXPECT_FALSE(s->saturated);
  EXPECT_EQ(s->force, w.base_force);
  // a non-finite truth never reads as NaN
  w.base_force.x() = std::numeric_limits<double>::quiet_NaN();
  s = fs.sample(w, 2e-3);
  ASSERT_TRUE(s);
  EXPECT_TRUE(s->force.allFinite());
  EXPECT_TRUE(s->saturated);
  EXPECT_EQ(fs.saturated_samples(), 2u);
}

// noise and saturation together: a reading at the range end is clamped, never beyond it
TEST(ForceSensor, NoisyReadingsNearTheRangeStayWithinIt) {
  ForceSensorParams p;
  p.force_noise = 0.05;
  ForceSensor fs(p);
  sim::Snapshot w = world(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  w.needle_base = Pose::Identity();
  w.base_force = Eigen::Vector3d(0.0, 0.0, p.force_range);
  int clamped = 0;
  const int n = 4000;
  for (int i = 0; i < n; ++i) {
    auto s = fs.sample(w, i * 1e-3);
    ASSERT_TRUE(s);
    EXPECT_LE(s->force.z(), p.force_range);
    clamped += s->saturated;
  }
  // half the readings (noise ≥ 0, plus the small bias) are clamped
  EXPECT_NEAR(clamped / double(n), 0.5, 0.1);
}

}  // namespace
}  // namespace acus::devices
