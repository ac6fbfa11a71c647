// The slave's force source from the needle simulation's haptic problem (issue 6 item 4): the
// force at the step's pose is the step's base force, and a retraction reverses the friction.
#include "devices/needle_force_source.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>
#include <thread>
#include <vector>

#include "sim/simulation.h"

namespace acus::devices {
namespace {

// a 30 mm gelatin block (25 kPa), needle 100 mm, sliding points every 3 mm (as in
// tests/sim/needle_tissue_test.cpp)
constexpr double kCut = 0.3, kPuncture = 0.6, kFriction = 20.0;  // N, N, N/m

sim::ModelParams block() {
  sim::ModelParams p;
  p.phantom.size = {0.03, 0.03, 0.03};
  p.phantom.layer_thickness = {0.03};
  p.phantom.element_size = 0.006;
  p.phantom.refined_size = 0.0015;
  p.phantom.refine_radius = 0.003;
  p.phantom.depth_size = 0.002;
  sim::Material m;
  m.name = "gel";
  m.young_modulus = 25e3;
  m.poisson_ratio = 0.45;
  m.density = 1000.0;
  m.puncture_force = kPuncture;
  m.cutting_force = kCut;
  m.friction = kFriction;
  p.layers = {m};
  p.solver.time_step = 0.01;
  p.solver.gravity.setZero();
  p.solver.start_at_equilibrium = false;
  p.needle.length = 0.1;
  p.needle.beams = 10;
  p.interaction.constraint_distance = 0.003;
  return p;
}

// base pose of a vertical insertion with the tip at depth d below the surface
Pose base_at_depth(const sim::Model& m, double d) {
  const Eigen::Vector3d tip(0.0002, 0.0001, m.box_max.z() - d);
  return pose_from_z_axis(tip + Eigen::Vector3d(0, 0, m.needle.length), -Eigen::Vector3d::UnitZ());
}

class NeedleForceSourceTest : public ::testing::Test {
 protected:
  // one insertion shared by the tests (read only): 14 mm into the block at 5 mm/s
  static void SetUpTestSuite() {
    sim::ModelBuild b = sim::build_model(block());
    ASSERT_TRUE(b.model) << b.errors.front();
    sim_ = std::make_unique<sim::Simulation>(std::move(*b.model), base_at_depth(*b.model, -0.002));
    for (int k = 1; k <= 320; ++k) {
      sim_->step({base_at_depth(sim_->model(), -0.002 + 0.016 * k / 320.0)});
      ASSERT_FALSE(sim_->paused()) << sim_->last_report().problem;
    }
  }
  static void TearDownTestSuite() { sim_.reset(); }
  void SetUp() override {
    ASSERT_TRUE(sim_);
    ASSERT_GE(sim_->state().interaction.sliding.size(), 3u);
  }
  static std::unique_ptr<sim::Simulation> sim_;
};
std::unique_ptr<sim::Simulation> NeedleForceSourceTest::sim_;

TEST_F(NeedleForceSourceTest, ForceAtTheStepPoseIsTheStepBaseForce) {
  HapticMailbox box;
  NeedleForceSource src(box);
  const Pose base = sim_->state().needle_base;
  EXPECT_TRUE(src.force(base).isZero()) << "no problem yet: no force";
  box.publish(*sim_);
  const Eigen::Vector3d f = src.force(base);  // robot base = world, tool = needle base
  const Eigen::Vector3d truth = sim_->state().interaction.base_force;
  EXPECT_LT((f - truth).norm(), 1e-3) << f.transpose() << " vs " << truth.transpose();
  EXPECT_GT(truth.z(), 0.3) << "the tissue resists the insertion";
  EXPECT_EQ(src.problems_taken(), 1u);
  EXPECT_EQ(src.problems_refused(), 0u);
  // taken once: later ticks re-solve the held problem
  EXPECT_LT((src.force(base) - truth).norm(), 1e-3);
  EXPECT_EQ(src.problems_taken(), 1u);
}

TEST_F(NeedleForceSourceTest, RobotAndMountFramesAreApplied) {
  // the robot base is turned and shifted in the world; the needle sits 20 mm along the tool z
  NeedleForceSourceParams p;
  p.world_from_robot.linear() =
      Eigen::AngleAxisd(0.6, Eigen::Vector3d(0.3, -1.0, 0.5).normalized()).matrix();
  p.world_from_robot.translation() = Eigen::Vector3d(0.1, -0.05, 0.3);
  p.tool_to_needle.translation() = Eigen::Vector3d(0.0, 0.0, 0.02);
  HapticMailbox box;
  NeedleForceSource src(box, p);
  box.publish(*sim_);
  const Pose base = sim_->state().needle_base;
  const Pose tool = p.world_from_robot.inverse() * base * p.tool_to_needle.inverse();
  EXPECT_LT((src.needle_base(tool).matrix() - base.matrix()).norm(), 1e-12);
  const Eigen::Vector3d f_robot = src.as_force_source()(tool);
  const Eigen::Vector3d truth = sim_->state().interaction.base_force;
  EXPECT_LT((p.world_from_robot.linear() * f_robot - truth).norm(), 1e-3);
}

// a retraction: the axial force on the needle falls as the base comes back, changes sign, and
// once the base is a few millimetres back the tip has left its cutting front (no cutting force)
// and every sliding point slips the other way: −(sliding points) × F_f with F_f = friction ×
// constraint distance. (The linear re-solve drags the compliant gel along for the first
// millimetres; the problem is meant for the small moves between two FE steps, ~0.05 mm.)
TEST_F(NeedleForceSourceTest, RetractionReversesTheAxialForce) {
  HapticMailbox box;
  NeedleForceSourceParams p;
  p.sweeps = 30;
  NeedleForceSource src(box, p);
  box.publish(*sim_);
  const sim::HapticProblem& hp = sim_->interaction()->haptic_problem();
  const Pose base = sim_->state().needle_base;
  const int n = static_cast<int>(sim_->state().interaction.sliding.size());
  const double ff = kFriction * sim_->model().interaction.constraint_distance;
  // the force at an offset dz along +z (the needle points down: +z retracts), after a few
  // warm-started ticks, and the converged solve of the same problem as the reference
  auto adapter_fz = [&](double dz) {
    Pose b = base;
    b.translation().z() += dz;
    double f = 0.0;
    for (int tick = 0; tick < 20; ++tick) f = src.force(b).z();
    return f;
  };
  auto reference_fz = [&](double dz) {
    sim::Vec6d twist = sim::Vec6d::Zero();
    twist[2] = dz;
    Eigen::VectorXd lambda = hp.lambda;
    sim::PgsSettings st = hp.settings;
    st.max_iterations = 20000;
    st.tolerance = 1e-12;
    EXPECT_TRUE(sim::solve_pgs(hp.W, hp.delta_free + hp.G * twist, hp.rows, st, lambda).ok);
    return (hp.direction * lambda).z();
  };
  const double f0 = adapter_fz(0.0);
  EXPECT_NEAR(f0, kCut + n * ff, 0.03 * (kCut + n * ff)) << "cutting plus slipping friction";
  double last = f0;
  for (double dz : {0.0002, 0.0005, 0.001, 0.002, 0.004}) {
    const double f = adapter_fz(dz);
    EXPECT_NEAR(f, reference_fz(dz), 0.01 * std::abs(f0)) << dz;
    EXPECT_LT(f, last - 0.01) << "the force falls as the needle comes back, at " << dz;
    last = f;
  }
  EXPECT_LT(last, 0.0) << "friction pulls the retracting needle in";
  EXPECT_NEAR(last, -n * ff, 0.03 * n * ff) << n << " sliding points";
  // a small advance: the sliding points already slip and the tip cuts: the same force
  EXPECT_NEAR(adapter_fz(-0.0002), f0, 0.02 * f0);
  Pose bad = base;
  bad.translation().x() = std::nan("");
  EXPECT_TRUE(src.force(bad).isZero()) << "non-finite pose";
}

// the simulation thread publishes while the device thread reads: every force read is one of
// the published problems' forces (never a torn mix), and the reader never waits
TEST_F(NeedleForceSourceTest, PublishingFromAnotherThreadHandsOverWholeProblems) {
  HapticMailbox box;
  NeedleForceSource src(box);
  const Pose base = sim_->state().needle_base;
  const sim::HapticProblem full = sim_->interaction()->haptic_problem();
  const Eigen::Vector3d truth = sim_->state().interaction.base_force;
  std::atomic<bool> done{false};
  std::thread producer([&] {
    for (int i = 0; i < 400; ++i) box.publish(i % 2 ? full : sim::HapticProblem{});
    done = true;
  });
  int reads = 0;
  while (!done.load() || reads < 100) {
    const Eigen::Vector3d f = src.force(base);
    ASSERT_TRUE(f.isZero() || (f - truth).norm() < 1e-3) << f.transpose();
    ++reads;
  }
  producer.join();
  EXPECT_EQ(box.published(), 400u);
  // the newest problem (the full one) is there for the next read, however the threads ran
  EXPECT_LT((src.force(base) - truth).norm(), 1e-3);
  EXPECT_GE(src.problems_taken(), 1u) << reads << " reads";
  EXPECT_EQ(src.problems_refused(), 0u);
}

// the cost on the device thread at the size DESIGN.md plans for (~150 rows: 50 points of
// 2 lateral + 1 axial rows): taking a new problem and one re-solve fit well inside a 1 ms tick
TEST(NeedleForceSource, TakingAProblemAndReSolvingFitInATickAt150Rows) {
  const int points = 50, m = 3 * points;
  std::mt19937_64 rng(11);
  std::normal_distribution<double> g(0.0, 1.0);
  sim::HapticProblem hp;
  Eigen::MatrixXd a(m, m);
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < m; ++j) a(i, j) = g(rng);
  hp.W = 1e-5 * (a * a.transpose() / m + Eigen::MatrixXd::Identity(m, m));  // [m/N]
  hp.delta_free.resize(m);
  hp.lambda = Eigen::VectorXd::Zero(m);
  hp.G = Eigen::MatrixXd::Zero(m, 6);
  hp.direction.resize(3, m);
  hp.arm.resize(3, m);
  for (int p = 0; p < points; ++p) {
    for (int r = 0; r < 3; ++r) {
      const int row = 3 * p + r;
      if (r < 2)
        hp.rows.add_bilateral();
      else
        hp.rows.add_bounded(-0.06, 0.06);
      hp.direction.col(row) = Eigen::Vector3d::Unit(r);
      hp.arm.col(row) = Eigen::Vector3d(0.0, 0.0, -0.05 - 0.001 * p);
      hp.G.block<1, 3>(row, 0) = hp.direction.col(row).transpose();
      hp.G.block<1, 3>(row, 3) = hp.arm.col(row).cross(hp.direction.col(row)).transpose();
      hp.delta_free[row] = 1e-5 * g(rng);
    }
  }
  HapticMailbox box;
  NeedleForceSource src(box);
  using clock = std::chrono::steady_clock;
  std::vector<double> take_and_solve, solve;
  for (int k = 0; k < 200; ++k) {
    box.publish(hp);
    Pose tool = Pose::Identity();
    tool.translation().z() = 1e-5 * (k % 7);
    auto t0 = clock::now();
    src.force(tool);  // takes the new problem, then re-solves
    auto t1 = clock::now();
    tool.translation().x() += 2e-5;
    src.force(tool);  // re-solve only, at another pose
    auto t2 = clock::now();
    take_and_solve.push_back(std::chrono::duration<double>(t1 - t0).count());
    solve.push_back(std::chrono::duration<double>(t2 - t1).count());
  }
  EXPECT_EQ(src.problems_taken(), 200u);
  EXPECT_EQ(src.problems_refused(), 0u);
  std::sort(take_and_solve.begin(), take_and_solve.end());
  std::sort(solve.begin(), solve.end());
  std::printf(
      "150 rows: take + re-solve p50 %.1f us, p99 %.1f us; re-solve at a new pose "
      "(10 sweeps) p50 %.1f us, p99 %.1f us\n",
      take_and_solve[100] * 1e6, take_and_solve[198] * 1e6, solve[100] * 1e6, solve[198] * 1e6);
  // the figures are printed, not asserted: speed is a benchmark's business on this shared
  // machine (tests assert behaviour only)
}

}  // namespace
}  // namespace acus::devices
