#include "devices/needle_driver.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <numbers>

#include "devices/joint_servo.h"

namespace acus::devices {
namespace {

constexpr double kDt = 1e-3;

TEST(JointServo, MotorLagStepResponseIsFirstOrder) {
  // no speed or acceleration limit: the reference steps, the position follows 1 − e^(−t/τ)
  JointParams p;
  p.min = -1;
  p.max = 1;
  p.max_speed = std::numeric_limits<double>::infinity();
  p.max_acceleration = std::numeric_limits<double>::infinity();
  p.motor_time_constant = 0.02;
  p.following_tolerance = 10.0;
  JointServo j(p);
  j.set_target(0.5);
  for (int n = 1; n <= 100; ++n) {
    j.step(kDt);
    const double t = n * kDt;
    EXPECT_NEAR(j.position(), 0.5 * (1.0 - std::exp(-t / p.motor_time_constant)), 1e-9) << t;
  }
}

TEST(JointServo, SpeedAndAccelerationLimitsGiveATrapezoid) {
  JointParams p;
  p.min = 0;
  p.max = 0.2;
  p.max_speed = 0.05;
  p.max_acceleration = 0.5;
  p.motor_time_constant = 0.005;
  JointServo j(p);
  j.set_target(0.1);
  double prev_v = 0.0, max_v = 0.0, max_a = 0.0;
  int n = 0;
  while (std::abs(j.reference() - 0.1) > 1e-9 && n < 10000) {
    j.step(kDt);
    max_v = std::max(max_v, std::abs(j.velocity()));
    max_a = std::max(max_a, std::abs(j.velocity() - prev_v) / kDt);
    prev_v = j.velocity();
    ++n;
    ASSERT_FALSE(j.flags().following_fault);
    ASSERT_LE(j.reference(), 0.1 + 1e-12);  // no overshoot of the target
  }
  EXPECT_LE(max_v, p.max_speed + 1e-12);
  EXPECT_LE(max_a, p.max_acceleration * (1 + 1e-9));
  // trapezoid: t = D / v + v / a = 2.0 s + 0.1 s
  EXPECT_NEAR(n * kDt, 0.1 / 0.05 + 0.05 / 0.5, 0.01);
  // steady lag at constant speed is v τ, below the tolerance
  for (int i = 0; i < 200; ++i) j.step(kDt);
  EXPECT_NEAR(j.position(), 0.1, 1e-9);
}

TEST(JointServo, TargetsBeyondTheRangeAreClampedAndFlagged) {
  JointServo j(NeedleDriverParams{}.insertion);
  EXPECT_TRUE(j.set_target(0.150));
  EXPECT_TRUE(j.flags().clamped);
  EXPECT_DOUBLE_EQ(j.target(), 0.110);
  EXPECT_TRUE(j.set_target(-0.01));
  EXPECT_DOUBLE_EQ(j.target(), 0.0);
  EXPECT_FALSE(j.set_target(0.05));
  EXPECT_FALSE(j.flags().clamped);
}

TEST(JointServo, HoldStopsWithinTheDecelerationLimit) {
  JointParams p;
  p.min = 0;
  p.max = 1;
  p.max_speed = 0.05;
  p.max_acceleration = 0.5;
  JointServo j(p);
  j.set_target(1.0);
  for (int i = 0; i < 500; ++i) j.step(kDt);
  ASSERT_NEAR(j.velocity(), 0.05, 1e-12);
  const double at_hold = j.reference();
  j.hold();
  for (int i = 0; i < 500; ++i) j.step(kDt);
  EXPECT_NEAR(j.velocity(), 0.0, 1e-12);
  // stopping distance v² / (2a) = 2.5 mm
  EXPECT_NEAR(j.reference() - at_hold, 0.05 * 0.05 / (2 * 0.5), 1e-4);
}

TEST(NeedleDriver, ToolPoseFollowsTheJointsAndRotationUnwraps) {
  NeedleDriver d;
  Pose t = Pose::Identity();
  // rotate in steps of 100° to 300°: the twist crosses ±180° and is unwrapped
  for (int k = 1; k <= 3; ++k) {
    t.linear() = Eigen::AngleAxisd(k * 100.0 * std::numbers::pi / 180.0, Eigen::Vector3d::UnitZ())
                     .toRotationMatrix();
    t.translation() = Eigen::Vector3d(0.01, 0.02, 0.01 * k);  // x: the guide; y unreachable
    EXPECT_FALSE(d.command(t));
    for (int i = 0; i < 1000; ++i) d.step(kDt);
  }
  EXPECT_NEAR(d.joint_positions()[0], 0.03, 1e-6);
  EXPECT_NEAR(d.joint_positions()[1], 300.0 * std::numbers::pi / 180.0, 1e-6);
  EXPECT_NEAR(d.joint_positions()[2], 0.01, 1e-6);
  const Pose tool = d.tool_pose();
  EXPECT_NEAR(tool.translation().x(), 0.01, 1e-6);
  EXPECT_NEAR(tool.translation().y(), 0.0, 1e-15);
  EXPECT_NEAR(tool.translation().z(), 0.03, 1e-6);
  EXPECT_NEAR(Eigen::AngleAxisd(tool.linear() * t.linear().transpose()).angle(), 0.0, 1e-6);
}

TEST(NeedleDriver, FollowingErrorFaultNamesTheJointAndStopsMotion) {
  NeedleDriver d;
  Pose t = Pose::Identity();
  t.translation().z() = 0.05;
  t.linear() = Eigen::AngleAxisd(1.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  d.command(t);
  d.joint(1).set_stalled(true);  // the rotation motor is blocked
  int n = 0;
  while (!d.status().faulted && n < 2000) {
    d.step(kDt);
    ++n;
  }
  ASSERT_TRUE(d.status().faulted);
  EXPECT_EQ(d.status().fault_joint, 1);
  EXPECT_NE(d.status().fault.find("'rotation'"), std::string::npos) << d.status().fault;
  const Eigen::VectorXd q = d.joint_positions();
  d.joint(1).set_stalled(false);
  EXPECT_FALSE(d.command(t));  // refused while faulted
  for (int i = 0; i < 500; ++i) d.step(kDt);
  EXPECT_EQ(d.joint_positions(), q);  // no motion on any joint
  d.reset();
  EXPECT_FALSE(d.status().faulted);
  d.command(t);
  for (int i = 0; i < 2000; ++i) d.step(kDt);
  EXPECT_NEAR(d.joint_positions()[0], 0.05, 1e-6);
}

TEST(NeedleDriver, EmergencyStopBrakesAtOnce) {
  NeedleDriver d;
  Pose t = Pose::Identity();
  t.translation().z() = 0.1;
  d.command(t);
  for (int i = 0; i < 300; ++i) d.step(kDt);
  ASSERT_GT(d.joint(0).velocity(), 0.01);
  d.emergency_stop();
  const Eigen::VectorXd q = d.joint_positions();
  d.step(kDt);
  EXPECT_EQ(d.joint_positions(), q);
  EXPECT_FALSE(d.command(t));
  for (int i = 0; i < 100; ++i) d.step(kDt);
  EXPECT_EQ(d.joint_positions(), q);
  EXPECT_TRUE(d.status().estopped);
}

TEST(NeedleDriver, ForwardKinematicsOfAKnownJointVector) {
  // q = (insertion 30 mm, rotation 90°, guide −15 mm): by hand, the tool origin is
  // (−15, 0, 30) mm and Rot_z(90°) maps x to y and y to −x
  const Pose p = needle_driver_forward(Eigen::Vector3d(0.030, std::numbers::pi / 2, -0.015));
  EXPECT_NEAR((p.translation() - Eigen::Vector3d(-0.015, 0.0, 0.030)).norm(), 0.0, 1e-15);
  Eigen::Matrix3d r;
  r << 0, -1, 0, 1, 0, 0, 0, 0, 1;
  EXPECT_NEAR((p.linear() - r).norm(), 0.0, 1e-15);
  // the driver at rest at those joints reports the same pose
  NeedleDriver d;
  d.place(Eigen::Vector3d(0.030, std::numbers::pi / 2, -0.015));
  EXPECT_NEAR((d.tool_pose().matrix() - p.matrix()).norm(), 0.0, 1e-15);
  EXPECT_EQ(d.joint_count(), 3);
  EXPECT_EQ(d.joint_name(2), "guide");
}

TEST(NeedleDriver, GuideIsClampedToItsRangeAndSpeedLimited) {
  const NeedleDriverParams np;
  NeedleDriver d(np);
  Pose t = Pose::Identity();
  t.translation().x() = 0.060;  // beyond +40 mm
  EXPECT_TRUE(d.command(t));
  EXPECT_TRUE(d.status().clamped);
  EXPECT_TRUE(d.joint(2).flags().clamped);
  EXPECT_DOUBLE_EQ(d.joint(2).target(), np.guide.max);
  int n = 0;
  double max_v = 0.0;
  while (std::abs(d.joint(2).reference() - np.guide.max) > 1e-9 && n < 10000) {
    d.step(kDt);
    max_v = std::max(max_v, std::abs(d.joint(2).velocity()));
    ++n;
    ASSERT_FALSE(d.status().faulted) << d.status().fault;
  }
  EXPECT_LE(max_v, np.guide.max_speed + 1e-12);
  EXPECT_NEAR(max_v, np.guide.max_speed, 1e-12);
  // trapezoid: D / v + v / a = 40 / 20 + 20 / 200 = 2.1 s
  EXPECT_NEAR(n * kDt, np.guide.max / np.guide.max_speed + np.guide.max_speed / np.guide.max_acceleration,
              0.01);
  t.translation().x() = -0.100;
  EXPECT_TRUE(d.command(t));
  EXPECT_DOUBLE_EQ(d.joint(2).target(), np.guide.min);
  t.translation().x() = 0.010;
  EXPECT_FALSE(d.command(t));
  EXPECT_FALSE(d.status().clamped);
  // a placement beyond the range is clamped too
  d.place(Eigen::Vector3d(0.2, 0.0, -0.3));
  EXPECT_DOUBLE_EQ(d.joint_positions()[0], np.insertion.max);
  EXPECT_DOUBLE_EQ(d.joint_positions()[2], np.guide.min);
}

TEST(NeedleDriver, FollowingErrorOnTheGuideNamesIt) {
  NeedleDriver d;
  Pose t = Pose::Identity();
  t.translation() = Eigen::Vector3d(0.02, 0.0, 0.03);
  d.command(t);
  d.joint(2).set_stalled(true);  // the guide's motor is blocked
  int n = 0;
  while (!d.status().faulted && n < 3000) {
    d.step(kDt);
    ++n;
  }
  ASSERT_TRUE(d.status().faulted);
  EXPECT_EQ(d.status().fault_joint, 2);
  EXPECT_NE(d.status().fault.find("'guide'"), std::string::npos) << d.status().fault;
  const Eigen::VectorXd q = d.joint_positions();
  for (int i = 0; i < 200; ++i) d.step(kDt);
  EXPECT_EQ(d.joint_positions(), q);  // every joint braked
}

}  // namespace
}  // namespace acus::devices
