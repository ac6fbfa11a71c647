// `acus experiment dorileo-steering` (seed 001): a reduced smoke run of the homogeneous case on
// the FE world (one reference, one steered insertion) with checks that can fail, the Kt
// mapping's compression test, and the [dorileo] table's input checks.
#include "app/experiments/dorileo_steering.h"

#include <gtest/gtest.h>

#include <string>

#include "app/commands.h"
#include "app/experiments/truth_world.h"
#include "sim/core/units.h"

namespace acus::app::experiments {
namespace {

const char* kHomogeneous = "assets/scenarios/experiment-dorileo-homogeneous.toml";

TEST(DorileoExperiment, CompressionTestGivesThePapersKtAndIsDeterministic) {
  std::string error;
  auto s = load_asset_scenario(kHomogeneous, &error);
  ASSERT_TRUE(s) << error;
  const double k1 = surface_stiffness_test(*s, 11, &error);
  ASSERT_TRUE(error.empty()) << error;
  // the phantom's modulus was chosen for the paper's 490 N/m
  EXPECT_NEAR(k1, 490.0, 0.25 * 490.0);
  EXPECT_EQ(surface_stiffness_test(*s, 11, &error), k1);
}

TEST(DorileoExperiment, SteeringBeatsTheUnsteeredInsertion) {
  DorileoCaseReport rep;
  std::string error;
  ASSERT_EQ(run_dorileo_case(kHomogeneous, 1, 1, 1, rep, &error), kExitOk) << error;
  ASSERT_EQ(rep.unsteered.size(), 1u);
  ASSERT_EQ(rep.steered.size(), 1u);
  const DorileoInsertion& u = rep.unsteered[0];
  const DorileoInsertion& st = rep.steered[0];
  ASSERT_TRUE(u.ok) << u.problem;
  ASSERT_TRUE(st.ok) << st.problem;
  // the bevel bends the free needle towards +x (H0 > 0) by millimetres at 65 mm
  EXPECT_GT(rep.method.h0, 0.0);
  EXPECT_GT(u.plane_error, 2.0 * units::kMm);
  // the method's parameters are off from the truth's (mismatch on by default)
  EXPECT_NEAR(rep.method.tissue_stiffness, 1.3 * 490.0, 1e-9);
  EXPECT_NEAR(rep.method.needle_young_modulus, 0.9 * 193e9, 1e3);
  // steered: the entry moved against the bevel, steering happened, the error is a fraction
  EXPECT_LT(st.entry.x(), -0.5 * units::kMm);
  EXPECT_FALSE(st.steering_angles.empty());
  EXPECT_LT(st.plane_error, 0.3 * u.plane_error);
  EXPECT_LT(st.plane_error, 1.5 * units::kMm);
  EXPECT_GE(st.h[0].size(), 2u);
}

TEST(DorileoExperiment, BadDorileoKeysNameFileLineAndKey) {
  std::string error;
  auto s = load_asset_scenario(kHomogeneous, &error);
  ASSERT_TRUE(s) << error;
  const std::string base =
      "[scenario]\nname = \"x\"\n[phantom]\nsize_mm = [40, 40, 60]\n"
      "[[phantom.layers]]\nname = \"a\"\nthickness_mm = 60\nyoung_modulus_kpa = 40\n";
  auto load = [&](const std::string& dorileo) { return parse_scenario(base + dorileo, "x.toml"); };
  ScenarioLoad l = load("[dorileo]\ntissue_stiffness_n_per_mm = 0.49\ntarget_depths_mm = [30]\n");
  ASSERT_TRUE(l.ok()) << l.error;
  EXPECT_NEAR(l.scenario->dorileo->tissue_stiffness, 490.0, 1e-9);
  EXPECT_NEAR(l.scenario->dorileo->target_depths[0], 0.03, 1e-12);

  l = load("[dorileo]\ntissue_stiffness_n_per_mm = 0.49\ntarget_depths_mm = [30]\nstepmm = 3\n");
  EXPECT_NE(l.error.find("x.toml:12: unknown key 'dorileo.stepmm'"), std::string::npos) << l.error;
  l = load("[dorileo]\ntarget_depths_mm = [30]\n");
  EXPECT_NE(l.error.find("x.toml:9: missing required key 'dorileo.tissue_stiffness_n_per_mm'"),
            std::string::npos)
      << l.error;
  l = load("[dorileo]\ntissue_stiffness_n_per_mm = 0.49\ntarget_depths_mm = [30, 70]\n");
  EXPECT_NE(l.error.find("x.toml:11: dorileo.target_depths_mm[1] must be > 0 and < 60, got 70"),
            std::string::npos)
      << l.error;
  l = load("[dorileo]\ntissue_stiffness_n_per_mm = 0.49\ntarget_depths_mm = [30]\nmode = \"4d\"\n");
  EXPECT_NE(l.error.find("x.toml:12: dorileo.mode must be one of \"2d\", \"3d\", got \"4d\""),
            std::string::npos)
      << l.error;

  // a case file without the table is refused with exit code 2
  DorileoCaseReport rep;
  EXPECT_EQ(run_dorileo_case("assets/scenarios/default.toml", 1, 1, 1, rep, &error),
            kExitBadInput);
  EXPECT_NE(error.find("missing required table 'dorileo'"), std::string::npos) << error;
}

}  // namespace
}  // namespace acus::app::experiments
