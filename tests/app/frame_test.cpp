// The whole UI rendered offscreen for a made-up state in which the needle-tissue interaction
// has filled the snapshot (base force, events, tip layer, a bent needle) and the session has
// histories: the Forces plots show the force series and dashed puncture marks, the Procedure
// panel the events, and a view that frames the whole needle shows the driver at the base.
// Set ACUS_KEEP_SCREENSHOTS=DIR to keep the pictures for a look.

#include "app/frame.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <string>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "app/scenario.h"
#include "app/session.h"
#include "app/ui.h"

namespace acus::app {
namespace {

namespace fs = std::filesystem;
constexpr int kW = 1280, kH = 720;

Eigen::Vector3f rgb_at(const cv::Mat& image, int x, int y) {
  const cv::Vec3b p = image.at<cv::Vec3b>(y, x);
  return Eigen::Vector3f(p[2], p[1], p[0]) / 255.0f;
}

template <class Pred>
int count(const cv::Mat& image, int x0, int y0, int x1, int y1, Pred pred) {
  int n = 0;
  for (int y = std::max(y0, 0); y < std::min(y1, image.rows); ++y) {
    for (int x = std::max(x0, 0); x < std::min(x1, image.cols); ++x) n += pred(rgb_at(image, x, y));
  }
  return n;
}

struct MadeUp {
  std::unique_ptr<Session> session;
  SessionStatus status;
  sim::Snapshot snapshot;
};

// The default scenario 6 s in, with the interaction fields and histories filled by hand: two
// punctures, a force that builds up before each and drops after it, a needle bent 2 mm sideways.
MadeUp made_up() {
  MadeUp m;
  const ScenarioLoad load = load_scenario(std::string(ACUS_SOURCE_DIR) + "/assets/scenarios/default.toml");
  EXPECT_TRUE(load.ok()) << load.error;
  std::string error;
  m.session = Session::create(*load.scenario, &error);
  EXPECT_TRUE(m.session) << error;
  m.status = m.session->status();
  m.snapshot = m.session->snapshot();
  sim::Snapshot& s = m.snapshot;
  SessionStatus& st = m.status;
  const double speed = 0.005, standoff = 0.01, t_end = 6.0;
  for (int i = 0; i <= 600; ++i) {
    const double t = 0.01 * i;
    const double depth = std::max(0.0, speed * t - standoff);
    // stiffness rise to 0.6 N at 1 mm, drop to friction; again to 1.2 N at 20 mm
    double f = 0.0;
    if (speed * t > standoff) {
      f = depth < 1e-3 ? 600.0 * depth : 0.25 + 10.0 * depth;
      if (depth > 0.018 && depth < 0.0205) f += 0.45 * (depth - 0.018) / 0.0025 * 1.0;
    }
    st.forces.push_back({t, depth, f, 0.05 * f});
  }
  s.events = {{2.0, "contact", 0, "gelatin 25 kPa", 0.0},
              {2.2, "puncture", 0, "gelatin 25 kPa", 0.001},
              {5.9, "puncture", 1, "gelatin 90 kPa", 0.0195}};
  s.time = t_end;
  s.step = 600;
  s.tip_layer = 1;
  s.base_force = Eigen::Vector3d(0.04, -0.01, 0.7);
  s.insertion_depth = 0.02;
  st.time = t_end;
  st.step = 600;
  st.insertion_depth = 0.02;
  // the needle from its base 150 mm up, bending 2 mm towards +x over the inserted 20 mm
  s.needle.clear();
  const int n = 21;
  for (int i = 0; i < n; ++i) {
    const double z = 0.13 - 0.15 * i / (n - 1);  // base at +130 mm, tip at -20 mm
    const double inside = std::max(0.0, -z);
    s.needle.push_back(Eigen::Vector3f(static_cast<float>(2.0 * inside * inside / 0.02 / 0.02 * 0.001), 0.0f,
                                       static_cast<float>(z)));
  }
  s.needle_tip = s.needle.back().cast<double>();
  s.needle_base = pose_from_z_axis(Eigen::Vector3d(0, 0, 0.13), Eigen::Vector3d(0, 0, -1));
  st.tip_history = {Eigen::Vector3d(0.00025, 0, -0.01), Eigen::Vector3d(0.002, 0, -0.02)};
  for (int i = 0; i <= 40; ++i) {
    const double z = -0.0005 * i;
    st.tip_trail.emplace_back(2.0 * z * z / 0.0004 * 0.001, 0.0, z);
  }
  return m;
}

fs::path picture(const char* name) {
  if (const char* keep = std::getenv("ACUS_KEEP_SCREENSHOTS")) return fs::path(keep) / name;
  return fs::temp_directory_path() / (std::to_string(::getpid()) + "_" + name);
}

TEST(UiFrame, ForcesPlotsShowTheSeriesAndThePunctureMarks) {
  MadeUp m = made_up();
  ASSERT_TRUE(m.session);
  UiFrame f;
  f.status = &m.status;
  f.snapshot = &m.snapshot;
  f.scenario = &m.session->scenario();
  const fs::path path = picture("ui_interaction.png");
  std::string error;
  ASSERT_EQ(write_ui_png(f, kW, kH, path.string(), &error), 0) << error;
  const cv::Mat image = cv::imread(path.string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(image.empty());
  const UiLayout l = compute_layout(kW, kH);
  // the axial series (250, 210, 80) and the dashed puncture marks (255, 110, 90)
  auto axial = [](const Eigen::Vector3f& c) {
    return c.x() > 0.85f && c.y() > 0.7f && c.y() < 0.9f && c.z() < 0.45f;
  };
  auto mark = [](const Eigen::Vector3f& c) {
    return c.x() > 0.6f && c.x() > c.y() + 0.3f && c.x() > c.z() + 0.3f;
  };
  const int rx0 = static_cast<int>(l.right_min.x), rx1 = static_cast<int>(l.right_max.x);
  const int mid = (static_cast<int>(l.right_max.y) + 360) / 2 + 10;  // between the two plots
  EXPECT_GT(count(image, rx0, 360, rx1, mid, axial), 150) << "no force against time";
  EXPECT_GT(count(image, rx0, mid, rx1, kH, axial), 150) << "no force against depth";
  EXPECT_GT(count(image, rx0, 360, rx1, mid, mark), 40) << "no puncture marks against time";
  EXPECT_GT(count(image, rx0, mid, rx1, kH, mark), 40) << "no puncture marks against depth";
  // negative control: neither colour in the left column
  EXPECT_LT(count(image, 0, 0, static_cast<int>(l.left_max.x), kH, mark), 5);
  if (!std::getenv("ACUS_KEEP_SCREENSHOTS")) fs::remove(path);
}

TEST(UiFrame, AViewOfTheWholeNeedleShowsTheDriverAtItsBase) {
  MadeUp m = made_up();
  ASSERT_TRUE(m.session);
  UiFrame f;
  f.status = &m.status;
  f.snapshot = &m.snapshot;
  f.scenario = &m.session->scenario();
  const UiLayout l = compute_layout(kW, kH);
  render::OrbitCamera camera;
  render::apply_preset(camera, render::CameraPreset::Front, -Eigen::Vector3f::UnitZ());
  fit_camera_to_layout(l, camera);
  camera.frame_box(m.snapshot.box_min, Eigen::Vector3d(0.03, 0.03, 0.14), 1280.0f / 720.0f,
                   (l.view_max.x - l.view_min.x) / kW, (l.view_max.y - l.view_min.y) / kH);
  const fs::path path = picture("ui_driver.png");
  std::string error;
  ASSERT_EQ(write_ui_png(f, kW, kH, path.string(), &error, nullptr, &camera), 0) << error;
  const cv::Mat image = cv::imread(path.string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(image.empty());
  // the orange gripper around the base (lit, so judged by hue: red high, blue low)
  auto orange = [](const Eigen::Vector3f& c) {
    return c.x() > 0.3f && c.x() > 2.0f * c.y() && c.y() > 3.0f * c.z();
  };
  const auto base = camera.project(m.snapshot.needle_base.translation().cast<float>(), kW, kH);
  ASSERT_TRUE(base);
  const int bx = static_cast<int>(base->x()), by = static_cast<int>(base->y());
  EXPECT_GT(count(image, bx - 25, by - 25, bx + 25, by + 25, orange), 50) << "no gripper at B";
  // negative control: none at the tissue's centre
  const auto centre = camera.project(Eigen::Vector3f(0.0f, 0.0f, -0.025f), kW, kH);
  ASSERT_TRUE(centre);
  EXPECT_LT(count(image, static_cast<int>(centre->x()) - 25, static_cast<int>(centre->y()) - 25,
                  static_cast<int>(centre->x()) + 25, static_cast<int>(centre->y()) + 25, orange),
            5);
  if (!std::getenv("ACUS_KEEP_SCREENSHOTS")) fs::remove(path);
}

TEST(UiFrame, EveryCameraPresetShowsTheTissueInTheFreeArea) {
  MadeUp m = made_up();
  ASSERT_TRUE(m.session);
  UiFrame f;
  f.status = &m.status;
  f.snapshot = &m.snapshot;
  f.scenario = &m.session->scenario();
  const UiLayout l = compute_layout(kW, kH);
  const char* names[] = {"front", "side", "top", "needle"};
  const render::CameraPreset presets[] = {render::CameraPreset::Front, render::CameraPreset::Side,
                                          render::CameraPreset::Top, render::CameraPreset::Needle};
  for (int i = 0; i < 4; ++i) {
    SCOPED_TRACE(names[i]);
    render::OrbitCamera camera;
    render::apply_preset(camera, presets[i], -Eigen::Vector3f::UnitZ());
    frame_tissue(l, m.snapshot, camera);
    const fs::path path = picture((std::string("ui_preset_") + names[i] + ".png").c_str());
    std::string error;
    ASSERT_EQ(write_ui_png(f, kW, kH, path.string(), &error, nullptr, &camera), 0) << error;
    const cv::Mat image = cv::imread(path.string(), cv::IMREAD_COLOR);
    ASSERT_FALSE(image.empty());
    // the block's centre (on the cut face, or under the top without a cut) is not background:
    // the background is the blue-grey gradient, the tissue warm or colour-mapped
    auto background = [](const Eigen::Vector3f& c) {
      return c.z() > c.x() + 0.05f && c.maxCoeff() - c.minCoeff() < 0.15f && c.maxCoeff() < 0.45f;
    };
    const auto p = camera.project(Eigen::Vector3f(0.0f, 0.0f, -0.025f), kW, kH);
    ASSERT_TRUE(p);
    EXPECT_GE(p->x(), l.view_min.x);
    EXPECT_LE(p->x(), l.view_max.x);
    const int x = static_cast<int>(p->x()), y = static_cast<int>(p->y());
    EXPECT_LT(count(image, x - 10, y - 10, x + 10, y + 10, background), 20);
    // negative control: the corner of the free area is background
    EXPECT_GT(count(image, static_cast<int>(l.view_min.x) + 5, 5, static_cast<int>(l.view_min.x) + 25, 25,
                    background),
              300);
    if (!std::getenv("ACUS_KEEP_SCREENSHOTS")) fs::remove(path);
  }
}

TEST(UiFrame, TinyAndOddWindowSizesRender) {
  // a minimised window reports tiny sizes; the panels are skipped, nothing asserts
  MadeUp m = made_up();
  ASSERT_TRUE(m.session);
  UiFrame f;
  f.status = &m.status;
  f.snapshot = &m.snapshot;
  f.scenario = &m.session->scenario();
  for (const auto& [w, h] : {std::pair{64, 64}, {100, 700}, {640, 360}, {1920, 400}}) {
    const fs::path path = picture(("ui_size_" + std::to_string(w) + "x" + std::to_string(h) + ".png").c_str());
    std::string error;
    EXPECT_EQ(write_ui_png(f, w, h, path.string(), &error), 0) << w << " x " << h << ": " << error;
    if (!std::getenv("ACUS_KEEP_SCREENSHOTS")) fs::remove(path);
  }
}

}  // namespace
}  // namespace acus::app
