#include "app/overlays.h"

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
  for (const auto& t : sc.targets) {
    add(t.position, {0.95f, 0.25f, 0.70f}, 0.0015f, t.name.empty() ? "T" : t.name);
  }
  for (size_t i = 0; i < status.tip_history.size(); ++i) {
    std::string label = "N";  // appended: "N" + to_string() trips GCC 12's -Wrestrict
    label.append(std::to_string(i + 1));
    add(status.tip_history[i], {0.95f, 0.60f, 0.20f}, 0.0006f, label);
  }
  add(s.needle_tip, {1.0f, 0.85f, 0.20f}, 0.0008f, "N");
  add(s.needle_base.translation(), {0.35f, 0.60f, 1.0f}, 0.0020f, "B");
  return markers;
}

std::vector<render::PathOverlay> session_paths(const Scenario& sc, const SessionStatus& status) {
  std::vector<render::PathOverlay> paths;
  const ProcedureParams& p = sc.procedure;
  const Eigen::Vector3d end = sc.targets.empty()
                                  ? Eigen::Vector3d(p.entry_point + p.direction.normalized() *
                                                                        p.insertion_depth)
                                  : sc.targets.front().position;
  render::PathOverlay planned;
  planned.points = {p.entry_point.cast<float>(), end.cast<float>()};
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

}  // namespace acus::app
