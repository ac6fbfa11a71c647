// app::Session: manual mode (the keyboard's moves reach the needle base through jog()), and the
// histories behind the Forces plots and the tip fiducials.

#include "app/session.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "app/scenario.h"

namespace acus::app {
namespace {

const std::string kSmall = R"([scenario]
name = "session"
[phantom]
size_mm = [20, 20, 20]
[phantom.generator]
element_size_mm = 5
refined_size_mm = 5
depth_size_mm = 5
[[phantom.layers]]
name = "gel"
thickness_mm = 20
young_modulus_kpa = 25
[procedure]
standoff_mm = 2
insertion_speed_mm_s = 10
insertion_depth_mm = 15
)";

std::unique_ptr<Session> small_session() {
  const ScenarioLoad load = parse_scenario(kSmall, "session.toml");
  EXPECT_TRUE(load.ok()) << load.error;
  std::string error;
  auto s = Session::create(*load.scenario, &error);
  EXPECT_TRUE(s) << error;
  return s;
}

// issue 5, a huge mesh: a session refuses a mesh above [simulation] max_nodes before its FE
// set-up (the 20 mm cube at 5 mm has 5 x 5 x 5 = 125 nodes)
TEST(Session, RefusesAMeshAboveMaxNodesNamingTheCountAndTheKey) {
  auto with = [](const char* max) {
    const ScenarioLoad load =
        parse_scenario(kSmall + "[simulation]\nmax_nodes = " + max + "\n", "big.toml");
    EXPECT_TRUE(load.ok()) << load.error;
    return *load.scenario;
  };
  std::string error;
  EXPECT_FALSE(Session::create(with("124"), &error));
  EXPECT_EQ(error.rfind("big.toml: phantom: the mesh has 125 nodes, more than simulation.max_nodes "
                        "= 124 (", 0), 0u) << error;
  EXPECT_NE(error.find("raise simulation.max_nodes"), std::string::npos) << error;
  error.clear();
  EXPECT_TRUE(Session::create(with("125"), &error)) << error;
}

TEST(Session, ManualJogMovesAndTurnsTheBaseFromTheNextStep) {
  auto s = small_session();
  ASSERT_TRUE(s);
  s->run_until(0.1);
  const Pose before = s->snapshot().needle_base;
  EXPECT_EQ(s->status().mode, DriveMode::Scripted);
  s->jog(Eigen::Vector3d(0.001, -0.002, -0.003), 0.5);
  EXPECT_EQ(s->status().mode, DriveMode::Manual);
  s->step();
  const Pose after = s->snapshot().needle_base;
  EXPECT_LT((after.translation() - before.translation() - Eigen::Vector3d(0.001, -0.002, -0.003))
                .norm(),
            1e-12);
  // the axis stays; the frame turns by 0.5 rad about it
  EXPECT_LT((after.linear().col(2) - before.linear().col(2)).norm(), 1e-12);
  EXPECT_NEAR(std::acos(std::clamp(after.linear().col(0).dot(before.linear().col(0)), -1.0, 1.0)),
              0.5, 1e-9);
  // without further jogs the base holds still in manual mode
  s->step();
  EXPECT_LT((s->snapshot().needle_base.translation() - after.translation()).norm(), 1e-15);
  // back to the script: the base follows the scripted insertion again
  s->set_mode(DriveMode::Scripted);
  s->step();
  EXPECT_GT((s->snapshot().needle_base.translation() - after.translation()).norm(), 1e-3);
}

TEST(Session, RecordsForcesTipTrailAndTipFiducials) {
  auto s = small_session();
  ASSERT_TRUE(s);
  s->run_until(1.5);  // 15 mm of travel, 13 mm past the entry
  const SessionStatus& st = s->status();
  EXPECT_EQ(st.forces.size(), static_cast<size_t>(st.step) + 1);  // one per step, and t = 0
  for (size_t i = 1; i < st.forces.size(); ++i) EXPECT_GT(st.forces[i].time, st.forces[i - 1].time);
  EXPECT_NEAR(st.forces.back().depth, st.insertion_depth, 1e-12);
  // trail points at least 0.5 mm apart, from the start to the tip
  ASSERT_GE(st.tip_trail.size(), 20u);
  EXPECT_LT((st.tip_trail.back() - s->snapshot().needle_tip).norm(), 0.5e-3);
  // N_i at every 10 mm of depth (one so far) and at each puncture
  size_t punctures = 0;
  for (const auto& e : s->snapshot().events) punctures += e.kind == "puncture";
  EXPECT_EQ(punctures, 1u) << "the one gel layer";
  ASSERT_EQ(st.tip_history.size(), 1u + punctures);
  s->reset();
  EXPECT_TRUE(s->status().tip_history.empty());
  EXPECT_EQ(s->status().forces.size(), 1u);  // the state after the reset
}

}  // namespace
}  // namespace acus::app
