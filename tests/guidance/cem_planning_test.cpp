// CEM planning (seed 003): each cost term of eqs. (1)–(5) against hand-computed values, the
// obstacle sampling, the driver geometry and schedule, the planner on a small model
// (deterministic, independent of the thread count, a warning for an unreachable target) and the
// tracker (stale on dropout, bang-bang bevel switch from a hand-computed prediction).
#include "guidance/cem_planning.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>

#include "sim/simulation.h"

namespace acus::guidance {
namespace {

constexpr double kPi = 3.14159265358979323846;

TEST(CemCost, DistanceIsTheNearestObstaclePoint) {
  // eq. (5): points at distances 5, 1 and 3 from the origin: d = 1
  PointObstacle o;
  o.points = {{3, 4, 0}, {0, 0, 1}, {0, 3, 0}};
  EXPECT_DOUBLE_EQ(obstacle_distance(Eigen::Vector3d::Zero(), o), 1.0);
  EXPECT_DOUBLE_EQ(obstacle_distance(Eigen::Vector3d(3, 4, 1), o), 1.0);  // on (3, 4, 0)
  EXPECT_TRUE(std::isinf(obstacle_distance(Eigen::Vector3d::Zero(), PointObstacle{})));
}

TEST(CemCost, InsideCountsNeedlePointsPerObstacle) {
  // eq. (3): a sphere of radius 1 at the origin and a cylinder x ∈ [0, 2], radius 0.5 about
  // the x axis; the points (0.2, 0, 0) is in both, (1.5, 0.4, 0) in the cylinder only,
  // (0, 0.9, 0) in the sphere only, (3, 0, 0) and (1.5, 0.6, 0) in neither: 2 + 1 + 1 = 4
  std::vector<PointObstacle> obs;
  obs.push_back(sample_sphere({Eigen::Vector3d::Zero(), 1.0}, 0.2));
  obs.push_back(sample_cylinder({0, 0, 0}, {2, 0, 0}, 0.5, 0.2));
  const std::vector<Eigen::Vector3d> needle = {
      {0.2, 0, 0}, {1.5, 0.4, 0}, {0, 0.9, 0}, {3, 0, 0}, {1.5, 0.6, 0}};
  EXPECT_EQ(obstacle_inside_count(needle, obs), 4);
  // a point beyond the cylinder's cap is outside even though it is on the axis line
  EXPECT_FALSE(obs[1].contains({2.1, 0, 0}));
  EXPECT_TRUE(obs[1].contains({2.0, 0.5, 0}));  // on the boundary counts ("on or in")
}

TEST(CemCost, ProximityIsTheHingeSummedOverNodesAndObstacles) {
  // eq. (4) with d_thresh = 1: obstacle A = {(0, 0, 0)}, B = {(10, 0, 0)}; needle points at
  // x = 0.25 (d_A = 0.25, d_B = 9.75) and x = 9.5 (d_A = 9.5, d_B = 0.5) and x = 5 (far):
  // J_dist = (1 − 0.25) + (1 − 0.5) = 1.25
  PointObstacle a, b;
  a.points = {{0, 0, 0}};
  b.points = {{10, 0, 0}};
  const std::vector<Eigen::Vector3d> needle = {{0.25, 0, 0}, {9.5, 0, 0}, {5, 0, 0}};
  EXPECT_DOUBLE_EQ(obstacle_proximity(needle, {a, b}, 1.0), 1.25);
  EXPECT_DOUBLE_EQ(obstacle_proximity(needle, {a, b}, 0.1), 0.0);
}

TEST(CemCost, SampledSurfacesLieOnTheSolidAndCoverIt) {
  const ObstacleSphere s{{1, 2, 3}, 0.004};
  const PointObstacle o = sample_sphere(s, 0.5e-3);
  for (const Eigen::Vector3d& p : o.points) EXPECT_NEAR((p - s.centre).norm(), s.radius, 1e-12);
  // every point of the sphere is within the spacing of a sample
  std::mt19937 rng(7);
  std::normal_distribution<double> n(0, 1);
  for (int i = 0; i < 200; ++i) {
    const Eigen::Vector3d d = Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized();
    EXPECT_LT(obstacle_distance(s.centre + d * s.radius, o), 0.5e-3);
  }
  const PointObstacle c = sample_cylinder({0, 0, 0}, {0, 0.01, 0}, 0.8e-3, 0.25e-3);
  for (int i = 0; i < 200; ++i) {
    const double az = 2 * kPi * i / 200.0, y = 0.01 * ((i * 37) % 200) / 200.0;
    EXPECT_LT(obstacle_distance(Eigen::Vector3d(0.8e-3 * std::cos(az), y, 0.8e-3 * std::sin(az)), c),
              0.25e-3);
  }
}

TEST(CemCost, StepCostsCountGuideMotionAndFlips) {
  // J_s: Δg = (1, −2, 0) mm → w_g (1 + 4) mm²; flips 1, 1, 0 from 0 → two changes
  CemSettings s;
  s.w_guide = 2e4;
  s.w_rotation = 0.05;
  CemPlan p;
  p.insertion = {0.01, 0.01, 0.01};
  p.flip = {1, 1, 0};
  p.guide = {1e-3, -2e-3, 0.0};
  CemCost c;
  plan_step_costs(p, s, c);
  EXPECT_NEAR(c.guide, 2e4 * 5e-6, 1e-15);
  EXPECT_DOUBLE_EQ(c.rotation, 0.1);
}

TEST(CemCost, FinalCostAddsTargetingCompressionAndObstacleTerms) {
  CemSettings s;
  s.w_target = 1e6;
  s.w_compression = 2e3;
  s.alpha = 100;
  s.beta = 1e3;
  s.d_thresh = 1e-3;
  s.needle_point_spacing = 1e-3;
  // the needle along z from (0, 0, 0) to (0, 0, −4 mm): refined to 5 points 1 mm apart; an
  // obstacle point at (0.5 mm, 0, −2 mm): the point at z = −2 mm is 0.5 mm away, those at −1
  // and −3 mm are √1.25 mm > d_thresh: J_dist = 0.5 mm, β J_dist = 0.5; no point inside
  PointObstacle o;
  o.shape = PointObstacle::Shape::Sphere;
  o.a = {0.5e-3, 0, -2e-3};
  o.radius = 0.0;
  o.points = {o.a};
  const Eigen::Vector3d target(3e-3, 4e-3, -4e-3);
  CemCost c;
  c.guide = 0.25;  // step costs already there
  final_costs(Eigen::Vector3d(0, 0, -4e-3), {{0, 0, 0}, {0, 0, -4e-3}}, 1e-4, target, {o}, s, c);
  EXPECT_NEAR(c.target_error, 5e-3, 1e-15);
  EXPECT_NEAR(c.target, 25.0, 1e-9);      // 1e6 · (5 mm)²
  EXPECT_NEAR(c.compression, 0.2, 1e-12);  // 2e3 · 0.1 mm
  EXPECT_EQ(c.inside_count, 0);
  EXPECT_NEAR(c.proximity, 0.5, 1e-9);
  EXPECT_NEAR(c.min_obstacle_distance, 0.5e-3, 1e-15);
  EXPECT_NEAR(c.total, 25.0 + 0.2 + 0.25 + 0.5, 1e-9);
  // a solid sphere of 0.6 mm there holds the point at z = −2 mm: α · 1
  o.radius = 0.6e-3;
  CemCost c2;
  final_costs(Eigen::Vector3d(0, 0, -4e-3), {{0, 0, 0}, {0, 0, -4e-3}}, 0.0, target, {o}, s, c2);
  EXPECT_EQ(c2.inside_count, 1);
  EXPECT_DOUBLE_EQ(c2.inside, 100.0);
}

TEST(CemCost, CompressionIsTheMeanNodalDisplacement) {
  Eigen::Matrix3Xd rest = Eigen::Matrix3Xd::Zero(3, 4);
  Eigen::Matrix3Xd x = rest;
  x.col(0) << 3, 4, 0;  // |u| = 5
  x.col(2) << 0, 0, 1;  // |u| = 1
  EXPECT_DOUBLE_EQ(tissue_compression(x, rest), 1.5);
}

TEST(CemCost, RefinedPolylineKeepsNodesAndSpacing) {
  const auto r = refine_polyline({{0, 0, 0}, {0, 0, 2.5}, {0, 0, 3}}, 1.0);
  // 2.5 → 3 parts, 0.5 → 1 part: 1 + 3 + 1 points
  ASSERT_EQ(r.size(), 5u);
  EXPECT_TRUE(r[3].isApprox(Eigen::Vector3d(0, 0, 2.5)));
  EXPECT_TRUE(r[4].isApprox(Eigen::Vector3d(0, 0, 3)));
}

TEST(CemDriver, GeometryPutsTheTipBeforeTheEntryAndTheGuideSideways) {
  DriverGeometry g;
  g.entry = {0, 0, 0.01};
  g.axis = {0, 0, -1};
  g.needle_length = 0.1;
  g.standoff = 0.002;
  EXPECT_TRUE(g.lateral().isApprox(Eigen::Vector3d::UnitX()));
  const Pose b0 = g.base_pose(0.0, 0.0, 0.0);
  // the tip (base + L along z) 2 mm above the entry
  EXPECT_TRUE((b0 * Eigen::Vector3d(0, 0, 0.1)).isApprox(Eigen::Vector3d(0, 0, 0.012)));
  const Pose b1 = g.base_pose(0.005, kPi, 0.001);
  EXPECT_TRUE((b1 * Eigen::Vector3d(0, 0, 0.1)).isApprox(Eigen::Vector3d(0.001, 0, 0.007)));
  // 180°: the bevel side (the base frame's x) points to −lateral
  EXPECT_TRUE((b1.linear().col(0)).isApprox(-Eigen::Vector3d::UnitX(), 1e-12));
  EXPECT_DOUBLE_EQ(g.depth(Eigen::Vector3d(0.003, 0, -0.02)), 0.03);
}

TEST(CemDriver, ScheduleRotatesFirstThenInsertsWithTheGuide) {
  CemSettings s;
  s.insertion_speed = 0.005;
  s.max_roll_speed = kPi / 0.1;  // 180° in 0.1 s
  CemPlan p;
  p.insertion = {0.002, 0.001};
  p.flip = {0, 1};
  p.guide = {0.001, -0.0005};
  const auto c = plan_schedule(p, s, 0.02);
  // segment 0: 0.002 / (0.005 · 0.02) = 20 steps; then 5 rotation steps; then 10 steps
  ASSERT_EQ(c.size(), 35u);
  EXPECT_NEAR(c[19].travel, 0.002, 1e-15);
  EXPECT_NEAR(c[19].guide, 0.001, 1e-15);
  EXPECT_NEAR(c[9].guide, 0.0005, 1e-15);  // in proportion to the travel
  EXPECT_NEAR(c[24].rotation, kPi, 1e-12);
  EXPECT_NEAR(c[24].travel, 0.002, 1e-15);  // insertion paused while rotating
  EXPECT_NEAR(c[22].rotation, 3 * kPi / 5, 1e-12);
  EXPECT_NEAR(c.back().travel, 0.003, 1e-15);
  EXPECT_NEAR(c.back().guide, 0.0005, 1e-15);
}

// a small two-layer block with a 0.5 mm-like flexible needle at its top centre
sim::Model small_model() {
  sim::ModelParams p;
  p.phantom.size = {0.024, 0.016, 0.024};
  p.phantom.layer_thickness = {0.008, 0.016};
  p.phantom.element_size = 0.008;
  p.phantom.refined_size = 0.004;
  p.phantom.refine_radius = 0.004;
  p.phantom.depth_size = 0.004;
  sim::Material soft, stiff;
  soft.young_modulus = 15e3;
  stiff.young_modulus = 45e3;
  for (sim::Material* m : {&soft, &stiff}) {
    m->puncture_force = 0.05;
    m->cutting_force = 0.02;
    m->friction = 0.2;
  }
  p.layers = {soft, stiff};
  p.solver.time_step = 0.02;
  p.solver.gravity.setZero();
  p.solver.start_at_equilibrium = false;
  p.solver.tissue.refactor = sim::RefactorPolicy::EveryN;
  p.needle.length = 0.05;
  p.needle.outer_diameter = 0.5e-3;
  p.needle.inner_diameter = 0.0;
  p.needle.young_modulus = 60e9;
  p.needle.shear_modulus = 23e9;
  p.needle.beams = 8;
  p.interaction.constraint_distance = 0.004;
  p.interaction.load_radius = 3e-3;
  sim::ModelBuild b = sim::build_model(p);
  EXPECT_TRUE(b.model) << (b.errors.empty() ? "" : b.errors.front());
  return std::move(*b.model);
}

DriverGeometry small_geometry(const sim::Model& m) {
  DriverGeometry g;
  g.entry = {0, 0, m.box_max.z()};
  g.axis = {0, 0, -1};
  g.needle_length = m.needle.length;
  g.standoff = 0.001;
  return g;
}

CemSettings small_settings() {
  CemSettings s;
  s.segments = 2;
  s.samples = 4;
  s.elites = 2;
  s.max_iterations = 2;
  s.insertion_speed = 0.01;
  s.seed = 3;
  return s;
}

TEST(CemPlanner, IsDeterministicAndIndependentOfTheThreadCount) {
  const sim::Model m = small_model();
  const DriverGeometry g = small_geometry(m);
  const Eigen::Vector3d target = g.entry + Eigen::Vector3d(0.3e-3, 0, -0.01);
  CemSettings s = small_settings();
  s.workers = 2;
  const CemPlanResult a = cem_plan(m, g, target, {}, s);
  s.workers = 1;
  const CemPlanResult b = cem_plan(m, g, target, {}, s);
  ASSERT_FALSE(a.rollout.cost.failed);
  EXPECT_EQ(a.samples, 1 + 2 * 4);  // the curvature rollout and N per iteration
  EXPECT_EQ(a.plan.insertion, b.plan.insertion);
  EXPECT_EQ(a.plan.guide, b.plan.guide);
  EXPECT_EQ(a.plan.flip, b.plan.flip);
  EXPECT_EQ(a.rollout.cost.total, b.rollout.cost.total);
  EXPECT_EQ(a.best_cost, b.best_cost);
  // the best cost never rises over the iterations, and it is the rollout's own J
  ASSERT_EQ(a.best_cost.size(), 2u);
  EXPECT_LE(a.best_cost[1], a.best_cost[0]);
  EXPECT_DOUBLE_EQ(a.best_cost.back(), a.rollout.cost.total);
  // the needle went in: the tip is near the target depth
  EXPECT_NEAR(g.depth(a.rollout.tip_final), 0.01, 3e-3);
}

TEST(CemPlanner, UnreachableTargetGetsAWarningAndABestEffortPlan) {
  const sim::Model m = small_model();
  const DriverGeometry g = small_geometry(m);
  // 8 mm sideways at 8 mm depth: beyond any bevel curvature and the guide's 2 mm
  const Eigen::Vector3d target = g.entry + Eigen::Vector3d(0.008, 0, -0.008);
  CemSettings s = small_settings();
  s.max_iterations = 1;
  s.max_guide = 0.002;
  const CemPlanResult r = cem_plan(m, g, target, {}, s);
  ASSERT_FALSE(r.warnings.empty());
  EXPECT_NE(r.warnings.front().find("unreachable"), std::string::npos) << r.warnings.front();
  EXPECT_FALSE(r.rollout.cost.failed);
  EXPECT_FALSE(r.rollout.tip_path.empty());  // a plan all the same
  EXPECT_GT(r.rollout.cost.target_error, s.unreachable_error);
}

// a hand-made plan: straight down, 30 mm, no flips; model curvature 10 /m towards +x at 0°
CemPlanResult straight_plan(const DriverGeometry& g) {
  CemPlanResult r;
  r.plan.insertion = {g.standoff + 0.03};
  r.plan.flip = {0};
  r.plan.guide = {0.0};
  for (int i = 0; i <= 31; ++i) {
    r.rollout.tip_path.push_back(g.entry + g.axis * (i * 1e-3 - g.standoff));
  }
  r.curvature = 10.0;
  return r;
}

Measurements tip_at(const DriverGeometry& g, double t, double lateral, double depth) {
  Measurements m;
  m.time = t;
  devices::EmSample e;
  e.time = t;
  e.position = g.entry + g.axis * depth + Eigen::Vector3d::UnitX() * lateral;
  e.direction = g.axis;
  m.tip = e;
  m.tip_fresh = true;
  m.tip_age = 0.0;
  return m;
}

TEST(CemTracker, DropoutMarksTheAssistanceStaleAndHolds) {
  sim::Model m = small_model();
  CemAssistantParams p;
  p.geometry = small_geometry(m);
  p.target = p.geometry.entry + p.geometry.axis * 0.03;
  CemPlanningAssistant a(p, std::move(m));
  a.set_plan(straight_plan(p.geometry));
  // no sample yet: stale, nothing moves
  Assistance first = a.update(Measurements{});
  EXPECT_TRUE(first.stale);
  EXPECT_FALSE(first.suggestion.any);
  EXPECT_DOUBLE_EQ(a.command().travel, 0.0);
  // a fresh sample: it advances
  Assistance ok = a.update(tip_at(p.geometry, 0.02, 0.0, 0.0));
  EXPECT_FALSE(ok.stale);
  EXPECT_TRUE(ok.suggestion.any);
  const double travel = a.command().travel;
  EXPECT_GT(travel, 0.0);
  EXPECT_EQ(ok.planned_path.size(), 32u);
  // the tracker goes silent for 0.2 s (> stale_after): stale, the command holds
  Measurements old = tip_at(p.geometry, 0.02, 0.0, 0.0);
  old.time = 0.22;
  old.tip_fresh = false;
  old.tip_age = 0.2;
  Assistance stale = a.update(old);
  EXPECT_TRUE(stale.stale);
  EXPECT_FALSE(stale.suggestion.any);
  EXPECT_DOUBLE_EQ(a.command().travel, travel);
  ASSERT_FALSE(stale.warnings.empty());
  EXPECT_NE(stale.warnings.back().find("stale"), std::string::npos);
}

TEST(CemTracker, SwitchesTheBevelWhenThePredictionMissesTheBand) {
  sim::Model m = small_model();
  CemAssistantParams p;
  p.geometry = small_geometry(m);
  p.target = p.geometry.entry + p.geometry.axis * 0.03;
  p.settings.band = 0.3e-3;
  CemPlanningAssistant a(p, std::move(m));
  a.set_plan(straight_plan(p.geometry));
  // on the plan: no switch
  a.update(tip_at(p.geometry, 0.02, 0.0, 0.005));
  EXPECT_FALSE(a.last_step().flipped);
  EXPECT_NEAR(a.last_step().predicted_keep, 0.0, 1e-12);
  // 1 mm to +x at 10 mm depth, heading along the axis: following the plan ends 1 mm off (out
  // of the band); the arcs over the remaining 20 mm: x_T = 1 mm ± ½ · 10 · 0.02² = 1 ± 2 mm:
  // the 180° side (−2 mm) ends at −1 mm, nearer: switch to 180°
  a.update(tip_at(p.geometry, 0.04, 1e-3, 0.01));
  EXPECT_TRUE(a.last_step().flipped);
  EXPECT_NEAR(a.last_step().predicted_keep, -1e-3, 1e-12);
  EXPECT_NEAR(a.last_step().predicted_flip, 3e-3, 1e-12);
  // it then rotates towards 180° with the insertion paused
  const double travel = a.command().travel;
  Assistance r = a.update(tip_at(p.geometry, 0.06, 1e-3, 0.01));
  EXPECT_GT(a.command().rotation, 0.0);
  EXPECT_DOUBLE_EQ(a.command().travel, travel);
  EXPECT_GT(r.suggestion.rotation, 0.0);
  // and does not switch back within min_flip_travel even if the prediction says so
  a.update(tip_at(p.geometry, 0.08, -1e-3, 0.01));
  EXPECT_FALSE(a.last_step().flipped);
}

TEST(CemTracker, AvoidsASideWhoseArcRunsIntoAnObstacle) {
  sim::Model m = small_model();
  CemAssistantParams p;
  p.geometry = small_geometry(m);
  p.target = p.geometry.entry + p.geometry.axis * 0.03;
  p.settings.obstacle_horizon = 8e-3;
  p.settings.obstacle_margin = 0.3e-3;
  // the 0° arc from the axis at 10 mm depth (κ = 10 /m) is at ½ · 10 · (8 mm)² = 0.32 mm at
  // 18 mm depth: inside a 0.2 mm sphere at 0.3 mm; the 180° arc is at −0.32 mm there, 0.42 mm
  // from the sphere's surface (> 0.3 mm)
  const Eigen::Vector3d c = p.geometry.entry + p.geometry.axis * 0.018 + Eigen::Vector3d(0.3e-3, 0, 0);
  p.obstacles = {sample_sphere({c, 0.2e-3}, 0.05e-3)};
  CemPlanningAssistant a(p, std::move(m));
  a.set_plan(straight_plan(p.geometry));
  // on the plan (predicted terminal error 0: the plan's 0° would be kept without the obstacle)
  a.update(tip_at(p.geometry, 0.02, 0.0, 0.01));
  EXPECT_TRUE(a.last_step().flipped);
  a.update(tip_at(p.geometry, 0.04, 0.0, 0.01));
  EXPECT_GT(a.command().rotation, 0.0);  // turning to 180°
}

}  // namespace
}  // namespace acus::guidance
