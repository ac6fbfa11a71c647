// `acus experiment cem-planning` (issue 7 item 4): the shipped scenario holds Table I's targets
// in the documented frame, and a reduced case (one target, a small CEM) runs the planner on the
// coarse mismatched model and the tracker on the truth world with EM noise.
#include "app/experiments/cem_planning.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "app/experiments/truth_world.h"

namespace acus::app {
namespace {

TEST(CemPlanningExperiment, ScenarioHoldsTableOneInTheFeFrame) {
  std::string error;
  std::optional<Scenario> s =
      experiments::load_asset_scenario("assets/scenarios/experiment-cem.toml", &error);
  ASSERT_TRUE(s) << error;
  ASSERT_EQ(s->targets.size(), 8u);
  // Table I: mean depth (x) 37.59 mm, hand-summed: 300.75 / 8
  double depth = 0.0, lateral = 0.0;
  for (const Target& t : s->targets) {
    depth += -t.position.z();
    lateral += t.position.x();
  }
  EXPECT_NEAR(depth / 8 * 1e3, 300.75 / 8, 1e-9);
  EXPECT_NEAR(lateral / 8 * 1e3, (1.82 - 2.58 + 4.33 - 3.66 - 0.25 + 0.12 + 2.39 - 4.79) / 8,
              1e-9);
  // the planning model is softer and coarser
  const Scenario m = experiments::cem_planning_model_scenario(*s, 0.8, 1.5, 2.0);
  EXPECT_DOUBLE_EQ(m.model.layers[0].young_modulus, 0.8 * s->model.layers[0].young_modulus);
  EXPECT_DOUBLE_EQ(m.model.phantom.refined_size, 1.5 * s->model.phantom.refined_size);
  EXPECT_DOUBLE_EQ(m.model.solver.time_step, 2.0 * s->model.solver.time_step);
}

TEST(CemPlanningExperiment, SmallCaseReachesTheTarget) {
  std::string error;
  std::optional<Scenario> s =
      experiments::load_asset_scenario("assets/scenarios/experiment-cem.toml", &error);
  ASSERT_TRUE(s) << error;
  const Scenario model = experiments::cem_planning_model_scenario(*s, 0.8, 1.5, 2.0);
  guidance::CemSettings set;
  set.segments = 2;
  set.samples = 4;
  set.elites = 2;
  set.max_iterations = 1;
  set.seed = 5;
  const Eigen::Vector3d target = s->targets[5].position;  // T6 (36.92, 0.12)
  const experiments::CemCaseResult c =
      experiments::run_cem_case(*s, model, target, {}, set, 11);
  ASSERT_TRUE(c.ok) << c.problem;
  std::printf("plan %.2f s (%d samples), targeting %.3f mm, EM %.3f mm, flips %d, model miss %.3f mm, kappa %.3f 1/m\n",
              c.plan.wall_seconds, c.plan.samples, c.targeting_error * 1e3, c.em_error * 1e3,
              c.tracker_flips, c.plan.rollout.cost.target_error * 1e3, c.plan.curvature);
  EXPECT_EQ(c.plan.samples, 1 + 4);
  EXPECT_EQ(c.stale_updates, 0);
  // the insertion stopped at the target's depth (EM noise 0.1 mm per axis) and near it
  EXPECT_NEAR(-c.executed.back().z(), -target.z(), 1e-3);
  EXPECT_LT(c.targeting_error, 1.5e-3);
}

}  // namespace
}  // namespace acus::app
