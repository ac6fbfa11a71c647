#pragma once
// The ImGui panels of the Acus window and screenshots. Layout (UiLayout): Procedure, Timing,
// Scene and Log in a column on the left; Controls and Forces in a column on the right; the axial
// and sagittal slice views side by side in a strip along the bottom of the centre; the 3D view
// fills the rest, with the marker labels and the von Mises colour bar drawn over it. Panels are
// placed when they first appear or when their content or the window changes shape. The code
// speaks SI; the panels print mm, kPa, N, ms. Call between ImGui::NewFrame() and ImGui::Render().

#include <imgui.h>

#include <cstddef>
#include <functional>
#include <memory>
#include <optional>
#include <vector>

#include "app/ct_imaging.h"
#include "app/overlays.h"
#include "app/scenario.h"
#include "app/session.h"
#include "app/sim_runner.h"
#include "render/renderer.h"
#include "sim/snapshot.h"

namespace acus::app {

/// Where the panels and the free 3D area are, for a display of a given size [px].
struct UiLayout {
  float margin = 10.0f;  // around the panels [px]
  float gap = 8.0f;      // between panels [px]
  float column = 300.0f; // width of the left and right columns [px]
  ImVec2 display{0.0f, 0.0f};
  ImVec2 left_min, left_max;    // left column
  ImVec2 right_min, right_max;  // right column
  ImVec2 strip_min, strip_max;  // bottom strip of the centre (slice views)
  ImVec2 view_min, view_max;    // the free part of the 3D view
};

/// The layout for a display of width x height pixels (the strip takes ~36% of the height,
/// between 200 and 320 px).
UiLayout compute_layout(float width, float height);

/// Sets the camera's lens shifts so the view centres on the layout's free area.
void fit_camera_to_layout(const UiLayout& layout, render::OrbitCamera& camera);

/// Frames the tissue box (and a little of the needle above it) in the free area.
void frame_tissue(const UiLayout& layout, const sim::Snapshot& snapshot,
                  render::OrbitCamera& camera);

/// The OpenIGTLink server as the Controls panel shows it (app/igtl_server.h).
struct IgtlView {
  bool running = false;
  std::string address;          // "127.0.0.1:18944"
  int clients = 0;              // connected now
  int64_t frames_dropped = 0;   // over every client
  std::string error;            // why it could not start
};

/// What a click on a slice view does (the Imaging tab's toggle; Ctrl+click sets the target
/// and Shift+click adds an obstacle whatever the toggle says).
enum class PickMode { Off, Target, Obstacle };

/// One slice picture as last uploaded (the CT is resampled only when one of these changes).
struct SliceCache {
  const CtImage* image = nullptr;
  SlicePlane plane;
  double x0 = 0, x1 = 0, y0 = 0, y1 = 0, level = 0, window = 0;
  int width = 0, height = 0;
  ImTextureID texture = nullptr;
};

/// CT in the panels (app/ct_imaging.h): the scan job as the frame loop sees it, the newest
/// scan, and the settings the Imaging tab edits in place.
struct ImagingView {
  bool busy = false;                       // a scan is running
  double progress = 0.0;                   // its fraction done
  std::string stage;                       // and stage
  std::shared_ptr<const CtImage> image;    // the newest finished scan (null: none)
  bool can_scan = true;                    // the scan buttons are offered (the window)
  double level = 40.0, window = 400.0;     // window/level [HU]: soft tissue by default
  PickMode pick = PickMode::Off;
  double obstacle_radius = 3e-3;           // of an obstacle added by a click [m]
  bool show_truth = false;                 // debug: the true tip and needle on the CT slices
  /// Uploads a grey picture (row 0 at the top) into texture `slot` and returns its id; empty
  /// without GL (the CT slices are then not drawn).
  std::function<ImTextureID(int slot, int width, int height, const std::vector<uint8_t>& grey)>
      upload;
  SliceCache cache[3];
  /// A CT image with a registration to draw the slices from (else: layers and stress).
  bool has_ct() const { return image && image->volume && image->registered; }
};

/// What the panels show this frame.
struct UiFrame {
  const SessionStatus* status = nullptr;
  const sim::Snapshot* snapshot = nullptr;
  const Scenario* scenario = nullptr;
  bool running = false;             // the simulation is stepping
  double real_time_factor = 0.0;    // simulated seconds per wall second (0: unknown)
  const IgtlView* igtl = nullptr;   // the OpenIGTLink row of Controls (absent: not shown)
  bool devices_tab = false;         // open the Forces panel on its Devices tab (screenshots)
  ImagingView* imaging = nullptr;   // CT: the Imaging tab and CT slice views (absent: none)
  bool imaging_tab = false;         // open the Forces panel on its Imaging tab (screenshots)
};

/// What the column was last laid out for; panels are placed again (overriding where the user
/// moved or sized them) only when one of these changes.
struct PanelLayout {
  size_t stages = 0;             // rows of the Timing table
  size_t layers = 0;             // rows of the Scene table
  size_t warnings = 0;           // warning lines of the Procedure panel
  bool teleop = false;           // the Procedure panel has its teleoperation and score part
  bool assisting = false;        // the Procedure panel shows a suggestion or the robot's state
  bool ct_views = false;         // three slice views (CT) instead of two
  float display_width = -1.0f;   // [px]
  float display_height = -1.0f;  // [px]
  bool operator==(const PanelLayout&) const = default;
};

/// What the user asked for in the panels (the Imaging tab, clicks on the slice views).
struct PanelRequests {
  std::optional<Eigen::Vector3d> target;              // a click set the target [m]
  std::optional<guidance::ObstacleSphere> obstacle;   // a click added an obstacle
  bool scan_preop = false;      // "scan pre-op" (the session's t = 0 state)
  bool scan_now = false;        // "scan now"
  bool cancel_scan = false;
  bool clear_obstacles = false;
};

/// Draws Procedure, Timing, Scene, Log (left), Forces (right, under Controls, with the Devices
/// and Imaging tabs) and the slice views (bottom strip: Axial and Sagittal, and Along needle
/// when a registered CT exists); `layout` remembers what they were laid out for (keep one per
/// ImGui context).
PanelRequests draw_panels(const UiFrame& frame, const render::DrawOptions& options,
                          PanelLayout& layout);

/// The content rectangles of the slice views (`views` 2 or 3) as draw_panels places them for
/// a layout, with ImGui's default style and a font of `font_size` px (for tests).
void slice_content_rects(const UiLayout& layout, int views, float font_size, ImVec2* min,
                         ImVec2* max);

/// What the user asked for in the Controls panel this frame.
struct ControlRequests {
  bool toggle_running = false;  // Start/Pause clicked
  bool step = false;            // Step clicked (one time step while paused)
  bool reset = false;           // Reset clicked
  bool frame_view = false;      // Frame clicked (fit the tissue box in the view)
  std::optional<DriveMode> mode;               // a drive mode was picked
  std::optional<std::string> assistant;        // another assistant method was picked
  bool apply_suggestion = false;               // "apply" clicked (assisted mode)
  std::optional<bool> record;                  // "record" (true) or "stop recording" clicked
  std::optional<bool> pedal;                   // the virtual master's pedal was set
  std::optional<bool> igtl;                    // start (true) or stop the OpenIGTLink server
  std::optional<render::CameraPreset> preset;  // a camera preset was picked
};

/// Draws the Controls panel at the top of the right column: run state, Start/Pause, Step,
/// Reset, drive mode with the manual keys, camera presets and the 3D view options (edited in
/// place).
ControlRequests draw_controls(const UiFrame& frame, render::DrawOptions& options);

/// The manual-mode keys held this frame (the window maps W/S, arrows, Q/E onto these).
struct ManualKeys {
  bool insert = false, retract = false;       // W, S: along the needle axis
  bool left = false, right = false;           // Left, Right arrows: -x, +x
  bool forward = false, back = false;         // Up, Down arrows: +y, -y
  bool rotate_ccw = false, rotate_cw = false; // Q, E: about the needle axis
  bool any() const {
    return insert || retract || left || right || forward || back || rotate_ccw || rotate_cw;
  }
};

/// Speeds of the manual mode.
struct ManualSpeeds {
  double insertion = 0.005;  // along the axis [m/s]
  double lateral = 0.002;    // across it [m/s]
  double rotation = 1.5708;  // about it [rad/s] (90 degrees per second)
};

/// The base move for the keys held during `dt` seconds, for a needle along `axis` (unit);
/// nullopt when no key is held.
std::optional<Jog> manual_jog(const ManualKeys& keys, double dt, const Eigen::Vector3d& axis,
                              const ManualSpeeds& speeds = {});

/// Writes each marker's label next to its projected position on the 3D view (which covers the
/// whole display, `camera` as drawn), with a shadow so it reads on any background.
void draw_marker_labels(const std::vector<render::Marker>& markers,
                        const render::OrbitCamera& camera);

/// Draws the von Mises colour bar (viridis, ticks in kPa) at the right edge of the free 3D
/// area, when the cut face or the surface shows stress.
void draw_colorbar(const UiLayout& layout, const render::DrawOptions& options);

/// Draws the legend of the path overlays (planned, predicted, tip trail) at the bottom left of
/// the free 3D area.
void draw_path_legend(const UiLayout& layout, bool master = false);

/// The pixel rectangle [min, max) of the colour bar's gradient for a layout (for tests).
void colorbar_rect(const UiLayout& layout, ImVec2* min, ImVec2* max);

}  // namespace acus::app
