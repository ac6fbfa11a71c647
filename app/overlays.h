#pragma once
// The session's fiducials and paths as render primitives, shared by the 3D view and the slice
// views: needle base B, entry point E, tip history N1..Nk, current tip N, targets T; the planned
// path (entry to target) and the tip trail.

#include <vector>

#include "app/scenario.h"
#include "app/session.h"
#include "render/renderer.h"

namespace acus::app {

/// Colours of the path overlays (the 3D view's legend uses them too).
inline const Eigen::Vector3f kPlannedColor{0.30f, 0.85f, 0.95f};    // dashed
inline const Eigen::Vector3f kPredictedColor{0.78f, 0.50f, 1.00f};  // finely dashed
inline const Eigen::Vector3f kTrailColor{1.00f, 0.55f, 0.15f};      // solid
inline const Eigen::Vector3f kSuggestionColor{0.35f, 1.00f, 0.45f};  // arrows
inline const Eigen::Vector3f kObstacleColor{0.30f, 0.50f, 1.00f};    // planning obstacles
inline const Eigen::Vector3f kMasterColor{0.92f, 0.92f, 0.92f};      // dashed: the master's
                                                                     // command (teleoperation)

/// The fiducials as markers: E, every target (named as in the scenario), the tip history N1..Nk
/// (status.tip_history), the current tip N and the needle base B.
std::vector<render::Marker> session_markers(const Scenario& scenario, const SessionStatus& status,
                                            const sim::Snapshot& snapshot);

/// The planning obstacles the assistant is given (status.obstacles) as spheres of their own
/// radius, labelled O1, O2, ... (the 3D view; the slice views draw their sections).
std::vector<render::Marker> obstacle_markers(const SessionStatus& status);

/// The overlays as paths: the planned path (the assistant's plan when it has one, else from the
/// entry point to the first target, or along the procedure's direction to its depth; dashed),
/// the assistant's predicted
/// tip path (when it has one) and the tip trail; under teleoperation while engaged, the needle
/// as the master's newest reading will hold it (TeleopView::master_command: straight from that
/// base along its axis for the needle's length), ahead of the link's latency and the robot.
std::vector<render::PathOverlay> session_paths(const Scenario& scenario,
                                               const SessionStatus& status);

/// The assistant's suggestion as arrows on the needle 12 mm above the entry surface, where the
/// operator looks (issue 5's steering-suggestion arrow; the base of a long needle is out of the
/// view): a straight arrow for the lateral base motion (its length grows with the motion, at
/// least 5 mm so that it shows; the Procedure panel gives the numbers), one beside the needle
/// for the insertion, and an arc round the needle for an axial rotation. Empty when there is
/// no suggestion or the assistance is stale.
std::vector<render::PathOverlay> suggestion_arrows(const Scenario& scenario,
                                                   const SessionStatus& status,
                                                   const sim::Snapshot& snapshot);

}  // namespace acus::app
