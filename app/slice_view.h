#pragma once
// The slice views (issue 5, item 2): an orthogonal plane through the target, drawn in an ImGui
// window with the draw list: the von Mises stress on the section of the deformed mesh
// (render/section.h, same colour range as the 3D view), the layer interfaces and names, the
// tissue outline, depth ticks from the rest surface, the needle, the path overlays and every
// fiducial projected onto the plane (hollow and labelled with its distance when more than 1 mm
// out of it, an arrow at the border when outside the picture), and the in-plane tip-target
// error (seed 001, eq. 9). Seed 001's GUI shows the axial and sagittal planes, both containing
// the insertion axis.

#include <Eigen/Core>
#include <vector>

#include "app/ui.h"
#include "render/renderer.h"

namespace acus::app {

/// Draws the window `title` showing the plane with normal world axis `normal_axis` (0: x, the
/// sagittal plane; 1: y, the axial plane) through `centre` [m], the other horizontal axis to
/// the right and depth downwards. Call between ImGui::NewFrame() and ImGui::Render(); the
/// window's position and size are the caller's.
void draw_slice_view(const char* title, const UiFrame& frame, const render::DrawOptions& options,
                     int normal_axis, const Eigen::Vector3d& centre,
                     const std::vector<render::Marker>& markers,
                     const std::vector<render::PathOverlay>& paths);

}  // namespace acus::app
