#include "guidance/straight_line.h"

#include <cmath>
#include <string>

namespace acus::guidance {

std::optional<Eigen::Vector3d> intersect_target_plane(const Eigen::Vector3d& p,
                                                      const Eigen::Vector3d& d,
                                                      const Eigen::Vector3d& target,
                                                      const Eigen::Vector3d& axis) {
  const double denom = d.dot(axis);
  if (std::abs(denom) < 1e-9) return std::nullopt;
  const double s = (target - p).dot(axis) / denom;
  return p + s * d;
}

Assistance StraightLineAssistant::update(const Measurements& m) {
  Assistance a;
  if (!m.tip) return a;
  a.valid = true;
  if (m.tip_age > stale_after_) {
    // the line is still drawn from the last tip, but flagged: nothing steers on it
    a.stale = true;
    a.warnings.push_back("tip measurement is " + std::to_string(static_cast<int>(m.tip_age * 1e3)) +
                         " ms old: the prediction is stale");
  }
  const Eigen::Vector3d axis = m.insertion_direction.normalized();
  const Eigen::Vector3d tip = m.tip->position;
  const Eigen::Vector3d dir = m.tip->direction.normalized();
  a.tip_target_distance = (m.target - tip).norm();
  a.remaining_depth = (m.target - tip).dot(axis);
  const auto hit = intersect_target_plane(tip, dir, m.target, axis);
  if (!hit) {
    a.warnings.push_back("needle axis is parallel to the target plane");
    return a;
  }
  a.predicted_miss = (*hit - m.target).norm();
  // predicted path from the tip to the target plane (only ahead of the tip)
  const double length = (*hit - tip).dot(dir);
  a.predicted_path.push_back(tip);
  if (length > 0.0) {
    const int n = std::max(1, static_cast<int>(std::ceil(length / path_step_)));
    for (int i = 1; i <= n; ++i) a.predicted_path.push_back(tip + dir * (length * i / n));
  } else {
    a.warnings.push_back("the tip is past the target depth");
  }
  return a;
}

}  // namespace acus::guidance
