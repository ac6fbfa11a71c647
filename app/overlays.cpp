#include "app/overlays.h"

#include <algorithm>
#include <cmath>
#include <string>

namespace acus::app {

std::vector<render::Marker> session_markers(const Scenario& sc, const SessionStatus& status,
                                            const sim::Snapshot& s) {
  std::vector<render::Marker> markers;
  auto add = [&](const Eigen::Vector3d& p, const Eigen::Vector3f& color, float radius,
                 const std::string& label) {
    markers.push_back({p.cast<float>(), color, radius, label});
  };
  add(sc.procedure.entry_point, {0.25f, 0.85f, 0.40f}, 0.0012f, "E");
  for (size_t i = 0; i < sc.targets.size(); ++i) {
    const Target& t = sc.targets[i];
    // the first target may have been moved (Session::set_target, e.g. over OpenIGTLink)
    add(i == 0 && status.target_moved ? status.target : t.position, {0.95f, 0.25f, 0.70f},
        0.0015f, t.name.empty() ? "T" : t.name);
  }
  if (sc.targets.empty() && status.target_moved) add(status.target, {0.95f, 0.25f, 0.70f}, 0.0015f, "T");
  for (size_t i = 0; i < status.tip_history.size(); ++i) {
    std::string label = "N";  // appended: "N" + to_string() trips GCC 12's -Wrestrict
    label.append(std::to_string(i + 1));
    add(status.tip_history[i], {0.95f, 0.60f, 0.20f}, 0.0006f, label);
  }
  if (status.assistance.valid && status.assistance.suggested_entry) {
    add(*status.assistance.suggested_entry, kSuggestionColor, 0.0010f, "S");
  }
  add(s.needle_tip, {1.0f, 0.85f, 0.20f}, 0.0008f, "N");
  add(s.needle_base.translation(), {0.35f, 0.60f, 1.0f}, 0.0020f, "B");
  return markers;
}

std::vector<render::Marker> obstacle_markers(const SessionStatus& status) {
  std::vector<render::Marker> markers;
  for (size_t i = 0; i < status.obstacles.size(); ++i) {
    std::string label = "O";
    label.append(std::to_string(i + 1));
    markers.push_back({status.obstacles[i].centre.cast<float>(), kObstacleColor,
                       static_cast<float>(status.obstacles[i].radius), label});
  }
  return markers;
}

std::vector<render::PathOverlay> session_paths(const Scenario& sc, const SessionStatus& status) {
  std::vector<render::PathOverlay> paths;
  const ProcedureParams& p = sc.procedure;
  const Eigen::Vector3d end = status.target_moved ? status.target
                              : sc.targets.empty()
                                  ? Eigen::Vector3d(p.entry_point + p.direction.normalized() *
                                                                        p.insertion_depth)
                                  : sc.targets.front().position;
  render::PathOverlay planned;
  if (status.assistance.valid && status.assistance.planned_path.size() >= 2) {
    for (const auto& q : status.assistance.planned_path) planned.points.push_back(q.cast<float>());
  } else {
    planned.points = {p.entry_point.cast<float>(), end.cast<float>()};
  }
  planned.color = kPlannedColor;
  planned.radius = 0.00025f;
  planned.min_pixels = 2.5f;
  planned.dash = 0.002f;
  paths.push_back(planned);
  if (status.assistance.valid && status.assistance.predicted_path.size() >= 2) {
    render::PathOverlay predicted;
    for (const auto& q : status.assistance.predicted_path) predicted.points.push_back(q.cast<float>());
    predicted.color = kPredictedColor;
    predicted.radius = 0.0002f;
    predicted.min_pixels = 2.0f;
    predicted.dash = 0.001f;
    paths.push_back(predicted);
  }
  if (status.teleop.master_command) {
    const Pose& b = *status.teleop.master_command;
    render::PathOverlay master;
    master.points = {b.translation().cast<float>(),
                     (b.translation() + b.linear().col(2) * sc.model.needle.length).cast<float>()};
    master.color = kMasterColor;
    master.radius = 0.0002f;
    master.min_pixels = 2.0f;
    master.dash = 0.0015f;
    paths.push_back(master);
  }
  if (status.tip_trail.size() >= 2) {
    render::PathOverlay trail;
    for (const auto& q : status.tip_trail) trail.points.push_back(q.cast<float>());
    trail.color = kTrailColor;
    trail.radius = 0.0002f;
    trail.min_pixels = 2.0f;
    paths.push_back(trail);
  }
  return paths;
}

std::vector<render::PathOverlay> suggestion_arrows(const Scenario& scenario,
                                                   const SessionStatus& status,
                                                   const sim::Snapshot& snapshot) {
  std::vector<render::PathOverlay> arrows;
  const guidance::Assistance& a = status.assistance;
  if (!a.valid || a.stale || !a.suggestion.any) return arrows;
  const guidance::Suggestion& sg = a.suggestion;
  const Eigen::Vector3d axis = snapshot.needle_base.linear().col(2);
  const Eigen::Vector3d base = snapshot.needle_base.translation();
  const double above = (scenario.procedure.entry_point - base).dot(axis) - 0.012;
  const Eigen::Vector3d b = base + axis * std::max(0.0, above);  // the arrows' anchor
  auto arrow = [&](std::vector<Eigen::Vector3d> pts) {
    render::PathOverlay o;
    for (const auto& q : pts) o.points.push_back(q.cast<float>());
    o.color = kSuggestionColor;
    o.radius = 0.0004f;
    o.min_pixels = 3.0f;
    o.arrow = true;
    arrows.push_back(std::move(o));
  };
  // the lateral motion (a continuous controller: towards its next base command)
  Eigen::Vector3d lateral = sg.base_translation;
  if (sg.base_pose) lateral = sg.base_pose->translation() - base;
  lateral -= lateral.dot(axis) * axis;
  if (lateral.norm() > 1e-6) {
    const double length = std::min(0.005 + 10.0 * lateral.norm(), 0.025);
    arrow({b, b + lateral.normalized() * length});
  }
  // the insertion, beside the needle (4 mm off its axis) so the shaft does not hide it
  const Eigen::Vector3d side = axis.unitOrthogonal() * 0.004;
  if (std::abs(sg.insertion) > 1e-6) {
    const double length = std::clamp(std::abs(sg.insertion), 0.004, 0.02);
    const Eigen::Vector3d start = b + side - axis * 0.004;
    arrow({start, start + axis * (sg.insertion > 0.0 ? length : -length)});
  }
  // the axial rotation: an arc of 4 mm radius round the needle, 8 mm above the anchor
  if (std::abs(sg.rotation) > 1e-4) {
    const double span = std::clamp(std::abs(sg.rotation), 0.5, 5.0) * (sg.rotation > 0 ? 1 : -1);
    const Eigen::Vector3d c = b - axis * 0.008;
    const Eigen::Vector3d u = side, v = axis.cross(side);
    std::vector<Eigen::Vector3d> pts;
    for (int k = 0; k <= 24; ++k) {
      const double t = span * k / 24.0;
      pts.push_back(c + std::cos(t) * u + std::sin(t) * v);
    }
    arrow(std::move(pts));
  }
  return arrows;
}

}  // namespace acus::app
