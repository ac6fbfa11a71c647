#include "app/frame.h"

#include <imgui.h>
#define GLFW_INCLUDE_NONE
#include <GLFW/glfw3.h>
#include <backends/imgui_impl_glfw.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <iostream>
#include <memory>
#include <optional>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>

#include "app/ct_imaging.h"
#include "app/gl_context.h"
#include "app/igtl_session.h"
#include "app/imgui_gl3_backend.h"
#include "app/sim_runner.h"
#include "app/overlays.h"
#include "app/ui.h"
#include "render/colormap.h"
#include "render/gl_api.h"
#include "sim/core/units.h"

namespace acus::app {

namespace {

constexpr const char* kGlslVersion = "#version 330 core";

// Owns an ImGui context (and the renderer backend once initialised) for one frame loop.
class ImGuiScope {
 public:
  ImGuiScope() {
    IMGUI_CHECKVERSION();
    ImGui::CreateContext();
    ImGuiIO& io = ImGui::GetIO();
    io.IniFilename = nullptr;  // no imgui.ini in the working directory
    io.LogFilename = nullptr;
    ImGui::StyleColorsDark();
    ImGuiStyle& style = ImGui::GetStyle();
    style.WindowRounding = 4.0f;
    style.FrameRounding = 3.0f;
  }
  ~ImGuiScope() {
    if (backend_) imgui_gl3_shutdown();
    ImGui::DestroyContext();
  }
  ImGuiScope(const ImGuiScope&) = delete;
  ImGuiScope& operator=(const ImGuiScope&) = delete;

  bool init_backend(void* (*get_proc)(const char*)) {
    backend_ = imgui_gl3_init(get_proc, kGlslVersion);
    return backend_;
  }

 private:
  bool backend_ = false;
};

// Loads GL for the current context and creates the renderer; false with `error` otherwise.
std::unique_ptr<render::Renderer> make_renderer(render::GetProcFn get_proc, std::string* error) {
  std::string missing;
  if (!render::load_gl(get_proc, &missing)) {
    if (error) *error = "the GL context lacks " + missing;
    return nullptr;
  }
  return render::Renderer::create(error);
}

// The view of one frame loop: camera, drawing options and the panel layout memory.
struct ViewState {
  render::OrbitCamera camera;
  render::DrawOptions options;
  PanelLayout layout;
  // the automatic stress range of these node stresses (a percentile: O(n), so only when the
  // published stresses changed)
  std::vector<float> range_of;
  float range = 0.0f;
  bool range_valid = false;
};

// The GL textures of the CT slice views (ImGui's image API draws them): one per view, RGBA
// (ImGui's shader samples colour) with the grey level in R, G and B. Destroy it while the
// context is current.
class SliceTextures {
 public:
  SliceTextures() = default;
  ~SliceTextures() {
    for (GLuint& t : textures_) {
      if (t != 0) render::gl::DeleteTextures(1, &t);
    }
  }
  SliceTextures(const SliceTextures&) = delete;
  SliceTextures& operator=(const SliceTextures&) = delete;

  ImTextureID upload(int slot, int width, int height, const std::vector<uint8_t>& grey) {
    GLuint& t = textures_[static_cast<size_t>(std::clamp(slot, 0, 2))];
    if (t == 0) {
      render::gl::GenTextures(1, &t);
      render::gl::BindTexture(GL_TEXTURE_2D, t);
      render::gl::TexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
      render::gl::TexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
      render::gl::TexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
      render::gl::TexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
    } else {
      render::gl::BindTexture(GL_TEXTURE_2D, t);
    }
    rgba_.resize(grey.size() * 4);
    for (size_t i = 0; i < grey.size(); ++i) {
      rgba_[4 * i] = rgba_[4 * i + 1] = rgba_[4 * i + 2] = grey[i];
      rgba_[4 * i + 3] = 255;
    }
    render::gl::PixelStorei(GL_UNPACK_ALIGNMENT, 1);
    render::gl::TexImage2D(GL_TEXTURE_2D, 0, GL_RGBA8, width, height, 0, GL_RGBA, GL_UNSIGNED_BYTE,
                           rgba_.data());
    render::gl::BindTexture(GL_TEXTURE_2D, 0);
    return reinterpret_cast<ImTextureID>(static_cast<intptr_t>(t));
  }

  // Points `view`'s upload at these textures (and forgets the old ones' cache).
  void attach(ImagingView& view) {
    for (SliceCache& c : view.cache) c = SliceCache{};
    view.upload = [this](int slot, int w, int h, const std::vector<uint8_t>& grey) {
      return upload(slot, w, h, grey);
    };
  }
  static void detach(ImagingView& view) {
    for (SliceCache& c : view.cache) c = SliceCache{};
    view.upload = nullptr;
  }

 private:
  GLuint textures_[3] = {0, 0, 0};
  std::vector<uint8_t> rgba_;
};

// Builds one whole-UI frame (ImGui panels, controls, labels, colour bar) for a display of
// `width` x `height`; ImGui::Render() is called, drawing is left to draw_frame().
ControlRequests build_frame(const UiFrame& f, ViewState& v, std::vector<render::Marker>& markers,
                            std::vector<render::PathOverlay>& paths,
                            PanelRequests* panel_requests = nullptr) {
  const ImVec2 display = ImGui::GetIO().DisplaySize;
  const UiLayout layout = compute_layout(display.x, display.y);
  fit_camera_to_layout(layout, v.camera);
  if (v.options.von_mises_auto) {
    const std::vector<float>& vm = f.snapshot->node_von_mises;
    if (!v.range_valid || v.range_of.size() != vm.size() ||
        (!vm.empty() && std::memcmp(vm.data(), v.range_of.data(), vm.size() * sizeof(float)) != 0)) {
      v.range = render::auto_stress_range(vm);
      v.range_of = vm;
      v.range_valid = true;
    }
    v.options.von_mises_max = v.range;
  }
  const ControlRequests r = draw_controls(f, v.options);
  const PanelRequests pr = draw_panels(f, v.options, v.layout);
  if (panel_requests) *panel_requests = pr;
  markers = session_markers(*f.scenario, *f.status, *f.snapshot);
  for (auto& o : obstacle_markers(*f.status)) markers.push_back(std::move(o));
  paths = session_paths(*f.scenario, *f.status);
  for (auto& arrow : suggestion_arrows(*f.scenario, *f.status, *f.snapshot)) paths.push_back(std::move(arrow));
  draw_marker_labels(markers, v.camera);
  draw_colorbar(layout, v.options);
  draw_path_legend(layout, f.status->teleop.master_command.has_value());
  ImGui::Render();
  return r;
}

// Draws the 3D view and the ImGui draw data of the frame just built.
void draw_frame(render::Renderer& renderer, const sim::Snapshot& snapshot, const ViewState& v,
                const std::vector<render::Marker>& markers,
                const std::vector<render::PathOverlay>& paths, int width, int height) {
  renderer.draw(snapshot, v.camera, markers, paths, v.options, width, height);
  imgui_gl3_render(ImGui::GetDrawData());
}

UiFrame frame_of(const Session& session) {
  UiFrame f;
  f.status = &session.status();
  f.snapshot = &session.snapshot();
  f.scenario = &session.scenario();
  return f;
}

}  // namespace

int write_screenshot(Session& session, int width, int height, const std::string& png_path,
                     std::string* error, const render::DrawOptions* options,
                     const render::OrbitCamera* camera) {
  return write_ui_png(frame_of(session), width, height, png_path, error, options, camera);
}

int write_ui_png(const UiFrame& f, int width, int height, const std::string& png_path,
                 std::string* error, const render::DrawOptions* options,
                 const render::OrbitCamera* camera) {
  auto context = OffscreenContext::create(width, height, error);
  if (!context) return 1;
  auto renderer = make_renderer(&OffscreenContext::get_proc, error);
  if (!renderer) return 1;
  ImGuiScope imgui;
  if (!imgui.init_backend(&OffscreenContext::get_proc)) {
    if (error) *error = "the ImGui OpenGL3 backend does not initialise";
    return 1;
  }
  ImGuiIO& io = ImGui::GetIO();
  io.DisplaySize = ImVec2(static_cast<float>(width), static_cast<float>(height));
  io.DeltaTime = 1.0f / 60.0f;

  SliceTextures textures;  // after the context: destroyed while it is current
  if (f.imaging) textures.attach(*f.imaging);
  struct Detach {
    ImagingView* view;
    ~Detach() {
      if (view) SliceTextures::detach(*view);
    }
  } detach{f.imaging};
  ViewState v;
  if (options) v.options = *options;
  if (camera) {
    v.camera = *camera;
  } else {
    frame_tissue(compute_layout(io.DisplaySize.x, io.DisplaySize.y), *f.snapshot, v.camera);
  }
  std::vector<render::Marker> markers;
  std::vector<render::PathOverlay> paths;
  // ImGui sizes tables and auto-fitted content over the first frames: draw a few, keep the last
  constexpr int kFrames = 3;
  for (int frame = 0; frame < kFrames; ++frame) {
    imgui_gl3_new_frame();
    ImGui::NewFrame();
    build_frame(f, v, markers, paths);
    if (frame + 1 < kFrames) continue;
    draw_frame(*renderer, *f.snapshot, v, markers, paths, width, height);
  }

  std::vector<uint8_t> rgba = context->read_rgba();
  cv::Mat image(height, width, CV_8UC4, rgba.data());
  cv::Mat bgr;
  cv::cvtColor(image, bgr, cv::COLOR_RGBA2BGR);
  try {
    if (!cv::imwrite(png_path, bgr)) {
      if (error) *error = "cannot write " + png_path;
      return 1;
    }
  } catch (const cv::Exception& e) {
    if (error) *error = "cannot write " + png_path + ": " + e.what();
    return 1;
  }
  return 0;
}

int time_offscreen_frames(Session& session, int width, int height, int frames,
                          std::vector<double>* seconds, std::string* error) {
  return time_ui_frames({frame_of(session)}, width, height, frames, seconds, error);
}

int time_ui_frames(const std::vector<UiFrame>& states, int width, int height, int frames,
                   std::vector<double>* seconds, std::string* error) {
  if (states.empty()) return 0;
  auto context = OffscreenContext::create(width, height, error);
  if (!context) return 1;
  auto renderer = make_renderer(&OffscreenContext::get_proc, error);
  if (!renderer) return 1;
  ImGuiScope imgui;
  if (!imgui.init_backend(&OffscreenContext::get_proc)) {
    if (error) *error = "the ImGui OpenGL3 backend does not initialise";
    return 1;
  }
  ImGuiIO& io = ImGui::GetIO();
  io.DisplaySize = ImVec2(static_cast<float>(width), static_cast<float>(height));
  io.DeltaTime = 1.0f / 60.0f;
  ViewState v;
  frame_tissue(compute_layout(io.DisplaySize.x, io.DisplaySize.y), *states.front().snapshot,
               v.camera);
  std::vector<render::Marker> markers;
  std::vector<render::PathOverlay> paths;
  using Clock = std::chrono::steady_clock;
  for (int frame = 0; frame < frames; ++frame) {
    const UiFrame& f = states[static_cast<size_t>(frame) % states.size()];
    const auto t0 = Clock::now();
    imgui_gl3_new_frame();
    ImGui::NewFrame();
    build_frame(f, v, markers, paths);
    draw_frame(*renderer, *f.snapshot, v, markers, paths, width, height);
    render::gl::Finish();
    if (seconds) seconds->push_back(std::chrono::duration<double>(Clock::now() - t0).count());
  }
  return 0;
}

int run_gui(Session& session, std::string* error, const IgtlServerOptions& igtl_options,
            bool start_igtl, bool scan_ct) {
  auto window = WindowContext::create("Acus - " + session.scenario().name, 1280, 800, error);
  if (!window) return 1;
  auto renderer = make_renderer(&WindowContext::get_proc, error);
  if (!renderer) return 1;
  ImGuiScope imgui;
  if (!ImGui_ImplGlfw_InitForOpenGL(window->window(), true)) {
    if (error) *error = "the ImGui GLFW backend does not initialise";
    return 1;
  }
  struct GlfwBackend {
    ~GlfwBackend() { ImGui_ImplGlfw_Shutdown(); }
  } glfw_backend;
  if (!imgui.init_backend(&WindowContext::get_proc)) {
    if (error) *error = "the ImGui OpenGL3 backend does not initialise";
    return 1;
  }
  ImGuiIO& io = ImGui::GetIO();
  ViewState v;
  bool framed = false;
  // a software rasteriser (llvmpipe under a virtual display) pays 3-4x for multisampling: start
  // without it there and keep the UI responsive (the Controls panel turns it back on)
  const auto* gl_renderer = reinterpret_cast<const char*>(render::gl::GetString(GL_RENDERER));
  const std::string renderer_name = gl_renderer ? gl_renderer : "";
  if (renderer_name.find("llvmpipe") != std::string::npos ||
      renderer_name.find("softpipe") != std::string::npos) {
    v.options.samples = 0;
  }

  // the simulation runs on its own thread; this loop draws the newest published state
  const Scenario& scenario = session.scenario();  // immutable while the session exists
  SimulationRunner runner(session, /*running=*/true);
  ManualSpeeds speeds;
  speeds.insertion = scenario.procedure.insertion_speed;
  std::vector<render::Marker> markers;
  std::vector<render::PathOverlay> paths;
  // CT (issue 8): scans on a worker thread from the newest snapshot or the t = 0 one
  SliceTextures textures;
  ImagingView imaging;
  textures.attach(imaging);
  CtScanJob ct_job;
  sim::Snapshot preop;  // the session's state at step 0 (the pre-operative scene)
  bool have_preop = false;
  int64_t preop_publication = -1;
  // OpenIGTLink: started and stopped from the Controls panel; the simulation thread publishes
  IgtlView igtl_view;
  igtl_view.address = igtl_options.bind + ":" + std::to_string(igtl_options.port);
  std::shared_ptr<IgtlServer> igtl;
  auto set_igtl = [&](bool on) {
    if (on && !igtl) {
      std::string e;
      igtl = IgtlServer::start(igtl_options, &e);
      igtl_view.error = e;
      if (!igtl) std::cerr << "acus: " << e << "\n";
      if (igtl) igtl_view.address = igtl_options.bind + ":" + std::to_string(igtl->port());
      // the newest GUI scan, for clients that ask (GET_IMAGE)
      if (igtl && imaging.image) serve_ct(*igtl, scenario, *imaging.image);  // and CtToEm
      runner.post_igtl(igtl);
    } else if (!on && igtl) {
      runner.post_igtl(nullptr);  // the simulation thread lets go of it; the last owner joins it
      igtl.reset();
    }
  };
  if (start_igtl) set_igtl(true);
  while (!window->should_close()) {
    window->poll();
    runner.update();
    const Published& pub = runner.latest();
    const sim::Snapshot& snapshot = pub.snapshot;
    igtl_view.running = igtl != nullptr;
    if (igtl) {
      igtl_view.clients = 0;
      igtl_view.frames_dropped = 0;
      for (const IgtlClientStats& c : igtl->clients()) {
        igtl_view.clients += c.open;
        igtl_view.frames_dropped += c.frames_dropped;
      }
    }
    if (pub.status.step == 0 && pub.publications != preop_publication) {
      preop = snapshot;  // after a reset too
      have_preop = true;
      preop_publication = pub.publications;
    }
    if (ct_job.poll()) {
      imaging.image = ct_job.image();
      const CtImage& im = *imaging.image;
      std::fprintf(stderr, "acus: CT %s: %d of %d markers, ICP RMS (eq. 12) %.3f mm, scan and "
                   "registration %.2f s (worker thread)%s%s\n",
                   im.label.c_str(), im.markers_found, im.markers_expected,
                   units::to_mm(im.icp_rms), im.seconds, im.error.empty() ? "" : "; ",
                   im.error.c_str());
      if (igtl) serve_ct(*igtl, scenario, im);  // IMAGE "CT" and, registered, TRANSFORM "CtToEm"
    }
    imaging.busy = ct_job.busy();
    imaging.progress = ct_job.progress();
    if (imaging.busy) imaging.stage = ct_job.stage();
    UiFrame f;
    f.imaging = &imaging;
    f.igtl = &igtl_view;
    f.status = &pub.status;
    f.snapshot = &snapshot;
    f.scenario = &scenario;
    f.running = pub.running;
    f.real_time_factor = pub.real_time_factor;

    imgui_gl3_new_frame();
    ImGui_ImplGlfw_NewFrame();
    ImGui::NewFrame();
    const UiLayout layout = compute_layout(io.DisplaySize.x, io.DisplaySize.y);
    if (!framed && io.DisplaySize.x > 0.0f && io.DisplaySize.y > 0.0f) {
      frame_tissue(layout, snapshot, v.camera);
      framed = true;
    }
    // camera: mouse and keys belong to the 3D view when ImGui does not want them
    if (!io.WantCaptureMouse) {
      const ImVec2 d = io.MouseDelta;
      if (io.MouseDown[0]) v.camera.orbit(-0.008f * d.x, 0.008f * d.y);
      if (io.MouseDown[1] || io.MouseDown[2]) {
        v.camera.pan(d.x, d.y, static_cast<int>(io.DisplaySize.y));
      }
      if (io.MouseWheel != 0.0f) v.camera.zoom(std::pow(0.88f, io.MouseWheel));
    }
    PanelRequests panel;
    const ControlRequests req = build_frame(f, v, markers, paths, &panel);
    if (scan_ct && have_preop) {
      panel.scan_preop = true;  // --ct: the pre-operative scan at launch
      scan_ct = false;
    }
    if (panel.scan_now || (panel.scan_preop && have_preop)) {
      const std::vector<Pose> refs = measured_references(pub.status.devices);
      char label[48];
      std::snprintf(label, sizeof(label), "%s, t = %.2f s", panel.scan_now ? "now" : "pre-op",
                    panel.scan_now ? snapshot.time : preop.time);
      ct_job.start(panel.scan_now ? snapshot : preop, scenario, refs, label);
    }
    if (panel.cancel_scan) ct_job.cancel();
    if (panel.target) runner.post_target(*panel.target);
    if (panel.obstacle) runner.post_obstacle(*panel.obstacle);
    if (panel.clear_obstacles) runner.post(RunnerCommand::ClearObstacles);

    bool toggle = req.toggle_running;
    bool reframe = req.frame_view;
    std::optional<render::CameraPreset> preset = req.preset;
    if (!io.WantCaptureKeyboard) {
      toggle = toggle || ImGui::IsKeyPressed(GLFW_KEY_SPACE, false);
      reframe = reframe || ImGui::IsKeyPressed(GLFW_KEY_F, false);
      const render::CameraPreset keys[] = {render::CameraPreset::Front, render::CameraPreset::Side,
                                           render::CameraPreset::Top, render::CameraPreset::Needle,
                                           render::CameraPreset::Oblique};
      for (int k = 0; k < 5; ++k) {
        if (ImGui::IsKeyPressed(GLFW_KEY_1 + k, false)) preset = keys[k];
      }
      // manual mode: held keys move the base by speed x frame time
      ManualKeys mk;
      mk.insert = ImGui::IsKeyDown(GLFW_KEY_W);
      mk.retract = ImGui::IsKeyDown(GLFW_KEY_S);
      mk.left = ImGui::IsKeyDown(GLFW_KEY_LEFT);
      mk.right = ImGui::IsKeyDown(GLFW_KEY_RIGHT);
      mk.forward = ImGui::IsKeyDown(GLFW_KEY_UP);
      mk.back = ImGui::IsKeyDown(GLFW_KEY_DOWN);
      mk.rotate_ccw = ImGui::IsKeyDown(GLFW_KEY_Q);
      mk.rotate_cw = ImGui::IsKeyDown(GLFW_KEY_E);
      const Eigen::Vector3d axis = snapshot.needle_base.linear().col(2);
      if (auto jog = manual_jog(mk, io.DeltaTime, axis, speeds)) runner.post(*jog);
    }
    if (toggle) runner.post(RunnerCommand::Toggle);
    if (req.step && !pub.running) runner.post(RunnerCommand::Step);
    if (req.reset) runner.post(RunnerCommand::Reset);
    if (req.mode) {
      switch (*req.mode) {
        case DriveMode::Manual: runner.post(RunnerCommand::Manual); break;
        case DriveMode::Teleop: runner.post(RunnerCommand::Teleop); break;
        case DriveMode::Assisted: runner.post(RunnerCommand::Assisted); break;
        case DriveMode::Autonomous: runner.post(RunnerCommand::Autonomous); break;
        case DriveMode::Scripted: runner.post(RunnerCommand::Scripted); break;
      }
    }
    if (req.assistant) runner.post_assistant(*req.assistant);
    if (req.record) {
      if (*req.record) {
        // a new file in the working directory, named by the wall-clock time
        char name[64];
        const std::time_t now = std::time(nullptr);
        std::strftime(name, sizeof(name), "acus-%Y%m%d-%H%M%S.acrec", std::localtime(&now));
        runner.post_record(name);
      } else {
        runner.post(RunnerCommand::StopRecording);
      }
    }
    // assisted mode: the Controls button or Enter executes the current suggestion once
    if (req.apply_suggestion ||
        (!io.WantCaptureKeyboard && ImGui::IsKeyPressed(GLFW_KEY_ENTER, false) &&
         pub.status.mode == DriveMode::Assisted)) {
      runner.post(RunnerCommand::ApplySuggestion);
    }
    // the virtual master's pedal: the Controls checkbox or P
    std::optional<bool> pedal = req.pedal;
    if (!io.WantCaptureKeyboard && ImGui::IsKeyPressed(GLFW_KEY_P, false)) {
      pedal = !pub.status.teleop.pedal;
    }
    if (pedal) runner.post(*pedal ? RunnerCommand::PedalDown : RunnerCommand::PedalUp);
    if (req.igtl) set_igtl(*req.igtl);
    if (preset) {
      render::apply_preset(v.camera, *preset, snapshot.needle_base.linear().col(2).cast<float>());
      reframe = true;
    }
    if (reframe) frame_tissue(layout, snapshot, v.camera);

    int fb_width = 0, fb_height = 0;
    window->framebuffer_size(&fb_width, &fb_height);
    if (fb_width > 0 && fb_height > 0) {
      render::gl::BindFramebuffer(GL_FRAMEBUFFER, 0);
      draw_frame(*renderer, snapshot, v, markers, paths, fb_width, fb_height);
    }
    window->swap();
  }
  return 0;
}

}  // namespace acus::app
