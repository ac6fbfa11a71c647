// acus_frame_profile: the UI frame (3D view, panels, slice views; offscreen, OSMesa) of a
// scenario's mesh without simulating it, for meshes too large for `acus bench --frames`
// (whose session factorises the tissue first: about 10 min and 7 GB at 110k nodes).
//
//   acus_frame_profile SCENARIO [--frames N] [--width W] [--height H] [--static] [--png OUT]
//
// Builds the scenario's model (sim::build_model) and two made-up states of it: the rest mesh
// with the top surface indented under the needle by 2.0 and 2.1 mm (a Gaussian dimple of 8 mm
// radius) and a von Mises field decaying from the entry point, the needle straight above the
// entry point. Frames alternate between the two states, as when the simulation thread
// publishes a new snapshot before every frame (the worst case for caches); --static shows the
// first state only (the GUI with the simulation paused). Prints min / median / mean / max of
// the frame wall time (glFinish included) and the build times. --png writes the first state's
// screenshot.

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "app/frame.h"
#include "app/scenario.h"
#include "app/session.h"
#include "render/section.h"
#include "sim/model.h"
#include "sim/simulation.h"

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// The made-up state: the dimple of depth `indent` [m] and the stress field.
acus::sim::Snapshot make_state(const acus::sim::Model& m,
                               std::shared_ptr<const acus::sim::SurfaceTopology> topology,
                               double indent) {
  acus::sim::Snapshot s;
  s.topology = std::move(topology);
  s.box_min = m.box_min;
  s.box_max = m.box_max;
  const auto n = static_cast<size_t>(m.mesh.nodes.cols());
  s.nodes.resize(n);
  s.node_von_mises.resize(n);
  const double top = m.box_max.z(), depth = m.box_max.z() - m.box_min.z();
  const double radius = 0.008;
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d p = m.mesh.nodes.col(static_cast<Eigen::Index>(i));
    const double r2 = p.x() * p.x() + p.y() * p.y();
    const double fall = std::exp(-r2 / (radius * radius)) * (p.z() - m.box_min.z()) / depth;
    s.nodes[i] = (p - Eigen::Vector3d(0, 0, indent * fall)).cast<float>();
    const double d2 = r2 + (p.z() - top) * (p.z() - top);
    s.node_von_mises[i] = static_cast<float>(20e3 * indent / 0.002 * std::exp(-d2 / (2 * radius * radius)));
  }
  // the needle straight above the entry point, its tip on the dimple
  const double tip_z = top - indent;
  for (int k = 0; k <= 20; ++k) s.needle.emplace_back(0.0f, 0.0f, static_cast<float>(tip_z + 0.15 * (20 - k) / 20.0));
  s.needle_radius = 0.000635f;
  s.needle_base = acus::Pose::Identity();
  s.needle_base.translation() = Eigen::Vector3d(0, 0, tip_z + 0.15);
  s.needle_base.linear() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();
  s.needle_tip = Eigen::Vector3d(0, 0, tip_z);
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || argv[1][0] == '-') {
    std::fprintf(stderr,
                 "usage: acus_frame_profile SCENARIO [--frames N] [--width W] [--height H] "
                 "[--static] [--png OUT]\n");
    return 2;
  }
  const std::string path = argv[1];
  int frames = 20, width = 1280, height = 720;
  bool alternate = true;
  std::string png;
  for (int i = 2; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> const char* {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "acus_frame_profile: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--frames") {
      frames = std::atoi(value());
    } else if (a == "--width") {
      width = std::atoi(value());
    } else if (a == "--height") {
      height = std::atoi(value());
    } else if (a == "--static") {
      alternate = false;
    } else if (a == "--png") {
      png = value();
    } else {
      std::fprintf(stderr, "acus_frame_profile: unknown option %s\n", a.c_str());
      return 2;
    }
  }
  if (frames < 1 || width < 64 || height < 64) {
    std::fprintf(stderr, "acus_frame_profile: --frames >= 1, --width and --height >= 64\n");
    return 2;
  }
  const acus::app::ScenarioLoad load = acus::app::load_scenario(path);
  if (!load.ok()) {
    std::fprintf(stderr, "%s\n", load.error.c_str());
    return 2;
  }
  auto t0 = Clock::now();
  const acus::sim::ModelBuild b = acus::sim::build_model(load.scenario->model);
  if (!b.model) {
    std::fprintf(stderr, "acus_frame_profile: %s\n", b.errors.front().c_str());
    return 1;
  }
  const double model_s = since(t0);
  t0 = Clock::now();
  const auto topology = acus::sim::make_surface_topology(*b.model);
  const double topology_s = since(t0);
  std::vector<acus::sim::Snapshot> snapshots;
  snapshots.push_back(make_state(*b.model, topology, 0.002));
  if (alternate) snapshots.push_back(make_state(*b.model, topology, 0.0021));
  acus::app::SessionStatus status;
  std::vector<acus::app::UiFrame> states;
  for (const auto& s : snapshots) {
    acus::app::UiFrame f;
    f.status = &status;
    f.snapshot = &s;
    f.scenario = &*load.scenario;
    states.push_back(f);
  }
  std::printf("%s: %ld nodes, %zu tets, %zu surface + interface triangles\n", path.c_str(),
              static_cast<long>(b.model->mesh.nodes.cols()), topology->tets.size(),
              topology->triangles.size());
  std::printf("model %.2f s, topology %.2f s\n", model_s, topology_s);
  {
    // the CPU side of one cut (the 3D view's and each slice view's), medians of 5: brute force
    // over every tetrahedron, through the index (after its one-off build), and a cache hit
    acus::render::Plane plane;
    plane.point = Eigen::Vector3f(1e-5f, 0.0f, 0.0f);  // off the grid planes, as the views do
    acus::render::Section section;
    auto median_of_5 = [](auto&& f) {
      std::vector<double> t;
      for (int k = 0; k < 5; ++k) {
        const auto t0 = Clock::now();
        f(k);
        t.push_back(since(t0));
      }
      std::sort(t.begin(), t.end());
      return t[2];
    };
    const double brute = median_of_5([&](int) { acus::render::cut_section(snapshots.front(), plane, section); });
    t0 = Clock::now();
    acus::render::SectionIndex index(snapshots.front());
    const double build = since(t0);
    const double indexed = median_of_5([&](int k) { index.cut(snapshots[static_cast<size_t>(k) % snapshots.size()], plane, section); });
    acus::render::SectionCache cache;
    cache.cut(snapshots.front(), plane);
    const double hit = median_of_5([&](int) { cache.cut(snapshots.front(), plane); });
    std::printf("section x = 0: %zu polygons; brute force %.1f ms, index build %.0f ms, indexed cut "
                "%.1f ms (%zu of %zu tets examined), cache hit %.2f ms\n",
                section.polygons.size(), 1e3 * brute, 1e3 * build, 1e3 * indexed,
                index.last_candidates(), topology->tets.size(), 1e3 * hit);
  }
  std::string error;
  if (!png.empty()) {
    t0 = Clock::now();
    if (acus::app::write_ui_png(states.front(), width, height, png, &error) != 0) {
      std::fprintf(stderr, "acus_frame_profile: %s\n", error.c_str());
      return 1;
    }
    std::printf("screenshot %s in %.2f s\n", png.c_str(), since(t0));
  }
  std::vector<double> s;
  if (acus::app::time_ui_frames(states, width, height, frames, &s, &error) != 0) {
    std::fprintf(stderr, "acus_frame_profile: %s\n", error.c_str());
    return 1;
  }
  const double first = s.front();
  if (s.size() > 1) s.erase(s.begin());
  std::vector<double> sorted = s;
  std::sort(sorted.begin(), sorted.end());
  double mean = 0.0;
  for (double x : s) mean += x / static_cast<double>(s.size());
  std::printf("first frame %.1f ms; then %zu frames (%s), %dx%d: min %.1f  median %.1f  mean %.1f  "
              "max %.1f ms\n",
              1e3 * first, s.size(), alternate ? "alternating states" : "static", width, height,
              1e3 * sorted.front(), 1e3 * sorted[sorted.size() / 2], 1e3 * mean,
              1e3 * sorted.back());
  return 0;
}
