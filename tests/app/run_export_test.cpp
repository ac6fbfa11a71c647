// Session data out (issue 8 item 7): the RFC 4180 CSV writer and reader, PLplot's PNG plots
// (written, sized, drawn where the data map, failures reported without exiting, several
// threads), and the command line: `acus run --csv/--plots` against the JSON report,
// `acus replay --csv` against the recording, bad directories.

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
#include <thread>
#include <vector>

#include "app/csv.h"
#include "app/plot.h"
#include "app/recording.h"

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
  const fs::path d = fs::temp_directory_path() /
                     ("acus_export_" + tag + "_" + std::to_string(::getpid()) + "_" +
                      ::testing::UnitTest::GetInstance()->current_test_info()->name());
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

// ---------------------------------------------------------------------------------------------
// CSV

TEST(Csv, QuotesExactlyTheFieldsRfc4180SaysMustBe) {
  // RFC 4180 section 2, rules 5-7: fields with a comma, a double quote or a line break are
  // enclosed in double quotes, and a double quote inside is written twice
  EXPECT_EQ(csv_field("plain"), "plain");
  EXPECT_EQ(csv_field(""), "");
  EXPECT_EQ(csv_field("  spaces kept  "), "  spaces kept  ");
  EXPECT_EQ(csv_field("gelatin, 25 kPa"), "\"gelatin, 25 kPa\"");
  EXPECT_EQ(csv_field("the \"skin\" layer"), "\"the \"\"skin\"\" layer\"");
  EXPECT_EQ(csv_field("two\nlines"), "\"two\nlines\"");
  EXPECT_EQ(csv_field("cr\rhere"), "\"cr\rhere\"");
  EXPECT_EQ(csv_field("\""), "\"\"\"\"");
  EXPECT_EQ(csv_field("µ° UTF-8"), "µ° UTF-8");
}

TEST(Csv, WritesRecordsWithCrlfAndReadsThemBack) {
  const fs::path d = temp_dir("csv");
  const std::string path = (d / "t.csv").string();
  const std::vector<std::vector<std::string>> rows = {
      {"kind", "layer", "note"},
      {"puncture", "gelatin, 25 kPa", "say \"hi\""},
      {"layer_exit", "", "two\r\nlines"},
      {"contact", "a,\"b\",c", "\"\""}};
  CsvWriter w;
  std::string error;
  ASSERT_TRUE(w.open(path, &error)) << error;
  for (const auto& r : rows) w.row(r);
  ASSERT_TRUE(w.close(&error)) << error;
  // the bytes, written out by hand from the RFC's rules
  EXPECT_EQ(slurp(path),
            "kind,layer,note\r\n"
            "puncture,\"gelatin, 25 kPa\",\"say \"\"hi\"\"\"\r\n"
            "layer_exit,,\"two\r\nlines\"\r\n"
            "contact,\"a,\"\"b\"\",c\",\"\"\"\"\"\"\r\n");
  const auto t = read_csv(path, &error);
  ASSERT_TRUE(t) << error;
  EXPECT_EQ(t->header, rows[0]);
  ASSERT_EQ(t->rows.size(), 3u);
  for (size_t i = 0; i < 3; ++i) EXPECT_EQ(t->rows[i], rows[i + 1]) << i;
  EXPECT_EQ(t->column("note"), 2);
  EXPECT_EQ(t->column("missing"), -1);
  fs::remove_all(d);
}

TEST(Csv, NumbersReadBackToTheSameDouble) {
  for (double v : {0.1, -1.0 / 3.0, 6.02214076e23, 1e-300, 0.0, -0.0, 123456789.125}) {
    const std::string s = csv_number(v);
    EXPECT_EQ(std::strtod(s.c_str(), nullptr), v) << s;
  }
  EXPECT_EQ(csv_number(0.5), "0.5");
  EXPECT_EQ(csv_number(std::nan("")), "");
  EXPECT_EQ(csv_number(INFINITY), "");
}

TEST(Csv, MalformedTextIsRejectedWithItsLine) {
  std::string error;
  EXPECT_FALSE(parse_csv("a,b\r\n1,\"open\r\n2,3\r\n", "x.csv", &error));
  EXPECT_EQ(error, "x.csv:2: a quoted field is not closed");
  EXPECT_FALSE(parse_csv("a,b\r\n1,2\r\n3\r\n", "x.csv", &error));
  EXPECT_EQ(error, "x.csv:3: record 2 has 1 fields, the header 2");
  EXPECT_FALSE(parse_csv("a,b\r\n1,x\"y\r\n", "x.csv", &error));
  EXPECT_EQ(error, "x.csv:2: a double quote inside an unquoted field");
  EXPECT_FALSE(parse_csv("a,b\r\n\"1\"x,2\r\n", "x.csv", &error));
  EXPECT_EQ(error, "x.csv:2: text after the closing quote of a field");
  // a quoted line break does not count as a record's end, and LF-only files read too
  const auto t = parse_csv("a,b\n\"1\n2\",3\n4,5\n", "y.csv", &error);
  ASSERT_TRUE(t) << error;
  ASSERT_EQ(t->rows.size(), 2u);
  EXPECT_EQ(t->rows[0][0], "1\n2");
  EXPECT_FALSE(parse_csv("a,b\n\"1\n2\",3\n4\n", "y.csv", &error));
  EXPECT_EQ(error, "y.csv:4: record 2 has 1 fields, the header 2");
}

// ---------------------------------------------------------------------------------------------
// PLplot plots

bool is_red(const cv::Vec3b& c) { return c[2] > 170 && c[1] < 110 && c[0] < 110; }  // BGR

// Pixel of data point (x, y) in a frame.
cv::Point2d to_pixel(const PlotFrame& f, double x, double y) {
  return {f.left + (x - f.x0) / (f.x1 - f.x0) * (f.right - f.left),
          f.bottom - (y - f.y0) / (f.y1 - f.y0) * (f.bottom - f.top)};
}

// Whether a red pixel is within `r` px of p.
bool red_near(const cv::Mat& img, cv::Point2d p, int r) {
  for (int dy = -r; dy <= r; ++dy) {
    for (int dx = -r; dx <= r; ++dx) {
      const int x = static_cast<int>(std::lround(p.x)) + dx, y = static_cast<int>(std::lround(p.y)) + dy;
      if (x >= 0 && y >= 0 && x < img.cols && y < img.rows && is_red(img.at<cv::Vec3b>(y, x))) {
        return true;
      }
    }
  }
  return false;
}

TEST(Plot, DrawsTheSeriesWhereTheAxesSay) {
  const fs::path d = temp_dir("plot");
  const std::string path = (d / "diag.png").string();
  PlotSpec spec;
  spec.title = "test";
  spec.x_label = "x [mm]";
  spec.y_label = "y [N]";
  spec.width = 400;
  spec.height = 300;
  PlotSeries diag;
  diag.label = "diagonal";
  diag.x = {0.0, 1.0};
  diag.y = {0.0, 1.0};
  diag.rgb = {255, 0, 0};
  spec.series = {diag};
  std::string error;
  PlotFrame f;
  ASSERT_TRUE(write_plot_png(spec, path, &error, &f)) << error;
  const cv::Mat img = cv::imread(path);
  ASSERT_FALSE(img.empty());
  ASSERT_EQ(img.cols, 400);
  ASSERT_EQ(img.rows, 300);
  // the plot area lies inside the image with room for the labels, and spans the padded data
  EXPECT_GT(f.left, 20);
  EXPECT_LT(f.right, 400);
  EXPECT_GT(f.top, 10);
  EXPECT_LT(f.bottom, 290);
  EXPECT_LT(f.x0, 0.0);
  EXPECT_GT(f.x1, 1.0);
  // the frame PLplot drew is where the reported plot area is: dark pixels along its left edge
  int dark = 0;
  for (int y = static_cast<int>(f.top) + 2; y < static_cast<int>(f.bottom) - 2; ++y) {
    bool found = false;  // (an antialiased 1 px line may spread over two grey pixels)
    for (int dx = -2; dx <= 2; ++dx) {
      const cv::Vec3b c = img.at<cv::Vec3b>(y, static_cast<int>(std::lround(f.left)) + dx);
      found = found || (c[0] < 170 && c[1] < 170 && c[2] < 170);
    }
    dark += found;
  }
  EXPECT_GT(dark, 0.9 * (f.bottom - f.top - 4));
  // red along the whole diagonal (the legend covers none of it)...
  for (int i = 1; i < 20; ++i) {
    const double t = i / 20.0;
    EXPECT_TRUE(red_near(img, to_pixel(f, t, t), 2)) << t;
  }
  // ...and not in the lower right, far from the line (background or grid only)
  const cv::Point2d off = to_pixel(f, 0.8, 0.2);
  EXPECT_FALSE(red_near(img, off, 6));
  EXPECT_TRUE(f.legend_inside);
  // the legend went to the free top-left corner: its text is dark pixels there
  int legend_ink = 0;
  for (int y = static_cast<int>(f.top) + 3; y < static_cast<int>(f.top) + 30; ++y) {
    for (int x = static_cast<int>(f.left) + 3; x < static_cast<int>(f.left) + 120; ++x) {
      const cv::Vec3b c = img.at<cv::Vec3b>(y, x);
      legend_ink += c[0] < 160 && c[1] < 160 && c[2] < 160;
    }
  }
  EXPECT_GT(legend_ink, 20);

  PlotSpec empty;
  empty.series = {PlotSeries{}};
  EXPECT_FALSE(write_plot_png(empty, path, &error));
  EXPECT_NE(error.find("no finite point"), std::string::npos);
  PlotSeries nan;
  nan.x = {std::nan(""), 1.0};
  nan.y = {1.0, INFINITY};
  empty.series = {nan};
  EXPECT_FALSE(write_plot_png(empty, path, &error));
  fs::remove_all(d);
}

TEST(Plot, DashedPointsAndMarkersAreDrawnWhereTheyMap) {
  const fs::path d = temp_dir("plot");
  const std::string path = (d / "m.png").string();
  PlotSpec spec;
  spec.x_label = "depth [mm]";
  spec.y_label = "force [N]";
  PlotSeries pts;
  pts.style = PlotSeries::Style::Points;
  pts.rgb = {255, 0, 0};
  pts.x = {10, 20, 30};
  pts.y = {1, 3, 2};
  PlotSeries dash;
  dash.style = PlotSeries::Style::Dashed;
  dash.rgb = {0, 0, 255};
  dash.x = {10, 30};
  dash.y = {0, 0};
  spec.series = {pts, dash};
  PlotMarker m;
  m.x = 15;
  m.label = "puncture: skin";
  m.rgb = {0, 160, 0};
  spec.markers = {m};
  std::string error;
  PlotFrame f;
  ASSERT_TRUE(write_plot_png(spec, path, &error, &f)) << error;
  const cv::Mat img = cv::imread(path);
  ASSERT_EQ(img.cols, 900);
  ASSERT_EQ(img.rows, 560);
  for (size_t i = 0; i < 3; ++i) EXPECT_TRUE(red_near(img, to_pixel(f, pts.x[i], pts.y[i]), 2)) << i;
  // the dashed line: blue and gaps along y = 0
  int blue = 0, columns = 0;
  for (double x = 11; x < 29; x += 0.05) {
    const cv::Point2d p = to_pixel(f, x, 0.0);
    const cv::Vec3b c = img.at<cv::Vec3b>(static_cast<int>(std::lround(p.y)), static_cast<int>(std::lround(p.x)));
    blue += c[0] > 170 && c[2] < 110;
    ++columns;
  }
  EXPECT_GT(blue, columns / 4);
  EXPECT_LT(blue, columns * 9 / 10) << "dashes have gaps";
  // the marker: a green vertical line at x = 15 over the plot's height
  int green = 0, rows = 0;
  for (double y = f.y0; y < f.y1; y += (f.y1 - f.y0) / 200) {
    const cv::Point2d p = to_pixel(f, 15.0, y);
    bool g = false;
    for (int dx = -1; dx <= 1; ++dx) {
      const cv::Vec3b c = img.at<cv::Vec3b>(static_cast<int>(p.y), static_cast<int>(std::lround(p.x)) + dx);
      g = g || (c[1] > 120 && c[0] < 100 && c[2] < 100);
    }
    green += g;
    ++rows;
  }
  EXPECT_GT(green, rows / 4);
  fs::remove_all(d);
}

TEST(Plot, FailuresReturnFalseWithAMessageAndTheProcessGoesOn) {
  PlotSpec spec;
  PlotSeries s;
  s.x = {0, 1};
  s.y = {0, 1};
  spec.series = {s};
  std::string error;
  EXPECT_FALSE(write_plot_png(spec, "/nonexistent-acus-dir/x.png", &error));
  EXPECT_NE(error.find("cannot write /nonexistent-acus-dir/x.png"), std::string::npos) << error;
  const fs::path d = temp_dir("plot");
  EXPECT_FALSE(write_plot_png(spec, d.string(), &error));  // a directory
  EXPECT_NE(error.find("cannot write"), std::string::npos) << error;
  // PLplot is still usable after the failures
  const std::string ok = (d / "ok.png").string();
  EXPECT_TRUE(write_plot_png(spec, ok, &error)) << error;
  EXPECT_FALSE(cv::imread(ok).empty());
  fs::remove_all(d);
}

TEST(Plot, SeveralThreadsPlotAtOnce) {
  const fs::path d = temp_dir("plot");
  constexpr int kThreads = 4, kEach = 3;
  std::vector<int> ok(kThreads, 0);
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      for (int k = 0; k < kEach; ++k) {
        PlotSpec spec;
        spec.width = 300 + 10 * t;
        spec.height = 200;
        PlotSeries s;
        s.rgb = {255, 0, 0};
        for (int i = 0; i <= 50; ++i) {
          s.x.push_back(i);
          s.y.push_back(std::sin(0.1 * i * (t + 1)));
        }
        spec.series = {s};
        std::string error;
        ok[t] += write_plot_png(spec, (d / (std::to_string(t) + "_" + std::to_string(k) + ".png")).string(),
                                &error);
      }
    });
  }
  for (auto& th : threads) th.join();
  for (int t = 0; t < kThreads; ++t) {
    EXPECT_EQ(ok[t], kEach) << t;
    for (int k = 0; k < kEach; ++k) {
      const cv::Mat img = cv::imread((d / (std::to_string(t) + "_" + std::to_string(k) + ".png")).string());
      ASSERT_FALSE(img.empty());
      EXPECT_EQ(img.cols, 300 + 10 * t);  // each file is its own plot
    }
  }
  fs::remove_all(d);
}

// ---------------------------------------------------------------------------------------------
// the command line

struct Result {
  int code = -1;
  std::string out, err;
};

class DataOut : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = temp_dir("cli"); }
  void TearDown() override { fs::remove_all(dir_); }

  Result run(const std::string& args) {
    const fs::path out = dir_ / "stdout", err = dir_ / "stderr";
    const std::string cmd = std::string("cd '") + ACUS_SOURCE_DIR + "' && '" + ACUS_BINARY + "' " +
                            args + " >'" + out.string() + "' 2>'" + err.string() + "'";
    const int status = std::system(cmd.c_str());
    Result r;
    r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    r.out = slurp(out);
    r.err = slurp(err);
    return r;
  }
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
  for (const char* name : {"force_depth.png", "force_time.png", "tip_target_time.png", "tip_path.png"}) {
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
    EXPECT_NE(r.err.find(std::string(opt) + " " + file.string() + ": exists and is not a directory"),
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
  const int tz = steps->column("tip_z_mm"), fz = steps->column("fz_n"), em = steps->column("em_x_mm");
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
