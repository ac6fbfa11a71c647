#include "guidance/straight_line.h"

#include <gtest/gtest.h>

#include <cmath>

namespace acus::guidance {
namespace {

Measurements tilted(double angle) {
  Measurements m;
  devices::EmSample s;
  s.position = Eigen::Vector3d(0, 0, -0.01);
  s.direction = Eigen::Vector3d(std::sin(angle), 0, -std::cos(angle));
  m.tip = s;
  m.insertion_direction = -Eigen::Vector3d::UnitZ();
  m.target = Eigen::Vector3d(0, 0, -0.05);
  return m;
}

TEST(StraightLine, InvalidWithoutMeasurement) {
  StraightLineAssistant a;
  EXPECT_FALSE(a.update(Measurements{}).valid);
}

TEST(StraightLine, PredictedMissIsTanOfTheTiltTimesRemainingDepth) {
  StraightLineAssistant a(0.001);
  const double angle = 0.05;  // rad
  const Assistance r = a.update(tilted(angle));
  ASSERT_TRUE(r.valid);
  EXPECT_NEAR(r.remaining_depth, 0.04, 1e-12);
  EXPECT_NEAR(r.tip_target_distance, 0.04, 1e-12);
  EXPECT_NEAR(r.predicted_miss, 0.04 * std::tan(angle), 1e-12);
  ASSERT_GE(r.predicted_path.size(), 2u);
  EXPECT_NEAR(r.predicted_path.back().z(), -0.05, 1e-12);
  EXPECT_NEAR(r.predicted_path.back().x(), 0.04 * std::tan(angle), 1e-12);
}

TEST(StraightLine, ParallelAxisIsAWarningNotANumber) {
  StraightLineAssistant a;
  Measurements m = tilted(M_PI / 2);
  const Assistance r = a.update(m);
  EXPECT_TRUE(r.valid);
  ASSERT_FALSE(r.warnings.empty());
  EXPECT_TRUE(std::isfinite(r.predicted_miss));
}

TEST(StraightLine, TipPastTheTargetIsFlagged) {
  StraightLineAssistant a;
  Measurements m = tilted(0.0);
  m.tip->position.z() = -0.06;
  const Assistance r = a.update(m);
  EXPECT_NEAR(r.remaining_depth, -0.01, 1e-12);
  ASSERT_FALSE(r.warnings.empty());
}

TEST(StraightLine, AnOldTipMarksThePredictionStale) {
  StraightLineAssistant a(0.001, 0.25);
  Measurements m = tilted(0.05);
  m.tip_age = 0.24;
  EXPECT_FALSE(a.update(m).stale);
  m.tip_age = 0.26;
  const Assistance r = a.update(m);
  EXPECT_TRUE(r.valid);
  EXPECT_TRUE(r.stale);
  ASSERT_FALSE(r.warnings.empty());
  EXPECT_NE(r.warnings.front().find("260 ms old"), std::string::npos) << r.warnings.front();
}

}  // namespace
}  // namespace acus::guidance
