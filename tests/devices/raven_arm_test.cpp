// The Raven-II-like RCM arm: forward kinematics at hand-computed poses, inverse against forward,
// the remote centre staying on the tool axis, limits through JointServo, faults naming the joint.

#include "devices/raven_arm.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

namespace acus::devices {
namespace {

constexpr double kPi = std::numbers::pi;

TEST(RavenKinematics, ForwardAtHandComputedPoses) {
  // zero pivot: the tool slides along the base z axis
  Pose t = raven_forward(Eigen::Vector4d(0, 0, -0.1, 0));
  EXPECT_LT((t.translation() - Eigen::Vector3d(0, 0, -0.1)).norm(), 1e-15);
  EXPECT_LT((t.linear() - Eigen::Matrix3d::Identity()).norm(), 1e-15);
  // shoulder 30°: axis d = (0, -sin 30°, cos 30°) = (0, -1/2, √3/2); tool at q2·d
  t = raven_forward(Eigen::Vector4d(kPi / 6, 0, -0.2, 0));
  EXPECT_LT((t.translation() - Eigen::Vector3d(0, 0.1, -0.2 * std::sqrt(3.0) / 2)).norm(), 1e-15);
  EXPECT_LT((t.linear().col(2) - Eigen::Vector3d(0, -0.5, std::sqrt(3.0) / 2)).norm(), 1e-15);
  // elbow 30°: d = (sin 30°, 0, cos 30°); roll 90° turns the tool's x onto the pivoted y
  t = raven_forward(Eigen::Vector4d(0, kPi / 6, 0.1, kPi / 2));
  EXPECT_LT((t.translation() - Eigen::Vector3d(0.05, 0, 0.1 * std::sqrt(3.0) / 2)).norm(), 1e-15);
  EXPECT_LT((t.linear().col(0) - Eigen::Vector3d(0, 1, 0)).norm(), 1e-15);
  EXPECT_LT((t.linear().col(1) - Eigen::Vector3d(-std::sqrt(3.0) / 2, 0, 0.5)).norm(), 1e-15);
  // both 45°: d = (sin 45°, -sin 45° cos 45°, cos 45° cos 45°) = (1/√2, -1/2, 1/2)
  t = raven_forward(Eigen::Vector4d(kPi / 4, kPi / 4, 1.0, 0));
  EXPECT_LT((t.translation() - Eigen::Vector3d(1 / std::sqrt(2.0), -0.5, 0.5)).norm(), 1e-15);
}

TEST(RavenKinematics, InverseUndoesForwardAndTheAxisPassesThroughTheCentre) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> pivot(-1.0, 1.0), ins(-0.3, -0.05), roll(-3.0, 3.0);
  for (int i = 0; i < 1000; ++i) {
    const Eigen::Vector4d q(pivot(rng), pivot(rng), ins(rng), roll(rng));
    const Pose t = raven_forward(q);
    // the remote centre of motion (the base origin) is on the tool's z axis: |p × z| = 0
    EXPECT_LT(t.translation().cross(t.linear().col(2)).norm(), 1e-15);
    bool reachable = false;
    const Eigen::Vector4d back = raven_inverse(t, 0.0, &reachable);
    EXPECT_TRUE(reachable);
    EXPECT_LT((back - q).cwiseAbs().maxCoeff(), 1e-12) << q.transpose();
    // and forward of the inverse of any pose is that pose when it is reachable
    const Pose again = raven_forward(back);
    EXPECT_LT((again.matrix() - t.matrix()).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(RavenKinematics, UnreachableOrientationKeepsPositionAndRoll) {
  // a target at (0, 0, -0.15) tilted 10° about x: its axis misses the RCM; the arm keeps the
  // position (axis straight down) and the roll (none)
  Pose t = Pose::Identity();
  t.translation() = Eigen::Vector3d(0, 0, -0.15);
  t.linear() = Eigen::AngleAxisd(0.1745, Eigen::Vector3d::UnitX()).toRotationMatrix();
  bool reachable = true;
  const Eigen::Vector4d q = raven_inverse(t, 0.0, &reachable);
  EXPECT_FALSE(reachable);
  EXPECT_NEAR(q[0], 0.0, 1e-15);
  EXPECT_NEAR(q[1], 0.0, 1e-15);
  EXPECT_NEAR(q[2], -0.15, 1e-15);
  EXPECT_NEAR(q[3], 0.0, 1e-12);
  // the roll is unwrapped next to the hint: 350° of roll is -10° from 0, +350° from 2π
  t.linear() = Eigen::AngleAxisd(-10.0 * kPi / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  EXPECT_NEAR(raven_inverse(t, 0.0)[3], -10.0 * kPi / 180, 1e-12);
  EXPECT_NEAR(raven_inverse(t, 2 * kPi)[3], 2 * kPi - 10.0 * kPi / 180, 1e-12);
}

TEST(RavenArm, FollowsACommandWithinItsSpeedLimitsAndClampsTheRange) {
  RavenArm arm;
  EXPECT_EQ(arm.joint_count(), 4);
  EXPECT_EQ(arm.joint_name(0), "shoulder");
  EXPECT_EQ(arm.joint_name(2), "insertion");
  const Eigen::Vector4d goal(0.2, -0.1, -0.15, 0.5);
  EXPECT_FALSE(arm.command(raven_forward(goal)));
  const double max_speed = 1.0;  // shoulder, elbow [rad/s]
  Eigen::VectorXd last = arm.joint_positions();
  for (int n = 0; n < 3000; ++n) {
    arm.step(1e-3);
    const Eigen::VectorXd q = arm.joint_positions();
    EXPECT_LE(std::abs(q[0] - last[0]), max_speed * 1e-3 * (1 + 1e-9));
    EXPECT_LE(std::abs(q[2] - last[2]), 0.10 * 1e-3 * (1 + 1e-9));
    last = q;
  }
  EXPECT_LT((arm.joint_positions() - goal).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_LT((arm.tool_pose().matrix() - raven_forward(goal).matrix()).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_FALSE(arm.status().faulted);
  // a pivot beyond 60°: clamped and flagged
  EXPECT_TRUE(arm.command(raven_forward(Eigen::Vector4d(1.3, 0, -0.15, 0))));
  EXPECT_TRUE(arm.status().clamped);
  EXPECT_DOUBLE_EQ(arm.joint(0).target(), 1.0472);
}

TEST(RavenArm, FollowingErrorFaultNamesTheJointAndStopsEveryJoint) {
  RavenArm arm;
  arm.joint(1).set_stalled(true);
  arm.command(raven_forward(Eigen::Vector4d(0.0, 0.5, -0.2, 0.0)));
  for (int n = 0; n < 200 && !arm.status().faulted; ++n) arm.step(1e-3);
  ASSERT_TRUE(arm.status().faulted);
  EXPECT_EQ(arm.status().fault_joint, 1);
  EXPECT_EQ(arm.status().fault, "following error beyond tolerance on joint 'elbow'");
  const Eigen::VectorXd q = arm.joint_positions();
  arm.step(1e-3);
  EXPECT_EQ(arm.joint_positions(), q);
  EXPECT_FALSE(arm.command(raven_forward(Eigen::Vector4d(0, 0, -0.1, 0))));
  arm.joint(1).set_stalled(false);
  arm.reset();
  EXPECT_FALSE(arm.status().faulted);
}

TEST(RavenArm, EmergencyStopBrakesInTheSameCycle) {
  RavenArm arm;
  arm.command(raven_forward(Eigen::Vector4d(0.3, 0.3, -0.1, 1.0)));
  for (int n = 0; n < 100; ++n) arm.step(1e-3);
  arm.emergency_stop();
  const Eigen::VectorXd q = arm.joint_positions();
  for (int n = 0; n < 10; ++n) arm.step(1e-3);
  EXPECT_EQ(arm.joint_positions(), q);
  EXPECT_TRUE(arm.status().estopped);
}

}  // namespace
}  // namespace acus::devices
