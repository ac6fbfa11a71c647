// The session's steering assistant (issue 7): the [assistant] table, every method made from a
// scenario, and the execution of suggestions in assisted and autonomous mode (rotation, the
// lateral motion about a pivot, insertion, the pause, and holding on stale assistance).

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <thread>

#include "app/assistants.h"
#include "app/scenario.h"
#include "app/session.h"
#include "sim/core/units.h"

namespace acus::app {
namespace {

std::string small_text(const std::string& extra) {
  return std::string(R"([scenario]
name = "assisted"
[phantom]
size_mm = [20, 20, 20]
[phantom.generator]
element_size_mm = 5
refined_size_mm = 5
depth_size_mm = 5
[[phantom.layers]]
name = "gel"
thickness_mm = 10
young_modulus_kpa = 25
[[phantom.layers]]
name = "stiff"
thickness_mm = 10
young_modulus_kpa = 60
[procedure]
standoff_mm = 2
insertion_speed_mm_s = 5
insertion_depth_mm = 15
)") + extra;
}

Scenario small(const std::string& extra) {
  const ScenarioLoad load = parse_scenario(small_text(extra), "assisted.toml");
  EXPECT_TRUE(load.ok()) << load.error;
  return load.ok() ? *load.scenario : Scenario{};
}

TEST(AssistantTable, ReadsEveryKeyInSi) {
  const Scenario s = small(R"([assistant]
method = "dorileo-steering"
drive = "autonomous"
model_stiffness_factor = 1.3
tissue_stiffness_n_per_m = 130
max_insertion_speed_mm_s = 4
max_lateral_speed_mm_s = 1.5
max_rotation_speed_deg_s = 90
max_turn_speed_deg_s = 20
settle_s = 0.25
)");
  EXPECT_EQ(s.assistant.method, "dorileo-steering");
  EXPECT_EQ(s.assistant.drive, "autonomous");
  EXPECT_DOUBLE_EQ(s.assistant.model_stiffness_factor, 1.3);
  EXPECT_DOUBLE_EQ(s.assistant.tissue_stiffness, 130.0);
  EXPECT_DOUBLE_EQ(s.assistant.max_insertion_speed, 0.004);
  EXPECT_DOUBLE_EQ(s.assistant.max_lateral_speed, 0.0015);
  EXPECT_NEAR(s.assistant.max_rotation_speed, units::kPi / 2.0, 1e-12);
  EXPECT_NEAR(s.assistant.max_turn_speed, units::kPi / 9.0, 1e-12);
  EXPECT_DOUBLE_EQ(s.assistant.settle, 0.25);
  // defaults: the straight-line predictor, the scenario's drive, no mismatch
  const Scenario d = small("");
  EXPECT_EQ(d.assistant.method, "straight-line");
  EXPECT_EQ(d.assistant.drive, "");
  EXPECT_LT(d.assistant.settle, 0.0);
}

TEST(AssistantTable, BadValuesNameFileLineAndKey) {
  struct Case {
    const char* text;
    const char* expect;
  };
  const Case cases[] = {
      {"[assistant]\nmethod = \"magic\"\n", "assistant.method"},
      {"[assistant]\ndrive = \"fly\"\n", "assistant.drive"},
      {"[assistant]\nmodel_stiffness_factor = 0\n", "assistant.model_stiffness_factor"},
      {"[assistant]\nmax_rotation_speed_deg_s = -1\n", "assistant.max_rotation_speed_deg_s"},
      {"[assistant]\nspeed = 3\n", "assistant.speed"},
  };
  for (const Case& c : cases) {
    const ScenarioLoad load = parse_scenario(small_text(c.text), "bad.toml");
    ASSERT_FALSE(load.ok()) << c.text;
    EXPECT_NE(load.error.find("bad.toml:"), std::string::npos) << load.error;
    EXPECT_NE(load.error.find(c.expect), std::string::npos) << load.error;
  }
}

TEST(Assistants, EveryMethodIsMadeFromAScenarioAndRunsInASession) {
  for (const std::string& method : assistant_methods()) {
    Scenario s = small("[assistant]\nmethod = \"" + method + "\"\n");
    std::string error;
    auto session = Session::create(s, &error);
    ASSERT_TRUE(session) << method << ": " << error;
    EXPECT_EQ(session->status().assistant_method, method);
    session->run_until(0.8);  // the tip reaches the surface and goes in 2 mm
    EXPECT_FALSE(session->simulation().paused()) << method;
    EXPECT_TRUE(session->status().assistance.valid) << method;
  }
  std::string error;
  EXPECT_FALSE(make_assistant("nope", small(""), Pose::Identity(), &error));
  EXPECT_NE(error.find("unknown assistant method 'nope'"), std::string::npos) << error;
  EXPECT_NE(error.find("dorileo-steering"), std::string::npos) << error;
}

// force-events runs its own model simulation along the session's insertion (issue 7 item 5)
// and shows its prediction: the model's force, the force at which its next layer gives way
TEST(Assistants, ForceEventsShowsItsOnlineModelsForce) {
  std::string error;
  auto session = Session::create(small("[assistant]\nmethod = \"force-events\"\n"), &error);
  ASSERT_TRUE(session) << error;
  session->run_until(0.5);
  const std::string& text = session->status().assistance.suggestion.text;
  EXPECT_NE(text.find("model force"), std::string::npos) << text;
  EXPECT_NE(text.find("gives way at"), std::string::npos) << text;
  EXPECT_NE(text.find("online updates"), std::string::npos) << text;
}

TEST(Assistants, SwitchingTheMethodRestartsTheSession) {
  std::string error;
  auto session = Session::create(small(""), &error);
  ASSERT_TRUE(session) << error;
  session->run_until(0.2);
  ASSERT_GT(session->status().step, 0);
  ASSERT_TRUE(session->set_assistant("moreira-curvature", &error)) << error;
  EXPECT_EQ(session->status().step, 0);
  EXPECT_EQ(session->status().assistant_method, "moreira-curvature");
  EXPECT_FALSE(session->set_assistant("nope", &error));
  EXPECT_EQ(session->status().assistant_method, "moreira-curvature");
}

// A method with one fixed suggestion, or stale assistance.
class FixedAssistant final : public guidance::Assistant {
 public:
  explicit FixedAssistant(guidance::Suggestion s, bool stale = false) : s_(std::move(s)), stale_(stale) {}
  const char* name() const override { return "fixed"; }
  guidance::Assistance update(const guidance::Measurements& m) override {
    guidance::Assistance a;
    a.valid = m.tip.has_value();
    a.stale = stale_;
    a.suggestion = s_;
    last_ = m;
    return a;
  }
  guidance::Measurements last_;

 private:
  guidance::Suggestion s_;
  bool stale_;
};

TEST(Execution, AutonomousModeRotatesTurnsAboutThePivotInsertsThenPauses) {
  Scenario sc = small(R"([devices.em_tracker]
position_noise_mm = 0
direction_noise_deg = 0
[assistant]
max_insertion_speed_mm_s = 5
max_lateral_speed_mm_s = 2
max_rotation_speed_deg_s = 180
)");
  sc.model.interaction.enabled = false;  // a kinematic needle: the geometry is exact
  std::string error;
  auto session = Session::create(sc, &error);
  ASSERT_TRUE(session) << error;
  const double h = sc.model.solver.time_step;
  const Pose b0 = session->snapshot().needle_base;
  const Eigen::Vector3d axis0 = b0.linear().col(2);
  const Eigen::Vector3d pivot = b0.translation() + axis0 * 0.1;  // 10 cm down the needle
  guidance::Suggestion s;
  s.any = true;
  s.rotation = 0.3;                                    // 0.3 rad at π rad/s
  s.base_translation = Eigen::Vector3d(0.001, 0, 0);   // 1 mm at 100 mm: 0.01 rad at 10 deg/s
  s.pivot = pivot;
  s.insertion = 0.002;                                 // 2 mm at 5 mm/s
  s.settle = 0.3;
  auto* fixed = new FixedAssistant(s);
  session->use_assistant(std::unique_ptr<guidance::Assistant>(fixed), "fixed");
  session->set_mode(DriveMode::Autonomous);
  // the tip starts 2 mm above the entry: insertion counts from the surface, so 2 + 2 mm
  const double rot_time = 0.3 / units::kPi, lat_time = 0.01 / (10 * units::kDeg),
               ins_time = 0.004 / 0.005;
  session->run_until(rot_time + lat_time + ins_time + 4 * h);
  EXPECT_EQ(session->status().execution.executed, 1);
  const Pose b1 = session->snapshot().needle_base;
  const Eigen::Vector3d axis1 = b1.linear().col(2);
  // the axial roll: 0.3 rad about the needle axis
  const Eigen::Matrix3d r = b0.linear().transpose() * b1.linear();
  EXPECT_NEAR(std::atan2(r(1, 0), r(0, 0)), 0.3, 2e-3);
  // the axis still passes through the pivot (a turn about it, not a shift)
  const Eigen::Vector3d off = (pivot - b1.translation()) - (pivot - b1.translation()).dot(axis1) * axis1;
  EXPECT_LT(off.norm(), 1e-5);
  // the base moved sideways by the suggested 1 mm (up to the arc's second-order term) and
  // 4 mm down the new axis
  const Eigen::Vector3d d = b1.translation() - b0.translation();
  EXPECT_NEAR((d - d.dot(axis1) * axis1).x(), 0.001, 2e-5);
  EXPECT_NEAR(d.dot(axis1), 0.004, 2e-5);
  // the pause: nothing moves for 0.3 s, then the (same) suggestion is executed again
  session->run_until(session->status().time + 0.25);
  EXPECT_TRUE(session->status().execution.settling);
  EXPECT_LT((session->snapshot().needle_base.translation() - b1.translation()).norm(), 1e-15);
  session->run_until(session->status().time + 0.2);
  EXPECT_TRUE(session->status().execution.active);
  // the measurements carry the robot's own readings: insertion and roll from the start pose
  EXPECT_GT(fixed->last_.insertion, 0.0035);
  EXPECT_GT(fixed->last_.rotation, 0.3);
}

TEST(Execution, StaleAssistanceHoldsTheBase) {
  Scenario sc = small("");
  std::string error;
  auto session = Session::create(sc, &error);
  ASSERT_TRUE(session) << error;
  guidance::Suggestion s;
  s.any = true;
  s.insertion = 0.01;
  session->use_assistant(std::make_unique<FixedAssistant>(s, true), "stale");
  session->set_mode(DriveMode::Autonomous);
  const Pose b0 = session->snapshot().needle_base;
  session->run_until(0.3);
  EXPECT_LT((session->snapshot().needle_base.translation() - b0.translation()).norm(), 1e-15);
  EXPECT_NE(session->status().execution.what.find("stale"), std::string::npos);
  EXPECT_FALSE(session->apply_suggestion());  // assisted: nothing to apply either
}

TEST(Execution, AssistedModeAppliesOneSuggestionOnRequest) {
  Scenario sc = small("");
  sc.model.interaction.enabled = false;
  std::string error;
  auto session = Session::create(sc, &error);
  ASSERT_TRUE(session) << error;
  guidance::Suggestion s;
  s.any = true;
  s.base_translation = Eigen::Vector3d(0, 0.0005, 0);  // no pivot: a translation
  session->use_assistant(std::make_unique<FixedAssistant>(s), "fixed");
  session->set_mode(DriveMode::Assisted);
  const Pose b0 = session->snapshot().needle_base;
  session->run_until(0.2);  // assisted: the operator drives; nothing happens by itself
  EXPECT_LT((session->snapshot().needle_base.translation() - b0.translation()).norm(), 1e-15);
  ASSERT_TRUE(session->apply_suggestion());
  session->run_until(0.6);
  const Eigen::Vector3d d = session->snapshot().needle_base.translation() - b0.translation();
  EXPECT_NEAR(d.y(), 0.0005, 1e-9);
  EXPECT_EQ(session->status().execution.executed, 1);
  // only once: it does not repeat by itself
  session->run_until(1.0);
  EXPECT_NEAR((session->snapshot().needle_base.translation() - b0.translation()).y(), 0.0005, 1e-9);
  EXPECT_EQ(session->status().mode, DriveMode::Assisted);
}

TEST(DevicesView, CountsTheTrackerFramesAndTheForceReadings) {
  std::string error;
  auto session = Session::create(small(""), &error);
  ASSERT_TRUE(session) << error;
  session->run_until(0.5);
  const DevicesView& d = session->status().devices;
  // 40 Hz from t = 0: frames at 0, 25, ..., 500 ms; the 1 kHz force sensor once per 10 ms step
  // at least (it reads the newest instant)
  EXPECT_DOUBLE_EQ(d.em_rate, 40.0);
  EXPECT_EQ(d.em_frames, 21);
  EXPECT_EQ(d.em_tip_missing, 0);
  EXPECT_EQ(d.em_tip_status, "OK");
  EXPECT_EQ(d.em_references.size(), 3u);
  for (const std::string& r : d.em_references) EXPECT_EQ(r, "OK");
  EXPECT_NEAR(d.em_noise_rms, 0.3e-3, 1e-12);
  EXPECT_GT(d.ft_samples, 0u);
  ASSERT_TRUE(d.has_ft);
  EXPECT_NEAR(d.ft.world_time, session->snapshot().time, 1e-12);
}

// seed 004's method with [moreira] tracker = "ultrasound" takes its tip from the probe's
// detection, as in its experiment: with the EM tip always missing (dropout 1) it still tracks
TEST(DevicesView, MoreiraWithTheUltrasoundTrackerTakesTheProbesTip) {
  const std::string no_em = "[devices.em_tracker]\ndropout_probability = 1\n"
                            "[assistant]\nmethod = \"moreira-curvature\"\n";
  std::string error;
  auto em = Session::create(small(no_em), &error);
  ASSERT_TRUE(em) << error;
  em->run_until(2.0);
  EXPECT_FALSE(em->status().em_tip);  // the control: no EM tip ever
  EXPECT_EQ(em->status().devices.tip_source, "simulated EM");

  auto us = Session::create(small(no_em + "[moreira]\nmodel_layer_top_mm = [0, 10]\n"
                                            "model_young_modulus_kpa = [25, 60]\ntracker = \"ultrasound\"\n"), &error);
  ASSERT_TRUE(us) << error;
  us->run_until(3.0);
  const SessionStatus& st = us->status();
  EXPECT_EQ(st.devices.tip_source, "ultrasound (tip detection)");
  // 25 Hz frames from t = 0 to 3 s
  EXPECT_EQ(st.devices.us_frames, 76);
  // 2 mm standoff at 5 mm/s: in the tissue (imaged) from 0.4 s on, give or take the lag
  EXPECT_GT(st.devices.us_found, 55);
  // the detector errs by up to 2.7 mm in the first 3 mm under the surface (acus us on this
  // phantom: mean 1.68 mm at 1 s, 0.55 mm at 3 s), then by about 0.1 mm
  EXPECT_LT(st.devices.us_error_mean, 1e-3);
  ASSERT_TRUE(st.em_tip);
  EXPECT_LT((*st.em_tip - us->snapshot().needle_tip).norm(), 0.5e-3);
  EXPECT_TRUE(st.assistance.valid);
  // picking another method goes back to the EM tracker
  ASSERT_TRUE(us->set_assistant("straight-line", &error)) << error;
  us->run_until(0.5);
  EXPECT_EQ(us->status().devices.tip_source, "simulated EM");
  EXPECT_FALSE(us->status().em_tip);
}

// cem-planning plans on a worker thread: the session keeps stepping, the assistance says it is
// planning, then the plan and the tracker's suggestion appear
TEST(Assistants, CemPlanningPlansInTheBackgroundThenTracks) {
  std::string error;
  auto session = Session::create(
      small("[assistant]\nmethod = \"cem-planning\"\ndrive = \"autonomous\"\n"), &error);
  ASSERT_TRUE(session) << error;
  const Pose b0 = session->snapshot().needle_base;
  session->step();
  EXPECT_NE(session->status().assistance.suggestion.text.find("planning"), std::string::npos);
  EXPECT_TRUE(session->status().assistance.busy);
  EXPECT_FALSE(session->status().assistance.suggestion.any);
  // wait (bounded, not timed) for the plan; the session holds still meanwhile
  for (int i = 0; i < 6000 && session->status().assistance.planned_path.empty(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    session->step();
  }
  const guidance::Assistance& a = session->status().assistance;
  ASSERT_FALSE(a.planned_path.empty()) << "no plan after 5 minutes";
  EXPECT_FALSE(a.busy);
  EXPECT_LT((session->snapshot().needle_base.translation() - b0.translation()).norm(), 1e-12);
  EXPECT_TRUE(a.suggestion.any);
  EXPECT_TRUE(a.suggestion.base_pose.has_value());
}

// headless: run_until waits for a busy (planning) assistant before stepping, so a scripted
// autonomous run executes the plan instead of holding through it
TEST(Assistants, HeadlessRunsWaitForThePlan) {
  std::string error;
  auto session = Session::create(
      small("[assistant]\nmethod = \"cem-planning\"\ndrive = \"autonomous\"\n"), &error);
  ASSERT_TRUE(session) << error;
  const Pose b0 = session->snapshot().needle_base;
  session->run_until(0.5);
  EXPECT_FALSE(session->status().assistance.busy);
  EXPECT_FALSE(session->status().assistance.planned_path.empty());
  EXPECT_GT((session->snapshot().needle_base.translation() - b0.translation()).norm(), 1e-4);
}

// With [teleop] the needle driver carries the base in the other drive modes too: a suggested
// lateral move along the robot base's x axis is executed by the lateral guide joint (seed 003);
// one across it (the robot's y) is not reachable by this robot: not executed, and logged.
TEST(Execution, TheNeedleDriversGuideExecutesLateralMoves) {
  Scenario sc = small(R"([devices.em_tracker]
position_noise_mm = 0
direction_noise_deg = 0
[assistant]
max_lateral_speed_mm_s = 2
[teleop]
)");
  sc.model.interaction.enabled = false;  // a kinematic needle: the geometry is exact
  std::string error;
  auto session = Session::create(sc, &error);
  ASSERT_TRUE(session) << error;
  const Pose b0 = session->snapshot().needle_base;
  const Eigen::Vector3d x = b0.linear().col(0), y = b0.linear().col(1);
  guidance::Suggestion s;
  s.any = true;
  s.base_translation = 0.002 * x;  // 2 mm along the guide at 2 mm/s
  session->use_assistant(std::make_unique<FixedAssistant>(s), "fixed");
  session->set_mode(DriveMode::Assisted);
  ASSERT_EQ(session->robot_drive(), RobotDrive::Direct);
  session->run_until(0.1);  // a tip reading first
  ASSERT_TRUE(session->apply_suggestion());
  session->run_until(0.1 + 1.0 + 0.3);  // 1 s of motion, then 0.3 s at rest (τ = 5 ms)
  const TeleopView& v = session->status().teleop;
  ASSERT_EQ(v.joints.size(), 3u);
  EXPECT_NEAR(v.joints[2], 0.002, 1e-7);
  EXPECT_NEAR(v.joints[0], 0.0, 1e-12);  // no insertion asked for
  Eigen::Vector3d d = session->snapshot().needle_base.translation() - b0.translation();
  EXPECT_NEAR(d.dot(x), v.joints[2], 1e-12);
  EXPECT_NEAR(d.dot(y), 0.0, 1e-12);
  EXPECT_EQ(session->status().execution.executed, 1);
  // across the guide: the robot cannot move there
  s.base_translation = 0.002 * y;
  session->use_assistant(std::make_unique<FixedAssistant>(s), "fixed");
  session->run_until(1.45);  // a step: the new suggestion is the session's
  ASSERT_TRUE(session->apply_suggestion());
  session->run_until(1.45 + 1.3);
  d = session->snapshot().needle_base.translation() - b0.translation();
  EXPECT_NEAR(d.dot(y), 0.0, 1e-12);
  EXPECT_NEAR(d.dot(x), 0.002, 1e-7);
  bool logged = false;
  for (const std::string& line : session->status().log) {
    logged = logged || line.find("not reachable") != std::string::npos;
  }
  EXPECT_TRUE(logged);
}

}  // namespace
}  // namespace acus::app
