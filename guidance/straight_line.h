#pragma once
// The unsteered baseline: predicts that the tip continues straight along its measured axis.
// It is what every steering method is compared against (seed 001's "unsteered deflection").

#include "guidance/assistant.h"

namespace acus::guidance {

/// Straight-line tip prediction from the tracked tip pose.
class StraightLineAssistant final : public Assistant {
 public:
  /// `path_step` is the spacing of predicted path points [m]; a tip measurement older than
  /// `stale_after` [s] marks the prediction stale (a tracker dropout, an external tracker
  /// that stopped sending).
  explicit StraightLineAssistant(double path_step = 0.002, double stale_after = 0.25)
      : path_step_(path_step), stale_after_(stale_after) {}
  const char* name() const override { return "straight-line"; }
  Assistance update(const Measurements& m) override;

 private:
  double path_step_;
  double stale_after_;
};

/// Point where the line (p, d) crosses the plane through `target` normal to `axis`; nullopt
/// when the line is parallel to the plane. `d` and `axis` are unit vectors.
std::optional<Eigen::Vector3d> intersect_target_plane(const Eigen::Vector3d& p,
                                                      const Eigen::Vector3d& d,
                                                      const Eigen::Vector3d& target,
                                                      const Eigen::Vector3d& axis);

}  // namespace acus::guidance
