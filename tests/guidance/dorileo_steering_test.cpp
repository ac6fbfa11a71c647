// Seed 001's adaptive deflection model and steering assistant (guidance/dorileo_steering.h):
// each equation against hand-computed values, the assistant on synthetic measurements (pause
// detection, H adaptation, entry suggestion, steering that zeroes the predicted miss, an
// unreachable target, a tracker dropout).
#include "guidance/dorileo_steering.h"

#include <gtest/gtest.h>

#include <cmath>

namespace acus::guidance {
namespace {

constexpr double kPi = 3.14159265358979323846;

TEST(DorileoModel, SecondMomentOfAHollowNeedleEq2) {
  // 18G: d_out = 1.27 mm, d_in = 0.838 mm; 1.27⁴ = 2.601446, 0.838⁴ = 0.493147 (mm⁴)
  // I = π/64 · 2.108300 mm⁴ = 0.0490874 · 2.108300 = 0.1034909 mm⁴
  EXPECT_NEAR(needle_second_moment(1.27e-3, 0.838e-3), 0.1034909e-12, 1e-18);
  // a solid wire: π d⁴/64
  EXPECT_NEAR(needle_second_moment(1e-3, 0.0), kPi / 64.0 * 1e-12, 1e-20);
}

TEST(DorileoModel, NeedleStiffnessEq1FallsWithTheCubeOfTheLength) {
  // Kn = 3 · 193e9 · 1.034909e-13 / 0.2³ = 0.0599212 / 0.008 = 7.49015 N/m
  EXPECT_NEAR(needle_stiffness(193e9, 1.034909e-13, 0.2), 7.49015, 1e-4);
  EXPECT_NEAR(needle_stiffness(193e9, 1.034909e-13, 0.1), 8.0 * 7.49015, 1e-3);
}

TEST(DorileoModel, DeflectionEq7AndItsInverseEq8) {
  // δx̂ = 490 · 0.03 · 0.1 / (490 + 10) = 0.00294 m
  EXPECT_NEAR(predicted_deflection(490.0, 10.0, 0.03, 0.1), 0.00294, 1e-12);
  // H = (490 + 10) · 0.00294 / (490 · 0.03) = 0.1
  EXPECT_NEAR(adapted_h(490.0, 10.0, 0.00294, 0.03), 0.1, 1e-12);
  // a stiff needle (Kn ≫ Kt) hardly deflects
  EXPECT_LT(predicted_deflection(490.0, 1e6, 0.03, 0.1), 1e-5);
}

TEST(DorileoModel, LineAtDepthAndPredictedTipEq3) {
  const PlanePoint a(0.0, -0.1), b(0.001, 0.0);
  // slope 0.001 / 0.1 = 0.01 per metre of depth: at y = 0.05, x = 0.001 + 0.0005
  const auto l = line_at_depth(a, b, 0.05);
  ASSERT_TRUE(l);
  EXPECT_NEAR(l->x(), 0.0015, 1e-12);
  EXPECT_FALSE(line_at_depth(PlanePoint(0, 0), PlanePoint(1, 0), 0.05));
  // N̂ = L + δx̂: 0.0015 + 490 · 0.05 · 0.1 / 500 = 0.0015 + 0.0049
  const auto n = predict_tip(a, b, 0.05, 490.0, 10.0, 0.1);
  ASSERT_TRUE(n);
  EXPECT_NEAR(n->x(), 0.0064, 1e-12);
  EXPECT_NEAR(n->y(), 0.05, 1e-15);
}

TEST(DorileoModel, SuggestedEntryInvertsTheModel) {
  // x_E = 0 − 490 · 0.085 · 0.1 / 500 = −0.00833 m: the needle that deflects +8.33 mm enters
  // that far on the other side
  const PlanePoint t(0.0, 0.085);
  const double xe = suggested_entry_x(t, 490.0, 10.0, 0.1);
  EXPECT_NEAR(xe, -0.00833, 1e-12);
  // forward check: from E = (x_E, 0) straight down, eq. (3) lands on T
  const auto n = predict_tip(PlanePoint(xe, -0.2), PlanePoint(xe, 0.0), 0.085, 490.0, 10.0, 0.1);
  ASSERT_TRUE(n);
  EXPECT_NEAR(n->x(), 0.0, 1e-12);
}

TEST(DorileoModel, SteeringAngleMovesTheFinalPredictionOntoTheTarget) {
  const PlanePoint base(0.0, -0.17), tip(0.002, 0.03), target(0.0, 0.085);
  // C = 0.002 + (0.055 / 0.2) · 0.002 = 0.00255; D = 0 − 490 · 0.055 · 0.05 / 500 = −0.002695
  // φ = (D − C) / 0.055 = −0.0953636
  const auto phi = steering_angle(base, tip, target, 490.0, 10.0, 0.05);
  ASSERT_TRUE(phi);
  EXPECT_NEAR(*phi, -0.0953636, 1e-6);
  // the base moved as the assistant suggests (lateral shift φ·(B_y − N_y)) puts N̂_F on T
  const PlanePoint moved(base.x() + *phi * (base.y() - tip.y()), base.y());
  const auto n = predict_tip(moved, tip, target.y(), 490.0, 10.0, 0.05);
  ASSERT_TRUE(n);
  EXPECT_NEAR(n->x(), target.x(), 1e-12);
  // no angle for a target above the tip
  EXPECT_FALSE(steering_angle(base, tip, PlanePoint(0.0, 0.01), 490.0, 10.0, 0.05));
}

TEST(DorileoModel, PlaneAdaptsHFromTheMeasuredDeflection) {
  DeflectionPlane p;
  p.reset(PlanePoint(0.0, -0.2), 0.3);
  EXPECT_DOUBLE_EQ(p.h(), 0.3);
  // first step from the vertical axis (B_0 E): δx_1 = 1 mm over 30 mm
  EXPECT_NEAR(p.add_node(PlanePoint(0.001, 0.03), 490.0, 10.0, ReferenceLine::Base), 0.001, 1e-15);
  EXPECT_NEAR(p.h(), 500.0 * 0.001 / (490.0 * 0.03), 1e-12);
  // second step, link reference: the line (N_0 N_1) at 60 mm is at x = 2 mm; N_2 at 3.5 mm
  // gives δx_2 = 1.5 mm
  EXPECT_NEAR(p.add_node(PlanePoint(0.0035, 0.06), 490.0, 10.0, ReferenceLine::Link), 0.0015,
              1e-12);
  EXPECT_NEAR(p.h(), 500.0 * 0.0015 / (490.0 * 0.03), 1e-12);
  ASSERT_EQ(p.h_history().size(), 3u);
  // base reference: the base the step started from (moved after steering) and N_2
  p.set_step_base(PlanePoint(-0.0035, -0.2));
  const auto [a, b] = p.reference(ReferenceLine::Base);
  EXPECT_DOUBLE_EQ(a.x(), -0.0035);
  EXPECT_DOUBLE_EQ(b.y(), 0.06);
}

// -------------------------------------------------------------------------------------------
// the assistant on synthetic measurements: a needle along −z, bevel towards +x, target 85 mm
// deep; the tracker gives 40 Hz samples
// -------------------------------------------------------------------------------------------

struct Feed {
  DorileoSteering a;
  Measurements m;
  double t = 0.0;
  explicit Feed(const DorileoParams& p) : a(p) {
    m.entry_point = Eigen::Vector3d::Zero();
    m.insertion_direction = -Eigen::Vector3d::UnitZ();
    m.target = Eigen::Vector3d(0, 0, -0.085);
    set_base(Eigen::Vector3d(0, 0, 0.203));
  }
  void set_base(const Eigen::Vector3d& b) {
    m.base_pose = pose_from_z_axis(b, -Eigen::Vector3d::UnitZ());
  }
  // `seconds` of updates every 10 ms with a fresh tip sample every 25 ms at `tip`
  Assistance run(const Eigen::Vector3d& tip, double seconds, bool tracked = true) {
    Assistance out;
    const int n = static_cast<int>(std::lround(seconds / 0.01));
    for (int k = 0; k < n; ++k) {
      t += 0.01;
      m.time = t;
      const bool sample = std::fmod(t + 1e-9, 0.025) < 0.01;
      if (tracked && sample) {
        devices::EmSample s;
        s.time = t;
        s.position = tip;
        s.direction = -Eigen::Vector3d::UnitZ();
        m.tip = s;
      }
      m.tip_fresh = tracked && sample;
      m.tip_age = m.tip ? t - m.tip->time : 0.0;
      out = a.update(m);
    }
    return out;
  }
};

DorileoParams params() {
  DorileoParams p;
  p.tissue_stiffness = 490.0;
  p.h0 = 0.1;
  return p;
}

TEST(DorileoSteering, SuggestsTheEntryPointFromH0) {
  Feed f(params());
  EXPECT_FALSE(f.a.update(Measurements{}).valid);
  const Assistance a = f.run(Eigen::Vector3d(0, 0, 0.003), 0.1);
  ASSERT_TRUE(a.valid);
  ASSERT_TRUE(a.suggested_entry);
  // L = 0.2 m of needle below the base (tip 3 mm above the entry): Kn = 3EI/L³
  const double kn = needle_stiffness(193e9, needle_second_moment(1.27e-3, 0.838e-3), 0.2);
  EXPECT_NEAR(f.a.needle_stiffness_now(), kn, 1e-9);
  EXPECT_NEAR(a.suggested_entry->x(), -490.0 * 0.085 * 0.1 / (490.0 + kn), 1e-9);
  EXPECT_NEAR(a.suggested_entry->y(), 0.0, 1e-12);
  EXPECT_NEAR(a.suggested_entry->z(), 0.0, 1e-12);
  // the first step: 85 mm in about 30 mm steps is three of 28.3 mm
  EXPECT_NEAR(a.suggestion.insertion, 0.085 / 3.0, 1e-12);
  EXPECT_DOUBLE_EQ(a.suggestion.lateral_angle, 0.0);
}

TEST(DorileoSteering, MeasuresANodeAtRestAdaptsHAndSteersOntoTheTarget) {
  Feed f(params());
  f.run(Eigen::Vector3d(0, 0, 0.003), 0.1);
  // insertion: the base moves (no node while it moves)
  for (int k = 1; k <= 30; ++k) {
    f.set_base(Eigen::Vector3d(0, 0, 0.203 - 0.001 * k));
    f.run(Eigen::Vector3d(0.0, 0, 0.003 - 0.001 * k), 0.01);
  }
  EXPECT_EQ(f.a.measured_nodes(), 0);
  // at rest: the tip 27 mm deep, deflected 1.2 mm; after settle (0.3 s) + averaging (0.25 s)
  const Eigen::Vector3d tip(0.0012, 0.0, -0.027);
  f.run(tip, 0.4);
  EXPECT_EQ(f.a.measured_nodes(), 0);
  Assistance a = f.run(tip, 0.3);
  ASSERT_EQ(f.a.measured_nodes(), 1);
  const double kn = f.a.needle_stiffness_now();
  // H_1 from eq. (8) with the Kn of the step (L = 0.2 m before this node): δx = 1.2 mm, δy = 27 mm
  const double kn_step = needle_stiffness(193e9, needle_second_moment(1.27e-3, 0.838e-3), 0.2);
  EXPECT_NEAR(f.a.plane(0).h(), (490.0 + kn_step) * 0.0012 / (490.0 * 0.027), 1e-9);
  // the suggestion: steer (the predicted miss is not zero) and insert the next 29 mm
  ASSERT_TRUE(a.suggestion.any);
  EXPECT_GT(a.predicted_miss, 1e-3);
  EXPECT_GT(a.suggestion.lateral_angle, 0.0);
  EXPECT_NEAR(a.suggestion.insertion, 0.058 / 2.0, 1e-9);
  EXPECT_NE(a.suggestion.text.find("steer"), std::string::npos);
  // the predicted path ends at the target depth at the predicted final tip
  ASSERT_GE(a.predicted_path.size(), 2u);
  EXPECT_NEAR(a.predicted_path.back().z(), -0.085, 1e-9);
  EXPECT_NEAR((a.predicted_path.back() - a.predicted_path.front()).z(), -0.058, 1e-9);
  // the robot applies the base translation: the new prediction is on the target
  const Eigen::Vector3d b = f.m.base_pose.translation() + a.suggestion.base_translation;
  f.set_base(b);
  a = f.run(tip, 0.05);
  EXPECT_LT(a.predicted_miss, 1e-6);
  EXPECT_NEAR(a.suggestion.lateral_angle, 0.0, 1e-12);
  EXPECT_NE(a.suggestion.text.find("on course"), std::string::npos);
  EXPECT_NEAR(kn, f.a.needle_stiffness_now(), 1e-12);
}

TEST(DorileoSteering, SteeringEfficacyScalesTheTurnAndTheModelsAxis) {
  // the same pause with the paper's rigid pivot (k = 1) and with k = 0.5 (extension)
  auto pause = [](double k, Eigen::Vector3d* shift) {
    DorileoParams p = params();
    p.h0 = 0.02;
    p.max_steering_angle = 20.0 * kPi / 180.0;  // no clipping here
    p.steering_efficacy = k;
    Feed f(p);
    f.run(Eigen::Vector3d(0, 0, 0.003), 0.1);
    f.set_base(Eigen::Vector3d(0, 0, 0.173));
    const Eigen::Vector3d tip(0.0012, 0.0, -0.027);
    Assistance a = f.run(tip, 0.7);
    *shift = a.suggestion.base_translation;
    // the robot turns as suggested: the model's axis turns by k times that, onto the target
    f.set_base(f.m.base_pose.translation() + a.suggestion.base_translation);
    return f.run(tip, 0.05);
  };
  Eigen::Vector3d s1, s2;
  const Assistance a1 = pause(1.0, &s1);
  const Assistance a2 = pause(0.5, &s2);
  ASSERT_GT(s1.norm(), 1e-4);
  EXPECT_NEAR((s2 - 2.0 * s1).norm(), 0.0, 1e-12);
  EXPECT_LT(a1.predicted_miss, 1e-6);
  EXPECT_LT(a2.predicted_miss, 1e-6);
}

TEST(DorileoSteering, UnreachableTargetIsWarnedAndTheLimitSuggested) {
  DorileoParams p = params();
  p.max_steering_angle = 2.0 * kPi / 180.0;
  Feed f(p);
  f.m.target = Eigen::Vector3d(0.04, 0, -0.085);  // 40 mm to the side
  f.run(Eigen::Vector3d(0, 0, 0.003), 0.1);
  f.set_base(Eigen::Vector3d(0, 0, 0.173));
  const Assistance a = f.run(Eigen::Vector3d(0.0, 0.0, -0.027), 0.8);
  ASSERT_EQ(f.a.measured_nodes(), 1);
  bool warned = false;
  for (const std::string& w : a.warnings) warned |= w.find("unreachable") != std::string::npos;
  EXPECT_TRUE(warned);
  EXPECT_NEAR(a.suggestion.lateral_angle, p.max_steering_angle, 1e-12);
  EXPECT_TRUE(a.suggestion.any);
  EXPECT_GT(a.suggestion.base_translation.norm(), 0.0);
}

TEST(DorileoSteering, TrackerDropoutMarksTheAssistanceStale) {
  Feed f(params());
  f.run(Eigen::Vector3d(0, 0, 0.003), 0.1);
  f.set_base(Eigen::Vector3d(0, 0, 0.173));
  // the tracker loses the tip as the needle stops: no node, stale, no suggestion
  Assistance a = f.run(Eigen::Vector3d(0.001, 0, -0.027), 1.0, false);
  EXPECT_TRUE(a.stale);
  EXPECT_FALSE(a.suggestion.any);
  EXPECT_DOUBLE_EQ(a.suggestion.lateral_angle, 0.0);
  EXPECT_EQ(f.a.measured_nodes(), 0);
  bool warned = false;
  for (const std::string& w : a.warnings) warned |= w.find("dropout") != std::string::npos;
  EXPECT_TRUE(warned);
  // the tracker comes back: fresh again, and the node is measured after the averaging time
  a = f.run(Eigen::Vector3d(0.001, 0, -0.027), 0.05);
  EXPECT_FALSE(a.stale);
  f.run(Eigen::Vector3d(0.001, 0, -0.027), 0.4);
  EXPECT_EQ(f.a.measured_nodes(), 1);
}

TEST(DorileoSteering, ThreeDimensionalModeSteersInBothPlanes) {
  DorileoParams p = params();
  p.three_d = true;
  p.image_lateral = Eigen::Vector3d::UnitX();
  p.h0_second = 0.05;
  Feed f(p);
  const Assistance pre = f.run(Eigen::Vector3d(0, 0, 0.003), 0.1);
  ASSERT_TRUE(pre.suggested_entry);
  const double kn = f.a.needle_stiffness_now();
  // plane 1's lateral axis is axis × x = (−z) × x = −y: its deflection moves the entry to +y
  EXPECT_NEAR(pre.suggested_entry->x(), -490.0 * 0.085 * 0.1 / (490.0 + kn), 1e-9);
  EXPECT_NEAR(pre.suggested_entry->y(), 490.0 * 0.085 * 0.05 / (490.0 + kn), 1e-9);
  f.set_base(Eigen::Vector3d(0, 0, 0.173));
  const Eigen::Vector3d tip(0.001, 0.0005, -0.027);
  Assistance a = f.run(tip, 0.7);
  ASSERT_EQ(f.a.measured_nodes(), 1);
  EXPECT_GT(std::abs(a.suggestion.base_translation.x()), 0.0);
  EXPECT_GT(std::abs(a.suggestion.base_translation.y()), 0.0);
  f.set_base(f.m.base_pose.translation() + a.suggestion.base_translation);
  a = f.run(tip, 0.05);
  EXPECT_LT(a.predicted_miss, 1e-6);
}

}  // namespace
}  // namespace acus::guidance
