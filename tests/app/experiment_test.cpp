// The experiment framework (issue 7): statistics, the verdict, the markdown and JSON reports,
// and the truth world an assistant acts on.

#include "app/experiment.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "app/commands.h"
#include "app/experiments/truth_world.h"
#include "sim/core/units.h"

namespace acus::app {
namespace {

TEST(Experiment, MeanAndSampleStandardDeviation) {
  // 2, 4, 4, 4, 5, 5, 7, 9: mean 5, sum of squares 32, sample variance 32/7
  const auto [m, s] = mean_std({2, 4, 4, 4, 5, 5, 7, 9});
  EXPECT_DOUBLE_EQ(m, 5.0);
  EXPECT_NEAR(s, std::sqrt(32.0 / 7.0), 1e-12);
  EXPECT_EQ(mean_std({3.0}).second, 0.0);
  EXPECT_EQ(mean_std({}).first, 0.0);
}

TEST(Experiment, VerdictComparesWithThePaperInTheRowsSense) {
  ExperimentRow r;
  r.ours_mean = 0.40;
  EXPECT_EQ(verdict(r), "");  // no paper value
  r.paper_mean = 0.55;
  EXPECT_EQ(verdict(r), "better");
  r.ours_mean = 0.70;
  EXPECT_EQ(verdict(r), "worse");
  r.lower_is_better = false;
  EXPECT_EQ(verdict(r), "better");
  r.ours_mean = 0.552;
  EXPECT_EQ(verdict(r), "equal");
}

ExperimentResult sample_result() {
  ExperimentResult r;
  r.experiment = "demo";
  r.paper = "Someone 2022 (seed 001)";
  ExperimentRow a;
  a.case_name = "homogeneous";
  a.ours_mean = 0.41;
  a.ours_std = 0.2;
  a.paper_mean = 0.55;
  a.paper_std = 0.47;
  a.runs = 18;
  ExperimentRow b;
  b.case_name = "puncture delay";
  b.unit = "ms";
  b.ours_mean = 42.0;
  b.ours_std = 5.0;
  b.runs = 3;
  b.note = "no paper std";
  b.paper_mean = 45.0;
  r.rows = {a, b};
  r.metrics = {{"planning_time_ms", 12.5}};
  r.notes = {"a note"};
  return r;
}

TEST(Experiment, JsonHasTheIssuesFormWithUnitsInTheKeys) {
  const nlohmann::json j = nlohmann::json::parse(format_json(sample_result()));
  EXPECT_EQ(j["experiment"], "demo");
  ASSERT_EQ(j["rows"].size(), 2u);
  const auto& a = j["rows"][0];
  EXPECT_EQ(a["case"], "homogeneous");
  EXPECT_DOUBLE_EQ(a["ours_mean_mm"].get<double>(), 0.41);
  EXPECT_DOUBLE_EQ(a["ours_std_mm"].get<double>(), 0.2);
  EXPECT_DOUBLE_EQ(a["paper_mean_mm"].get<double>(), 0.55);
  EXPECT_DOUBLE_EQ(a["paper_std_mm"].get<double>(), 0.47);
  EXPECT_EQ(a["runs"], 18);
  EXPECT_EQ(a["verdict"], "better");
  const auto& b = j["rows"][1];
  EXPECT_DOUBLE_EQ(b["ours_mean_ms"].get<double>(), 42.0);
  EXPECT_TRUE(b["paper_std_ms"].is_null());
  EXPECT_FALSE(b.contains("ours_mean_mm"));
  EXPECT_DOUBLE_EQ(j["metrics"]["planning_time_ms"].get<double>(), 12.5);
}

TEST(Experiment, MarkdownTableHasOneLinePerRow) {
  const std::string md = format_markdown(sample_result());
  EXPECT_NE(md.find("| homogeneous | 18 | 0.41 ± 0.20 mm | 0.55 ± 0.47 mm | better |"),
            std::string::npos)
      << md;
  EXPECT_NE(md.find("| puncture delay | 3 | 42.00 ± 5.00 ms | 45.00 ms | better | no paper std |"),
            std::string::npos)
      << md;
}

TEST(Experiment, UnknownNameIsBadInput) {
  ExperimentOptions o;
  o.name = "no-such-experiment";
  EXPECT_EQ(cmd_experiment(o), kExitBadInput);
}

TEST(Experiment, RegistryHasEachMethodOnceWithItsSeed) {
  std::vector<std::string> names;
  for (const ExperimentInfo& e : experiment_registry()) {
    EXPECT_FALSE(e.seed.empty()) << e.name;
    EXPECT_GE(e.default_runs, 1) << e.name;
    EXPECT_TRUE(static_cast<bool>(e.run)) << e.name;
    EXPECT_EQ(std::count(names.begin(), names.end(), e.name), 0) << e.name;
    names.push_back(e.name);
  }
  EXPECT_NE(std::find(names.begin(), names.end(), "inverse-fe-tracking"), names.end());
}

// The plots (app/plot.h, PLplot) are tested in run_export_test.cpp.

TEST(TruthWorld, MeasuresThroughTheDevicesOnly) {
  std::string error;
  auto s = experiments::load_asset_scenario("assets/scenarios/default.toml", &error);
  ASSERT_TRUE(s) << error;
  const ProcedureParams& p = s->procedure;
  const Eigen::Vector3d dir = p.direction.normalized();
  auto base_at = [&](double t) {
    const Eigen::Vector3d tip = p.entry_point - dir * p.standoff + dir * (p.insertion_speed * t);
    return pose_from_z_axis(tip - dir * s->model.needle.length, dir);
  };
  auto world = experiments::TruthWorld::create(*s, 7, base_at(0.0), &error);
  ASSERT_TRUE(world) << error;
  int fresh = 0;
  const int steps = static_cast<int>(std::lround(0.5 / world->time_step()));
  double max_tip_error = 0.0;
  for (int i = 1; i <= steps; ++i) {
    ASSERT_TRUE(world->step(base_at(i * world->time_step()))) << world->problem();
    const guidance::Measurements m = world->measurements();
    if (m.tip_fresh) {
      ++fresh;
      max_tip_error = std::max(max_tip_error, (m.tip->position - world->truth().needle_tip).norm());
    }
    EXPECT_TRUE(m.base_force.has_value());
    EXPECT_GE(m.tip_age, 0.0);
  }
  // 40 Hz over 0.5 s: 20 samples (21 with the one at t = 0 counted before the loop)
  EXPECT_NEAR(fresh, 20, 1);
  // noisy (0.3 mm RMS) but the truth's tip: far below 2 mm, not exactly equal
  EXPECT_LT(max_tip_error, 2.0 * units::kMm);
  EXPECT_GT(max_tip_error, 0.0);

  // model mismatch scales every deformable layer's modulus
  Scenario model = *s;
  experiments::scale_stiffness(model, 1.3);
  for (size_t i = 0; i < model.model.layers.size(); ++i) {
    EXPECT_DOUBLE_EQ(model.model.layers[i].young_modulus, 1.3 * s->model.layers[i].young_modulus);
  }
  EXPECT_NE(experiments::run_seed(1, 0, 1), experiments::run_seed(1, 1, 1));
  EXPECT_EQ(experiments::run_seed(5, 3, 2), experiments::run_seed(5, 3, 2));
}

}  // namespace
}  // namespace acus::app
