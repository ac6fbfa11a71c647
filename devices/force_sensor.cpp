#include "devices/force_sensor.h"

#include <algorithm>
#include <cassert>
#include <cmath>

namespace acus::devices {

ForceSensor::ForceSensor(const ForceSensorParams& params)
    : params_(params),
      rng_(params.seed),
      force_bias_(params.initial_force_bias),
      torque_bias_(params.initial_torque_bias) {
  assert(params.rate > 0.0 && params.drift_time > 0.0);
}

std::optional<FtSample> ForceSensor::sample(const sim::Snapshot& world, double now) {
  // instant k is at k / rate; the epsilon keeps sums of 1e-3 on their instants
  const int64_t k = static_cast<int64_t>(std::floor(now * params_.rate + 1e-6));
  if (k < next_index_ || !std::isfinite(now)) return std::nullopt;

  // drift: exact Gauss–Markov transition over the n instants since the bias was last advanced
  const int64_t n = k - bias_index_;
  bias_index_ = k;
  if (n > 0) {
    const double a = std::exp(-static_cast<double>(n) / (params_.rate * params_.drift_time));
    const double s = std::sqrt(std::max(0.0, 1.0 - a * a));
    for (int i = 0; i < 3; ++i)
      force_bias_[i] = a * force_bias_[i] + params_.force_drift * s * gauss_(rng_);
    for (int i = 0; i < 3; ++i)
      torque_bias_[i] = a * torque_bias_[i] + params_.torque_drift * s * gauss_(rng_);
  }
  next_index_ = k + 1;

  FtSample out;
  out.time = static_cast<double>(k) / params_.rate;
  out.world_time = world.time;
  out.frame = world.needle_base;
  const Eigen::Matrix3d rt = world.needle_base.linear().transpose();
  Eigen::Vector3d f = rt * world.base_force + force_bias_;
  Eigen::Vector3d t = rt * world.base_torque + torque_bias_;
  for (int i = 0; i < 3; ++i) f[i] += params_.force_noise * gauss_(rng_);
  for (int i = 0; i < 3; ++i) t[i] += params_.torque_noise * gauss_(rng_);
  // saturation per axis (a non-finite truth reads as the range end it is nearest: NaN as +range)
  for (int i = 0; i < 3; ++i) {
    const double fc = std::isnan(f[i])
                          ? params_.force_range
                          : std::clamp(f[i], -params_.force_range, params_.force_range);
    const double tc = std::isnan(t[i])
                          ? params_.torque_range
                          : std::clamp(t[i], -params_.torque_range, params_.torque_range);
    out.saturated = out.saturated || fc != f[i] || tc != t[i];
    f[i] = fc;
    t[i] = tc;
  }
  out.force = f;
  out.torque = t;
  ++samples_;
  saturated_ += out.saturated;
  return out;
}

}  // namespace acus::devices
