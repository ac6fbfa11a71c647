// Seed 004's steering method (guidance/moreira_curvature.h): eq. 4, the arc model (eqs. 7-9),
// PCA plane, least-squares circle, the indirect Kalman filter against its closed-form steady
// state, golden-section search, eq. 10's rotation pair, the spline path, and the assistant's
// closed loop, dropout and unreachable-target behaviour on a kinematic (arc) world.
#include "guidance/moreira_curvature.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>

#include "sim/core/units.h"

namespace acus::guidance::moreira {
namespace {

constexpr double kPi = units::kPi;

TEST(MoreiraModel, OfflineRadiusIsEquation4) {
  // r = 17900·E^-0.49 + 25.98 (mm, Pa), evaluated by hand (Python): 151.2544 mm at 25 kPa,
  // 92.8566 mm at 90 kPa, 115.1785 mm at 50 kPa
  EXPECT_NEAR(offline_radius(25e3), 151.2544275e-3, 1e-9);
  EXPECT_NEAR(offline_radius(90e3), 92.8566024e-3, 1e-9);
  EXPECT_NEAR(offline_radius(50e3), 115.1785365e-3, 1e-9);
  EXPECT_GT(offline_radius(25e3), offline_radius(90e3)) << "stiffer tissue, tighter curve";
}

TEST(MoreiraModel, IncrementalMotionIsTheArcOfEquations7And8) {
  // 1.2 mm on r = 100 mm: forward 100 sin(0.012) = 1.19997120 mm, lateral 100 (1 - cos 0.012)
  // = 0.00719991 mm, towards the bevel (+x)
  const Eigen::Vector3d inc = incremental_motion(1.2e-3, 0.1);
  EXPECT_NEAR(inc.z(), 1.1999712002e-3, 1e-12);
  EXPECT_NEAR(inc.x(), 7.1999136e-6, 1e-12);
  EXPECT_EQ(inc.y(), 0.0);
  // eq. (6): x_inc² + z_inc² − 2 r·lateral = 0 (the paper's axes: forward, lateral)
  EXPECT_NEAR(inc.z() * inc.z() + inc.x() * inc.x() - 2.0 * 0.1 * inc.x(), 0.0, 1e-15);
  // a huge radius is a straight step
  EXPECT_EQ(incremental_motion(1e-3, std::numeric_limits<double>::infinity()),
            Eigen::Vector3d(0, 0, 1e-3));
}

TEST(MoreiraModel, PredictionStaysOnTheCircleAndRotationFlipsIt) {
  TipPose t;
  t.p = Eigen::Vector3d(0.01, 0.0, 0.0);
  t.r = pose_from_z_axis(Eigen::Vector3d::Zero(), -Eigen::Vector3d::UnitZ()).linear();
  const double r = 0.08;
  // the arc's centre is r along the bevel direction (the tip frame's x)
  const Eigen::Vector3d centre = t.p + r * t.r.col(0);
  TipPose s = t;
  for (int i = 0; i < 50; ++i) {
    s = predict(s, 0.0, 1e-3, r);
    EXPECT_NEAR((s.p - centre).norm(), r, 1e-12);
  }
  // fifty steps of 1 mm equal one step of 50 mm (the same arc) and the heading turned 50/80 rad
  const TipPose once = predict(t, 0.0, 0.05, r);
  EXPECT_LT((once.p - s.p).norm(), 1e-12);
  EXPECT_NEAR(std::acos(s.r.col(2).dot(t.r.col(2))), 0.05 / r, 1e-9);
  // a half turn about the axis bends the other way, mirrored
  const TipPose flipped = predict(t, kPi, 0.05, r);
  EXPECT_NEAR((flipped.p - t.p).dot(t.r.col(0)), -(once.p - t.p).dot(t.r.col(0)), 1e-12);
  EXPECT_GT((once.p - t.p).dot(t.r.col(0)), 0.01);
}

TEST(MoreiraFit, PcaRecoversATiltedPlane) {
  std::mt19937_64 rng(3);
  std::normal_distribution<double> noise(0.0, 1e-5);
  const Eigen::Vector3d n = Eigen::Vector3d(1.0, -2.0, 0.5).normalized();
  const Eigen::Vector3d a = n.unitOrthogonal(), b = n.cross(a);
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 40; ++i) {
    const double s = 0.001 * i, w = 0.004 * std::sin(0.3 * i);
    pts.push_back(Eigen::Vector3d(0.1, 0.2, -0.3) + s * a + w * b + noise(rng) * n);
  }
  const PlaneFit f = fit_plane(pts);
  ASSERT_TRUE(f.ok);
  EXPECT_GT(std::abs(f.normal.dot(n)), std::cos(units::deg(0.5)));
  EXPECT_LT(f.variances[2], 1e-9);
  EXPECT_GT(f.variances[0], f.variances[1]);
  EXPECT_FALSE(fit_plane({Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones()}).ok);
}

std::vector<Eigen::Vector3d> arc_points(double radius, double length, int n, double sigma,
                                        std::mt19937_64& rng) {
  // an arc in a tilted plane, starting at p0 along direction t0
  std::normal_distribution<double> noise(0.0, sigma);
  const Eigen::Matrix3d rot = Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 1, 0).normalized()).toRotationMatrix();
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < n; ++i) {
    const double s = length * i / (n - 1), th = s / radius;
    const Eigen::Vector3d local(radius * (1.0 - std::cos(th)), 0.0, radius * std::sin(th));
    pts.push_back(Eigen::Vector3d(0.01, -0.02, -0.03) + rot * local +
                  Eigen::Vector3d(noise(rng), noise(rng), noise(rng)));
  }
  return pts;
}

TEST(MoreiraFit, CircleFitRecoversAKnownArcFromNoisySamples) {
  std::mt19937_64 rng(11);
  // exact samples: exact radius
  const ArcFit exact = fit_arc(arc_points(0.1, 0.03, 30, 0.0, rng));
  ASSERT_TRUE(exact.circle.ok);
  EXPECT_NEAR(exact.circle.radius, 0.1, 1e-7);
  EXPECT_LT(exact.circle.rms, 1e-9);
  // 30 noisy samples (10 µm) over 30 mm of a 100 mm arc: within 3 %; and the reported standard
  // error matches the scatter over repeated draws (within 30 %)
  std::vector<double> kappa;
  double reported = 0.0;
  for (int k = 0; k < 200; ++k) {
    const ArcFit f = fit_arc(arc_points(0.1, 0.03, 30, 1e-5, rng));
    ASSERT_TRUE(f.circle.ok);
    kappa.push_back(f.circle.curvature);
    reported += f.circle.curvature_std / 200.0;
  }
  double mean = 0.0, var = 0.0;
  for (double v : kappa) mean += v / kappa.size();
  for (double v : kappa) var += (v - mean) * (v - mean) / (kappa.size() - 1);
  EXPECT_NEAR(mean, 10.0, 0.3);  // 1/m
  EXPECT_NEAR(std::sqrt(var) / reported, 1.0, 0.3) << std::sqrt(var) << " vs " << reported;
  // a straight line: curvature ≈ 0, no blow-up, the line's residual
  std::vector<Eigen::Vector2d> line;
  for (int i = 0; i < 20; ++i) line.emplace_back(0.001 * i, 0.5 * 0.001 * i + 0.002);
  const CircleFit l = fit_circle(line);
  ASSERT_TRUE(l.ok);
  EXPECT_LT(l.curvature, 1e-6);
  EXPECT_LT(l.rms, 1e-12);
}

// Poses along the model's chain of arcs (radius r, 0.2 mm per pose, a half turn after pose 30
// and a quarter turn after pose 60), with N(0, sigma) on every coordinate.
std::vector<TrackedPose> chain_of_arcs(double r, double sigma, uint64_t seed, int n = 90) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, sigma);
  TipPose t;
  t.p = Eigen::Vector3d(0.002, -0.001, -0.01);
  t.r = pose_from_z_axis(Eigen::Vector3d::Zero(), Eigen::Vector3d(0.1, 0.05, -1.0).normalized()).linear();
  std::vector<TrackedPose> out;
  double roll = 0.3, q = 0.02;
  for (int i = 0; i < n; ++i) {
    double alpha = 0.0;
    if (i == 30) alpha = kPi;
    if (i == 60) alpha = kPi / 2;
    if (i > 0) {
      roll += alpha;
      t = predict(t, alpha, 2e-4, r);
      q += 2e-4 / 0.95;  // the tip advances 0.95 of the base's insertion (c = 0.95)
    }
    TrackedPose p;
    p.p = t.p + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    p.r = t.r;  // the measured frame: axis and roll exact, the fit turns it slightly
    p.insertion = q;
    p.roll = roll;
    out.push_back(p);
  }
  return out;
}

TEST(MoreiraFit, SpanFitIsExactOnNoiseFreeArcsAcrossRotations) {
  const SpanFit f = fit_span(chain_of_arcs(0.1, 0.0, 1));
  ASSERT_TRUE(f.ok);
  EXPECT_NEAR(f.curvature, 10.0, 1e-4);  // 1 / 0.1 m
  EXPECT_LT(f.rms, 1e-8);
  EXPECT_NEAR(f.span, 89 * 2e-4 / 0.95, 1e-12);
}

TEST(MoreiraFit, SpanFitResolvesTheCurvatureWhereOneBlockCannot) {
  // the experiment's setting: 0.1 mm tracker noise, 0.2 mm between poses (5 mm/s at 25 Hz)
  const double sigma = 1e-4, kappa = 1.0 / 0.1;
  std::vector<double> est, std_pred, block_std;
  for (uint64_t seed = 1; seed <= 200; ++seed) {
    const std::vector<TrackedPose> poses = chain_of_arcs(0.1, sigma, seed);
    const SpanFit f = fit_span(poses);
    ASSERT_TRUE(f.ok) << seed;
    est.push_back(f.curvature);
    std_pred.push_back(f.curvature_std);
    // the paper's one block: the last 30 poses (no rotation inside), PCA + circle
    std::vector<Eigen::Vector3d> block;
    for (size_t i = 60; i < poses.size(); ++i) block.push_back(poses[i].p);
    block_std.push_back(fit_arc(block).circle.curvature_std);
  }
  auto mean = [](const std::vector<double>& v) {
    double s = 0.0;
    for (double x : v) s += x;
    return s / static_cast<double>(v.size());
  };
  const double m = mean(est);
  double var = 0.0;
  for (double x : est) var += (x - m) * (x - m);
  const double sd = std::sqrt(var / static_cast<double>(est.size() - 1));
  // unbiased within the standard error of the mean of 200 fits (3 sigma), and the reported
  // standard error matches the scatter of the estimates within 25%
  EXPECT_NEAR(m, kappa, 3.0 * sd / std::sqrt(200.0));
  EXPECT_NEAR(mean(std_pred) / sd, 1.0, 0.25) << "predicted " << mean(std_pred) << " seen " << sd;
  // resolvable: the error is a fraction of the curvature (below the assistant's gate of one
  // half); one 6 mm block's curvature error is larger than the curvature itself
  EXPECT_LT(sd, 0.3 * kappa);
  EXPECT_GT(mean(block_std), kappa);
}

TEST(MoreiraFit, SpanFitOfAStraightPathIsZeroWithinItsError) {
  const SpanFit f = fit_span(chain_of_arcs(std::numeric_limits<double>::infinity(), 1e-4, 3));
  ASSERT_TRUE(f.ok);
  EXPECT_LT(std::abs(f.curvature), 3.0 * f.curvature_std);
  EXPECT_FALSE(fit_span(std::vector<TrackedPose>(5)).ok) << "too few poses";
  EXPECT_FALSE(fit_span(std::vector<TrackedPose>(40)).ok) << "no insertion";
}

TEST(MoreiraFusion, SteadyStateGainMatchesTheClosedForm) {
  // Kalata's α-β gains for Q = 0.01, R = 0.1 (λ = √0.1), by hand: α = 0.5462108, β = 0.2130233
  const Eigen::Vector2d closed = steady_state_gain(0.01, 0.1);
  EXPECT_NEAR(closed[0], 0.5462107896, 1e-9);
  EXPECT_NEAR(closed[1], 0.2130232875, 1e-9);
  IndirectKalman kf(0.01, 0.1);
  for (int i = 0; i < 400; ++i) kf.update(0.0);
  EXPECT_NEAR(kf.gain()[0], closed[0], 1e-6);
  EXPECT_NEAR(kf.gain()[1], closed[1], 1e-6);
  // another ratio: Q = R gives λ = 1
  IndirectKalman kf2(0.1, 0.1);
  for (int i = 0; i < 400; ++i) kf2.update(0.0);
  EXPECT_NEAR(kf2.gain()[0], steady_state_gain(0.1, 0.1)[0], 1e-6);
}

TEST(MoreiraFusion, FilterCorrectsTheOfflineRadiusWithAConstantError) {
  IndirectKalman kf;
  const double r_off = 0.15, r_true = 0.12;
  for (int i = 0; i < 60; ++i) kf.update(r_true - r_off);
  EXPECT_NEAR(kf.fused(r_off), r_true, 1e-6);
  EXPECT_EQ(kf.updates(), 60);
}

TEST(MoreiraSearch, GoldenSectionFindsAKnownMinimum) {
  int evaluations = 0;
  const double x = golden_section([](double v) { return (v - 0.7) * (v - 0.7) + 1.0; }, -2.0, 3.0,
                                  1e-6, &evaluations);
  EXPECT_NEAR(x, 0.7, 1e-6);
  // the interval shrinks by 1/φ per evaluation: log(5e6)/log(1.618) ≈ 32 evaluations
  EXPECT_LE(evaluations, 36);
  EXPECT_GE(evaluations, 30);
  // periodic: a minimum near the wrap-around at ±π
  const double a = minimise_angle([](double t) { return 1.0 - std::cos(t - 3.1); }, 12, 1e-6);
  EXPECT_NEAR(a, 3.1, 1e-5);
  const double b = minimise_angle([](double t) { return 1.0 - std::cos(t + 2.0); }, 12, 1e-6);
  EXPECT_NEAR(b, -2.0, 1e-5);
}

TEST(MoreiraSearch, RotationPairPointsTheBevelAtThePath) {
  // the tip goes down (-z) with its bevel towards world +x; the path curves towards world +y
  // with the model's own radius, so the best first rotation turns the bevel to +y: the tip
  // frame's x after a rotation α is (cos α, −sin α, 0), hence α = −π/2, with J ≈ 0
  TipPose tip;
  tip.r = pose_from_z_axis(Eigen::Vector3d::Zero(), -Eigen::Vector3d::UnitZ()).linear();
  const double r = 0.1;
  auto path_at = [&](const Eigen::Vector3d& p) {
    const double d = -p.z();
    return Eigen::Vector3d(0.0, r - std::sqrt(r * r - d * d), -d);
  };
  const RotationPlan plan = plan_rotations(tip, 1.2e-3, r, path_at);
  EXPECT_NEAR(plan.alpha, -kPi / 2, 0.01);
  EXPECT_NEAR(std::remainder(plan.alpha_next, 2 * kPi), 0.0, 0.05);
  EXPECT_LT(plan.cost, 1e-7);
  EXPECT_GT(plan.evaluations, 100);
  // and J itself is eq. 10 by hand for a straight path: both predicted tips lie r(1 − cos)
  // off the axis at 1.2 mm and 2.4 mm of arc: 100(1 − cos 0.012) + 100(1 − cos 0.024) mm
  auto straight = [](const Eigen::Vector3d& p) { return Eigen::Vector3d(0, 0, p.z()); };
  EXPECT_NEAR(lookahead_cost(tip, 0.0, 0.0, 1.2e-3, r, straight),
              0.1 * (1 - std::cos(0.012)) + 0.1 * (1 - std::cos(0.024)), 1e-12);
}

TEST(MoreiraPath, SplineAvoidsTheObstacleAndStartsAlongTheAxis) {
  const Eigen::Vector3d entry(0, 0, 0), axis(0, 0, -1), target(0.002, 0, -0.08);
  const PlannedPath straight = plan_path(entry, axis, target, {}, 0.002, 1.2e-3, 0.1);
  ASSERT_GE(straight.points.size(), 60u);
  EXPECT_TRUE(straight.reachable);
  EXPECT_LT((straight.points.back() - target).norm(), 1e-12);
  EXPECT_NEAR(straight.depth[1] - straight.depth[0], 0.08 / std::ceil(0.08 / 1.2e-3), 1e-12);
  ObstacleSphere o;
  o.centre = Eigen::Vector3d(0.0005, 0, -0.04);
  o.radius = 0.0015;
  const PlannedPath around = plan_path(entry, axis, target, {o}, 0.001, 1.2e-3, 0.1);
  EXPECT_TRUE(around.reachable) << (around.warnings.empty() ? "" : around.warnings[0]);
  double closest = 1.0;
  for (const auto& p : around.points) closest = std::min(closest, (p - o.centre).norm() - o.radius);
  EXPECT_GT(closest, 0.0008);
  // tangent to the axis at the entry: the first point is off the axis by no more than the
  // path's curvature allows from a zero slope, κ d²/2
  const double d1 = around.depth[1];
  EXPECT_LT(std::hypot(around.points[1].x(), around.points[1].y()),
            0.5 * around.max_curvature * d1 * d1 * 1.01);
  EXPECT_LT(around.max_curvature, 10.0);  // gentler than the 100 mm needle
  EXPECT_TRUE(around.warnings.empty());
}

TEST(MoreiraPath, UnreachableTargetWarnsAndPlansTheNearestReachablePoint) {
  // 30 mm sideways at 50 mm depth with r = 100 mm: at most 100 − √(100² − 50²) = 13.40 mm
  const PlannedPath p = plan_path({0, 0, 0}, {0, 0, -1}, {0.03, 0, -0.05}, {}, 0.002, 1.2e-3, 0.1);
  EXPECT_FALSE(p.reachable);
  ASSERT_FALSE(p.warnings.empty());
  EXPECT_NE(p.warnings[0].find("target unreachable"), std::string::npos) << p.warnings[0];
  EXPECT_NEAR(p.planned_target.x(), 0.1 - std::sqrt(0.01 - 0.0025), 1e-9);
  EXPECT_NEAR(p.planned_target.z(), -0.05, 1e-12);
}

// A kinematic world for the assistant: the tip follows the arc model with the true radius,
// the tracker samples it at 40 Hz with noise, the robot applies the suggested rotations
// instantly and inserts at constant speed.
struct ArcWorld {
  TipPose truth;
  double roll = 0.0, time = 0.0, last_sample = -1.0, inserted = 0.0;
  std::optional<devices::EmSample> sample;
  std::mt19937_64 rng{5};
  double sigma = 1e-4;
  bool dropout = false;

  Measurements measure(const Eigen::Vector3d& target) {
    Measurements m;
    m.time = time;
    if (!dropout && time - last_sample >= 0.025 - 1e-9) {
      std::normal_distribution<double> n(0.0, sigma);
      devices::EmSample s;
      s.time = time;
      s.position = truth.p + Eigen::Vector3d(n(rng), n(rng), n(rng));
      s.direction = truth.r.col(2);
      sample = s;
      last_sample = time;
      m.tip_fresh = true;
    }
    m.tip = sample;
    m.tip_age = sample ? time - sample->time : 0.0;
    m.base_pose.linear() = truth.r;
    m.rotation = roll;
    m.insertion = inserted;
    m.entry_point = Eigen::Vector3d::Zero();
    m.insertion_direction = -Eigen::Vector3d::UnitZ();
    m.target = target;
    return m;
  }
  void insert(double step, double radius) {
    truth = predict(truth, 0.0, step, radius);
    inserted += step;
  }
};

TEST(MoreiraAssistant, SteersAMismatchedArcWorldOntoTheTarget) {
  MoreiraParams p;
  p.layers = {ModelLayer{0.0, 25e3}};  // the method believes 25 kPa: r = 151 mm
  p.insertion_speed = 5e-3;
  MoreiraAssistant a(p);
  ArcWorld w;
  w.truth.r = pose_from_z_axis(Eigen::Vector3d::Zero(), -Eigen::Vector3d::UnitZ()).linear();
  const double r_true = 0.11;  // the needle really bends tighter (mismatch)
  const Eigen::Vector3d target(-0.004, 0.003, -0.07);
  const double h = 0.01;
  Assistance last;
  for (int i = 0; i < 3000; ++i) {
    last = a.update(w.measure(target));
    ASSERT_TRUE(last.valid);
    ASSERT_FALSE(last.stale);
    if (last.remaining_depth <= 0.0) break;
    w.truth.r = w.truth.r * Eigen::AngleAxisd(last.suggestion.rotation, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    w.roll += last.suggestion.rotation;
    w.insert(p.insertion_speed * h, r_true);
    w.time += h;
  }
  EXPECT_LE(last.remaining_depth, 0.0);
  EXPECT_LT((w.truth.p - target).norm(), 0.8e-3);
  EXPECT_GT(a.decisions(), 8);
  EXPECT_GE(a.curvature_history().size(), 8u);
}

TEST(MoreiraAssistant, OnlineFitPullsTheRadiusTowardsTheTruth) {
  // low tracker noise and long blocks (3 s at 5 mm/s = 15 mm): the fits pass the gate and the
  // fused radius moves from the offline 151 mm towards the true 110 mm
  MoreiraParams p;
  p.layers = {ModelLayer{0.0, 25e3}};
  p.insertion_speed = 5e-3;
  p.period = 3.0;
  p.window = 75;
  MoreiraAssistant a(p);
  ArcWorld w;
  w.sigma = 1e-5;
  w.truth.r = pose_from_z_axis(Eigen::Vector3d::Zero(), -Eigen::Vector3d::UnitZ()).linear();
  const Eigen::Vector3d target(0.008, 0.0, -0.09);
  for (int i = 0; i < 4000; ++i) {
    const Assistance s = a.update(w.measure(target));
    if (s.remaining_depth <= 0.0) break;
    w.truth.r = w.truth.r * Eigen::AngleAxisd(s.suggestion.rotation, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    w.roll += s.suggestion.rotation;
    w.insert(p.insertion_speed * 0.01, 0.11);
    w.time += 0.01;
  }
  const auto& h = a.curvature_history();
  ASSERT_GE(h.size(), 4u);
  int used = 0;
  for (const auto& c : h) used += c.online_used ? 1 : 0;
  EXPECT_GE(used, 2);
  EXPECT_NEAR(h.back().r_offline, 0.1512544, 1e-6);
  EXPECT_LT(std::abs(h.back().r_fused - 0.11), 0.25 * std::abs(h.back().r_offline - 0.11))
      << h.back().r_fused;
}

// The experiment's setting (5 mm/s, 1.2 s periods, 30-pose blocks, 0.1 mm noise) on an arc
// world whose radius is 110 mm while the method's model says 151 mm; returns the history.
std::vector<CurvatureRecord> protocol_run(int fit_blocks) {
  MoreiraParams p;
  p.layers = {ModelLayer{0.0, 25e3}};
  p.insertion_speed = 5e-3;
  p.fit_blocks = fit_blocks;
  MoreiraAssistant a(p);
  ArcWorld w;
  w.truth.r = pose_from_z_axis(Eigen::Vector3d::Zero(), -Eigen::Vector3d::UnitZ()).linear();
  const Eigen::Vector3d target(0.006, 0.0, -0.09);
  for (int i = 0; i < 4000; ++i) {
    const Assistance s = a.update(w.measure(target));
    if (s.remaining_depth <= 0.0) break;
    w.truth.r = w.truth.r * Eigen::AngleAxisd(s.suggestion.rotation, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    w.roll += s.suggestion.rotation;
    w.insert(p.insertion_speed * 0.01, 0.11);
    w.time += 0.01;
  }
  return a.curvature_history();
}

TEST(MoreiraAssistant, MultiBlockFitsAreFusedAtTheProtocolsSetting) {
  const std::vector<CurvatureRecord> paper = protocol_run(1), ours = protocol_run(3);
  int used_paper = 0, used_ours = 0;
  for (const auto& c : paper) used_paper += c.online_used ? 1 : 0;
  for (const auto& c : ours) used_ours += c.online_used ? 1 : 0;
  EXPECT_EQ(used_paper, 0) << "one 6 mm block cannot resolve a 110 mm radius at 0.1 mm noise";
  ASSERT_GE(ours.size(), 10u);
  EXPECT_GE(used_ours, static_cast<int>(ours.size()) / 2);
  // over the second half of the insertion the fused radius is closer to the truth than the
  // offline one: its mean error at most half the offline error (seen: 13 mm against 41 mm)
  double err = 0.0;
  int n = 0;
  for (size_t i = ours.size() / 2; i < ours.size(); ++i, ++n) err += std::abs(ours[i].r_fused - 0.11);
  EXPECT_LT(err / n, 0.5 * std::abs(ours.back().r_offline - 0.11)) << err / n;
}

TEST(MoreiraAssistant, TrackerDropoutMarksTheAssistanceStale) {
  MoreiraParams p;
  p.insertion_speed = 5e-3;
  MoreiraAssistant a(p);
  ArcWorld w;
  w.truth.r = pose_from_z_axis(Eigen::Vector3d::Zero(), -Eigen::Vector3d::UnitZ()).linear();
  const Eigen::Vector3d target(0, 0, -0.05);
  for (int i = 0; i < 100; ++i) {
    const Assistance s = a.update(w.measure(target));
    EXPECT_FALSE(s.stale);
    EXPECT_TRUE(s.suggestion.any);
    w.insert(5e-5, 0.1);
    w.time += 0.01;
  }
  w.dropout = true;
  bool stale = false;
  for (int i = 0; i < 40; ++i) {
    const Assistance s = a.update(w.measure(target));
    if (s.stale) {
      stale = true;
      EXPECT_FALSE(s.suggestion.any) << "no suggestion while blind";
      ASSERT_FALSE(s.warnings.empty());
      EXPECT_NE(s.warnings.back().find("tracker dropout"), std::string::npos);
    }
    w.time += 0.01;
  }
  EXPECT_TRUE(stale);
  // the tracker comes back: fresh assistance again
  w.dropout = false;
  const Assistance back = a.update(w.measure(target));
  EXPECT_FALSE(back.stale);
  EXPECT_TRUE(back.suggestion.any);
  // no tip at all yet: stale as well
  MoreiraAssistant fresh(p);
  Measurements none;
  EXPECT_TRUE(fresh.update(none).stale);
}

TEST(MoreiraAssistant, UnreachableTargetIsWarnedInEveryAssistance) {
  MoreiraParams p;
  p.layers = {ModelLayer{0.0, 90e3}};  // r = 93 mm
  MoreiraAssistant a(p);
  ArcWorld w;
  w.truth.r = pose_from_z_axis(Eigen::Vector3d::Zero(), -Eigen::Vector3d::UnitZ()).linear();
  const Assistance s = a.update(w.measure(Eigen::Vector3d(0.04, 0.0, -0.04)));
  ASSERT_FALSE(s.warnings.empty());
  EXPECT_NE(s.warnings[0].find("target unreachable"), std::string::npos);
  EXPECT_FALSE(a.path().reachable);
  EXPECT_FALSE(s.planned_path.empty());
  EXPECT_TRUE(s.suggestion.any) << "a best-effort plan is still followed";
}

}  // namespace
}  // namespace acus::guidance::moreira
