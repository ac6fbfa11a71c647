#pragma once
// The slice views (issue 5, item 2; issue 8 item 5): a plane through the target, drawn in an
// ImGui window with the draw list.
//
// Without a CT scan: the von Mises stress on the section of the deformed mesh
// (render/section.h, same colour range as the 3D view), the layer interfaces and names, the
// tissue outline, the needle, the path overlays and every fiducial projected onto the plane.
//
// With a registered CT scan (app/ct_imaging.h): the CT resampled on the plane through the
// estimated registration chain, grey with a window/level, uploaded as a texture and drawn with
// ImGui's image API; the fiducials the devices measured (EM tip samples N_i and N, the robot's
// base B, entry E, target T, suggested entry S) are drawn where the estimated registration
// puts them, so the registration error shows as in seed 001's Fig. 9. The truth (tip, needle)
// only with the Imaging tab's debug toggle, labelled.
//
// Both: depth ticks from the rest surface, the planning obstacles' sections, fiducials hollow
// and labelled with their distance when more than 1 mm out of the plane and an arrow at the
// border when outside the picture, the in-plane tip-target error (seed 001, eq. 9), and
// picking: a click in the Imaging tab's mode (or Ctrl+click: target, Shift+click: obstacle)
// returns the point of the plane under the cursor.

#include <Eigen/Core>
#include <optional>
#include <vector>

#include "app/ct_imaging.h"
#include "app/ui.h"
#include "render/renderer.h"

namespace acus::app {

/// Where a slice picture sits in its window and what it covers.
struct SliceGeometry {
  bool ok = false;            // the window is large enough for a picture
  ImVec2 pic0, pic1;          // the picture [px]
  double scale = 0.0;         // [px/m]
  double x_lo = 0, x_hi = 0;  // plane x at the left and right edges [m]
  double y_lo = 0, y_hi = 0;  // plane y at the bottom and top edges [m]
  double top = 0.0;           // plane y of the rest surface (depth 0) [m]
  ImVec2 to_px(const Eigen::Vector2d& q) const {
    return ImVec2(pic0.x + static_cast<float>(scale * (q.x() - x_lo)),
                  pic0.y + static_cast<float>(scale * (y_hi - q.y())));
  }
  Eigen::Vector2d to_plane(ImVec2 p) const {
    return {x_lo + (p.x - pic0.x) / scale, y_hi - (p.y - pic0.y) / scale};
  }
};

/// The picture of `plane` for a window whose content region is [content_min, content_max)
/// with text lines `text_h` px high: the tissue box (rest) plus 2 mm around, 12 mm above.
SliceGeometry slice_geometry(ImVec2 content_min, ImVec2 content_max, float text_h,
                             const Eigen::Vector3d& box_min, const Eigen::Vector3d& box_max,
                             const SlicePlane& plane);

/// A click on a slice view: the plane's point under the cursor [m] and what to do with it.
struct SlicePick {
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
  PickMode mode = PickMode::Off;
};

/// Draws the window `title` showing `plane` (`axis_name` for the title, e.g. "y = 0.0 mm").
/// `slot` (0-2) picks the texture cache of frame.imaging. Call between ImGui::NewFrame() and
/// ImGui::Render(); the window's position and size are the caller's.
std::optional<SlicePick> draw_slice_view(const char* title, const char* axis_name,
                                         const UiFrame& frame, const render::DrawOptions& options,
                                         const SlicePlane& plane, int slot,
                                         const std::vector<render::Marker>& markers,
                                         const std::vector<render::PathOverlay>& paths);

/// The fiducials as the devices measured them (the CT slice views): E, the targets (the first
/// as the assistant has it), S, the EM tip samples N1..Nk at the tip-history instants, the
/// newest EM tip N and the robot's base B, in the tracker (world) frame.
std::vector<render::Marker> measured_markers(const Scenario& scenario, const SessionStatus& status,
                                             const sim::Snapshot& snapshot);

}  // namespace acus::app
