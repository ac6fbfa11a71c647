// Costs of the CD-stage geometric queries (sim/collision.h) on the mesh of
// assets/scenarios/bench-tissue.toml: a uniform 4 mm grid of 64 x 64 x 44 mm (3,468 nodes,
// 16,896 tetrahedra, 2,432 surface triangles). Refits alternate between the rest positions and
// an indented copy, so that every refit sees moved nodes.
// Run: build/tests/bench/acus_collision_bench

#include <benchmark/benchmark.h>

#include <cmath>
#include <random>
#include <vector>

#include "sim/box_phantom.h"
#include "sim/collision.h"
#include "sim/probe.h"
#include "sim/tet_mesh.h"

namespace {

using acus::sim::TetMesh;
using Vec3 = Eigen::Vector3d;

const TetMesh& bench_mesh() {
  static const TetMesh m = [] {
    acus::sim::BoxPhantomParams p;
    p.size = {0.064, 0.064, 0.044};
    p.layer_thickness = {0.044};
    p.element_size = p.refined_size = p.depth_size = 0.004;
    p.refine_radius = 0.0;
    return acus::sim::make_box_phantom(p);
  }();
  return m;
}

// the rest mesh pushed down by a smooth 6 mm dip around the axis (the scenario's indenter)
Eigen::Matrix3Xd indented(const TetMesh& m) {
  Eigen::Matrix3Xd x = m.nodes;
  for (int i = 0; i < x.cols(); ++i) {
    const double r2 = x(0, i) * x(0, i) + x(1, i) * x(1, i);
    x(2, i) -= 0.006 * std::exp(-r2 / (2 * 0.008 * 0.008)) * (1.0 + x(2, i) / 0.044);
  }
  return x;
}

// deterministic query points in the box grown by `margin` [m]
std::vector<Vec3> points(int n, double margin, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const Vec3 lo = Vec3(-0.032, -0.032, -0.044).array() - margin;
  const Vec3 hi = Vec3(0.032, 0.032, 0.0).array() + margin;
  std::vector<Vec3> p(n);
  for (auto& q : p) q = lo + Vec3(u(rng), u(rng), u(rng)).cwiseProduct(hi - lo);
  return p;
}

void BM_SurfaceBuild(benchmark::State& state) {
  const auto surface = acus::sim::boundary_surface(bench_mesh());
  for (auto _ : state)
    benchmark::DoNotOptimize(acus::sim::SurfaceCollider(surface, bench_mesh().nodes));
  state.counters["triangles"] = static_cast<double>(surface.size());
}
BENCHMARK(BM_SurfaceBuild)->Unit(benchmark::kMicrosecond);

void BM_SurfaceRefit(benchmark::State& state) {
  const auto surface = acus::sim::boundary_surface(bench_mesh());
  acus::sim::SurfaceCollider c(surface, bench_mesh().nodes);
  const Eigen::Matrix3Xd x[2] = {bench_mesh().nodes, indented(bench_mesh())};
  int k = 0;
  for (auto _ : state) c.update(x[++k & 1]);
}
BENCHMARK(BM_SurfaceRefit)->Unit(benchmark::kMicrosecond);

// a 30 mm needle segment from above the entry surface, slightly tilted, into the tissue
void BM_SurfaceFirstHit(benchmark::State& state) {
  const auto surface = acus::sim::boundary_surface(bench_mesh());
  const acus::sim::SurfaceCollider c(surface, indented(bench_mesh()));
  const auto p = points(1024, 0.0, 1);
  size_t i = 0;
  int hits = 0;
  for (auto _ : state) {
    const Vec3 a(p[i].x(), p[i].y(), 0.01);
    const Vec3 b = a + Vec3(0.003, -0.002, -0.03);
    hits += c.first_hit(a, b).has_value();
    i = (i + 1) % p.size();
  }
  state.counters["hit_rate"] = benchmark::Counter(hits, benchmark::Counter::kAvgIterations);
}
BENCHMARK(BM_SurfaceFirstHit)->Unit(benchmark::kMicrosecond);

void BM_SurfaceClosest(benchmark::State& state) {
  const auto surface = acus::sim::boundary_surface(bench_mesh());
  const acus::sim::SurfaceCollider c(surface, indented(bench_mesh()));
  const auto p = points(1024, 0.0, 2);
  size_t i = 0;
  for (auto _ : state) {
    // within 2 mm above the entry surface
    const Vec3 q(p[i].x(), p[i].y(), 0.002 * (p[i].z() / -0.044));
    benchmark::DoNotOptimize(c.closest(q, 0.002));
    i = (i + 1) % p.size();
  }
}
BENCHMARK(BM_SurfaceClosest)->Unit(benchmark::kMicrosecond);

void BM_LocatorBuild(benchmark::State& state) {
  for (auto _ : state)
    benchmark::DoNotOptimize(acus::sim::ElementLocator(bench_mesh().tets, bench_mesh().nodes));
  state.counters["elements"] = static_cast<double>(bench_mesh().tets.size());
}
BENCHMARK(BM_LocatorBuild)->Unit(benchmark::kMicrosecond);

void BM_LocatorRefit(benchmark::State& state) {
  acus::sim::ElementLocator loc(bench_mesh().tets, bench_mesh().nodes);
  const Eigen::Matrix3Xd x[2] = {bench_mesh().nodes, indented(bench_mesh())};
  int k = 0;
  for (auto _ : state) loc.update(x[++k & 1]);
}
BENCHMARK(BM_LocatorRefit)->Unit(benchmark::kMicrosecond);

// points in the box grown by 2 mm: most inside, some outside
void BM_Locate(benchmark::State& state) {
  const acus::sim::ElementLocator loc(bench_mesh().tets, indented(bench_mesh()));
  const auto p = points(4096, 0.002, 3);
  size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(loc.locate(p[i]));
    i = (i + 1) % p.size();
  }
}
BENCHMARK(BM_Locate)->Unit(benchmark::kMicrosecond);

// the reference: every element (as sim/probe.cpp's locate_probe does)
void BM_LocateBruteForce(benchmark::State& state) {
  const TetMesh& m = bench_mesh();
  const auto p = points(256, 0.002, 3);
  size_t i = 0;
  for (auto _ : state) {
    double best = -1e300;
    for (const auto& t : m.tets)
      best = std::max(best, acus::sim::tet_barycentric(m.nodes, t, p[i]).minCoeff());
    benchmark::DoNotOptimize(best);
    i = (i + 1) % p.size();
  }
}
BENCHMARK(BM_LocateBruteForce)->Unit(benchmark::kMicrosecond);

void BM_Nearest(benchmark::State& state) {
  const acus::sim::ElementLocator loc(bench_mesh().tets, indented(bench_mesh()));
  const auto p = points(4096, 0.002, 4);
  size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(loc.nearest(p[i], 0.003));
    i = (i + 1) % p.size();
  }
}
BENCHMARK(BM_Nearest)->Unit(benchmark::kMicrosecond);

// the tissue surface itself as a closed obstacle of the same size
acus::sim::ObstacleSet surface_obstacle() {
  std::vector<std::array<int, 3>> t;
  for (const auto& s : acus::sim::boundary_surface(bench_mesh())) t.push_back(s.v);
  acus::sim::ObstacleSet set;
  set.add("block", bench_mesh().nodes, t);
  return set;
}

void BM_ObstacleFirstHit(benchmark::State& state) {
  const auto set = surface_obstacle();
  const auto p = points(1024, 0.0, 5);
  size_t i = 0;
  for (auto _ : state) {
    const Vec3 a(p[i].x(), p[i].y(), 0.01);
    benchmark::DoNotOptimize(set.first_hit(a, a + Vec3(0.003, -0.002, -0.03)));
    i = (i + 1) % p.size();
  }
}
BENCHMARK(BM_ObstacleFirstHit)->Unit(benchmark::kMicrosecond);

void BM_ObstacleInside(benchmark::State& state) {
  const auto set = surface_obstacle();
  const auto p = points(1024, 0.002, 6);
  size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(set.inside(p[i]));
    i = (i + 1) % p.size();
  }
}
BENCHMARK(BM_ObstacleInside)->Unit(benchmark::kMicrosecond);

void BM_ObstacleClosest(benchmark::State& state) {
  const auto set = surface_obstacle();
  const auto p = points(1024, 0.002, 7);
  size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(set.closest(p[i], 0.003));
    i = (i + 1) % p.size();
  }
}
BENCHMARK(BM_ObstacleClosest)->Unit(benchmark::kMicrosecond);

}  // namespace
