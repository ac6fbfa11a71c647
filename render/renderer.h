#pragma once
// render::Renderer: draws a sim::Snapshot (tissue surface, cut face, needle, needle driver,
// fiducial markers, path overlays) into the current OpenGL 3.3 core context, which it does not
// create. GL calls go through gl_api.h, so
// render::load_gl() must have succeeded for the context before a Renderer is created.
//
// The tissue surface and the cut face are rebuilt and uploaded when the snapshot (node positions,
// stresses), the plane or the colouring changed since the last frame, so a paused or slow
// simulation costs the UI no geometry work; the cut goes through a spatial index built once per
// mesh (render/section.h), and a surface over DrawOptions::max_surface_triangles is drawn
// decimated (render/decimate.h). Needle, driver and overlays are uploaded every frame (they are
// small); shaders and static meshes are built once. Colours are RGB in [0, 1].

#include <Eigen/Core>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "render/colormap.h"
#include "render/section.h"
#include "sim/snapshot.h"

namespace acus::render {

/// How the tissue surface is coloured.
enum class TissueColoring {
  Layer,     // a distinct colour per layer (see layer_color())
  VonMises,  // per-node von Mises stress through the viridis colormap
};

/// An orbit camera: the eye sits on a sphere around `target`, z is up.
struct OrbitCamera {
  Eigen::Vector3f target = Eigen::Vector3f::Zero();  // point looked at and orbited [m]
  float yaw = 0.75f;       // azimuth of the eye about +z, measured from +x [rad]
  float pitch = 0.55f;     // elevation of the eye above the target's xy plane [rad]
  float distance = 0.25f;  // eye-to-target distance [m]
  float fov_y = 0.6f;      // vertical field of view [rad]
  float shift_x = 0.0f;    // horizontal lens shift of the view centre, in NDC units (-1..1)
  float shift_y = 0.0f;    // vertical lens shift of the view centre, in NDC units (-1..1)

  /// Eye position [m].
  Eigen::Vector3f eye() const;
  /// World-to-view matrix (right-handed, the eye looks along -z of the view frame).
  Eigen::Matrix4f view() const;
  /// Perspective projection for a viewport of the given width/height ratio.
  Eigen::Matrix4f projection(float aspect) const;
  /// Aims at the centre of the axis-aligned box [lo, hi] [m] and sets the distance so the box
  /// fills most of a viewport of width/height ratio `aspect`: the part around the lens-shifted
  /// centre with NDC half-sizes `half_width` x `half_height` (<= 0: 1 - |shift|), keeping yaw,
  /// pitch and the shifts.
  void frame_box(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, float aspect,
                 float half_width = 0.0f, float half_height = 0.0f);
  /// Rotates the eye by `dyaw` and `dpitch` [rad]; the pitch is clamped to +-89 degrees.
  void orbit(float dyaw, float dpitch);
  /// Moves the target in the view plane by a mouse drag of (dx, dy) pixels (y down) in a
  /// viewport `viewport_height` pixels tall, so the scene follows the cursor.
  void pan(float dx, float dy, int viewport_height);
  /// Multiplies the distance by `factor` (< 1 moves closer).
  void zoom(float factor);
  /// Projects `p` [m] to pixel coordinates (origin top left, y down) of a width x height
  /// viewport; nullopt when the point is behind the eye.
  std::optional<Eigen::Vector2f> project(const Eigen::Vector3f& p, int width, int height) const;
};

/// Standard views: the eye looks along a world axis or along the needle.
enum class CameraPreset {
  Front,   // from -y towards +y (the xz plane faces the viewer), slightly from above
  Side,    // from +x towards -x (the yz plane faces the viewer), slightly from above
  Top,     // from above, looking down -z
  Needle,  // along the needle axis from behind its base (a "bull's-eye" view)
  Oblique, // the default three-quarter view
};

/// Sets the camera's yaw and pitch for `preset` (keeping target and distance); for Needle,
/// `needle_axis` is the unit insertion direction.
void apply_preset(OrbitCamera& camera, CameraPreset preset, const Eigen::Vector3f& needle_axis);

/// A fiducial point drawn as a small shaded sphere.
struct Marker {
  Eigen::Vector3f position = Eigen::Vector3f::Zero();  // [m]
  Eigen::Vector3f color = Eigen::Vector3f::Ones();     // RGB in [0, 1]
  float radius = 0.0015f;                              // sphere radius [m]
  std::string label;  // short name (E, T, N, B) for the UI to print; the renderer ignores it
};

/// Which plane through the needle axis cuts the tissue open.
enum class CutPlane {
  Off,
  Auto,      // Sagittal or Axial, whichever faces the camera more; none when the camera looks
             // within 30 degrees of along the axis (the plane would be seen edge-on)
  Sagittal,  // the plane through the axis spanned by it and world y (x = const for a vertical
             // needle); the camera's side of it is cut away
  Axial,     // the plane through the axis spanned by it and world x (y = const)
  Facing,    // the plane through the axis that faces the camera most directly
};

/// A polyline overlay drawn as a tube at least `min_pixels` wide (planned path, tip trail).
struct PathOverlay {
  std::vector<Eigen::Vector3f> points;              // [m]
  Eigen::Vector3f color = Eigen::Vector3f::Ones();  // RGB in [0, 1]
  float radius = 0.0003f;                           // tube radius [m]
  float min_pixels = 3.0f;                          // minimum on-screen width [px]
  float dash = 0.0f;                                // dash length [m]; 0 = solid
  bool arrow = false;                               // a cone head at the last point (the
                                                    // steering-suggestion arrow)
};

/// What to draw and how; plain settings, defaults give the standard view.
struct DrawOptions {
  TissueColoring coloring = TissueColoring::Layer;  // layer colours or von Mises colormap
  bool smooth_shading = false;     // per-node normals (with 40 degree creases) instead of flat
  float tissue_opacity = 0.8f;     // 1 = opaque; below 1 the far side shows through
  float occluded_opacity = 0.6f;   // needle and markers inside or behind the tissue are drawn
                                   // over it at this opacity (0 = hidden, as in reality)
  float von_mises_max = 20e3f;     // stress mapped to the top of the colormap [Pa]
  bool von_mises_auto = true;      // the app sets von_mises_max from auto_stress_range()
  CutPlane cut = CutPlane::Auto;   // the cut face shows the stress inside (von Mises)
  bool show_driver = true;         // draw the needle driver (robot end-effector) at the base;
                                   // it is left out while it stands between the eye and the
                                   // camera's target (a view down the needle), and markers
                                   // nearer the eye than a fifth of the camera distance too
  bool show_tissue = true;         // draw the tissue surface
  bool show_needle = true;         // draw the needle tube
  bool show_markers = true;        // draw the markers
  float needle_min_pixels = 3.0f;  // the tube is drawn at least this wide on screen [px]
  float marker_min_pixels = 9.0f;  // markers are drawn at least this wide on screen [px]
  float marker_max_pixels = 16.0f; // and at most this wide, so a near one hides nothing [px]
  int samples = 4;                 // multisampling of the 3D view (<= 1: none)
  Eigen::Vector3f background_top{0.30f, 0.34f, 0.40f};     // gradient colour at the top
  Eigen::Vector3f background_bottom{0.12f, 0.13f, 0.16f};  // gradient colour at the bottom
  std::vector<Eigen::Vector3f> layer_colors;  // per-layer override; empty = layer_color()
  size_t max_surface_triangles = 100000;  // triangle budget of the tissue surface (boundary and
                                          // interfaces): a larger one is drawn decimated
                                          // (render/decimate.h); 0 = no budget
};

/// The colour of layer `index` named `name`: a tissue-like colour for common names (skin, fat,
/// muscle, liver, ...), otherwise a distinct colour from a fixed palette.
Eigen::Vector3f layer_color(const std::string& name, int index);

/// The colour of layer `index` as `options` says (the override if present, else layer_color()).
Eigen::Vector3f layer_color(const DrawOptions& options, const sim::SurfaceTopology& topology,
                            int index);

/// The plane `options.cut` selects through the needle axis of `snapshot` (the base pose's z
/// axis through its origin), oriented so that the camera's eye is on its positive side (the
/// side that is cut away); nullopt when the cut is off.
std::optional<Plane> cut_plane(const sim::Snapshot& snapshot, const OrbitCamera& camera,
                               CutPlane cut);

/// Draws snapshots into the current GL 3.3 core context.
class Renderer {
 public:
  /// Compiles the shaders and builds the static meshes in the current context; returns nullptr
  /// and sets `error` (shader log, missing loader) when it cannot.
  static std::unique_ptr<Renderer> create(std::string* error);
  /// Frees the GL objects; the context that created them must be current.
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  /// Clears and draws the whole 3D view (background, tissue, needle, markers) into the
  /// framebuffer bound for drawing, covering `width` x `height` pixels from its origin.
  void draw(const sim::Snapshot& snapshot, const OrbitCamera& camera,
            const std::vector<Marker>& markers, const DrawOptions& options, int width, int height);
  /// The same with path overlays (drawn like the needle: over the tissue faintly where hidden).
  void draw(const sim::Snapshot& snapshot, const OrbitCamera& camera,
            const std::vector<Marker>& markers, const std::vector<PathOverlay>& paths,
            const DrawOptions& options, int width, int height);
  /// The section the last draw() showed as its cut face (empty when the cut was off).
  const Section& last_section() const;
  /// What the last draw() did with the tissue surface.
  struct SurfaceStats {
    size_t triangles = 0;    // of the snapshot's surface (boundary and interfaces)
    size_t drawn = 0;        // drawn (fewer when decimated)
    bool decimated = false;  // over options.max_surface_triangles: vertex-clustered
    bool rebuilt = false;    // the vertices were rebuilt and uploaded (the snapshot, the
                             // colouring or the budget changed since the frame before)
  };
  const SurfaceStats& last_surface() const;

 private:
  struct Impl;
  explicit Renderer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace acus::render
