// The simulation thread: publication through the triple buffer, commands between steps.

#include "app/sim_runner.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <thread>

#include "app/recording.h"
#include "app/scenario.h"

namespace acus::app {
namespace {

using namespace std::chrono_literals;

std::unique_ptr<Session> small_session() {
  const ScenarioLoad load = parse_scenario(R"([scenario]
name = "runner"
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
insertion_depth_mm = 15
)", "runner.toml");
  EXPECT_TRUE(load.ok()) << load.error;
  std::string error;
  auto s = Session::create(*load.scenario, &error);
  EXPECT_TRUE(s) << error;
  return s;
}

// waits (bounded) until `pred` holds for the newest published state
template <typename Pred>
bool wait_for(SimulationRunner& r, Pred pred) {
  for (int i = 0; i < 2000; ++i) {
    r.update();
    if (pred(r.latest())) return true;
    std::this_thread::sleep_for(5ms);
  }
  return false;
}

TEST(SimulationRunner, PublishesConsistentStatesThatAdvance) {
  auto session = small_session();
  SimulationRunner runner(*session, true, Pacing::AsFastAsPossible);
  int64_t last_step = -1;
  for (int k = 0; k < 50; ++k) {
    ASSERT_TRUE(wait_for(runner, [&](const Published& p) { return p.snapshot.step > last_step; }));
    const Published& p = runner.latest();
    // snapshot and status of one publication belong to the same step (no torn copies)
    EXPECT_EQ(p.snapshot.step, p.status.step);
    EXPECT_DOUBLE_EQ(p.snapshot.time, p.status.time);
    last_step = p.snapshot.step;
  }
  EXPECT_GE(last_step, 50);
}

TEST(SimulationRunner, PauseStepAndResetAreAppliedBetweenSteps) {
  auto session = small_session();
  SimulationRunner runner(*session, false, Pacing::AsFastAsPossible);
  ASSERT_TRUE(wait_for(runner, [](const Published& p) { return p.publications >= 1; }));
  EXPECT_FALSE(runner.latest().running);
  EXPECT_EQ(runner.latest().snapshot.step, 0);
  runner.post(RunnerCommand::Step);
  ASSERT_TRUE(wait_for(runner, [](const Published& p) { return p.snapshot.step == 1; }));
  runner.post(RunnerCommand::Step);
  runner.post(RunnerCommand::Step);
  ASSERT_TRUE(wait_for(runner, [](const Published& p) { return p.snapshot.step == 3; }));
  // paused: nothing advances on its own
  std::this_thread::sleep_for(100ms);
  runner.update();
  EXPECT_EQ(runner.latest().snapshot.step, 3);
  runner.post(RunnerCommand::Start);
  ASSERT_TRUE(wait_for(runner, [](const Published& p) { return p.snapshot.step > 10; }));
  EXPECT_TRUE(runner.latest().running);
  runner.post(RunnerCommand::Pause);
  ASSERT_TRUE(wait_for(runner, [](const Published& p) { return !p.running; }));
  runner.post(RunnerCommand::Reset);
  ASSERT_TRUE(wait_for(runner, [](const Published& p) { return p.snapshot.step == 0; }));
}

TEST(SimulationRunner, ManualJogsReachTheBaseAtTheNextStep) {
  auto session = small_session();
  SimulationRunner runner(*session, false, Pacing::AsFastAsPossible);
  ASSERT_TRUE(wait_for(runner, [](const Published& p) { return p.publications >= 1; }));
  const Eigen::Vector3d before = runner.latest().snapshot.needle_base.translation();
  Jog jog;
  jog.translation = Eigen::Vector3d(0.0, 0.0, -0.002);
  runner.post(jog);
  runner.post(jog);
  runner.post(RunnerCommand::Step);
  ASSERT_TRUE(wait_for(runner, [](const Published& p) { return p.snapshot.step == 1; }));
  const Published& p = runner.latest();
  EXPECT_EQ(p.status.mode, DriveMode::Manual);
  EXPECT_LT((p.snapshot.needle_base.translation() - before - Eigen::Vector3d(0, 0, -0.004)).norm(),
            1e-12);
  runner.post(RunnerCommand::Scripted);
  runner.post(RunnerCommand::Step);
  ASSERT_TRUE(wait_for(runner, [](const Published& q) { return q.snapshot.step == 2; }));
  EXPECT_EQ(runner.latest().status.mode, DriveMode::Scripted);
}

TEST(SimulationRunner, RealTimePacingNeverRunsAheadOfTheClock) {
  auto session = small_session();
  const auto t0 = std::chrono::steady_clock::now();
  SimulationRunner runner(*session, true, Pacing::RealTime);
  ASSERT_TRUE(wait_for(runner, [](const Published& p) { return p.snapshot.step >= 5; }));
  std::this_thread::sleep_for(200ms);
  runner.update();
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  // an upper bound only (a loaded machine may fall behind, never ahead): one step of slack
  EXPECT_LE(runner.latest().snapshot.time, wall + 0.011);
}

// Recording from the GUI (issue 6 item 6): the Controls' record / stop reach the session
// through the queue, and the file is a complete recording.
TEST(SimulationRunner, RecordsATeleoperatedSessionBetweenStartAndStop) {
  const ScenarioLoad load =
      load_scenario(std::string(ACUS_SOURCE_DIR) + "/assets/scenarios/teleop-training.toml");
  ASSERT_TRUE(load.ok()) << load.error;
  std::string error;
  auto session = Session::create(*load.scenario, &error);
  ASSERT_TRUE(session) << error;
  const std::string path = ::testing::TempDir() + "runner_record.acrec";
  {
    SimulationRunner runner(*session, false, Pacing::AsFastAsPossible);
    runner.post_record(path);
    ASSERT_TRUE(wait_for(runner, [&](const Published& p) { return p.status.teleop.recording == path; }));
    runner.post(RunnerCommand::Start);
    ASSERT_TRUE(wait_for(runner, [](const Published& p) { return p.status.step >= 20; }));
    runner.post(RunnerCommand::Pause);
    runner.post(RunnerCommand::StopRecording);
    ASSERT_TRUE(wait_for(runner, [](const Published& p) {
      return !p.running && p.status.teleop.recording.empty();
    }));
  }
  const RecordingLoad rec = read_recording(path);
  ASSERT_TRUE(rec.ok()) << rec.error;
  EXPECT_GE(rec.recording->steps.size(), 20u);
  EXPECT_EQ(rec.recording->ticks.size(), 10 * rec.recording->steps.size());  // 1 kHz, 10 ms steps
  std::remove(path.c_str());
  // a file that cannot be created: the session logs why, nothing else happens
  SimulationRunner runner(*session, false, Pacing::AsFastAsPossible);
  runner.post_record("/nonexistent-dir/x.acrec");
  EXPECT_TRUE(wait_for(runner, [](const Published& p) {
    return !p.status.log.empty() && p.status.log.back().rfind("error: ", 0) == 0;
  }));
}

// Picking on the slice views (issue 8 item 3): a target and obstacles posted from the UI
// reach the session between steps, so the assistant's measurements and the panels follow; the
// obstacles survive a reset, "clear" removes them.
TEST(SimulationRunner, PickedTargetAndObstaclesReachTheSession) {
  auto session = small_session();
  SimulationRunner runner(*session, false, Pacing::AsFastAsPossible);
  ASSERT_TRUE(wait_for(runner, [](const Published& p) { return p.publications >= 1; }));
  EXPECT_TRUE(runner.latest().status.obstacles.empty());
  const Eigen::Vector3d target(0.003, -0.002, -0.012);
  runner.post_target(target);
  runner.post_obstacle({Eigen::Vector3d(0.001, 0.0, -0.006), 0.002});
  runner.post(RunnerCommand::Step);
  runner.post(RunnerCommand::Step);
  ASSERT_TRUE(wait_for(runner, [](const Published& p) { return p.snapshot.step == 2; }));
  const SessionStatus& st = runner.latest().status;
  EXPECT_TRUE(st.target_moved);
  EXPECT_NEAR((st.target - target).norm(), 0.0, 1e-12);
  // the target depth along the procedure's axis (straight down from z = 0): 12 mm
  EXPECT_NEAR(st.target_depth, 0.012, 1e-9);
  ASSERT_EQ(st.obstacles.size(), 1u);
  EXPECT_NEAR(st.obstacles[0].radius, 0.002, 1e-12);
  runner.post(RunnerCommand::Reset);
  runner.post(RunnerCommand::Step);
  ASSERT_TRUE(wait_for(runner, [](const Published& p) { return p.snapshot.step == 1; }));
  EXPECT_EQ(runner.latest().status.obstacles.size(), 1u);
  runner.post(RunnerCommand::ClearObstacles);
  runner.post(RunnerCommand::Step);
  ASSERT_TRUE(wait_for(runner, [](const Published& p) { return p.snapshot.step == 2; }));
  EXPECT_TRUE(runner.latest().status.obstacles.empty());
}

}  // namespace
}  // namespace acus::app
