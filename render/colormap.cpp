#include "render/colormap.h"

#include <algorithm>
#include <cmath>
#include <iterator>

namespace acus::render {

namespace {

// viridis (van der Walt and Smith's matplotlib map) sampled at t = k/9, k = 0..9:
// #440154 #482878 #3E4A89 #31688E #26828E #1F9E89 #35B779 #6DCD59 #B4DE2C #FDE725
constexpr float kStops[][3] = {
    {0x44, 0x01, 0x54}, {0x48, 0x28, 0x78}, {0x3E, 0x4A, 0x89}, {0x31, 0x68, 0x8E},
    {0x26, 0x82, 0x8E}, {0x1F, 0x9E, 0x89}, {0x35, 0xB7, 0x79}, {0x6D, 0xCD, 0x59},
    {0xB4, 0xDE, 0x2C}, {0xFD, 0xE7, 0x25},
};
constexpr int kCount = static_cast<int>(std::size(kStops));

Eigen::Vector3f stop(int i) {
  return Eigen::Vector3f(kStops[i][0], kStops[i][1], kStops[i][2]) / 255.0f;
}

}  // namespace

Eigen::Vector3f viridis(float t) {
  if (!(t > 0.0f)) return stop(0);  // also catches NaN
  if (t >= 1.0f) return stop(kCount - 1);
  const float x = t * static_cast<float>(kCount - 1);
  const int i = std::min(static_cast<int>(x), kCount - 2);
  const float w = x - static_cast<float>(i);
  return (1.0f - w) * stop(i) + w * stop(i + 1);
}

float viridis_inverse(const Eigen::Vector3f& rgb, float* distance) {
  // the nearest point on each of the nine segments, by projection
  float best_t = 0.0f;
  float best_d = 1e30f;
  for (int i = 0; i + 1 < kCount; ++i) {
    const Eigen::Vector3f a = stop(i);
    const Eigen::Vector3f ab = stop(i + 1) - a;
    const float w = std::clamp((rgb - a).dot(ab) / ab.squaredNorm(), 0.0f, 1.0f);
    const float d = (a + w * ab - rgb).norm();
    if (d < best_d) {
      best_d = d;
      best_t = (static_cast<float>(i) + w) / static_cast<float>(kCount - 1);
    }
  }
  if (distance) *distance = best_d;
  return best_t;
}

namespace {

// The "nice" mantissas of a colour bar's top and the tick step (in the same decade) for each:
// 4 to 6 ticks in every case.
struct Nice {
  double top, step;
};
constexpr Nice kNice[] = {{1.0, 0.25}, {1.5, 0.5}, {2.0, 0.5}, {2.5, 0.5}, {3.0, 1.0},
                          {4.0, 1.0},  {5.0, 1.0}, {6.0, 2.0}, {8.0, 2.0}, {10.0, 2.5}};

}  // namespace

double nice_ceiling(double value) {
  if (!(value > 0.0)) return 1.0;
  const double decade = std::pow(10.0, std::floor(std::log10(value)));
  for (const Nice& n : kNice) {
    if (n.top * decade >= value * (1.0 - 1e-9)) return n.top * decade;
  }
  return 10.0 * decade;
}

float auto_stress_range(const std::vector<float>& node_von_mises, float floor_pa) {
  if (node_von_mises.empty()) return static_cast<float>(nice_ceiling(floor_pa));
  std::vector<float> v(node_von_mises);
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(0.99 * static_cast<double>(v.size())));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  const double p98 = std::isfinite(v[k]) ? v[k] : 0.0;
  return static_cast<float>(nice_ceiling(std::max<double>(p98, floor_pa)));
}

std::vector<double> colorbar_ticks(double max) {
  if (!(max > 0.0)) return {0.0};
  const double decade = std::pow(10.0, std::floor(std::log10(max) + 1e-9));
  const double m = max / decade;
  for (const Nice& n : kNice) {
    if (std::abs(n.top - m) > 1e-9 * n.top) continue;
    std::vector<double> ticks;
    const double step = n.step * decade;
    for (int i = 0; i * step <= max * (1.0 + 1e-9); ++i) ticks.push_back(i * step);
    return ticks;
  }
  return {0.0, max};
}

}  // namespace acus::render
