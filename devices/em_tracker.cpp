#include "devices/em_tracker.h"

#include <Eigen/Geometry>
#include <cmath>

namespace acus::devices {

namespace {

// seeds of the dropout and reference streams, derived from the one configured seed (splitmix64
// constants: different seeds give unrelated streams)
uint64_t derived_seed(uint64_t seed, uint64_t stream) {
  uint64_t z = seed + stream * 0x9E3779B97F4A7C15ULL;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

}  // namespace

const char* to_string(ToolStatus s) {
  switch (s) {
    case ToolStatus::kOk: return "OK";
    case ToolStatus::kMissing: return "MISSING";
    case ToolStatus::kOutOfVolume: return "OUT_OF_VOLUME";
  }
  return "?";
}

std::vector<Pose> default_em_references() {
  std::vector<Pose> refs;
  for (const auto& xy : {Eigen::Vector2d(-0.05, -0.05), Eigen::Vector2d(0.05, -0.05),
                         Eigen::Vector2d(-0.05, 0.05)}) {
    Pose p = Pose::Identity();
    p.translation() = Eigen::Vector3d(xy.x(), xy.y(), 0.0);
    refs.push_back(p);
  }
  return refs;
}

EmTracker::EmTracker(const EmTrackerParams& params)
    : params_(params),
      rng_(params.seed),
      dropout_rng_(derived_seed(params.seed, 1)),
      ref_rng_(derived_seed(params.seed, 2)) {}

ToolStatus EmTracker::status_of(const Eigen::Vector3d& truth) {
  // the dropout draw is made for every tool and sample, so one tool's status does not shift
  // the others' draws
  const bool dropped = uniform_(dropout_rng_) < params_.dropout_probability;
  const bool inside = (truth.array() >= params_.volume_min.array()).all() &&
                      (truth.array() <= params_.volume_max.array()).all();
  if (!inside) return ToolStatus::kOutOfVolume;
  return dropped ? ToolStatus::kMissing : ToolStatus::kOk;
}

std::optional<EmFrame> EmTracker::sample_frame(const sim::Snapshot& world) {
  // a small epsilon keeps sampling on the intended instants despite floating-point time sums
  if (world.time + 1e-9 < next_time_ || world.needle.size() < 2) return std::nullopt;
  const double period = 1.0 / params_.rate;
  // the next instant on the tracker's own clock (skipped instants are lost, as in hardware)
  next_time_ = (std::floor(world.time / period + 1e-9) + 1.0) * period;

  EmFrame f;
  f.time = world.time;

  // tip: the noise is drawn whatever the status, so the tip's noise sequence depends only on
  // the seed and the number of samples
  EmSample& s = f.tip;
  s.time = world.time;
  const Eigen::Vector3d tip = world.needle.back().cast<double>();
  const Eigen::Vector3d before = world.needle[world.needle.size() - 2].cast<double>();
  Eigen::Vector3d axis = tip - before;
  axis = axis.norm() > 0.0 ? axis.normalized() : Eigen::Vector3d::UnitZ();
  s.position = tip + params_.position_noise *
                         Eigen::Vector3d(gauss_(rng_), gauss_(rng_), gauss_(rng_));
  // tilt the axis by a small random rotation about a random axis orthogonal to it
  if (params_.direction_noise > 0.0) {
    Eigen::Vector3d w(gauss_(rng_), gauss_(rng_), gauss_(rng_));
    w -= w.dot(axis) * axis;
    if (w.norm() > 1e-12) {
      const double angle = params_.direction_noise * gauss_(rng_);
      axis = Eigen::AngleAxisd(angle, w.normalized()) * axis;
    }
  }
  s.direction = axis.normalized();
  f.tip_status = status_of(tip);

  // references: fixed in the world; position noise per coordinate, orientation noise as a
  // small rotation whose rotation vector has independent Gaussian components
  f.references.resize(params_.references.size());
  for (size_t i = 0; i < params_.references.size(); ++i) {
    const Pose& truth = params_.references[i];
    EmReferenceSample& r = f.references[i];
    const Eigen::Vector3d dp(ref_gauss_(ref_rng_), ref_gauss_(ref_rng_), ref_gauss_(ref_rng_));
    const Eigen::Vector3d dr(ref_gauss_(ref_rng_), ref_gauss_(ref_rng_), ref_gauss_(ref_rng_));
    r.status = status_of(truth.translation());
    r.pose = truth;
    r.pose.translation() += params_.reference_position_noise * dp;
    const Eigen::Vector3d rv = params_.reference_orientation_noise * dr;
    if (rv.norm() > 0.0) {
      r.pose.linear() = Eigen::AngleAxisd(rv.norm(), rv.normalized()).toRotationMatrix() *
                        truth.linear();
    }
  }
  return f;
}

std::optional<EmSample> EmTracker::sample(const sim::Snapshot& world) {
  std::optional<EmFrame> f = sample_frame(world);
  if (!f || f->tip_status != ToolStatus::kOk) return std::nullopt;
  return f->tip;
}

}  // namespace acus::devices
