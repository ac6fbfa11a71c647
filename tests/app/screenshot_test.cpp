// Screenshot tests of the whole offscreen UI: `acus screenshot` renders a scenario through
// OSMesa at 1280 x 720, and the PNG is checked for facts: where the tissue, needle and target
// project (the camera is reproduced with the same layout and framing functions the app uses),
// panel text in every column, the colour bar present and ordered, the slice views showing the
// stress, and the cut face hotter under the indenter of bench-tissue.toml than far from it.
// Colours are compared by chromaticity where lighting scales them, and by their distance to the
// viridis map where they are colour-mapped (the cut face and slices are drawn unlit). Every
// check has a negative control so it cannot pass by accepting everything. Finally the picture
// of bench-tissue.toml at 2 s is compared with a stored reference (tests/app/data/README.md
// says how to regenerate it).

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "app/ct_imaging.h"
#include "app/overlays.h"
#include "app/scenario.h"
#include "app/session.h"
#include "app/slice_view.h"
#include "app/ui.h"
#include "render/colormap.h"
#include "render/renderer.h"

namespace {

namespace fs = std::filesystem;
namespace app = acus::app;
namespace render = acus::render;
namespace sim = acus::sim;

constexpr int kWidth = 1280;
constexpr int kHeight = 720;

/// An axis-aligned pixel rectangle [x0, x1) x [y0, y1).
struct Rect {
  int x0, y0, x1, y1;
  int area() const { return (x1 - x0) * (y1 - y0); }
};

Rect rect_of(ImVec2 a, ImVec2 b) {
  return {static_cast<int>(a.x), static_cast<int>(a.y), static_cast<int>(b.x),
          static_cast<int>(b.y)};
}

/// RGB in [0, 1] of an image pixel (the image is BGR, 8 bit).
Eigen::Vector3f rgb_at(const cv::Mat& image, int x, int y) {
  const cv::Vec3b p = image.at<cv::Vec3b>(y, x);
  return Eigen::Vector3f(p[2], p[1], p[0]) / 255.0f;
}

/// Chromaticity: the colour with its brightness divided out.
Eigen::Vector3f chroma(const Eigen::Vector3f& c) { return c / std::max(c.sum(), 1e-6f); }

/// Fraction of the pixels in `r` for which `pred(rgb)` holds.
template <class Pred>
double fraction(const cv::Mat& image, const Rect& r, Pred pred) {
  int hits = 0;
  for (int y = r.y0; y < r.y1; ++y) {
    for (int x = r.x0; x < r.x1; ++x) hits += pred(rgb_at(image, x, y)) ? 1 : 0;
  }
  return static_cast<double>(hits) / r.area();
}

/// A colour of the viridis map (within 8-bit rounding and blending at polygon edges).
bool is_viridis(const Eigen::Vector3f& c) {
  float d = 1.0f;
  render::viridis_inverse(c, &d);
  return d < 0.03f;
}

// ImGui's dark style: window background (0.06, 0.06, 0.06) at 94% opacity; white glyphs.
bool is_window_background(const Eigen::Vector3f& c) { return c.maxCoeff() < 0.13f; }
bool is_text(const Eigen::Vector3f& c) { return c.minCoeff() > 0.70f; }

/// Mean viridis parameter of the colour-mapped pixels in a (2r+1)^2 window around p; -1 when
/// fewer than half of them are colour-mapped.
float mean_stress_t(const cv::Mat& image, const Eigen::Vector2f& p, int r) {
  double sum = 0.0;
  int n = 0, total = 0;
  for (int y = static_cast<int>(p.y()) - r; y <= static_cast<int>(p.y()) + r; ++y) {
    for (int x = static_cast<int>(p.x()) - r; x <= static_cast<int>(p.x()) + r; ++x) {
      ++total;
      float d = 1.0f;
      const float t = render::viridis_inverse(rgb_at(image, x, y), &d);
      if (d < 0.03f) {
        sum += t;
        ++n;
      }
    }
  }
  return 2 * n >= total ? static_cast<float>(sum / n) : -1.0f;
}

/// Runs `acus screenshot` (with `extra` arguments) and reads the PNG; empty on failure.
cv::Mat screenshot(const std::string& scenario, double seconds, const fs::path& out,
                   const std::string& extra = "") {
  const std::string cmd = std::string("'") + ACUS_BINARY + "' screenshot '" + scenario +
                          "' --out '" + out.string() + "' --width " + std::to_string(kWidth) +
                          " --height " + std::to_string(kHeight) + " --seconds " +
                          std::to_string(seconds) + " " + extra + " >/dev/null 2>&1";
  const int status = std::system(cmd.c_str());
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) return {};
  return cv::imread(out.string(), cv::IMREAD_COLOR);
}

/// The camera `acus screenshot` uses for a scenario (framing depends only on the rest box).
render::OrbitCamera screenshot_camera(const app::Scenario& scenario) {
  std::string error;
  auto session = app::Session::create(scenario, &error);
  EXPECT_TRUE(session) << error;
  render::OrbitCamera camera;
  if (session) app::frame_tissue(app::compute_layout(kWidth, kHeight), session->snapshot(), camera);
  return camera;
}

Eigen::Vector2f project(const render::OrbitCamera& camera, const Eigen::Vector3d& p) {
  const auto q = camera.project(p.cast<float>(), kWidth, kHeight);
  EXPECT_TRUE(q);
  return q ? *q : Eigen::Vector2f(-1.0f, -1.0f);
}

class Screenshot : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    const fs::path dir = fs::temp_directory_path();
    const std::string pid = std::to_string(::getpid());
    default_path_ = dir / ("acus_screenshot_default_" + pid + ".png");
    bench_path_ = dir / ("acus_screenshot_bench_" + pid + ".png");
    default_scenario_ = std::string(ACUS_SOURCE_DIR) + "/assets/scenarios/default.toml";
    bench_scenario_ = std::string(ACUS_SOURCE_DIR) + "/assets/scenarios/bench-tissue.toml";
    default_ = screenshot(default_scenario_, 1.0, default_path_);
    bench_ = screenshot(bench_scenario_, 2.0, bench_path_);
  }
  static void TearDownTestSuite() {
    std::error_code ignored;
    fs::remove(default_path_, ignored);
    fs::remove(bench_path_, ignored);
  }

  static inline fs::path default_path_, bench_path_;
  static inline std::string default_scenario_, bench_scenario_;
  static inline cv::Mat default_, bench_;
};

TEST_F(Screenshot, TissueNeedleTargetAndLayersWhereTheyProject) {
  ASSERT_FALSE(default_.empty()) << "acus screenshot failed for " << default_scenario_;
  ASSERT_EQ(default_.cols, kWidth);
  ASSERT_EQ(default_.rows, kHeight);
  const app::ScenarioLoad load = app::load_scenario(default_scenario_);
  ASSERT_TRUE(load.ok()) << load.error;
  const app::Scenario& sc = *load.scenario;
  const render::OrbitCamera camera = screenshot_camera(sc);

  // layer colours (by chromaticity) and the colour-mapped cut face make up the tissue
  sim::SurfaceTopology topology;
  for (const auto& layer : sc.model.layers) topology.layer_names.push_back(layer.name);
  const render::DrawOptions options;
  std::vector<Eigen::Vector3f> layer_chroma;
  for (int l = 0; l < static_cast<int>(topology.layer_names.size()); ++l) {
    layer_chroma.push_back(chroma(render::layer_color(options, topology, l)));
  }
  auto layer_of = [&](const Eigen::Vector3f& c) {
    if (c.maxCoeff() < 0.12f) return -1;
    int best = -1;
    float best_d = 0.035f;
    for (size_t l = 0; l < layer_chroma.size(); ++l) {
      const float d = (chroma(c) - layer_chroma[l]).norm();
      if (d < best_d) {
        best_d = d;
        best = static_cast<int>(l);
      }
    }
    return best;
  };
  auto is_tissue = [&](const Eigen::Vector3f& c) { return layer_of(c) >= 0 || is_viridis(c); };

  const app::UiLayout layout = app::compute_layout(kWidth, kHeight);
  {
    SCOPED_TRACE("tissue at the projected centre of the block");
    const Eigen::Vector2f c = project(camera, Eigen::Vector3d(0.0, 0.0, -0.025));
    const Rect centre{static_cast<int>(c.x()) - 30, static_cast<int>(c.y()) - 30,
                      static_cast<int>(c.x()) + 30, static_cast<int>(c.y()) + 30};
    EXPECT_GT(fraction(default_, centre, is_tissue), 0.85);
    // negative control: the background above the block is not tissue
    const Rect sky{static_cast<int>(layout.view_min.x) + 10, 5, static_cast<int>(layout.view_min.x) + 80, 60};
    EXPECT_LT(fraction(default_, sky, is_tissue), 0.02);
  }
  {
    SCOPED_TRACE("every layer shows on the outer surface");
    const Rect view = rect_of(layout.view_min, layout.view_max);
    std::vector<int> count(layer_chroma.size(), 0);
    for (int y = view.y0; y < view.y1; ++y) {
      for (int x = view.x0; x < view.x1; ++x) {
        const int l = layer_of(rgb_at(default_, x, y));
        if (l >= 0) ++count[static_cast<size_t>(l)];
      }
    }
    for (size_t l = 0; l < count.size(); ++l) {
      EXPECT_GT(count[l], view.area() / 100) << "layer " << l << " is (almost) not visible";
    }
  }
  {
    SCOPED_TRACE("the needle where it projects, above the tissue");
    // at 1 s the tip is 5 mm above the entry; 20 mm above it the shaft is in the air
    auto needle_grey = [](const Eigen::Vector3f& c) {
      return c.minCoeff() > 0.45f && c.maxCoeff() - c.minCoeff() < 0.12f;
    };
    const Eigen::Vector2f on = project(camera, sc.procedure.entry_point + Eigen::Vector3d(0, 0, 0.02));
    const Rect shaft{static_cast<int>(on.x()) - 2, static_cast<int>(on.y()) - 2,
                     static_cast<int>(on.x()) + 3, static_cast<int>(on.y()) + 3};
    EXPECT_GT(fraction(default_, shaft, needle_grey), 0.3);
    const Eigen::Vector2f off =
        project(camera, sc.procedure.entry_point + Eigen::Vector3d(0.012, -0.012, 0.02));
    const Rect air{static_cast<int>(off.x()) - 2, static_cast<int>(off.y()) - 2,
                   static_cast<int>(off.x()) + 3, static_cast<int>(off.y()) + 3};
    EXPECT_LT(fraction(default_, air, needle_grey), 0.05);
  }
  {
    SCOPED_TRACE("the target marker where the target projects");
    ASSERT_FALSE(sc.targets.empty());
    auto magenta = [](const Eigen::Vector3f& c) {
      return c.x() > c.y() + 0.3f && c.z() > c.y() + 0.2f;
    };
    const Eigen::Vector2f t = project(camera, sc.targets.front().position);
    const Rect at{static_cast<int>(t.x()) - 2, static_cast<int>(t.y()) - 2,
                  static_cast<int>(t.x()) + 3, static_cast<int>(t.y()) + 3};
    EXPECT_GT(fraction(default_, at, magenta), 0.5);
    const Eigen::Vector2f below = project(camera, sc.targets.front().position + Eigen::Vector3d(0, 0, -0.008));
    const Rect not_at{static_cast<int>(below.x()) - 2, static_cast<int>(below.y()) - 2,
                      static_cast<int>(below.x()) + 3, static_cast<int>(below.y()) + 3};
    EXPECT_LT(fraction(default_, not_at, magenta), 0.1);
  }
}

TEST_F(Screenshot, PanelsColourBarAndSliceViews) {
  ASSERT_FALSE(default_.empty()) << "acus screenshot failed for " << default_scenario_;
  const app::UiLayout l = app::compute_layout(kWidth, kHeight);
  {
    SCOPED_TRACE("text in both columns and under the slice titles");
    // bands: Procedure, Timing, Scene (left); Controls, Forces (right)
    const int lx0 = static_cast<int>(l.left_min.x) + 4, lx1 = static_cast<int>(l.left_max.x) - 4;
    const int rx0 = static_cast<int>(l.right_min.x) + 4, rx1 = static_cast<int>(l.right_max.x) - 4;
    for (const Rect r : {Rect{lx0, 30, lx1, 200}, Rect{lx0, 260, lx1, 420}, Rect{lx0, 480, lx1, 560},
                         Rect{rx0, 30, rx1, 300}, Rect{rx0, 410, rx1, 470}}) {
      EXPECT_GT(fraction(default_, r, is_text), 0.01) << "no text at " << r.x0 << ", " << r.y0;
      EXPECT_GT(fraction(default_, r, is_window_background), 0.4) << "no panel at " << r.x0
                                                                   << ", " << r.y0;
    }
    const Rect title{static_cast<int>(l.strip_min.x) + 20, static_cast<int>(l.strip_min.y) + 2,
                     static_cast<int>(l.strip_min.x) + 160, static_cast<int>(l.strip_min.y) + 16};
    EXPECT_GT(fraction(default_, title, is_text), 0.05) << "no slice view title";
    // negative control: the sky of the 3D view is neither panel nor text
    const Rect sky{static_cast<int>(l.view_min.x) + 10, 5, static_cast<int>(l.view_min.x) + 80, 60};
    EXPECT_LT(fraction(default_, sky, is_text), 0.01);
    EXPECT_LT(fraction(default_, sky, is_window_background), 0.01);
  }
  {
    SCOPED_TRACE("colour bar: viridis from the top (high) to the bottom (low), monotone");
    ImVec2 a, b;
    app::colorbar_rect(l, &a, &b);
    const int x = static_cast<int>(0.5f * (a.x + b.x));
    float last = 2.0f;
    int mapped = 0, rows = 0;
    for (int y = static_cast<int>(a.y) + 2; y < static_cast<int>(b.y) - 2; ++y, ++rows) {
      float d = 1.0f;
      const float t = render::viridis_inverse(rgb_at(default_, x, y), &d);
      if (d > 0.03f) continue;
      ++mapped;
      EXPECT_LE(t, last + 0.01f) << "the bar is not ordered at y " << y;
      last = t;
    }
    EXPECT_GT(mapped, rows * 9 / 10) << "the bar is not a viridis gradient";
    float d = 1.0f;
    EXPECT_GT(render::viridis_inverse(rgb_at(default_, x, static_cast<int>(a.y) + 2), &d), 0.95f);
    EXPECT_LT(render::viridis_inverse(rgb_at(default_, x, static_cast<int>(b.y) - 3), &d), 0.05f);
    // tick labels beside it
    const Rect labels{static_cast<int>(b.x) + 5, static_cast<int>(a.y) - 8, static_cast<int>(b.x) + 40,
                      static_cast<int>(b.y) + 8};
    EXPECT_GT(fraction(default_, labels, is_text), 0.02);
    // negative control: the same column well left of the bar is no gradient
    EXPECT_LT(fraction(default_, Rect{x - 90, static_cast<int>(a.y), x - 89, static_cast<int>(b.y)},
                       is_viridis),
              0.5);
  }
  {
    SCOPED_TRACE("slice views show the stress on the section");
    const float mid = 0.5f * (l.strip_min.x + l.strip_max.x);
    const float cy = 0.5f * (l.strip_min.y + l.strip_max.y) + 20.0f;
    for (float cx : {0.5f * (l.strip_min.x + mid), 0.5f * (mid + l.strip_max.x)}) {
      const Rect picture{static_cast<int>(cx) - 50, static_cast<int>(cy) - 30,
                         static_cast<int>(cx) + 50, static_cast<int>(cy) + 60};
      EXPECT_GT(fraction(default_, picture, is_viridis), 0.6) << "no section at x " << cx;
    }
    // negative control: the Forces plots are not colour-mapped
    const Rect forces{static_cast<int>(l.right_min.x) + 60, 450, static_cast<int>(l.right_max.x) - 20,
                      500};
    EXPECT_LT(fraction(default_, forces, is_viridis), 0.05);
  }
}

TEST_F(Screenshot, CutFaceIsHotterUnderTheIndenterThanFarFromIt) {
  ASSERT_FALSE(bench_.empty()) << "acus screenshot failed for " << bench_scenario_;
  const app::ScenarioLoad load = app::load_scenario(bench_scenario_);
  ASSERT_TRUE(load.ok()) << load.error;
  const render::OrbitCamera camera = screenshot_camera(*load.scenario);
  // the indenter pushes |x|, |y| < 6 mm of the top down by 3 mm at 2 s; the sagittal cut x = 0
  // passes through it (4 mm beside the axis, off the planned-path overlay)
  const float near = mean_stress_t(bench_, project(camera, Eigen::Vector3d(0.0, 0.004, -0.009)), 3);
  const float far = mean_stress_t(bench_, project(camera, Eigen::Vector3d(0.0, -0.026, -0.036)), 3);
  ASSERT_GE(near, 0.0f) << "no colour-mapped cut face under the indenter";
  ASSERT_GE(far, 0.0f) << "no colour-mapped cut face far from the indenter";
  EXPECT_GT(near, 0.6f);
  EXPECT_LT(far, 0.3f);
  // negative control: the outer surface (layer colour) is not read as stress
  const Eigen::Vector2f side = project(camera, Eigen::Vector3d(-0.016, 0.032, -0.02));
  EXPECT_LT(mean_stress_t(bench_, side, 3), 0.0f);
}

TEST_F(Screenshot, MatchesTheReferenceImage) {
  ASSERT_FALSE(bench_.empty()) << "acus screenshot failed for " << bench_scenario_;
  const std::string ref_path = std::string(ACUS_SOURCE_DIR) + "/tests/app/data/bench-tissue-2s.png";
  const cv::Mat ref = cv::imread(ref_path, cv::IMREAD_COLOR);
  ASSERT_FALSE(ref.empty()) << "no reference image " << ref_path;
  ASSERT_EQ(ref.size(), bench_.size());
  // pixels off by more than 16/255 in any channel: at most 1%
  int off = 0;
  for (int y = 0; y < ref.rows; ++y) {
    for (int x = 0; x < ref.cols; ++x) {
      const cv::Vec3b a = ref.at<cv::Vec3b>(y, x), b = bench_.at<cv::Vec3b>(y, x);
      for (int c = 0; c < 3; ++c) {
        if (std::abs(static_cast<int>(a[c]) - static_cast<int>(b[c])) > 16) {
          ++off;
          break;
        }
      }
    }
  }
  const double share = static_cast<double>(off) / (ref.rows * ref.cols);
  std::printf("%d pixels (%.3f%%) differ from the reference by more than 16/255\n", off,
              100.0 * share);
  EXPECT_LE(share, 0.01) << off << " pixels differ from " << ref_path
                         << " (regenerate it as tests/app/data/README.md says if the change is "
                            "intended)";
}

// The steering-suggestion arrows (issue 5 with issue 7's assistants): the autonomous Dorileo
// scenario at 2.3 s is turning the base about the tip; the session run in this process to the
// same time (deterministic) gives the arrows, whose projected shafts must be drawn in the
// suggestion colour, and the mirror image of the lateral arrow (the other side of the needle)
// must not be.
TEST(ScreenshotArrows, SuggestionArrowsAreDrawnWhereTheyProject) {
  const std::string path = std::string(ACUS_SOURCE_DIR) + "/assets/scenarios/assisted-dorileo.toml";
  const fs::path out = fs::temp_directory_path() / ("acus_arrows_" + std::to_string(::getpid()) + ".png");
  const cv::Mat image = screenshot(path, 2.3, out);
  std::error_code ignored;
  fs::remove(out, ignored);
  ASSERT_FALSE(image.empty()) << "acus screenshot failed for " << path;
  const app::ScenarioLoad load = app::load_scenario(path);
  ASSERT_TRUE(load.ok()) << load.error;
  std::string error;
  auto session = app::Session::create(*load.scenario, &error);
  ASSERT_TRUE(session) << error;
  render::OrbitCamera camera;
  app::frame_tissue(app::compute_layout(kWidth, kHeight), session->snapshot(), camera);
  session->run_until(2.3);
  const auto arrows = app::suggestion_arrows(*load.scenario, session->status(), session->snapshot());
  ASSERT_FALSE(arrows.empty()) << "no suggestion at 2.3 s: " << session->status().assistance.suggestion.text;
  auto green = [](const Eigen::Vector3f& c) {
    const Eigen::Vector3f k = chroma(c), g = chroma(app::kSuggestionColor);
    return (k - g).norm() < 0.05f && c.y() > 0.35f;
  };
  for (const render::PathOverlay& a : arrows) {
    ASSERT_GE(a.points.size(), 2u);
    const Eigen::Vector3f mid = 0.5f * (a.points.front() + a.points[a.points.size() / 2]);
    const Eigen::Vector2f p = project(camera, mid.cast<double>());
    const Rect at{static_cast<int>(p.x()) - 3, static_cast<int>(p.y()) - 3,
                  static_cast<int>(p.x()) + 4, static_cast<int>(p.y()) + 4};
    EXPECT_GT(fraction(image, at, green), 0.1) << "no arrow at " << p.transpose();
  }
  // negative control: the lateral arrow's mirror image about its start
  const render::PathOverlay& lateral = arrows.front();
  const Eigen::Vector3f mirror = 2.0f * lateral.points.front() - lateral.points.back();
  const Eigen::Vector2f q = project(camera, mirror.cast<double>());
  const Rect off{static_cast<int>(q.x()) - 3, static_cast<int>(q.y()) - 3,
                 static_cast<int>(q.x()) + 4, static_cast<int>(q.y()) + 4};
  EXPECT_LT(fraction(image, off, green), 0.02);
}

// CT on the slice views (issue 8 item 5): `acus screenshot tests/app/data/ct-screenshot.toml
// --seconds 1 --ct` (the default scenario inserting at 15 mm/s) scans the scene (the needle
// 10 mm deep), registers it and draws three CT slice views. The test
// rebuilds each view's picture geometry from the layout (ImGui's default style, 13 px font),
// the rest box and the planes the app uses (the session run here to the same time: the EM
// tip is deterministic), and checks grey tissue and black air (soft-tissue window: 40 HU is
// mid-grey), the steel needle bright where it lies on the along-needle slice and not beside
// it, and the target marker at T; then the whole picture against a reference. One test for
// both: the scan and the two runs of the session are the cost.
class ScreenshotCt : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    scenario_ = std::string(ACUS_SOURCE_DIR) + "/tests/app/data/ct-screenshot.toml";
    path_ = fs::temp_directory_path() / ("acus_screenshot_ct_" + std::to_string(::getpid()) + ".png");
    image_ = screenshot(scenario_, 1.0, path_, "--ct");
  }
  static void TearDownTestSuite() {
    std::error_code ignored;
    fs::remove(path_, ignored);
  }
  static inline fs::path path_;
  static inline std::string scenario_;
  static inline cv::Mat image_;
};

TEST_F(ScreenshotCt, SlicesShowCtGreyTheNeedleAndTheTargetAndMatchTheReference) {
  ASSERT_FALSE(image_.empty()) << "acus screenshot --ct failed for " << scenario_;
  const app::ScenarioLoad load = app::load_scenario(scenario_);
  ASSERT_TRUE(load.ok()) << load.error;
  const app::Scenario& sc = *load.scenario;
  std::string error;
  auto session = app::Session::create(sc, &error);
  ASSERT_TRUE(session) << error;
  session->run_until(1.0);
  const sim::Snapshot& s = session->snapshot();
  ASSERT_TRUE(session->status().em_tip);

  const app::UiLayout l = app::compute_layout(kWidth, kHeight);
  ImVec2 cmin[3], cmax[3];
  app::slice_content_rects(l, 3, 13.0f, cmin, cmax);
  const Eigen::Vector3d target = sc.targets.front().position;
  const app::SlicePlane planes[3] = {
      app::axis_plane(1, target), app::axis_plane(0, target),
      app::needle_plane(sc.procedure.entry_point, sc.procedure.direction, session->status().em_tip,
                        s.needle_base.linear().col(0))};
  app::SliceGeometry g[3];
  for (int v = 0; v < 3; ++v) {
    g[v] = app::slice_geometry(cmin[v], cmax[v], 17.0f, s.box_min, s.box_max, planes[v]);
    ASSERT_TRUE(g[v].ok);
  }
  // a (2r+1)^2 window at plane point (x, depth below the rest surface) of view v
  auto window = [&](int v, double x, double depth, int r) {
    const ImVec2 p = g[v].to_px(Eigen::Vector2d(x, g[v].top - depth));
    return Rect{static_cast<int>(p.x) - r, static_cast<int>(p.y) - r, static_cast<int>(p.x) + r + 1,
                static_cast<int>(p.y) + r + 1};
  };
  auto grey_tissue = [](const Eigen::Vector3f& c) {
    return c.maxCoeff() - c.minCoeff() < 0.02f && c.x() > 0.3f && c.x() < 0.7f;
  };
  auto black = [](const Eigen::Vector3f& c) { return c.maxCoeff() < 0.12f; };
  auto white = [](const Eigen::Vector3f& c) { return c.minCoeff() > 0.8f && c.maxCoeff() - c.minCoeff() < 0.05f; };
  for (int v = 0; v < 3; ++v) {
    SCOPED_TRACE("view " + std::to_string(v));
    // tissue 15 mm beside the axis, 30 mm deep: the CT's mid-grey, not the stress colours
    const Rect tissue = window(v, 0.015, 0.030, 6);
    EXPECT_GT(fraction(image_, tissue, grey_tissue), 0.9);
    EXPECT_LT(fraction(image_, tissue, is_viridis), 0.05);
    // air 6 mm above the surface (left of the axis: B's label is on the right): black, a
    // negative control for the grey
    const Rect air = window(v, -0.015, -0.006, 4);
    EXPECT_GT(fraction(image_, air, black), 0.9);
    EXPECT_LT(fraction(image_, air, grey_tissue), 0.05);
  }
  {
    SCOPED_TRACE("the needle bright on the along-needle slice, 5 mm deep and 6 mm above");
    // (between the fiducials N1, the puncture at about 3 mm, and N, the tip at 10 mm)
    for (double depth : {0.005, -0.006}) {
      const Rect on = window(2, 0.0, depth, 2);
      EXPECT_GE(fraction(image_, on, white) * on.area(), 3.0) << "depth " << depth;
      for (double beside : {-0.008, 0.008}) {
        const Rect off = window(2, beside, depth, 3);
        EXPECT_EQ(fraction(image_, off, white), 0.0) << "beside " << beside << ", depth " << depth;
      }
    }
  }
  {
    SCOPED_TRACE("the target marker where T projects (axial and along the needle)");
    auto magenta = [](const Eigen::Vector3f& c) { return c.x() > c.y() + 0.3f && c.z() > c.y() + 0.2f; };
    for (int v : {0, 2}) {
      const Eigen::Vector2d q = planes[v].to_plane(target);
      const ImVec2 p = g[v].to_px(q);
      const Rect at{static_cast<int>(p.x) - 2, static_cast<int>(p.y) - 2, static_cast<int>(p.x) + 3,
                    static_cast<int>(p.y) + 3};
      EXPECT_GT(fraction(image_, at, magenta), 0.5) << "view " << v;
      const ImVec2 b = g[v].to_px(q - Eigen::Vector2d(0.0, 0.008));
      const Rect below{static_cast<int>(b.x) - 2, static_cast<int>(b.y) - 2, static_cast<int>(b.x) + 3,
                       static_cast<int>(b.y) + 3};
      EXPECT_LT(fraction(image_, below, magenta), 0.1) << "view " << v;
    }
  }
  SCOPED_TRACE("the whole picture against the reference");
  const std::string ref_path = std::string(ACUS_SOURCE_DIR) + "/tests/app/data/ct-screenshot-1s.png";
  const cv::Mat ref = cv::imread(ref_path, cv::IMREAD_COLOR);
  ASSERT_FALSE(ref.empty()) << "no reference image " << ref_path;
  ASSERT_EQ(ref.size(), image_.size());
  int off = 0;
  for (int y = 0; y < ref.rows; ++y) {
    for (int x = 0; x < ref.cols; ++x) {
      const cv::Vec3b a = ref.at<cv::Vec3b>(y, x), b = image_.at<cv::Vec3b>(y, x);
      for (int c = 0; c < 3; ++c) {
        if (std::abs(static_cast<int>(a[c]) - static_cast<int>(b[c])) > 16) {
          ++off;
          break;
        }
      }
    }
  }
  const double share = static_cast<double>(off) / (ref.rows * ref.cols);
  std::printf("%d pixels (%.3f%%) differ from the reference by more than 16/255\n", off, 100.0 * share);
  EXPECT_LE(share, 0.01) << off << " pixels differ from " << ref_path
                         << " (regenerate it as tests/app/data/README.md says if the change is intended)";
}

}  // namespace
