#pragma once
// The von Mises colour map and its range: viridis (perceptually uniform, ordered in lightness,
// readable by colour-blind viewers), and a "nice" automatic range for the colour bar.

#include <Eigen/Core>
#include <vector>

namespace acus::render {

/// The viridis colour map at t in [0, 1] (clamped; NaN maps to 0), RGB in [0, 1]: piecewise
/// linear between ten samples of the published map at t = k/9.
Eigen::Vector3f viridis(float t);

/// The t in [0, 1] whose viridis colour is nearest to `rgb` (Euclidean in RGB), and that
/// distance in `distance` if given; for tests that read stress back from pixels.
float viridis_inverse(const Eigen::Vector3f& rgb, float* distance = nullptr);

/// The smallest "nice" number (1, 1.5, 2, 2.5, 3, 4, 5, 6 or 8 times a power of ten) that is
/// >= `value` (> 0).
double nice_ceiling(double value);

/// An automatic top of the colour bar [Pa]: the nice ceiling of the 99th percentile of the
/// per-node stresses (so a few singular nodes at a clamp or a tip do not flatten the map),
/// and never below `floor_pa`.
float auto_stress_range(const std::vector<float>& node_von_mises, float floor_pa = 100.0f);

/// Tick values of a colour bar from 0 to `max` [any unit]: 4 to 7 evenly spaced round values
/// when max is nice (see nice_ceiling), else just 0 and max.
std::vector<double> colorbar_ticks(double max);

}  // namespace acus::render
