// A teleoperated session (app/teleop_rig.h, app/session.h): the scripted operator drives the
// needle driver through the in-memory link; the needle base follows the robot's tool; the force
// fed back is the needle simulation's, scaled; a recorded session replays bit for bit, and a
// changed master reading makes the replay diverge (so the comparison can fail).

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <chrono>
#include <filesystem>
#include <thread>

#include "app/recording.h"
#include "app/replay_commands.h"
#include "app/scenario.h"
#include "app/overlays.h"
#include "app/session.h"
#include "app/sim_runner.h"
#include "guidance/assistant.h"

namespace acus::app {
namespace {

namespace fs = std::filesystem;

// A 20 mm gel cube; the tip starts 2 mm above it. The operator presses the pedal at 0.1 s and
// moves the handle 36 mm up (+z) between 0.2 and 1.4 s: 18 mm at the needle (scale 0.5).
const char* kScenario = R"([scenario]
name = "teleop test"
[simulation]
refactor = "every-n"
refactor_interval = 5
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
puncture_force_n = 0.3
cutting_force_n = 0.2
friction_n_per_mm = 0.02
[procedure]
standoff_mm = 2
insertion_speed_mm_s = 10
insertion_depth_mm = 15
[[targets]]
name = "T"
position_mm = [0, 0, -15]
[teleop]
force_scale = 2
reaction_delay_ms = 100
[[teleop.waypoints]]
time_s = 0
position_mm = [0, 0, -18]
[[teleop.waypoints]]
time_s = 0.1
position_mm = [0, 0, -18]
pedal = true
[[teleop.waypoints]]
time_s = 0.2
position_mm = [0, 0, -18]
pedal = true
[[teleop.waypoints]]
time_s = 1.4
position_mm = [0, 0, 18]
pedal = true
[[teleop.waypoints]]
time_s = 1.8
position_mm = [0, 0, 18]
)";
constexpr double kSeconds = 1.9;

Scenario scenario() {
  const ScenarioLoad load = parse_scenario(kScenario, "teleop-test.toml");
  EXPECT_TRUE(load.ok()) << load.error;
  return *load.scenario;
}

// One recorded session, shared by the tests (it takes a few seconds).
class TeleopSession : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    path_ = (fs::temp_directory_path() / ("acus_teleop_" + std::to_string(::getpid()) + ".acrec"))
                .string();
    std::string error;
    auto s = Session::create(scenario(), &error);
    ASSERT_TRUE(s) << error;
    ASSERT_EQ(s->status().mode, DriveMode::Teleop);
    ASSERT_TRUE(s->start_recording(path_, &error)) << error;
    s->run_until(kSeconds);
    ASSERT_TRUE(s->finish_recording(&error)) << error;
    final_status_ = new SessionStatus(s->status());
    const RecordingLoad load = read_recording(path_);
    ASSERT_TRUE(load.ok()) << load.error;
    recording_ = new Recording(*load.recording);
  }
  static void TearDownTestSuite() {
    fs::remove(path_);
    delete recording_;
    delete final_status_;
  }
  static std::string path_;
  static Recording* recording_;
  static SessionStatus* final_status_;
};
std::string TeleopSession::path_;
Recording* TeleopSession::recording_ = nullptr;
SessionStatus* TeleopSession::final_status_ = nullptr;

TEST_F(TeleopSession, RecordsEveryTickAndStep) {
  ASSERT_TRUE(recording_);
  const Recording& r = *recording_;
  EXPECT_EQ(r.steps.size(), 190u);
  EXPECT_EQ(r.ticks.size(), 1900u);  // 1 kHz, 10 ticks per 10 ms step
  for (size_t i = 0; i < r.ticks.size(); ++i) {
    EXPECT_EQ(r.ticks[i].tick, static_cast<int64_t>(i) + 1);
    EXPECT_DOUBLE_EQ(r.ticks[i].time, 1e-3 * static_cast<double>(i + 1));
  }
  EXPECT_EQ(r.header.robot, "needle-driver");
  EXPECT_EQ(r.header.operator_kind, "scripted");
  EXPECT_EQ(r.header.joint_count, 3u);
  EXPECT_EQ(r.header.scenario_text, kScenario);
  EXPECT_FALSE(r.events.empty());  // contact, puncture
  // the force sensor samples every tick (1 kHz)
  for (const TickRecord& t : r.ticks) EXPECT_TRUE(t.has_ft);
  // the score in the end record is the session's
  EXPECT_EQ(r.end.score.targeting_error, final_status_->score.targeting_error);
  EXPECT_EQ(r.end.score.peak_force, final_status_->score.peak_force);
}

TEST_F(TeleopSession, NeedleBaseFollowsTheSlaveTool) {
  ASSERT_TRUE(recording_);
  const Recording& r = *recording_;
  // the robot's base: the needle base at the scripted start (tip 2 mm above the entry point,
  // needle 150 mm long, pointing down -z): x = -z_world
  const Eigen::Vector3d dir(0, 0, -1);
  const Pose world_from_robot = pose_from_z_axis(Eigen::Vector3d(0, 0, 0.002 + 0.150), dir);
  for (const StepRecord& s : r.steps) {
    const TickRecord& t = r.ticks[static_cast<size_t>(10 * s.step - 1)];  // the step's last tick
    ASSERT_EQ(t.tick, 10 * s.step);
    const Pose expected = world_from_robot * t.tool;
    EXPECT_LT((s.needle_base.translation() - expected.translation()).norm(), 1e-15) << s.step;
    EXPECT_LT((s.needle_base.linear() - expected.linear()).norm(), 1e-12) << s.step;
  }
  // motion scaling: the insertion joint moved half the master's travel since the pedal went
  // down (tremor 0.1 mm at the master: 0.05 mm at the tool; motor lag at rest: none)
  size_t engage = 0;
  while (engage < r.ticks.size() && r.ticks[engage].safety_state != 2) ++engage;
  ASSERT_LT(engage, r.ticks.size());
  const size_t last_engaged = [&] {
    size_t k = engage;
    for (size_t i = engage; i < r.ticks.size(); ++i) {
      if (r.ticks[i].safety_state == 2) k = i;
    }
    return k;
  }();
  const double master_travel = r.ticks[last_engaged].master.pose.translation().z() -
                               r.ticks[engage].master.pose.translation().z();
  EXPECT_NEAR(master_travel, 0.036, 2.5e-4);
  EXPECT_NEAR(r.ticks.back().joints[0], 0.5 * master_travel, 1e-4);
  // and the needle went in: 18 mm of travel from 2 mm above the surface
  EXPECT_NEAR(final_status_->insertion_depth, 0.016, 1e-3);
  EXPECT_EQ(final_status_->teleop.fault, "");
}

TEST_F(TeleopSession, MasterFeelsTheNeedleForceScaled) {
  ASSERT_TRUE(recording_);
  const Recording& r = *recording_;
  // the master renders force_scale x the slave's force from the previous tick (the feedback
  // takes one tick), at full gain once engaged for longer than the 40 ms ramp
  int compared = 0;
  double largest = 0.0;
  int engaged_run = 0;
  for (size_t i = 1; i < r.ticks.size(); ++i) {
    engaged_run = (r.ticks[i].safety_state == 2 && r.ticks[i - 1].safety_state == 2) ? engaged_run + 1 : 0;
    if (engaged_run < 50) continue;
    const Eigen::Vector3d want = 2.0 * r.ticks[i - 1].environment_force;
    EXPECT_LT((r.ticks[i].master_force - want).norm(), 1e-12) << "tick " << r.ticks[i].tick;
    largest = std::max(largest, want.norm());
    ++compared;
  }
  EXPECT_GT(compared, 800);
  EXPECT_GT(largest, 0.3);  // the needle was felt (puncture force 0.3 N, doubled)
  // the slave's force is the simulation's: the tick after a step re-solves the step's problem
  // at a pose a few micrometres on, so it matches that step's base force (robot frame: the
  // needle points along the robot's +z = world -z)
  int matched = 0;
  for (const StepRecord& s : r.steps) {
    if (s.base_force.norm() < 0.1 || 10 * s.step >= static_cast<int64_t>(r.ticks.size())) continue;
    const TickRecord& t = r.ticks[static_cast<size_t>(10 * s.step)];  // first tick after the step
    const Pose world_from_robot =
        pose_from_z_axis(Eigen::Vector3d(0, 0, 0.152), Eigen::Vector3d(0, 0, -1));
    const Eigen::Vector3d in_robot = world_from_robot.linear().transpose() * s.base_force;
    EXPECT_LT((t.environment_force - in_robot).norm(), 0.02 + 0.05 * in_robot.norm())
        << "step " << s.step;
    ++matched;
  }
  EXPECT_GT(matched, 20);
}

TEST_F(TeleopSession, ScoreAgreesWithTheRecordedSteps) {
  ASSERT_TRUE(recording_);
  const Recording& r = *recording_;
  double peak = 0.0;
  for (const StepRecord& s : r.steps) peak = std::max(peak, s.base_force.norm());
  EXPECT_EQ(r.end.score.peak_force, peak);
  EXPECT_EQ(r.end.score.targeting_error, (r.steps.back().tip - Eigen::Vector3d(0, 0, -0.015)).norm());
  // engaged time: from the first to the last step whose ticks were engaged
  int64_t first = -1, last = -1;
  for (const TickRecord& t : r.ticks) {
    if (t.safety_state != 2) continue;
    const int64_t step = (t.tick + 9) / 10;
    if (first < 0) first = step;
    last = step;
  }
  EXPECT_NEAR(r.end.score.time, 0.01 * static_cast<double>(last - first), 1e-9);
  EXPECT_GT(r.end.score.lateral_displacement, 0.0);
}

TEST_F(TeleopSession, ReplayReproducesTheTrajectoryBitForBit) {
  ASSERT_TRUE(recording_);
  std::string error;
  int code = -1;
  const auto r = replay_recording(*recording_, path_, std::nullopt, &error, &code);
  ASSERT_TRUE(r) << error;
  EXPECT_EQ(code, 0);
  EXPECT_TRUE(r->identical());
  EXPECT_EQ(r->steps, 190);
  EXPECT_EQ(r->ticks, 1900);
  EXPECT_EQ(r->max_tip_deviation, 0.0);
  EXPECT_EQ(r->max_joint_deviation, 0.0);
  EXPECT_EQ(r->score.targeting_error, recording_->end.score.targeting_error);
  EXPECT_EQ(r->score.peak_force, recording_->end.score.peak_force);
  EXPECT_EQ(r->score.lateral_displacement, recording_->end.score.lateral_displacement);
  EXPECT_EQ(r->score.time, recording_->end.score.time);
}

TEST_F(TeleopSession, ReplayOfAChangedMasterReadingDiverges) {
  ASSERT_TRUE(recording_);
  Recording changed = *recording_;
  // 1 mm more at the master from tick 1000 (step 100) on, while engaged
  for (size_t i = 999; i < changed.ticks.size(); ++i) {
    changed.ticks[i].master.pose.translation().z() += 0.001;
  }
  std::string error;
  int code = -1;
  const auto r = replay_recording(changed, path_, std::nullopt, &error, &code);
  ASSERT_TRUE(r) << error;
  EXPECT_EQ(code, 1);
  EXPECT_FALSE(r->identical());
  EXPECT_EQ(r->first_divergent_step, 100);
  EXPECT_GT(r->max_tip_deviation, 2e-4);  // towards the extra 0.5 mm at the needle
}

TEST_F(TeleopSession, ReplayRefusesAScenarioThatDoesNotFit) {
  ASSERT_TRUE(recording_);
  Recording r = *recording_;
  std::string text = r.header.scenario_text;
  r.header.scenario_text = text.substr(0, text.find("[teleop]"));
  std::string error;
  int code = -1;
  EXPECT_FALSE(replay_recording(r, "x.acrec", std::nullopt, &error, &code));
  EXPECT_EQ(code, 2);
  EXPECT_EQ(error, "x.acrec (recorded scenario): has no [teleop] table: nothing to replay into");
  r.header.scenario_text = "[scenario]\nname = 3\n";
  EXPECT_FALSE(replay_recording(r, "x.acrec", std::nullopt, &error, &code));
  EXPECT_EQ(code, 2);
  EXPECT_EQ(error, "x.acrec: the recorded scenario does not load: teleop-test.toml:2: "
                   "scenario.name must be a non-empty string, got integer 3");
}

// The Raven-like arm as the slave: its remote centre of motion sits on the entry point, so the
// needle axis passes through the entry point at every step while the master moves sideways.
TEST(TeleopRig, RavenArmPivotsTheNeedleAboutTheEntryPoint) {
  std::string text = kScenario;
  text.replace(text.find("[teleop]\n"), 9, "[teleop]\nrobot = \"raven\"\n");
  // the handle also moves 12 mm along +x (6 mm at the tool, a pivot of about 2.3 degrees)
  const std::string from = "time_s = 1.4\nposition_mm = [0, 0, 18]";
  text.replace(text.find(from), from.size(), "time_s = 1.4\nposition_mm = [12, 0, 18]");
  const std::string hold = "time_s = 1.8\nposition_mm = [0, 0, 18]";
  text.replace(text.find(hold), hold.size(), "time_s = 1.8\nposition_mm = [12, 0, 18]");
  const ScenarioLoad load = parse_scenario(text, "raven.toml");
  ASSERT_TRUE(load.ok()) << load.error;
  std::string error;
  auto s = Session::create(*load.scenario, &error);
  ASSERT_TRUE(s) << error;
  // at the start the needle base is where the scripted procedure starts it
  EXPECT_LT((s->snapshot().needle_base.translation() - Eigen::Vector3d(0, 0, 0.152)).norm(), 1e-12);
  double worst = 0.0, tilt = 0.0;
  for (int i = 0; i < 190; ++i) {
    s->step();
    const Pose& b = s->snapshot().needle_base;
    const Eigen::Vector3d z = b.linear().col(2);
    worst = std::max(worst, (Eigen::Vector3d::Zero() - b.translation()).cross(z).norm());
    tilt = std::max(tilt, std::acos(std::clamp(-z.z(), -1.0, 1.0)));
  }
  EXPECT_LT(worst, 1e-12);  // the axis through the entry point (0, 0, 0)
  EXPECT_EQ(s->status().teleop.robot, "raven");
  EXPECT_EQ(s->status().teleop.fault, "");
  ASSERT_EQ(s->status().teleop.joints.size(), 4u);
  // the tool moved 6 mm sideways at about 150 mm from the centre
  EXPECT_NEAR(tilt, std::atan(0.006 / 0.134), 0.01);
  EXPECT_GT(s->status().insertion_depth, 0.010);
}

// The needle driver's lateral guide (seed 003): sideways master motion along the robot's x axis
// moves the guide joint by motion scale × that motion, and the needle base with it, without
// tilting the needle.
TEST(TeleopRig, SidewaysMasterMotionMovesTheNeedleDriversGuide) {
  std::string text = kScenario;
  // the handle also moves 12 mm along +x: 6 mm at the tool (scale 0.5)
  const std::string from = "time_s = 1.4\nposition_mm = [0, 0, 18]";
  text.replace(text.find(from), from.size(), "time_s = 1.4\nposition_mm = [12, 0, 18]");
  const std::string hold = "time_s = 1.8\nposition_mm = [0, 0, 18]";
  text.replace(text.find(hold), hold.size(), "time_s = 1.8\nposition_mm = [12, 0, 18]");
  const ScenarioLoad load = parse_scenario(text, "guide.toml");
  ASSERT_TRUE(load.ok()) << load.error;
  std::string error;
  auto s = Session::create(*load.scenario, &error);
  ASSERT_TRUE(s) << error;
  const Pose start = s->snapshot().needle_base;
  for (int i = 0; i < 190; ++i) s->step();
  const TeleopView& v = s->status().teleop;
  ASSERT_EQ(v.joints.size(), 3u);
  ASSERT_EQ(v.joint_names[2], "guide");
  EXPECT_EQ(v.fault, "");
  // 6 mm, to the tremor (0.1 mm per axis at the master) and the operator's lag
  EXPECT_NEAR(v.joints[2], 0.006, 3e-4);
  // the base moved along the robot base's x axis by the guide, and kept its axis
  const Pose& b = s->snapshot().needle_base;
  const Eigen::Vector3d d = b.translation() - start.translation();
  EXPECT_NEAR(d.dot(start.linear().col(0)), v.joints[2], 1e-9);
  EXPECT_NEAR(d.dot(start.linear().col(1)), 0.0, 1e-12);
  EXPECT_NEAR((b.linear().col(2) - start.linear().col(2)).norm(), 0.0, 1e-12);
}

// issue 7: under teleoperation the overlays follow the master's motion. With a 40 ms link the
// master's command (TeleopView::master_command) leads the needle base along the insertion by
// the tool's speed times the latency plus the robot's lag; without latency by the lag only
double master_lead_mid_stroke(const std::string& link) {
  std::string text = kScenario;
  text.replace(text.find("reaction_delay_ms = 100"), 23, "reaction_delay_ms = 100\n" + link);
  const ScenarioLoad load = parse_scenario(text, "lead.toml");
  EXPECT_TRUE(load.ok()) << load.error;
  std::string error;
  auto s = Session::create(*load.scenario, &error);
  EXPECT_TRUE(s) << error;
  if (!s) return 0.0;
  for (int i = 0; i < 80; ++i) s->step();  // 0.8 s: mid-stroke (0.3-1.5 s with the delay)
  const TeleopView& v = s->status().teleop;
  EXPECT_EQ(v.state, devices::SafetyState::kEngaged) << v.fault;
  EXPECT_EQ(v.watchdog_trips, 0u);
  if (!v.master_command) {
    ADD_FAILURE() << "no master command while engaged";
    return 0.0;
  }
  const Pose& base = s->snapshot().needle_base;
  const Eigen::Vector3d axis = base.linear().col(2);
  // the overlay: the needle from the commanded base along its axis
  bool drawn = false;
  for (const render::PathOverlay& p : session_paths(s->scenario(), s->status())) {
    if (p.color != kMasterColor) continue;
    drawn = (p.points.front() - v.master_command->translation().cast<float>()).norm() < 1e-6f;
  }
  EXPECT_TRUE(drawn);
  return (v.master_command->translation() - base.translation()).dot(axis);
}

TEST(TeleopRig, TheMastersCommandLeadsTheNeedleByTheLinkLatency) {
  // the master's handle moves 36 mm in 1.2 s: 15 mm/s at the tool (scale 0.5)
  const double speed = 0.015;
  const double none = master_lead_mid_stroke("");
  const double lag = master_lead_mid_stroke("link_latency_ms = 40");
  EXPECT_GT(none, 0.0);
  // without latency: the robot's lag (5 ms motor lag) and the snapshot's base, which is the
  // robot's pose when the step began (10 ms steps): 18 ms measured
  EXPECT_LT(none, speed * 0.025);
  EXPECT_NEAR(lag - none, speed * 0.040, 0.25 * speed * 0.040);
}

TEST(TeleopRig, DerivedPathClutchesWhenTheStrokeIsLongerThanTheMaster) {
  Scenario s = scenario();
  s.teleop.path_from_procedure = true;
  s.procedure.standoff = 0.01;
  s.procedure.insertion_depth = 0.08;  // 90 mm at the needle = 180 mm at the master: 2 strokes
  const auto path = derived_operator_path(s);
  double engaged_travel = 0.0;
  int presses = 0;
  for (size_t i = 1; i < path.size(); ++i) {
    EXPECT_GT(path[i].time, path[i - 1].time - 1e-12);
    EXPECT_LE(std::abs(path[i].position.z()), s.teleop.master.workspace_half_height);
    if (path[i].buttons.pedal && path[i - 1].buttons.pedal) {
      engaged_travel += path[i].position.z() - path[i - 1].position.z();
    }
    presses += path[i].buttons.pedal && !path[i - 1].buttons.pedal;
  }
  EXPECT_NEAR(engaged_travel, 0.18, 1e-12);
  EXPECT_EQ(presses, 2);
  EXPECT_FALSE(path.back().buttons.pedal);
}

// ---------------------------------------------------------------------------------------------
// The device thread (DeviceClock::Thread, the GUI's): no timed assertions; every wait below is
// bounded (20 s) and checks counts, not durations.

// Polls `pred` every 2 ms for at most 20 s.
template <typename Pred>
bool eventually(Pred pred) {
  for (int i = 0; i < 10000; ++i) {
    if (pred()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return pred();
}

std::unique_ptr<Session> threaded_session() {
  SessionOptions o;
  o.operator_kind = "virtual";
  o.device_thread = true;
  o.device_loop.realtime = false;  // the test does not need SCHED_FIFO
  std::string error;
  auto s = Session::create(scenario(), &error, o);
  EXPECT_TRUE(s) << error;
  return s;
}

TEST(DeviceThread, DevicesViewGetsPeriodStatisticsFromTheRunningThread) {
  auto s = threaded_session();
  ASSERT_TRUE(s);
  ASSERT_TRUE(s->devices_threaded());
  SimulationRunner runner(*s, /*running=*/true, Pacing::RealTime);
  ASSERT_TRUE(eventually([&] {
    runner.update();
    const SessionStatus& st = runner.latest().status;
    return st.step >= 3 && st.devices.loop.period.count >= 100;
  }));
  const SessionStatus& st = runner.latest().status;
  const DevicesView& d = st.devices;
  EXPECT_TRUE(d.device_thread);
  EXPECT_GE(d.loop.ticks, 100u);
  EXPECT_GT(d.loop.period.p50, 0.0);
  EXPECT_LE(d.loop.period.p50, d.loop.period.p99);
  EXPECT_LE(d.loop.period.p99, d.loop.period.p999);
  EXPECT_LE(d.loop.period.p999, d.loop.period.max);
  EXPECT_LE(d.loop.late, d.loop.ticks);
  EXPECT_GT(st.teleop.ticks, 0);
}

TEST(DeviceThread, TicksWhileTheSimulationIsPaused) {
  auto s = threaded_session();
  ASSERT_TRUE(s);
  SimulationRunner runner(*s, /*running=*/false);  // paused from the start
  ASSERT_TRUE(eventually([&] {
    runner.update();
    return runner.latest().status.teleop.ticks >= 200;
  }));
  EXPECT_EQ(runner.latest().status.step, 0);  // no step was taken
  EXPECT_GE(runner.latest().status.devices.loop.ticks, 200u);
}

// An assistant whose update (inside Session::step) blocks until the device thread has ticked
// 50 more times: if the thread waited on the simulation, the step would never end.
class BlockingAssistant final : public guidance::Assistant {
 public:
  explicit BlockingAssistant(const TeleopRig* rig) : rig_(rig) {}
  const char* name() const override { return "blocking"; }
  guidance::Assistance update(const guidance::Measurements&) override {
    const uint64_t start = rig_->loop_stats().ticks;
    ++calls;
    ticked = ticked && eventually([&] { return rig_->loop_stats().ticks >= start + 50; });
    return {};
  }
  int calls = 0;
  bool ticked = true;

 private:
  const TeleopRig* rig_;
};

TEST(DeviceThread, ASlowSimulationStepDoesNotStopTheTicks) {
  auto s = threaded_session();
  ASSERT_TRUE(s);
  auto* blocking = new BlockingAssistant(s->teleop());
  s->use_assistant(std::unique_ptr<guidance::Assistant>(blocking), "blocking");
  s->step();
  s->step();
  EXPECT_GE(blocking->calls, 2);
  EXPECT_TRUE(blocking->ticked);
  EXPECT_EQ(s->status().step, 2);
}

// Teleoperation through the device thread while the simulation does not step: the pedal and
// the handle go to the virtual master from this thread; the guide joint follows on the device
// thread, and the session sees it through sync(). Then shutdown joins the thread.
TEST(DeviceThread, TeleoperatesTheGuideAndShutsDownCleanly) {
  auto s = threaded_session();
  ASSERT_TRUE(s);
  auto state = [&] {
    s->refresh_devices();
    return s->status().teleop.state;
  };
  s->set_pedal(false);
  ASSERT_TRUE(eventually([&] { return state() == devices::SafetyState::kPedalUp; }));
  s->set_pedal(true);
  ASSERT_TRUE(eventually([&] { return state() == devices::SafetyState::kEngaged; }));
  // 4 mm at the tool along the robot's x axis (the handle moves 8 mm: scale 0.5)
  const Eigen::Vector3d x = s->snapshot().needle_base.linear().col(0);
  s->jog(0.004 * x, 0.0);
  ASSERT_TRUE(eventually([&] {
    s->refresh_devices();
    const auto& q = s->status().teleop.joints;
    return q.size() == 3 && std::abs(q[2] - 0.004) < 1e-5;
  })) << s->status().teleop.joints[2];
  EXPECT_EQ(s->status().teleop.fault, "");
  // the session's needle base follows at its next step
  s->step();
  EXPECT_NEAR((s->snapshot().needle_base.translation() - s->teleop()->needle_base().translation()).norm(),
              0.0, 1e-15);

  // shutdown: stop_thread joins; nothing ticks afterwards
  const Scenario sc = scenario();
  std::string error;
  auto rig = TeleopRig::create(sc, Pose::Identity(), nullptr, "virtual", &error);
  ASSERT_TRUE(rig) << error;
  devices::DeviceLoopParams lp;
  lp.realtime = false;
  rig->start_thread(0.0, lp);
  ASSERT_TRUE(rig->threaded());
  ASSERT_TRUE(eventually([&] { return rig->loop_stats().ticks >= 20; }));
  rig->stop_thread();
  EXPECT_FALSE(rig->threaded());
  rig->stop_thread();  // a second stop is a no-op
  sim::Snapshot world;
  rig->sync(world);
  const int64_t after = rig->view().ticks;
  EXPECT_GE(after, 20);
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  rig->sync(world);
  EXPECT_EQ(rig->view().ticks, after);  // joined: no tick since
  rig->start_thread(0.0, lp);           // and it starts again; the destructor joins it
  ASSERT_TRUE(eventually([&] { return rig->loop_stats().ticks >= 5; }));
  rig.reset();
  s.reset();  // the session's rig joins its thread too
}

TEST(DeviceThread, ARecordingSwitchesBackToLockStepFromTheStart) {
  auto s = threaded_session();
  ASSERT_TRUE(s);
  for (int i = 0; i < 3; ++i) s->step();
  const std::string path =
      (fs::temp_directory_path() / ("acus_devthread_" + std::to_string(::getpid()) + ".acrec")).string();
  std::string error;
  ASSERT_TRUE(s->start_recording(path, &error)) << error;
  EXPECT_FALSE(s->devices_threaded());
  EXPECT_EQ(s->status().step, 0);  // restarted: the recording replays from the start
  for (int i = 0; i < 5; ++i) s->step();
  EXPECT_EQ(s->status().teleop.ticks, 50);  // lock-step: 10 ticks per 10 ms step
  ASSERT_TRUE(s->finish_recording(&error)) << error;
  s->reset();
  EXPECT_TRUE(s->devices_threaded());  // the device thread again after the recording
  fs::remove(path);
}

}  // namespace
}  // namespace acus::app
