// `acus experiment force-events` (seed 002), reduced: one case (constraint distance 5 mm), one
// run, no offline model correction (the online one runs). The full protocol runs with `acus experiment force-events`.

#include <gtest/gtest.h>

#include <cmath>

#include "app/commands.h"
#include "app/experiments/force_events.h"

namespace acus::app {
namespace {

experiments::ForceEventsProtocol smoke() {
  experiments::ForceEventsProtocol p;
  p.cases = {experiments::force_events_default_cases().front()};
  p.runs = 1;
  p.corrections = 0;
  p.seed = 2;
  return p;
}

TEST(ForceEventsExperiment, DetectsEveryLayerWithinTheSeedsBandAndIsDeterministic) {
  ExperimentResult a, b;
  std::string error;
  ASSERT_EQ(experiments::run_force_events_protocol(smoke(), a, &error), kExitOk) << error;
  ASSERT_EQ(a.rows.size(), 4u);  // skin, fat, muscle, liver
  for (const ExperimentRow& r : a.rows) {
    EXPECT_EQ(r.unit, "ms");
    EXPECT_EQ(r.runs, 1) << r.case_name << " not detected";
    // one sample after the truth at the earliest, and within the seed's 30–60 ms band
    EXPECT_GE(r.ours_mean, 0.0) << r.case_name;
    EXPECT_LE(r.ours_mean, 60.0) << r.case_name;
    ASSERT_TRUE(r.paper_mean.has_value());
  }
  auto metric = [](const ExperimentResult& r, const std::string& k) {
    for (const auto& [name, v] : r.metrics) {
      if (name == k) return v;
    }
    return std::nan("");
  };
  EXPECT_EQ(metric(a, "cd5_false_detections_per_run"), 0.0);
  EXPECT_EQ(metric(a, "cd5_missed_layers_per_run"), 0.0);
  EXPECT_EQ(metric(a, "cd5_true_punctures"), 4.0);
  // the mismatched model's force differs from the measured one
  EXPECT_GT(metric(a, "cd5_model_force_rms_initial_n"), 0.05);
  // the model updated online during the insertion (guidance::OnlineModelParams) follows the
  // measured force more closely than the same model without updates (the initial one)
  EXPECT_GT(metric(a, "cd5_online_updates"), 0.0);
  EXPECT_LT(metric(a, "cd5_model_force_rms_online_n"), metric(a, "cd5_model_force_rms_initial_n"));
  EXPECT_TRUE(a.warnings.empty()) << a.warnings.front();

  ASSERT_EQ(experiments::run_force_events_protocol(smoke(), b, &error), kExitOk) << error;
  ASSERT_EQ(b.rows.size(), a.rows.size());
  for (size_t i = 0; i < a.rows.size(); ++i) EXPECT_EQ(a.rows[i].ours_mean, b.rows[i].ours_mean);
  ASSERT_EQ(a.metrics.size(), b.metrics.size());
  for (size_t i = 0; i < a.metrics.size(); ++i) {
    EXPECT_EQ(a.metrics[i].second, b.metrics[i].second) << a.metrics[i].first;
  }
}

TEST(ForceEventsExperiment, AMissingScenarioIsBadInputNamingTheFile) {
  experiments::ForceEventsProtocol p = smoke();
  p.cases[0].scenario = "assets/scenarios/no-such-force-events.toml";
  ExperimentResult r;
  std::string error;
  EXPECT_EQ(experiments::run_force_events_protocol(p, r, &error), kExitBadInput);
  EXPECT_NE(error.find("no-such-force-events.toml"), std::string::npos) << error;
}

}  // namespace
}  // namespace acus::app
