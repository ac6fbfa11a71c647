// app/plot.h (PLplot): the PNG written at its size, the series, dashes, points and event
// markers drawn where the data map, the legend off the data, failures reported without exiting,
// several threads at once.

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <thread>
#include <vector>

#include "app/plot.h"

namespace acus::app {
namespace {

namespace fs = std::filesystem;

fs::path temp_dir(const std::string& tag) {
  const fs::path d =
      fs::temp_directory_path() / ("acus_export_" + tag + "_" + std::to_string(::getpid()) + "_" +
                                   ::testing::UnitTest::GetInstance()->current_test_info()->name());
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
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
      const int x = static_cast<int>(std::lround(p.x)) + dx,
                y = static_cast<int>(std::lround(p.y)) + dy;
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
  for (size_t i = 0; i < 3; ++i)
    EXPECT_TRUE(red_near(img, to_pixel(f, pts.x[i], pts.y[i]), 2)) << i;
  // the dashed line: blue and gaps along y = 0
  int blue = 0, columns = 0;
  for (double x = 11; x < 29; x += 0.05) {
    const cv::Point2d p = to_pixel(f, x, 0.0);
    const cv::Vec3b c =
        img.at<cv::Vec3b>(static_cast<int>(std::lround(p.y)), static_cast<int>(std::lround(p.x)));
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
      const cv::Vec3b c =
          img.at<cv::Vec3b>(static_cast<int>(p.y), static_cast<int>(std::lround(p.x)) + dx);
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
        ok[t] += write_plot_png(
            spec, (d / (std::to_string(t) + "_" + std::to_string(k) + ".png")).string(), &error);
      }
    });
  }
  for (auto& th : threads) th.join();
  for (int t = 0; t < kThreads; ++t) {
    EXPECT_EQ(ok[t], kEach) << t;
    for (int k = 0; k < kEach; ++k) {
      const cv::Mat img =
          cv::imread((d / (std::to_string(t) + "_" + std::to_string(k) + ".png")).string());
      ASSERT_FALSE(img.empty());
      EXPECT_EQ(img.cols, 300 + 10 * t);  // each file is its own plot
    }
  }
  fs::remove_all(d);
}

}  // namespace
}  // namespace acus::app
