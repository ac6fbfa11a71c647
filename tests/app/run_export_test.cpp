// Session data out on the command line (issue 8 item 7): `acus run --csv/--plots` against the
// JSON report, seed 004's curvature estimates, `acus replay --csv` against the recording, bad
// directories.

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "app/csv.h"
#include "app/recording.h"
#include "tests/app/run_acus.h"

namespace acus::app {
namespace {

namespace fs = std::filesystem;

std::string slurp(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

fs::path temp_dir(const std::string& tag) {
  const fs::path d =
      fs::temp_directory_path() / ("acus_export_" + tag + "_" + std::to_string(::getpid()) + "_" +
                                   ::testing::UnitTest::GetInstance()->current_test_info()->name());
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

// ---------------------------------------------------------------------------------------------
// the command line

using Result = test_support::AcusRun;

class DataOut : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = temp_dir("cli"); }
  void TearDown() override { fs::remove_all(dir_); }

  Result run(const std::string& args) { return test_support::run_acus(args, dir_); }
  std::string q(const fs::path& p) const { return "'" + p.string() + "'"; }
  fs::path write(const std::string& name, const std::string& text) {
    const fs::path p = dir_ / name;
    std::ofstream(p) << text;
    return p;
  }
  fs::path dir_;
};

// Two layers, the needle through both in 0.6 s (60 steps): contact, punctures, a layer exit.
const char* kSmall = R"([scenario]
name = "small, two layers"
[phantom]
size_mm = [20, 20, 20]
[phantom.generator]
element_size_mm = 5
refined_size_mm = 5
depth_size_mm = 2.5
[[phantom.layers]]
name = "skin, \"outer\""
thickness_mm = 5
young_modulus_kpa = 60
puncture_force_n = 0.3
[[phantom.layers]]
name = "gel"
thickness_mm = 15
young_modulus_kpa = 25
puncture_force_n = 0.2
[procedure]
standoff_mm = 1
insertion_speed_mm_s = 20
insertion_depth_mm = 11
)";

double num(const std::string& s) { return std::strtod(s.c_str(), nullptr); }

TEST_F(DataOut, RunCsvHoldsTheReportsNumbers) {
  const fs::path scenario = write("small.toml", kSmall);
  const fs::path csv = dir_ / "csv", report = dir_ / "r.json";
  const Result r = run("run " + q(scenario) + " --csv " + q(csv) + " --report " + q(report));
  ASSERT_EQ(r.code, 0) << r.err;
  const auto j = nlohmann::json::parse(slurp(report));
  std::string error;
  const auto tip = read_csv((csv / "tip_trajectory.csv").string(), &error);
  ASSERT_TRUE(tip) << error;
  EXPECT_EQ(tip->header, (std::vector<std::string>{"t_s", "x_mm", "y_mm", "z_mm"}));
  const auto& jt = j["tip_trajectory"];
  ASSERT_EQ(tip->rows.size(), jt.size());
  ASSERT_GT(jt.size(), 50u);
  for (size_t i = 0; i < jt.size(); ++i) {
    EXPECT_EQ(num(tip->rows[i][0]), jt[i]["t_s"].get<double>()) << i;
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(num(tip->rows[i][1 + k]), 1e3 * jt[i]["tip_m"][k].get<double>(), 1e-12) << i;
    }
  }
  const auto force = read_csv((csv / "base_force.csv").string(), &error);
  ASSERT_TRUE(force) << error;
  EXPECT_EQ(force->header, (std::vector<std::string>{"t_s", "fx_n", "fy_n", "fz_n", "depth_mm"}));
  const auto& jf = j["base_force"];
  ASSERT_EQ(force->rows.size(), jf.size());
  for (size_t i = 0; i < jf.size(); ++i) {
    for (int k = 0; k < 3; ++k) {
      EXPECT_EQ(num(force->rows[i][1 + k]), jf[i]["force_n"][k].get<double>()) << i;
    }
  }
  // the depth column: the tip beyond the entry point along the axis (entry at z = 0, axis -z),
  // as the report's last value says
  EXPECT_NEAR(num(force->rows.back()[4]), j["insertion_depth_mm"].get<double>(), 1e-9);
  EXPECT_NEAR(num(force->rows.back()[4]), -1e3 * jt.back()["tip_m"][2].get<double>(), 1e-6);
  const auto events = read_csv((csv / "events.csv").string(), &error);
  ASSERT_TRUE(events) << error;
  EXPECT_EQ(events->header, (std::vector<std::string>{"t_s", "kind", "layer", "depth_mm",
                                                      "material_depth_mm", "rupture"}));
  const auto& je = j["events"];
  ASSERT_EQ(events->rows.size(), je.size());
  ASSERT_GE(je.size(), 2u);
  bool quoted_layer = false;
  for (size_t i = 0; i < je.size(); ++i) {
    EXPECT_EQ(events->rows[i][1], je[i]["kind"].get<std::string>());
    EXPECT_EQ(events->rows[i][2], je[i].value("layer", std::string()));
    EXPECT_NEAR(num(events->rows[i][3]), 1e3 * je[i]["depth_m"].get<double>(), 1e-12);
    quoted_layer = quoted_layer || events->rows[i][2] == "skin, \"outer\"";
  }
  EXPECT_TRUE(quoted_layer) << "the layer name with a comma and quotes reads back";
  EXPECT_FALSE(fs::exists(csv / "curvature.csv")) << "straight-line has no curvature estimates";
}

TEST_F(DataOut, RunPlotsWritesTheNamedPngsWithContent) {
  const fs::path scenario = write("small.toml", kSmall);
  const fs::path plots = dir_ / "plots" / "nested";  // made with its parents
  const Result r = run("run " + q(scenario) + " --plots " + q(plots));
  ASSERT_EQ(r.code, 0) << r.err;
  for (const char* name :
       {"force_depth.png", "force_time.png", "tip_target_time.png", "tip_path.png"}) {
    const fs::path p = plots / name;
    ASSERT_TRUE(fs::exists(p)) << name;
    const std::string bytes = slurp(p);
    ASSERT_GT(bytes.size(), 8u);
    EXPECT_EQ(bytes.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8)) << name;
    const cv::Mat img = cv::imread(p.string());
    ASSERT_FALSE(img.empty()) << name;
    EXPECT_EQ(img.cols, 900);
    EXPECT_EQ(img.rows, 560);
    // coloured (series) pixels in the middle 80% of the picture, where the plot area is
    int coloured = 0;
    for (int y = img.rows / 10; y < img.rows * 9 / 10; ++y) {
      for (int x = img.cols / 10; x < img.cols * 9 / 10; ++x) {
        const cv::Vec3b c = img.at<cv::Vec3b>(y, x);
        const int spread = std::max({c[0], c[1], c[2]}) - std::min({c[0], c[1], c[2]});
        coloured += spread > 60;
      }
    }
    EXPECT_GT(coloured, 200) << name;
    EXPECT_NE(r.out.find(p.string()), std::string::npos) << name;
  }
  EXPECT_FALSE(fs::exists(plots / "curvature.png"));
}

TEST_F(DataOut, BadOutputDirectoriesExitWithTwoBeforeTheRun) {
  const fs::path scenario = write("small.toml", kSmall);
  const fs::path file = write("a-file", "x");
  for (const char* opt : {"--plots", "--csv"}) {
    Result r = run("run " + q(scenario) + " --seconds 0.05 " + opt + " " + q(file));
    EXPECT_EQ(r.code, 2) << opt;
    EXPECT_NE(
        r.err.find(std::string(opt) + " " + file.string() + ": exists and is not a directory"),
        std::string::npos)
        << r.err;
    EXPECT_EQ(r.out.find("simulated"), std::string::npos) << "no run";
    r = run("run " + q(scenario) + " --seconds 0.05 " + opt + " " + q(file / "sub"));
    EXPECT_EQ(r.code, 2) << opt;
    EXPECT_NE(r.err.find("cannot create the directory"), std::string::npos) << r.err;
    r = run("run " + q(scenario) + " --seconds 0.05 " + opt + " ''");
    EXPECT_EQ(r.code, 2) << opt;
    EXPECT_NE(r.err.find("empty directory name"), std::string::npos) << r.err;
  }
  const Result r = run("run " + q(scenario) + " --plots");
  EXPECT_EQ(r.code, 2);  // CLI11: the option needs a value
}

// seed 004's assistant driving the robot: its radius estimates are exported and plotted; the
// offline radius is eq. (4) of seed 004 at the method's modulus of the upper layer (20 kPa).
TEST_F(DataOut, RunExportsTheMoreiraAssistantsCurvatureEstimates) {
  const fs::path out = dir_ / "out";
  const Result r = run("run assets/scenarios/assisted-moreira.toml --seconds 4 --csv " + q(out) +
                       " --plots " + q(out));
  ASSERT_EQ(r.code, 0) << r.err;
  std::string error;
  const auto c = read_csv((out / "curvature.csv").string(), &error);
  ASSERT_TRUE(c) << error;
  EXPECT_EQ(c->header, (std::vector<std::string>{"t_s", "depth_mm", "r_offline_mm", "r_online_mm",
                                                 "online_used", "r_fused_mm"}));
  ASSERT_GE(c->rows.size(), 2u);  // one estimate per 1.2 s period in the tissue
  const double r_eq4 = 17900.0 * std::pow(20e3, -0.49) + 25.98;  // [mm], E in Pa
  double last_t = -1.0;
  for (const auto& row : c->rows) {
    EXPECT_GT(num(row[0]), last_t);
    last_t = num(row[0]);
    ASSERT_LT(num(row[1]), 22.0) << "still in the upper layer";
    EXPECT_NEAR(num(row[2]), r_eq4, 1e-9);
    EXPECT_TRUE(row[4] == "0" || row[4] == "1");
    EXPECT_GT(num(row[5]), 0.0);
  }
  const cv::Mat img = cv::imread((out / "curvature.png").string());
  ASSERT_FALSE(img.empty());
  EXPECT_EQ(img.cols, 900);
}

// A teleoperated small scenario for a recording.
const char* kTeleop = R"([scenario]
name = "small teleop"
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
[procedure]
standoff_mm = 2
insertion_speed_mm_s = 20
insertion_depth_mm = 8
[teleop]
reaction_delay_ms = 50
)";

TEST_F(DataOut, ReplayCsvHoldsTheRecordingsRecords) {
  const fs::path scenario = write("teleop.toml", kTeleop);
  const fs::path rec = dir_ / "s.acrec", csv = dir_ / "rec csv";  // a space in the name
  ASSERT_EQ(run("run " + q(scenario) + " --seconds 0.3 --record " + q(rec)).code, 0);
  const Result r = run("replay " + q(rec) + " --csv " + q(csv));
  ASSERT_EQ(r.code, 0) << r.err;
  const RecordingLoad load = read_recording(rec.string());
  ASSERT_TRUE(load.ok()) << load.error;
  const Recording& recording = *load.recording;
  std::string error;
  const auto steps = read_csv((csv / "steps.csv").string(), &error);
  ASSERT_TRUE(steps) << error;
  ASSERT_EQ(steps->rows.size(), recording.steps.size());
  ASSERT_GT(recording.steps.size(), 20u);
  const int tz = steps->column("tip_z_mm"), fz = steps->column("fz_n"),
            em = steps->column("em_x_mm");
  ASSERT_GE(tz, 0);
  ASSERT_GE(fz, 0);
  ASSERT_GE(em, 0);
  int with_em = 0;
  for (size_t i = 0; i < recording.steps.size(); ++i) {
    const StepRecord& s = recording.steps[i];
    EXPECT_EQ(num(steps->rows[i][0]), static_cast<double>(s.step));
    EXPECT_NEAR(num(steps->rows[i][tz]), 1e3 * s.tip.z(), 1e-12);
    EXPECT_EQ(num(steps->rows[i][fz]), s.base_force.z());
    EXPECT_EQ(steps->rows[i][em].empty(), !s.has_em);
    if (s.has_em) {
      ++with_em;
      EXPECT_NEAR(num(steps->rows[i][em]), 1e3 * s.em_tip.x(), 1e-12);
    }
  }
  EXPECT_GT(with_em, 0);
  const auto ticks = read_csv((csv / "ticks.csv").string(), &error);
  ASSERT_TRUE(ticks) << error;
  ASSERT_EQ(ticks->rows.size(), recording.ticks.size());
  ASSERT_GT(recording.ticks.size(), 200u);  // 1 kHz
  const int mx = ticks->column("master_x_mm"), safety = ticks->column("safety");
  const int q0 = ticks->column("q0_si");
  ASSERT_GE(mx, 0);
  ASSERT_GE(safety, 0);
  ASSERT_GE(q0, 0);
  EXPECT_EQ(ticks->header.size(), 26u + recording.header.joint_count + 9u);
  for (size_t i = 0; i < recording.ticks.size(); i += 37) {
    const TickRecord& t = recording.ticks[i];
    EXPECT_NEAR(num(ticks->rows[i][mx]), 1e3 * t.master.pose.translation().x(), 1e-12);
    EXPECT_EQ(num(ticks->rows[i][q0]), t.joints[0]);
    EXPECT_FALSE(ticks->rows[i][safety].empty());
  }
  const auto meta = read_csv((csv / "recording.csv").string(), &error);
  ASSERT_TRUE(meta) << error;
  EXPECT_EQ(meta->header, (std::vector<std::string>{"key", "value", "unit"}));
  bool found_steps = false;
  for (const auto& row : meta->rows) {
    if (row[0] == "steps") {
      found_steps = true;
      EXPECT_EQ(num(row[1]), static_cast<double>(recording.end.steps));
    }
    if (row[0] == "robot") {
      EXPECT_EQ(row[1], recording.header.robot);
    }
  }
  EXPECT_TRUE(found_steps);
  EXPECT_TRUE(fs::exists(csv / "events.csv"));
  // a bad directory: exit 2, nothing replayed
  const fs::path file = write("f", "x");
  const Result bad = run("replay " + q(rec) + " --csv " + q(file));
  EXPECT_EQ(bad.code, 2);
  EXPECT_NE(bad.err.find("--csv " + file.string() + ": exists and is not a directory"),
            std::string::npos)
      << bad.err;
  EXPECT_EQ(bad.out.find("replayed"), std::string::npos);
}

}  // namespace
}  // namespace acus::app
