// app::ScoreKeeper against scores computed by hand on three synthetic steps.

#include "app/score.h"

#include <gtest/gtest.h>

#include <sstream>

namespace acus::app {
namespace {

sim::Snapshot snap(double t, const Eigen::Vector3d& tip, const Eigen::Vector3d& force,
                   std::vector<Eigen::Vector3f> nodes) {
  sim::Snapshot s;
  s.time = t;
  s.needle_tip = tip;
  s.base_force = force;
  s.nodes = std::move(nodes);
  return s;
}

const std::vector<Eigen::Vector3f> kRest = {{0.0f, 0.0f, 0.0f}, {0.001f, 0.0f, 0.0f},
                                            {0.0f, 0.001f, 0.0f}};

TEST(ScoreKeeper, TeleoperatedStepsScoredByHand) {
  const Eigen::Vector3d target(0.0, 0.0, -0.04), axis(0.0, 0.0, -1.0);
  ScoreKeeper k(snap(0.0, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), kRest), target, axis);
  EXPECT_FALSE(k.score().valid);
  // step 1 (not engaged): node 1 moved by (0.3, 0.4, 5) mm -> 0.5 mm across the axis; the tip
  // is (3, 4, 0) mm off the target: 5 mm, all of it across; |F| = |(3, 4, 0)| = 5 N
  std::vector<Eigen::Vector3f> n1 = kRest;
  n1[1] += Eigen::Vector3f(0.0003f, 0.0004f, 0.005f);
  k.add(snap(0.01, Eigen::Vector3d(0.003, 0.004, -0.04), Eigen::Vector3d(3, 4, 0), n1), false);
  EXPECT_TRUE(k.score().valid);
  EXPECT_NEAR(k.score().targeting_error, 0.005, 1e-15);
  EXPECT_NEAR(k.score().lateral_targeting_error, 0.005, 1e-15);
  EXPECT_NEAR(k.score().peak_force, 5.0, 1e-15);
  EXPECT_NEAR(k.score().lateral_displacement, 0.0005, 1e-9);  // float node positions
  EXPECT_EQ(k.score().time, 0.0);
  // step 2 (engaged): node 2 moves along the axis only (no lateral part); the tip is 10 mm past
  // the target on the axis: error 10 mm, 0 across; a smaller force: the peak stays
  std::vector<Eigen::Vector3f> n2 = kRest;
  n2[2] += Eigen::Vector3f(0.0f, 0.0f, -0.002f);
  k.add(snap(0.02, Eigen::Vector3d(0.0, 0.0, -0.05), Eigen::Vector3d(1, 0, 0), n2), true);
  EXPECT_NEAR(k.score().targeting_error, 0.010, 1e-15);
  EXPECT_NEAR(k.score().lateral_targeting_error, 0.0, 1e-15);
  EXPECT_NEAR(k.score().peak_force, 5.0, 1e-15);
  EXPECT_NEAR(k.score().peak_force_time, 0.01, 1e-15);
  EXPECT_NEAR(k.score().lateral_displacement, 0.0005, 1e-9);  // the largest so far
  EXPECT_EQ(k.score().time, 0.0);                              // first engaged step
  // steps 3 (engaged) and 4 (released): time = 0.03 - 0.02
  k.add(snap(0.03, Eigen::Vector3d(0.0, 0.0, -0.05), Eigen::Vector3d(0, 0, 6), kRest), true);
  k.add(snap(0.04, Eigen::Vector3d(0.0, 0.0, -0.05), Eigen::Vector3d(0, 0, 1), kRest), false);
  EXPECT_NEAR(k.score().time, 0.01, 1e-15);
  EXPECT_NEAR(k.score().peak_force, 6.0, 1e-15);
  EXPECT_NEAR(k.score().peak_force_time, 0.03, 1e-15);
  EXPECT_EQ(k.score().steps, 4);
}

TEST(ScoreKeeper, WithoutTeleoperationTimeIsWhileTheTipAdvances) {
  const Eigen::Vector3d target(0.0, 0.0, -0.04), axis(0.0, 0.0, -2.0);  // normalised inside
  ScoreKeeper k(snap(0.0, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), kRest), target, axis);
  const double z[] = {0.0, -0.001, -0.002, -0.002, -0.003, -0.003};  // advances at 0.02, 0.03, 0.05
  for (int i = 0; i < 6; ++i) {
    k.add(snap(0.01 * (i + 1), Eigen::Vector3d(0, 0, z[i]), Eigen::Vector3d::Zero(), kRest),
          std::nullopt);
  }
  EXPECT_NEAR(k.score().time, 0.05 - 0.02, 1e-15);
  EXPECT_NEAR(k.score().targeting_error, 0.037, 1e-15);
}

TEST(ScoreKeeper, JsonAndTextInTheReportsUnits) {
  SessionScore s;
  s.valid = true;
  s.targeting_error = 0.00125;
  s.lateral_displacement = 0.002;
  s.peak_force = 1.5;
  s.time = 3.0;
  const nlohmann::json j = score_json(s);
  EXPECT_DOUBLE_EQ(j["targeting_error_mm"].get<double>(), 1.25);
  EXPECT_DOUBLE_EQ(j["lateral_tissue_displacement_mm"].get<double>(), 2.0);
  EXPECT_DOUBLE_EQ(j["peak_force_n"].get<double>(), 1.5);
  EXPECT_DOUBLE_EQ(j["time_s"].get<double>(), 3.0);
  std::ostringstream text;
  print_score(s, text);
  EXPECT_NE(text.str().find("targeting error 1.25 mm"), std::string::npos) << text.str();
  EXPECT_NE(text.str().find("peak force 1.500 N"), std::string::npos) << text.str();
}

}  // namespace
}  // namespace acus::app
