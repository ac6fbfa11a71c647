// Inverse-FE tracking (seed 000): the path, the damped least squares, the twist, and the
// tracker's behaviour on a small model (it follows a path; a dropout stops it; a path it cannot
// reach gives a warning).
#include "guidance/inverse_fe_tracking.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "sim/simulation.h"

namespace acus::guidance {
namespace {

TEST(PolylinePath, ArcLengthPointTangentAndClosest) {
  // an L: 3 along x then 4 along y
  PolylinePath p({{0, 0, 0}, {3, 0, 0}, {3, 4, 0}});
  ASSERT_TRUE(p.valid());
  EXPECT_DOUBLE_EQ(p.length(), 7.0);
  EXPECT_TRUE(p.point_at(1.5).isApprox(Eigen::Vector3d(1.5, 0, 0)));
  EXPECT_TRUE(p.point_at(5.0).isApprox(Eigen::Vector3d(3, 2, 0)));
  EXPECT_TRUE(p.point_at(99.0).isApprox(Eigen::Vector3d(3, 4, 0)));
  EXPECT_TRUE(p.tangent_at(1.0).isApprox(Eigen::Vector3d::UnitX()));
  EXPECT_TRUE(p.tangent_at(4.0).isApprox(Eigen::Vector3d::UnitY()));
  double d = 0.0;
  EXPECT_DOUBLE_EQ(p.closest({4, 1, 0}, &d), 4.0);  // (3, 1) on the second leg
  EXPECT_DOUBLE_EQ(d, 1.0);
  EXPECT_FALSE(PolylinePath({{1, 1, 1}}).valid());
}

TEST(InverseFe, TimedPathGivesTheArcDueAtEachTime) {
  // a trajectory that goes out 3, comes back 1 (a bounce, as a dynamic tip does at a
  // puncture) and goes on 4: the arc due follows the times, not a uniform speed
  PolylinePath p({{0, 0, 0}, {3, 0, 0}, {2, 0, 0}, {2, 4, 0}}, {0.0, 1.0, 1.5, 3.5});
  ASSERT_TRUE(p.valid());
  ASSERT_TRUE(p.timed());
  EXPECT_DOUBLE_EQ(p.length(), 8.0);
  EXPECT_DOUBLE_EQ(p.arc_at_time(-1.0), 0.0);
  EXPECT_DOUBLE_EQ(p.arc_at_time(0.5), 1.5);
  EXPECT_DOUBLE_EQ(p.arc_at_time(1.25), 3.5);  // half way back: at x = 2.5
  EXPECT_TRUE(p.point_at(p.arc_at_time(1.25)).isApprox(Eigen::Vector3d(2.5, 0, 0)));
  EXPECT_DOUBLE_EQ(p.arc_at_time(2.5), 6.0);
  EXPECT_DOUBLE_EQ(p.arc_at_time(9.0), 8.0);
  EXPECT_FALSE(PolylinePath({{0, 0, 0}, {1, 0, 0}}).timed());
  EXPECT_FALSE(PolylinePath({{0, 0, 0}, {1, 0, 0}}, {0.0}).valid()) << "one time for two points";
  EXPECT_FALSE(PolylinePath({{0, 0, 0}, {1, 0, 0}}, {1.0, 0.5}).valid()) << "time runs back";
}

TEST(InverseFe, DampedLeastSquaresSolvesAndRegularises) {
  // J = diag(2, 1, 0.5, 1, 1, 0): with μ → 0 each solvable component is −E/J; the singular
  // direction gets no motion
  Eigen::Matrix<double, 6, 6> j = Eigen::Matrix<double, 6, 6>::Zero();
  j.diagonal() << 2, 1, 0.5, 1, 1, 0;
  Eigen::Matrix<double, 6, 1> e;
  e << 1, 1, 1, 0, 0, 1;
  const auto dx = damped_least_squares(j, e, 1e-6);
  EXPECT_NEAR(dx[0], -0.5, 1e-9);
  EXPECT_NEAR(dx[1], -1.0, 1e-9);
  EXPECT_NEAR(dx[2], -2.0, 1e-9);
  EXPECT_NEAR(dx[5], 0.0, 1e-9);
  // with μ: component i is −J_i E_i / (J_i² + μ²) (hand computed for μ = 1, J = 2: −2/5)
  const auto damped = damped_least_squares(j, e, 1.0);
  EXPECT_NEAR(damped[0], -2.0 / 5.0, 1e-12);
  EXPECT_NEAR(damped[2], -0.5 / 1.25, 1e-12);
}

TEST(InverseFe, TwistTranslatesAndRotatesAboutTheBase) {
  Pose b = Pose::Identity();
  b.translation() << 1, 2, 3;
  Eigen::Matrix<double, 6, 1> t;
  t << 0.1, 0, 0, 0, 0, 3.14159265358979323846 / 2;
  const Pose p = apply_twist(b, t);
  EXPECT_TRUE(p.translation().isApprox(Eigen::Vector3d(1.1, 2, 3)));
  EXPECT_TRUE((p.linear() * Eigen::Vector3d::UnitX()).isApprox(Eigen::Vector3d::UnitY(), 1e-12));
}

// a small soft block, a 10-beam needle pointing down at the origin
sim::Model small_model() {
  sim::ModelParams p;
  p.phantom.size = {0.03, 0.03, 0.03};
  p.phantom.layer_thickness = {0.03};
  p.phantom.element_size = 0.01;
  p.phantom.refined_size = 0.0025;
  p.phantom.refine_radius = 0.004;
  p.phantom.depth_size = 0.004;
  sim::Material gel;
  gel.young_modulus = 20e3;
  gel.poisson_ratio = 0.4;
  gel.puncture_force = 0.4;
  gel.cutting_force = 0.2;
  gel.friction = 10.0;
  p.layers = {gel};
  p.solver.time_step = 0.01;
  p.solver.gravity.setZero();
  p.solver.start_at_equilibrium = false;
  p.solver.tissue.refactor = sim::RefactorPolicy::EveryStep;
  p.needle.length = 0.08;
  p.needle.beams = 8;
  p.interaction.constraint_distance = 0.004;
  sim::ModelBuild b = sim::build_model(p);
  EXPECT_TRUE(b.model);
  return std::move(*b.model);
}

Pose start_base(const sim::Model& m) {
  return pose_from_z_axis(Eigen::Vector3d(0, 0, m.box_max.z() + 0.002 + m.needle.length),
                          Eigen::Vector3d(0, 0, -1));
}

// Drives a "truth" simulation (E ×1.3 of the tracker's model) by the tracker's command and
// feeds back its exact tip (no tracker noise: the control law alone) at every step.
struct Loop {
  std::unique_ptr<sim::Simulation> truth;
  std::unique_ptr<InverseFeTracker> tracker;
  Measurements m;

  Loop(const PolylinePath& path, double speed) {
    sim::Model t = small_model();
    for (sim::Material& mat : t.layers) mat.young_modulus *= 1.3;
    const Pose b = start_base(t);
    truth = std::make_unique<sim::Simulation>(std::move(t), b);
    InverseFeSettings set;
    set.speed = speed;
    sim::Model model = small_model();
    tracker = std::make_unique<InverseFeTracker>(
        std::make_unique<sim::Simulation>(std::move(model), b), path, set, 0.0);
    m.base_pose = b;
  }
  Assistance step(bool measure = true) {
    truth->step({tracker->command()});
    EXPECT_FALSE(truth->paused()) << truth->last_report().problem;
    m.time = truth->state().time;
    m.base_pose = tracker->command();
    const Eigen::Matrix3Xd& x = truth->state().needle.x;
    if (measure) {
      devices::EmSample s;
      s.time = m.time;
      s.position = x.col(x.cols() - 1);
      s.direction = (x.col(x.cols() - 1) - x.col(x.cols() - 2)).normalized();
      m.tip = s;
      m.tip_fresh = true;
      m.tip_age = 0.0;
    } else {
      m.tip_fresh = false;
      m.tip_age = m.tip ? m.time - m.tip->time : 0.0;
    }
    return tracker->update(m);
  }
  Eigen::Vector3d tip() const {
    const Eigen::Matrix3Xd& x = truth->state().needle.x;
    return x.col(x.cols() - 1);
  }
};

TEST(InverseFeTracker, FollowsASlantedPathInAStifferTruth) {
  // from 2 mm above the surface straight to 6 mm deep (through the puncture: the stiffer
  // truth punctures earlier than the model, and the model's Jacobian is wrong meanwhile), then
  // 1.5 mm sideways over 10 mm of depth
  const sim::Model ref = small_model();
  const Eigen::Vector3d top(0, 0, ref.box_max.z() + 0.002);
  const PolylinePath path({top, top + Eigen::Vector3d(0, 0, -0.008),
                           top + Eigen::Vector3d(0.0015, 0, -0.018)});
  Loop loop(path, 0.01);
  const int steps = static_cast<int>(path.length() / 0.01 / 0.01) + 30;
  double worst = 0.0;
  for (int k = 0; k < steps; ++k) {
    const Assistance a = loop.step();
    EXPECT_FALSE(a.stale);
    double d = 0.0;
    path.closest(loop.tip(), &d);
    if (k > 20) worst = std::max(worst, d);
    if (std::getenv("ACUS_VERBOSE")) {
      const auto& st = loop.tracker->last_step();
      std::printf("k %d tip %.2f %.2f %.2f ref %.2f %.2f %.2f d %.2f mm rows %d\n", k,
                  loop.tip().x() * 1e3, loop.tip().y() * 1e3, loop.tip().z() * 1e3,
                  st.reference.x() * 1e3, st.reference.y() * 1e3, st.reference.z() * 1e3, d * 1e3,
                  st.rows);
    }
  }
  // the tip ends at the path's end and never strays far from it
  EXPECT_LT((loop.tip() - path.point_at(path.length())).norm(), 0.5e-3);
  EXPECT_LT(worst, 0.5e-3);
  // and it went sideways: a straight insertion would end 1.5 mm away
  EXPECT_GT(loop.tip().x(), 1.0e-3);
}

TEST(InverseFeTracker, ADropoutHoldsTheNeedleAndMarksTheAssistanceStale) {
  const sim::Model ref = small_model();
  const Eigen::Vector3d top(0, 0, ref.box_max.z() + 0.002);
  const PolylinePath path({top, top + Eigen::Vector3d(0, 0, -0.012)});
  Loop loop(path, 0.01);
  for (int k = 0; k < 40; ++k) loop.step();
  const Pose before = loop.tracker->command();
  Assistance a;
  for (int k = 0; k < 30; ++k) a = loop.step(false);  // 300 ms without a sample
  EXPECT_TRUE(a.stale);
  ASSERT_FALSE(a.warnings.empty());
  EXPECT_NE(a.warnings.front().find("old"), std::string::npos);
  // the base did not move after the measurement went stale (0.15 s = 15 steps)
  EXPECT_LT((loop.tracker->command().translation() - before.translation()).norm(), 3e-3);
  const Pose held = loop.tracker->command();
  loop.step(false);
  EXPECT_TRUE(loop.tracker->command().isApprox(held));
}

TEST(InverseFeTracker, AnUnreachablePathIsWarnedAboutOnce) {
  // 100 mm sideways at 6 mm depth, far outside the 30 mm block, with a reference moving at
  // 50 mm/s where the base may move 20 mm/s (0.2 mm per step): the tip falls behind for good.
  // (A soft block shears a long way with the shaft: a slower reference is followed for tens of
  // millimetres.)
  const sim::Model ref = small_model();
  const Eigen::Vector3d top(0, 0, ref.box_max.z() + 0.002);
  const PolylinePath path({top, top + Eigen::Vector3d(0, 0, -0.005),
                           top + Eigen::Vector3d(0.1, 0, -0.006)});
  Loop loop(path, 0.05);
  int warnings = 0;
  double worst = 0.0;
  for (int k = 0; k < 150; ++k) {
    const Assistance a = loop.step();
    for (const std::string& w : a.warnings) warnings += w.find("reachable") != std::string::npos;
    worst = std::max(worst, loop.tracker->last_step().error.head<3>().norm());
  }
  EXPECT_GT(worst, 5e-3);
  EXPECT_EQ(warnings, 1);  // once, not every step
  // best effort: the tip still went the plan's way
  EXPECT_GT(loop.tip().x(), 2e-3);
}

}  // namespace
}  // namespace acus::guidance
