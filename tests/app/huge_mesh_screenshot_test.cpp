// A screenshot of a large mesh (issue 5, "a huge mesh is drawn without stalling the UI"):
// tests/bench/scenarios/frame-100k.toml (111,843 nodes, 630,000 tetrahedra, 31,800 surface and
// interface triangles) in a made-up state, without the FE solve its session would need first
// (minutes): the top indented under the needle and a von Mises field decaying from the entry
// point in closed form. Rendered offscreen through app::write_ui_png with a surface budget below
// its triangle count (decimated) and without one: the cut face is hotter near the needle tip
// than far from it, the decimated picture matches the full one but for a few pixels, and only
// the decimated one says so in the Scene panel.

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "app/frame.h"
#include "app/scenario.h"
#include "app/ui.h"
#include "render/colormap.h"
#include "render/renderer.h"
#include "sim/simulation.h"

namespace {

namespace fs = std::filesystem;
namespace app = acus::app;
namespace render = acus::render;
namespace sim = acus::sim;

constexpr int kWidth = 1280;
constexpr int kHeight = 720;
constexpr double kIndent = 0.002;   // depth of the dimple under the needle [m]
constexpr double kRadius = 0.008;   // its radius, and the stress field's [m]
constexpr double kPeak = 20e3;      // von Mises stress at the entry point [Pa]

struct Rect {
  int x0, y0, x1, y1;
};

Eigen::Vector3f rgb_at(const cv::Mat& image, int x, int y) {
  const cv::Vec3b p = image.at<cv::Vec3b>(y, x);
  return Eigen::Vector3f(p[2], p[1], p[0]) / 255.0f;
}

// Mean viridis parameter of the colour-mapped pixels around p (-1: fewer than half are).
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

TEST(HugeMeshScreenshot, DecimatedViewShowsTheStressLikeTheFullOneAndSaysSo) {
  const std::string path = std::string(ACUS_SOURCE_DIR) + "/tests/bench/scenarios/frame-100k.toml";
  const app::ScenarioLoad load = app::load_scenario(path);
  ASSERT_TRUE(load.ok()) << load.error;
  const sim::ModelBuild b = sim::build_model(load.scenario->model);
  ASSERT_TRUE(b.model.has_value());
  const sim::Model& m = *b.model;
  ASSERT_GT(m.mesh.nodes.cols(), 100000);
  sim::Snapshot s;
  s.topology = sim::make_surface_topology(m);
  s.box_min = m.box_min;
  s.box_max = m.box_max;
  const double top = m.box_max.z(), depth = m.box_max.z() - m.box_min.z();
  for (Eigen::Index i = 0; i < m.mesh.nodes.cols(); ++i) {
    const Eigen::Vector3d p = m.mesh.nodes.col(i);
    const double r2 = p.x() * p.x() + p.y() * p.y();
    const double fall = std::exp(-r2 / (kRadius * kRadius)) * (p.z() - m.box_min.z()) / depth;
    s.nodes.push_back((p - Eigen::Vector3d(0, 0, kIndent * fall)).cast<float>());
    const double d2 = r2 + (p.z() - top) * (p.z() - top);
    s.node_von_mises.push_back(static_cast<float>(kPeak * std::exp(-d2 / (2 * kRadius * kRadius))));
  }
  const double tip_z = top - kIndent;
  for (int k = 0; k <= 20; ++k) {
    s.needle.emplace_back(0.0f, 0.0f, static_cast<float>(tip_z + 0.15 * (20 - k) / 20.0));
  }
  s.needle_radius = 0.000635f;
  s.needle_base.translation() = Eigen::Vector3d(0, 0, tip_z + 0.15);
  s.needle_base.linear() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();
  s.needle_tip = Eigen::Vector3d(0, 0, tip_z);
  app::SessionStatus status;
  app::UiFrame f;
  f.status = &status;
  f.snapshot = &s;
  f.scenario = &*load.scenario;

  const fs::path dir = fs::temp_directory_path();
  const std::string pid = std::to_string(::getpid());
  const fs::path decimated_path = dir / ("acus_huge_decimated_" + pid + ".png");
  const fs::path full_path = dir / ("acus_huge_full_" + pid + ".png");
  render::DrawOptions options;
  options.max_surface_triangles = 10000;  // below the mesh's 31,800: decimated
  std::string error;
  ASSERT_EQ(app::write_ui_png(f, kWidth, kHeight, decimated_path.string(), &error, &options), 0)
      << error;
  options.max_surface_triangles = 0;  // no budget: every triangle
  ASSERT_EQ(app::write_ui_png(f, kWidth, kHeight, full_path.string(), &error, &options), 0)
      << error;
  const cv::Mat decimated = cv::imread(decimated_path.string(), cv::IMREAD_COLOR);
  const cv::Mat full = cv::imread(full_path.string(), cv::IMREAD_COLOR);
  std::error_code ignored;
  fs::remove(decimated_path, ignored);
  fs::remove(full_path, ignored);
  ASSERT_FALSE(decimated.empty());
  ASSERT_FALSE(full.empty());

  // the camera write_ui_png frames, and the cut plane it chooses
  render::OrbitCamera camera;
  const app::UiLayout layout = app::compute_layout(kWidth, kHeight);
  app::frame_tissue(layout, s, camera);
  const auto plane = render::cut_plane(s, camera, render::CutPlane::Auto);
  ASSERT_TRUE(plane);
  const Eigen::Vector3f across = plane->normal.cross(Eigen::Vector3f::UnitZ()).normalized();
  auto at = [&](double lateral, double below_top) {
    const Eigen::Vector3f p = across * static_cast<float>(lateral) +
                              Eigen::Vector3f(0, 0, static_cast<float>(top - below_top));
    const auto q = camera.project(p, kWidth, kHeight);
    EXPECT_TRUE(q);
    return q ? *q : Eigen::Vector2f(-100, -100);
  };
  // 4 mm beside the axis (off the planned path) at 5 mm depth: the field is 20 kPa * e^(-0.64)
  // = 10.5 kPa there; at 24 mm beside it and 42 mm deep it is below 1 Pa
  for (const cv::Mat* image : {&decimated, &full}) {
    for (double side : {-0.004, 0.004}) {
      const float near = mean_stress_t(*image, at(side, 0.005), 2);
      const float far = mean_stress_t(*image, at(6 * side, 0.042), 3);
      ASSERT_GE(near, 0.0f) << "no colour-mapped cut face near the tip";
      ASSERT_GE(far, 0.0f) << "no colour-mapped cut face far from the tip";
      EXPECT_GT(near, 0.5f);
      EXPECT_LT(far, 0.1f);
    }
  }
  // the decimated 3D view differs from the full one in few pixels (by more than 16/255)
  const Rect view{static_cast<int>(layout.view_min.x), static_cast<int>(layout.view_min.y),
                  static_cast<int>(layout.view_max.x), static_cast<int>(layout.view_max.y)};
  int off = 0, total = 0;
  for (int y = view.y0; y < view.y1; ++y) {
    for (int x = view.x0; x < view.x1; ++x) {
      ++total;
      off += (rgb_at(decimated, x, y) - rgb_at(full, x, y)).cwiseAbs().maxCoeff() > 16.0f / 255.0f;
    }
  }
  EXPECT_LT(off, total / 50) << off << " of " << total << " pixels differ";
  // the Scene panel's amber note (1, 0.8, 0.3) only in the decimated picture
  auto amber = [&](const cv::Mat& image) {
    int n = 0;
    for (int y = 0; y < kHeight; ++y) {
      for (int x = 0; x < static_cast<int>(layout.view_min.x); ++x) {
        const Eigen::Vector3f c = rgb_at(image, x, y);
        n += c.x() > 0.85f && c.y() > 0.65f && c.y() < 0.88f && c.z() < 0.42f;
      }
    }
    return n;
  };
  EXPECT_GT(amber(decimated), 30);
  EXPECT_LT(amber(full), 5);
}

}  // namespace
