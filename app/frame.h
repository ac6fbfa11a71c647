#pragma once
// Frame composition: the 3D view of a session's snapshot (render::Renderer) under the ImGui
// panels (app/ui.h), either once into an OSMesa buffer written as PNG, or continuously into a
// GLFW window with the session stepped in real time.

#include <string>
#include <vector>

#include "app/igtl_server.h"
#include "app/session.h"
#include "app/ui.h"
#include "render/renderer.h"

namespace acus::app {

/// Draws one frame of the whole UI (3D view, panels, slice views) offscreen at width x height
/// pixels and writes it to `png_path`; returns 0, or 1 with `error` set (no OSMesa context,
/// missing GL functions, unwritable file). `options` and `camera` override the standard view
/// (the camera's shifts are set from the layout; it is framed on the tissue unless given).
int write_screenshot(Session& session, int width, int height, const std::string& png_path,
                     std::string* error, const render::DrawOptions* options = nullptr,
                     const render::OrbitCamera* camera = nullptr);

/// The same for any state (a recorded or made-up one, as the UI tests do): the panels show
/// `frame` (status, snapshot and scenario must be set), the 3D view its snapshot.
int write_ui_png(const UiFrame& frame, int width, int height, const std::string& png_path,
                 std::string* error, const render::DrawOptions* options = nullptr,
                 const render::OrbitCamera* camera = nullptr);

/// Renders `frames` whole-UI frames (3D view and panels) of the session's current state into an
/// offscreen width x height buffer and records the wall time of each, GPU work included
/// (glFinish); returns 0, or 1 with `error` set. For `acus bench --frames N`.
int time_offscreen_frames(Session& session, int width, int height, int frames,
                          std::vector<double>* seconds, std::string* error);

/// The same for made-up states (tests/bench/frame_profile.cpp): frame i shows
/// `states[i % states.size()]` (status, snapshot and scenario set), so alternating states time
/// what a new simulation publication costs the UI; the camera is framed on the first.
int time_ui_frames(const std::vector<UiFrame>& states, int width, int height, int frames,
                   std::vector<double>* seconds, std::string* error);

/// Opens the window and runs the session in real time on its own simulation thread
/// (app/sim_runner.h) until the window is closed: left drag orbits, right or middle drag pans,
/// the wheel zooms, Space starts/pauses, F frames the tissue, 1-5 pick the camera presets
/// (front, side, top, along the needle, three-quarter), W/S/arrows/Q/E drive the needle base in
/// manual mode. Returns 0 when closed, or 1 with `error` set when no window can be opened.
/// The Controls panel starts and stops an OpenIGTLink server with `igtl` (app/igtl_server.h);
/// `start_igtl` starts it at launch; `scan_ct` starts a pre-operative CT scan at launch (the
/// Imaging tab; scans run on a worker thread, app/ct_imaging.h, and each finished one is
/// reported on stderr).
int run_gui(Session& session, std::string* error, const IgtlServerOptions& igtl = {},
            bool start_igtl = false, bool scan_ct = false);

}  // namespace acus::app
