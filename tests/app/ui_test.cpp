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
