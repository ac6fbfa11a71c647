#include "devices/haptic_master.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <numbers>

namespace acus::devices {
namespace {

TEST(HapticMaster, ForceAboveTheLimitIsScaledAndNaNGivesZero) {
  bool sat = false;
  const Eigen::Vector3d f = limit_force({30.0, 0.0, 40.0}, 20.0, &sat);  // |f| = 50 N
  EXPECT_TRUE(sat);
  EXPECT_NEAR(f.norm(), 20.0, 1e-12);
  EXPECT_NEAR(f.x() / f.z(), 0.75, 1e-12);  // direction kept
  EXPECT_EQ(limit_force({1, 2, 2}, 20.0, &sat), Eigen::Vector3d(1, 2, 2));
  EXPECT_FALSE(sat);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(limit_force({nan, 1, 1}, 20.0, &sat), Eigen::Vector3d::Zero());
  EXPECT_TRUE(sat);
  EXPECT_EQ(limit_force({std::numeric_limits<double>::infinity(), 0, 0}, 20.0),
            Eigen::Vector3d::Zero());

  VirtualMaster m;
  EXPECT_NEAR(m.apply_force({0, 0, 100}).norm(), m.params().force_limit, 1e-12);
  EXPECT_EQ(m.saturated_count(), 1u);
}

TEST(HapticMaster, WorkspaceClampsTranslationAndTilt) {
  MasterParams p;
  VirtualMaster m(p);
  Pose far = Pose::Identity();
  far.translation() = Eigen::Vector3d(0.3, 0.4, 0.2);
  far.linear() = Eigen::AngleAxisd(2.0, Eigen::Vector3d::UnitX()).toRotationMatrix();
  EXPECT_TRUE(m.set_pose(far));
  const MasterSample s = m.read(0.5);
  EXPECT_NEAR(std::hypot(s.pose.translation().x(), s.pose.translation().y()), p.workspace_radius, 1e-12);
  EXPECT_NEAR(s.pose.translation().x() / s.pose.translation().y(), 0.75, 1e-12);
  EXPECT_DOUBLE_EQ(s.pose.translation().z(), p.workspace_half_height);
  EXPECT_NEAR(Eigen::AngleAxisd(s.pose.linear()).angle(), p.max_tilt, 1e-9);
  EXPECT_DOUBLE_EQ(s.time, 0.5);
  Pose in = Pose::Identity();
  in.translation() = Eigen::Vector3d(0.01, 0.0, -0.02);
  EXPECT_FALSE(m.set_pose(in));
  m.set_buttons({.pedal = true});
  const MasterSample s2 = m.read(0.6);
  EXPECT_TRUE(s2.pose.isApprox(in));
  EXPECT_TRUE(s2.buttons.pedal);
}

OperatorWaypoint waypoint(double t, const Eigen::Vector3d& x, bool pedal = false) {
  OperatorWaypoint w;
  w.time = t;
  w.position = x;
  w.buttons.pedal = pedal;
  return w;
}

ScriptedOperatorParams step_path() {
  ScriptedOperatorParams op;
  op.path = {waypoint(0.0, {0, 0, 0}), waypoint(1.0, {0, 0, 0}),
             waypoint(1.001, {0, 0, 0.05}, true)};
  op.reaction_delay = 0.2;
  op.max_speed = 0.1;
  op.tremor_amplitude = 0.0;
  return op;
}

TEST(ScriptedOperator, FollowsThePathLateAndWithinTheSpeedLimit) {
  ScriptedOperator op(step_path());
  double prev = 0.0, max_speed = 0.0, start = -1.0, arrive = -1.0;
  for (int i = 0; i <= 3000; ++i) {
    const double t = i * 1e-3;
    const MasterSample s = op.read(t);
    const double z = s.pose.translation().z();
    if (i > 0) max_speed = std::max(max_speed, (z - prev) / 1e-3);
    if (start < 0 && z > 1e-9) start = t;
    if (arrive < 0 && z >= 0.05 - 1e-12) arrive = t;
    prev = z;
    EXPECT_EQ(s.buttons.pedal, t >= 1.001) << t;  // buttons without delay
  }
  EXPECT_NEAR(start, 1.0 + 0.2, 2e-3);                 // reaction delay
  EXPECT_LE(max_speed, 0.1 + 1e-9);                   // speed limit
  EXPECT_NEAR(arrive - start, 0.05 / 0.1, 3e-3);      // 50 mm at 0.1 m/s
}

TEST(ScriptedOperator, TremorIsBetween8And12HzAndDeterministic) {
  for (uint64_t seed : {1u, 2u, 3u}) {
    ScriptedOperatorParams p;
    p.path = {waypoint(0.0, {0, 0, 0})};
    p.tremor_amplitude = 1e-4;
    p.seed = seed;
    ScriptedOperator op(p), twin(p);
    EXPECT_GE(op.tremor_frequency(), 8.0);
    EXPECT_LE(op.tremor_frequency(), 12.0);
    // measure the frequency independently: zero crossings of x over 4 s at 1 kHz
    int crossings = 0;
    double prev = op.read(0.0).pose.translation().x();
    twin.read(0.0);
    double peak = 0.0;
    for (int i = 1; i <= 4000; ++i) {
      const double x = op.read(i * 1e-3).pose.translation().x();
      EXPECT_EQ(x, twin.read(i * 1e-3).pose.translation().x());
      crossings += (x > 0) != (prev > 0);
      peak = std::max(peak, std::abs(x));
      prev = x;
    }
    EXPECT_NEAR(crossings / (2.0 * 4.0), op.tremor_frequency(), 0.3);
    EXPECT_NEAR(peak, 1e-4, 2e-6);
  }
  ScriptedOperatorParams a, b;
  a.seed = 1;
  b.seed = 2;
  EXPECT_NE(ScriptedOperator(a).tremor_frequency(), ScriptedOperator(b).tremor_frequency());
}

}  // namespace
}  // namespace acus::devices
