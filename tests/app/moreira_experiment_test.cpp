// `acus experiment moreira-curvature` (issue 7 item 2): the [moreira] scenario table's checks
// and messages, and a reduced smoke run of case 1 on the truth world (one shortened insertion,
// twice: deterministic for a seed).
#include "app/experiments/moreira_curvature.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sys/wait.h>
#include <unistd.h>

#include "app/experiments/truth_world.h"
#include "sim/core/units.h"

namespace acus::app {
namespace {

const std::string kBase = R"([scenario]
name = "x"
[phantom]
size_mm = [60, 60, 50]
[[phantom.layers]]
name = "gel"
thickness_mm = 50
young_modulus_kpa = 25
)";

std::string error_of(const std::string& text) {
  const ScenarioLoad r = parse_scenario(text, "x.toml");
  EXPECT_FALSE(r.ok()) << text;
  return r.error;
}

TEST(MoreiraScenario, ReadsTheTableInSiUnits) {
  const ScenarioLoad r = parse_scenario(kBase + R"([moreira]
model_layer_top_mm = [0, 22]
model_young_modulus_kpa = [20, 75]
obstacle_mm = [1, 0, -45]
obstacle_radius_mm = 2.5
target_amplitude_mm = 2
target_frequency_hz = 0.5
period_s = 1.2
window = 30
fit_blocks = 3
max_roll_speed_deg_s = 360
)",
                                        "x.toml");
  ASSERT_TRUE(r.ok()) << r.error;
  const MoreiraSettings& m = r.scenario->moreira;
  EXPECT_TRUE(m.present);
  ASSERT_EQ(m.model_layer_top.size(), 2u);
  EXPECT_DOUBLE_EQ(m.model_layer_top[1], 0.022);
  EXPECT_DOUBLE_EQ(m.model_young_modulus[1], 75e3);
  ASSERT_TRUE(m.obstacle.has_value());
  EXPECT_DOUBLE_EQ(m.obstacle->z(), -0.045);
  EXPECT_DOUBLE_EQ(m.obstacle_radius, 0.0025);
  EXPECT_DOUBLE_EQ(m.target_amplitude, 0.002);
  EXPECT_NEAR(m.max_roll_speed, units::kPi * 2.0, 1e-12);
  const auto p = experiments::moreira_params(*r.scenario);
  ASSERT_EQ(p.layers.size(), 2u);
  EXPECT_DOUBLE_EQ(p.layers[1].young_modulus, 75e3);
  EXPECT_EQ(p.window, 30);
  EXPECT_EQ(p.fit_blocks, 3);
  EXPECT_FALSE(parse_scenario(kBase, "x.toml").scenario->moreira.present);
}

TEST(MoreiraScenario, BadKeysNameFileLineAndKey) {
  EXPECT_EQ(error_of(kBase + "[moreira]\nmodel_layer_top_mm = [0]\nmodel_young_modulus_kpa = [25]\n"
                             "windw = 3\n"),
            "x.toml:12: unknown key 'moreira.windw' (expected one of: model_layer_top_mm, "
            "model_young_modulus_kpa, obstacle_mm, obstacle_radius_mm, clearance_mm, "
            "target_amplitude_mm, target_frequency_hz, period_s, tracking_rate_hz, window, "
            "kalman_q, kalman_r, fit_gate, fit_blocks, max_roll_speed_deg_s, tracker)");
  EXPECT_EQ(error_of(kBase + "[moreira]\nmodel_layer_top_mm = [0, 20]\n"
                             "model_young_modulus_kpa = [25]\n"),
            "x.toml:11: moreira.model_young_modulus_kpa must have one value per "
            "model_layer_top_mm (2), got 1");
  EXPECT_EQ(error_of(kBase + "[moreira]\nmodel_layer_top_mm = [0, 20, 10]\n"
                             "model_young_modulus_kpa = [25, 30, 40]\n"),
            "x.toml:10: moreira.model_layer_top_mm must start at 0 and increase, got 10 at [2]");
  EXPECT_EQ(error_of(kBase + "[moreira]\nmodel_layer_top_mm = [0]\n"
                             "model_young_modulus_kpa = [-5]\n"),
            "x.toml:11: moreira.model_young_modulus_kpa[0] must be > 0, got -5");
  EXPECT_EQ(error_of(kBase + "[moreira]\nmodel_young_modulus_kpa = [5]\n"),
            "x.toml:9: missing required key 'moreira.model_layer_top_mm'");
  EXPECT_EQ(error_of(kBase + "[moreira]\nmodel_layer_top_mm = [0]\nmodel_young_modulus_kpa = [25]\n"
                             "obstacle_mm = [0, 0, -20]\n"),
            "x.toml:9: missing required key 'moreira.obstacle_radius_mm'");
  EXPECT_EQ(error_of(kBase + "[moreira]\nmodel_layer_top_mm = [0]\nmodel_young_modulus_kpa = [25]\n"
                             "window = 2\n"),
            "x.toml:12: moreira.window must be >= 4 and <= 10000, got 2");
  EXPECT_EQ(error_of(kBase + "[moreira]\nmodel_layer_top_mm = [0]\nmodel_young_modulus_kpa = [25]\n"
                             "fit_blocks = 0\n"),
            "x.toml:12: moreira.fit_blocks must be >= 1 and <= 100, got 0");
}

TEST(MoreiraScenario, BadFileExitsWithCodeTwoAndTheMessage) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("acus_moreira_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const fs::path file = dir / "bad.toml";
  std::ofstream(file) << kBase << "[moreira]\nmodel_layer_top_mm = [0]\nmodel_young_modulus_kpa = [25]\n"
                      << "period_s = 0\n";
  const fs::path err = dir / "err.txt";
  const std::string cmd = std::string("'") + ACUS_BINARY + "' run '" + file.string() + "' >/dev/null 2>'" +
                          err.string() + "'";
  const int status = std::system(cmd.c_str());
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 2);
  std::ifstream in(err);
  const std::string message((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(message.find(file.string() + ":12: moreira.period_s must be > 0 and <= 60, got 0"),
            std::string::npos)
      << message;
  fs::remove_all(dir);
}

TEST(MoreiraExperiment, ScenarioWithoutTheTableIsRefused) {
  std::string error;
  auto s = experiments::load_asset_scenario("assets/scenarios/default.toml", &error);
  ASSERT_TRUE(s) << error;
  experiments::MoreiraRun run;
  EXPECT_FALSE(experiments::run_moreira_insertion(*s, 1, run, &error));
  EXPECT_NE(error.find("missing table [moreira]"), std::string::npos) << error;
}

// Case 1 shortened to a target 40 mm deep behind an obstacle at 25 mm: the tip reaches the
// target depth, misses it by little, passes the obstacle, and the same seed gives the same run.
TEST(MoreiraExperiment, ShortenedCase1SteersAroundTheObstacleDeterministically) {
  std::string error;
  auto s = experiments::load_asset_scenario("assets/scenarios/experiment-moreira-case1.toml", &error);
  ASSERT_TRUE(s) << error;
  s->targets.front().position = Eigen::Vector3d(0.002, 0.0, -0.04);
  s->moreira.obstacle = Eigen::Vector3d(0.0018, 0.0, -0.025);  // blocks the straight line
  s->moreira.obstacle_radius = 0.0005;
  s->moreira.clearance = 0.0005;
  experiments::MoreiraRun a, b;
  ASSERT_TRUE(experiments::run_moreira_insertion(*s, 42, a, &error)) << error;
  EXPECT_TRUE(a.reached);
  EXPECT_TRUE(a.warnings.empty()) << a.warnings.front();
  EXPECT_LT(a.error, 1.5e-3);
  EXPECT_GT(a.obstacle_clearance, 0.0);
  EXPECT_GE(a.decisions, 5);
  EXPECT_EQ(a.stale_steps, 0);
  ASSERT_FALSE(a.curvature.empty());
  // the offline radius follows the method's layer map: 20 kPa above 22 mm, 75 kPa below
  EXPECT_NEAR(a.curvature.front().r_offline, guidance::moreira::offline_radius(20e3), 1e-12);
  EXPECT_NEAR(a.curvature.back().r_offline, guidance::moreira::offline_radius(75e3), 1e-12);
  EXPECT_FALSE(a.truth_radius.empty());
  ASSERT_TRUE(experiments::run_moreira_insertion(*s, 42, b, &error)) << error;
  EXPECT_EQ(a.error, b.error);
  EXPECT_EQ(a.truth_path.size(), b.truth_path.size());
}

}  // namespace
}  // namespace acus::app
