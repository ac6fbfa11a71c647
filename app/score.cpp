#include "app/score.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <ostream>

#include "sim/core/units.h"

namespace acus::app {

ScoreKeeper::ScoreKeeper(const sim::Snapshot& initial, const Eigen::Vector3d& target,
                         const Eigen::Vector3d& axis)
    : rest_(initial.nodes), target_(target), axis_(axis.normalized()) {}

void ScoreKeeper::add(const sim::Snapshot& s, std::optional<bool> engaged) {
  SessionScore& sc = score_;
  sc.valid = true;
  ++sc.steps;
  const Eigen::Vector3d miss = s.needle_tip - target_;
  sc.targeting_error = miss.norm();
  sc.lateral_targeting_error = (miss - miss.dot(axis_) * axis_).norm();
  const double f = s.base_force.norm();
  if (f > sc.peak_force) {
    sc.peak_force = f;
    sc.peak_force_time = s.time;
  }
  // lateral displacement: the rest and current positions are floats in the snapshot; the
  // difference is taken in double
  const size_t n = std::min(rest_.size(), s.nodes.size());
  const Eigen::Vector3d a = axis_;
  double worst2 = sc.lateral_displacement * sc.lateral_displacement;
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d u = (s.nodes[i].cast<double>() - rest_[i].cast<double>());
    const Eigen::Vector3d across = u - u.dot(a) * a;
    worst2 = std::max(worst2, across.squaredNorm());
  }
  sc.lateral_displacement = std::sqrt(worst2);
  // time: engaged steps, or steps in which the tip advanced along the axis
  const double depth = s.needle_tip.dot(a);
  const bool active = engaged ? *engaged : (have_depth_ && depth > last_depth_ + 1e-9);
  last_depth_ = depth;
  have_depth_ = true;
  if (active) {
    if (first_time_ < 0.0) first_time_ = s.time;
    sc.time = s.time - first_time_;
  }
}

nlohmann::json score_json(const SessionScore& s) {
  return {{"valid", s.valid},
          {"targeting_error_mm", units::to_mm(s.targeting_error)},
          {"lateral_targeting_error_mm", units::to_mm(s.lateral_targeting_error)},
          {"time_s", s.time},
          {"peak_force_n", s.peak_force},
          {"peak_force_time_s", s.peak_force_time},
          {"lateral_tissue_displacement_mm", units::to_mm(s.lateral_displacement)},
          {"steps", s.steps}};
}

void print_score(const SessionScore& s, std::ostream& out) {
  char line[320];
  std::snprintf(line, sizeof line,
                "score           targeting error %.2f mm (%.2f mm across the axis), time %.2f s\n"
                "                peak force %.3f N at %.2f s, lateral tissue displacement %.2f mm\n",
                units::to_mm(s.targeting_error), units::to_mm(s.lateral_targeting_error), s.time,
                s.peak_force, s.peak_force_time, units::to_mm(s.lateral_displacement));
  out << line;
}

}  // namespace acus::app
