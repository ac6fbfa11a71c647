// app/ui.h without a GL context: the layout, the camera framing into the free area, and the
// manual-mode key mapping.

#include "app/ui.h"

#include <gtest/gtest.h>

#include <cmath>

namespace acus::app {
namespace {

TEST(UiLayout, ColumnsStripAndViewDoNotOverlapAndFillTheWindow) {
  for (const auto& [w, h] : {std::pair{1280.0f, 720.0f}, {1280.0f, 800.0f}, {1920.0f, 1080.0f},
                             {800.0f, 600.0f}}) {
    const UiLayout l = compute_layout(w, h);
    EXPECT_GE(l.left_min.x, 0.0f);
    EXPECT_LE(l.right_max.x, w);
    EXPECT_LT(l.left_max.x, l.view_min.x);
    EXPECT_LT(l.view_max.x, l.right_min.x);
    EXPECT_LT(l.view_max.y, l.strip_min.y);
    EXPECT_LE(l.strip_max.y, h);
    EXPECT_GT(l.view_max.x - l.view_min.x, 0.2f * w) << w << " x " << h;
    EXPECT_GT(l.view_max.y - l.view_min.y, 0.4f * h) << w << " x " << h;
  }
}

TEST(UiLayout, FramedTissueProjectsInsideTheFreeArea) {
  sim::Snapshot s;
  s.box_min = Eigen::Vector3d(-0.03, -0.03, -0.05);
  s.box_max = Eigen::Vector3d(0.03, 0.03, 0.0);
  const UiLayout l = compute_layout(1280.0f, 720.0f);
  for (auto preset : {render::CameraPreset::Oblique, render::CameraPreset::Front,
                      render::CameraPreset::Side, render::CameraPreset::Top}) {
    render::OrbitCamera camera;
    render::apply_preset(camera, preset, -Eigen::Vector3f::UnitZ());
    frame_tissue(l, s, camera);
    float x0 = 1e9f, x1 = -1e9f, y0 = 1e9f, y1 = -1e9f;
    for (int k = 0; k < 8; ++k) {
      const Eigen::Vector3d c((k & 1) ? s.box_max.x() : s.box_min.x(),
                              (k & 2) ? s.box_max.y() : s.box_min.y(),
                              (k & 4) ? s.box_max.z() : s.box_min.z());
      const auto p = camera.project(c.cast<float>(), 1280, 720);
      ASSERT_TRUE(p);
      x0 = std::min(x0, p->x());
      x1 = std::max(x1, p->x());
      y0 = std::min(y0, p->y());
      y1 = std::max(y1, p->y());
    }
    EXPECT_GE(x0, l.view_min.x);
    EXPECT_LE(x1, l.view_max.x);
    EXPECT_GE(y0, l.view_min.y);
    EXPECT_LE(y1, l.view_max.y);
    // and it is not lost in it: it spans most of the free width or height
    const float fill = std::max((x1 - x0) / (l.view_max.x - l.view_min.x),
                                (y1 - y0) / (l.view_max.y - l.view_min.y));
    EXPECT_GT(fill, 0.6f) << "preset " << static_cast<int>(preset);
  }
}

TEST(ManualMode, KeysMapToAxisLateralAndRotationAtTheSetSpeeds) {
  const Eigen::Vector3d axis(0.0, 0.0, -1.0);
  ManualSpeeds speeds;
  EXPECT_FALSE(manual_jog(ManualKeys{}, 0.1, axis, speeds));
  ManualKeys k;
  k.insert = true;
  auto j = manual_jog(k, 0.1, axis, speeds);
  ASSERT_TRUE(j);
  EXPECT_LT((j->translation - 0.1 * speeds.insertion * axis).norm(), 1e-12);
  EXPECT_EQ(j->rotation, 0.0);
  k = ManualKeys{};
  k.right = true;
  k.forward = true;
  j = manual_jog(k, 0.05, axis, speeds);
  ASSERT_TRUE(j);
  EXPECT_LT((j->translation - 0.05 * speeds.lateral * Eigen::Vector3d(1.0, 1.0, 0.0)).norm(),
            1e-12);
  k = ManualKeys{};
  k.rotate_cw = true;
  j = manual_jog(k, 0.1, axis, speeds);
  ASSERT_TRUE(j);
  EXPECT_NEAR(j->rotation, -0.1 * speeds.rotation, 1e-12);
  // opposite keys cancel; a stalled frame is capped at 0.1 s
  k = ManualKeys{};
  k.insert = k.retract = true;
  j = manual_jog(k, 0.1, axis, speeds);
  ASSERT_TRUE(j);
  EXPECT_LT(j->translation.norm(), 1e-15);
  k = ManualKeys{};
  k.insert = true;
  j = manual_jog(k, 5.0, axis, speeds);
  EXPECT_NEAR(j->translation.norm(), 0.1 * speeds.insertion, 1e-12);
}

TEST(ManualMode, LateralKeysStayOrthogonalToATiltedNeedle) {
  const Eigen::Vector3d axis = Eigen::Vector3d(1.0, 0.0, -1.0).normalized();
  ManualKeys k;
  k.right = true;
  const auto j = manual_jog(k, 0.1, axis);
  ASSERT_TRUE(j);
  EXPECT_NEAR(j->translation.dot(axis), 0.0, 1e-12);
  EXPECT_GT(j->translation.x(), 0.0);
}

}  // namespace
}  // namespace acus::app

namespace acus::app {
namespace {

// The Procedure panel grows a teleoperation and score part for a teleoperated session (issue 6),
// and only then (the reference image of a plain scenario stays as it was).
TEST(Panels, ProcedureShowsTeleoperationAndScoreWhenTeleoperated) {
  ImGuiContext* ctx = ImGui::CreateContext();
  ImGuiIO& io = ImGui::GetIO();
  io.DisplaySize = ImVec2(1280.0f, 800.0f);
  io.DeltaTime = 1.0f / 60.0f;
  io.IniFilename = nullptr;
  unsigned char* pixels = nullptr;
  int w = 0, h = 0;
  io.Fonts->GetTexDataAsRGBA32(&pixels, &w, &h);
  SessionStatus status;
  sim::Snapshot snapshot;
  UiFrame f;
  f.status = &status;
  f.snapshot = &snapshot;
  render::DrawOptions options;
  PanelLayout layout;
  auto procedure_height = [&] {
    float height = 0.0f;
    for (int frame = 0; frame < 2; ++frame) {  // the second frame has the placed size
      ImGui::NewFrame();
      draw_panels(f, options, layout);
      if (ImGui::Begin("Procedure")) height = ImGui::GetWindowHeight();
      ImGui::End();
      ImGui::Render();
    }
    return height;
  };
  const float plain = procedure_height();
  EXPECT_FALSE(layout.teleop);
  status.teleop.enabled = true;
  status.teleop.robot = "needle-driver";
  status.teleop.joints = {0.02, 0.5};
  status.score.valid = true;
  status.score.targeting_error = 0.002;
  const float teleop = procedure_height();
  EXPECT_TRUE(layout.teleop);
  EXPECT_NEAR(teleop - plain, 11.0f * ImGui::GetTextLineHeightWithSpacing(), 1.0f);
  ImGui::DestroyContext(ctx);
}

// the OpenIGTLink rows (issue 8 item 6) add two lines to Controls, and everything still fits
TEST(Panels, ControlsGrowByTheOpenIgtLinkRowsAndFit) {
  ImGuiContext* ctx = ImGui::CreateContext();
  ImGuiIO& io = ImGui::GetIO();
  io.DisplaySize = ImVec2(1280.0f, 800.0f);
  io.DeltaTime = 1.0f / 60.0f;
  io.IniFilename = nullptr;
  unsigned char* pixels = nullptr;
  int w = 0, h = 0;
  io.Fonts->GetTexDataAsRGBA32(&pixels, &w, &h);
  SessionStatus status;
  sim::Snapshot snapshot;
  UiFrame f;
  f.status = &status;
  f.snapshot = &snapshot;
  render::DrawOptions options;
  IgtlView view;
  view.running = true;
  view.address = "127.0.0.1:18944";
  view.clients = 2;
  view.frames_dropped = 17;
  auto controls = [&](float* height, float* scroll) {
    for (int frame = 0; frame < 2; ++frame) {
      ImGui::NewFrame();
      draw_controls(f, options);
      if (ImGui::Begin("Controls")) {
        *height = ImGui::GetWindowHeight();
        *scroll = ImGui::GetScrollMaxY();
      }
      ImGui::End();
      ImGui::Render();
    }
  };
  float plain = 0.0f, with = 0.0f, scroll_plain = -1.0f, scroll_with = -1.0f;
  controls(&plain, &scroll_plain);
  f.igtl = &view;
  controls(&with, &scroll_with);
  EXPECT_NEAR(with - plain, 2.0f * ImGui::GetTextLineHeightWithSpacing(), 1.0f);
  EXPECT_EQ(scroll_with, 0.0f);  // no line clipped
  ImGui::DestroyContext(ctx);
}

}  // namespace
}  // namespace acus::app

#include "app/slice_view.h"

namespace acus::app {
namespace {

// Picking on the slice views (issue 8 item 3): a click on a slice picture in the Imaging tab's
// mode, or with Ctrl / Shift, returns the plane's point under the cursor as a target or an
// obstacle request. The cursor is put where slice_content_rects() + slice_geometry() (what the
// screenshot test uses) place a known point, so this also checks that geometry against
// ImGui's real layout. With a registered CT there are three views, the third along the needle.
TEST(Panels, ClicksOnSliceViewsPickTargetsAndObstacles) {
  ImGuiContext* ctx = ImGui::CreateContext();
  ImGuiIO& io = ImGui::GetIO();
  io.DisplaySize = ImVec2(1280.0f, 720.0f);
  io.DeltaTime = 1.0f / 60.0f;
  io.IniFilename = nullptr;
  unsigned char* pixels = nullptr;
  int w = 0, h = 0;
  io.Fonts->GetTexDataAsRGBA32(&pixels, &w, &h);
  Scenario scenario;
  scenario.targets.push_back(Target{"T", Eigen::Vector3d(0.0, 0.0, -0.04)});
  SessionStatus status;
  status.em_tip = Eigen::Vector3d(0.0, 0.0, -0.01);
  sim::Snapshot snapshot;
  snapshot.box_min = Eigen::Vector3d(-0.03, -0.03, -0.05);
  snapshot.box_max = Eigen::Vector3d(0.03, 0.03, 0.0);
  UiFrame f;
  f.status = &status;
  f.snapshot = &snapshot;
  f.scenario = &scenario;
  ImagingView imaging;
  f.imaging = &imaging;
  render::DrawOptions options;
  PanelLayout layout;
  const UiLayout l = compute_layout(1280.0f, 720.0f);
  // one click at world point p on view `v` of `views`: returns the frame's requests
  auto click = [&](int views, int v, const SlicePlane& plane, const Eigen::Vector3d& p, bool ctrl,
                   bool shift) {
    ImVec2 cmin[3], cmax[3];
    slice_content_rects(l, views, 13.0f, cmin, cmax);
    const SliceGeometry g = slice_geometry(cmin[v], cmax[v], 17.0f, snapshot.box_min, snapshot.box_max, plane);
    EXPECT_TRUE(g.ok);
    io.MousePos = g.to_px(plane.to_plane(p));
    io.KeyCtrl = ctrl;
    io.KeyShift = shift;
    PanelRequests r;
    for (int frame = 0; frame < 4; ++frame) {  // placed, hovered, pressed, released
      io.MouseDown[0] = frame == 2;
      ImGui::NewFrame();
      const PanelRequests got = draw_panels(f, options, layout);
      if (frame == 2) r = got;
      ImGui::Render();
    }
    return r;
  };
  const Eigen::Vector3d centre = scenario.targets.front().position;
  const double pixel = 60e-3 / 150.0;  // well above the picture's mm per pixel
  {
    SCOPED_TRACE("no mode, no modifier: nothing");
    const PanelRequests r = click(2, 0, axis_plane(1, centre), Eigen::Vector3d(0.01, 0.0, -0.02), false, false);
    EXPECT_FALSE(r.target);
    EXPECT_FALSE(r.obstacle);
  }
  {
    SCOPED_TRACE("Ctrl+click on the axial view: the target there");
    const Eigen::Vector3d p(0.01, 0.0, -0.02);
    const PanelRequests r = click(2, 0, axis_plane(1, centre), p, true, false);
    ASSERT_TRUE(r.target);
    EXPECT_LT((*r.target - p).norm(), pixel) << r.target->transpose();
    EXPECT_FALSE(r.obstacle);
  }
  {
    SCOPED_TRACE("obstacle mode on the sagittal view: a sphere of the tab's radius");
    imaging.pick = PickMode::Obstacle;
    imaging.obstacle_radius = 4e-3;
    const Eigen::Vector3d p(0.0, -0.012, -0.03);
    const PanelRequests r = click(2, 1, axis_plane(0, centre), p, false, false);
    ASSERT_TRUE(r.obstacle);
    EXPECT_LT((r.obstacle->centre - p).norm(), pixel) << r.obstacle->centre.transpose();
    EXPECT_DOUBLE_EQ(r.obstacle->radius, 4e-3);
    EXPECT_FALSE(r.target);
  }
  {
    SCOPED_TRACE("with a registered CT: three views, Shift+click on the one along the needle");
    auto image = std::make_shared<CtImage>();
    auto volume = std::make_shared<devices::CtVolume>();
    volume->dims = Eigen::Vector3i(2, 2, 2);
    volume->hu.assign(8, 40);
    image->volume = volume;
    image->registered = true;
    imaging.image = image;
    imaging.pick = PickMode::Off;
    int uploads = 0;
    imaging.upload = [&](int, int, int, const std::vector<uint8_t>&) {
      ++uploads;
      return reinterpret_cast<ImTextureID>(static_cast<intptr_t>(1));
    };
    const SlicePlane plane = needle_plane(scenario.procedure.entry_point, scenario.procedure.direction,
                                          status.em_tip, snapshot.needle_base.linear().col(0));
    const Eigen::Vector3d p = plane.to_world(-0.008, -0.025);
    const PanelRequests r = click(3, 2, plane, p, false, true);
    EXPECT_TRUE(layout.ct_views);
    ASSERT_TRUE(r.obstacle);
    EXPECT_LT((r.obstacle->centre - p).norm(), pixel) << r.obstacle->centre.transpose();
    EXPECT_GE(uploads, 3);  // each view uploaded its picture
    // the cache holds them while nothing changes; a new window/level resamples all three
    auto frames = [&](int n) {
      for (int frame = 0; frame < n; ++frame) {
        ImGui::NewFrame();
        draw_panels(f, options, layout);
        ImGui::Render();
      }
    };
    io.MousePos = ImVec2(5.0f, 5.0f);  // off the pictures (the hover line changes nothing)
    frames(2);
    const int settled = uploads;
    frames(2);
    EXPECT_EQ(uploads, settled);
    imaging.level = 100.0;
    frames(1);
    EXPECT_EQ(uploads, settled + 3);
  }
  ImGui::DestroyContext(ctx);
}

}  // namespace
}  // namespace acus::app
