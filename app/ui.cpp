#include "app/ui.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include "app/assistants.h"
#include "app/slice_view.h"
#include "render/colormap.h"
#include "sim/core/units.h"

// [SECTION] layout
// [SECTION] helpers
// [SECTION] left column: Procedure, Timing, Scene, Log
// [SECTION] right column: Controls, Forces
// [SECTION] 3D view overlays: labels, colour bar
// [SECTION] manual mode

namespace acus::app {

// ---------------------------------------------------------------------------------------------
// [SECTION] layout

UiLayout compute_layout(float width, float height) {
  UiLayout l;
  l.display = ImVec2(width, height);
  // narrow windows: the columns shrink before the centre disappears
  l.column = std::clamp(0.235f * width, 200.0f, 300.0f);
  const float m = l.margin;
  l.left_min = ImVec2(m, m);
  l.left_max = ImVec2(m + l.column, height - m);
  l.right_min = ImVec2(width - m - l.column, m);
  l.right_max = ImVec2(width - m, height - m);
  const float strip = std::clamp(0.36f * height, 200.0f, 320.0f);
  l.strip_min = ImVec2(l.left_max.x + l.gap, height - m - strip);
  l.strip_max = ImVec2(l.right_min.x - l.gap, height - m);
  l.view_min = ImVec2(l.left_max.x + l.gap, 0.0f);
  l.view_max = ImVec2(l.right_min.x - l.gap, l.strip_min.y - l.gap);
  return l;
}

void fit_camera_to_layout(const UiLayout& l, render::OrbitCamera& camera) {
  const float w = std::max(l.display.x, 1.0f);
  const float h = std::max(l.display.y, 1.0f);
  // NDC of the free area's centre (y up)
  camera.shift_x = std::clamp((l.view_min.x + l.view_max.x) / w - 1.0f, -0.8f, 0.8f);
  camera.shift_y = std::clamp(1.0f - (l.view_min.y + l.view_max.y) / h, -0.8f, 0.8f);
}

void frame_tissue(const UiLayout& l, const sim::Snapshot& s, render::OrbitCamera& camera) {
  fit_camera_to_layout(l, camera);
  const float w = std::max(l.display.x, 1.0f);
  const float h = std::max(l.display.y, 1.0f);
  // the free area's NDC half-sizes
  const float free_w = (l.view_max.x - l.view_min.x) / w;
  const float free_h = (l.view_max.y - l.view_min.y) / h;
  Eigen::Vector3d lo = s.box_min, hi = s.box_max;
  hi.z() += 0.15 * (hi.z() - lo.z());  // some needle above the surface
  camera.frame_box(lo, hi, w / h, free_w, free_h);
}

// ---------------------------------------------------------------------------------------------
// [SECTION] helpers

namespace {

// Height of a panel showing `lines` lines of text or table rows [px], from the style metrics.
float panel_height(float lines) {
  const ImGuiStyle& style = ImGui::GetStyle();
  return ImGui::GetFrameHeight() + 2.0f * style.WindowPadding.y +
         lines * ImGui::GetTextLineHeightWithSpacing() + 2.0f;
}

ImU32 to_imgui(const Eigen::Vector3f& c, float alpha = 1.0f) {
  return ImGui::GetColorU32(ImVec4(c.x(), c.y(), c.z(), alpha));
}

// Places the next window at (x, y) with the given size, the first time it appears or always.
void place(float x, float y, float w, float h, ImGuiCond cond) {
  ImGui::SetNextWindowPos(ImVec2(x, y), cond);
  ImGui::SetNextWindowSize(ImVec2(w, h), cond);
}

// One "label | value" row of a two-column table.
template <class... Args>
void row(const char* label, const char* format, Args... args) {
  ImGui::TableNextRow();
  ImGui::TableNextColumn();
  ImGui::TextUnformatted(label);
  ImGui::TableNextColumn();
  ImGui::Text(format, args...);
}

void row_missing(const char* label, const char* why) {
  ImGui::TableNextRow();
  ImGui::TableNextColumn();
  ImGui::TextUnformatted(label);
  ImGui::TableNextColumn();
  ImGui::TextDisabled("%s", why);
}

// Text with a dark shadow, for labels drawn over pictures.
void shadowed_text(ImDrawList* draw, ImVec2 at, ImU32 color, const char* text) {
  draw->AddText(ImVec2(at.x + 1.0f, at.y + 1.0f), IM_COL32(0, 0, 0, 220), text);
  draw->AddText(at, color, text);
}

const char* layer_name(const sim::Snapshot& s, int layer) {
  if (!s.topology || layer < 0 || layer >= static_cast<int>(s.topology->layer_names.size())) {
    return "outside";
  }
  return s.topology->layer_names[static_cast<size_t>(layer)].c_str();
}

// Rows of the Procedure panel, for its height, and of its teleoperation and score part.
constexpr float kProcedureLines = 11.5f;
constexpr float kAssistLines = 4.0f;  // the suggestion (up to 3 wrapped lines) and the robot
constexpr float kTeleopLines = 11.0f;

// The teleoperation state and the training score (issue 6), under the Procedure table.
void teleop_rows(const SessionStatus& status) {
  const TeleopView& t = status.teleop;
  const SessionScore& sc = status.score;
  ImGui::Separator();
  ImGui::TextDisabled("teleoperation");
  if (ImGui::BeginTable("teleop", 2, ImGuiTableFlags_SizingFixedFit)) {
    ImGui::TableSetupColumn("what", ImGuiTableColumnFlags_WidthFixed, 140.0f);
    ImGui::TableSetupColumn("value", ImGuiTableColumnFlags_WidthStretch);
    const std::string state(devices::to_string(t.state));
    row("safety", "%s%s", state.c_str(), t.pedal ? ", pedal down" : "");
    if (t.joints.size() >= 3 && t.robot == "needle-driver") {
      row("insert, roll, guide", "%.1f mm, %.0f deg, %.1f mm", units::to_mm(t.joints[0]),
          units::to_deg(t.joints[1]), units::to_mm(t.joints[2]));
    }
    row("master force", "%.2f N", t.master_force.norm());
    if (!t.fault.empty()) row("fault", "%s", t.fault.c_str());
    ImGui::EndTable();
  }
  ImGui::Separator();
  ImGui::TextDisabled("%s", t.recording.empty() ? "score" : "score (recording)");
  if (ImGui::BeginTable("score", 2, ImGuiTableFlags_SizingFixedFit)) {
    ImGui::TableSetupColumn("what", ImGuiTableColumnFlags_WidthFixed, 140.0f);
    ImGui::TableSetupColumn("value", ImGuiTableColumnFlags_WidthStretch);
    if (!sc.valid) {
      row_missing("targeting error", "no step yet");
    } else {
      row("targeting error", "%.2f mm", units::to_mm(sc.targeting_error));
      row("  across the axis", "%.2f mm", units::to_mm(sc.lateral_targeting_error));
      row("time engaged", "%.1f s", sc.time);
      row("peak force", "%.2f N", sc.peak_force);
      row("lateral tissue shift", "%.2f mm", units::to_mm(sc.lateral_displacement));
    }
    ImGui::EndTable();
  }
}
constexpr float kControlsLines = 20.0f;

// ---------------------------------------------------------------------------------------------
// [SECTION] left column: Procedure, Timing, Scene, Log

void procedure_panel(const UiFrame& f) {
  if (!ImGui::Begin("Procedure")) {
    ImGui::End();
    return;
  }
  const SessionStatus& status = *f.status;
  const sim::Snapshot& s = *f.snapshot;
  ImGui::TextUnformatted(status.scenario_name.empty() ? "(unnamed scenario)"
                                                      : status.scenario_name.c_str());
  ImGui::Separator();
  const auto& a = status.assistance;
  if (ImGui::BeginTable("procedure", 2, ImGuiTableFlags_SizingFixedFit)) {
    ImGui::TableSetupColumn("what", ImGuiTableColumnFlags_WidthFixed, 140.0f);
    ImGui::TableSetupColumn("value", ImGuiTableColumnFlags_WidthStretch);
    row("time, step", "%.2f s, %lld", status.time, static_cast<long long>(status.step));
    row("drive", "%s",
        status.mode == DriveMode::Manual       ? "manual (keyboard)"
        : status.mode == DriveMode::Assisted   ? "assisted (keyboard + suggestion)"
        : status.mode == DriveMode::Autonomous ? "autonomous (robot executes)"
        : status.mode == DriveMode::Teleop ? (status.teleop.operator_kind == "virtual"
                                                  ? "teleop (virtual master)"
                                                  : "teleop (scripted)")
                                           : "demo (scripted)");
    row("assistant", "%s", status.assistant_method.c_str());
    row("insertion depth", "%.1f mm", units::to_mm(status.insertion_depth));
    row("target depth", "%.1f mm", units::to_mm(status.target_depth));
    if (a.valid) {
      row("tip-target distance", "%.2f mm", units::to_mm(a.tip_target_distance));
      row("predicted miss", "%.2f mm", units::to_mm(a.predicted_miss));
    } else {
      row_missing("tip-target distance", "no tip reading yet");
      row_missing("predicted miss", "no tip reading yet");
    }
    row("tip in", "%s%s", layer_name(s, s.tip_layer), s.tip_contact ? " (contact)" : "");
    const Eigen::Vector3d& fb = s.base_force;
    row("base force", "%.2f N", fb.norm());
    if (s.events.empty()) {
      row_missing("last event", "none yet");
    } else {
      const sim::SimEvent& e = s.events.back();
      row("last event", "%s at %.1f mm", e.kind.c_str(), units::to_mm(e.depth_m));
    }
    ImGui::EndTable();
  }
  // the assistant's instruction and what the robot does with it (wrapped: they are long)
  if (a.valid && a.stale) {
    ImGui::TextColored(ImVec4(1.0f, 0.75f, 0.3f, 1.0f), "assistance stale: no fresh tip reading");
  } else if (a.valid && !a.suggestion.text.empty()) {
    ImGui::PushStyleColor(ImGuiCol_Text, ImVec4(0.45f, 1.0f, 0.55f, 1.0f));
    ImGui::TextWrapped("suggestion: %s", a.suggestion.text.c_str());
    ImGui::PopStyleColor();
  }
  if (!status.execution.what.empty() &&
      (status.mode == DriveMode::Autonomous || status.mode == DriveMode::Assisted)) {
    ImGui::PushStyleColor(ImGuiCol_Text, ImGui::GetStyleColorVec4(ImGuiCol_TextDisabled));
    ImGui::TextWrapped("robot: %s", status.execution.what.c_str());
    ImGui::PopStyleColor();
  }
  if (status.teleop.enabled) teleop_rows(status);
  for (const auto& w : a.warnings) {
    ImGui::TextColored(ImVec4(1.0f, 0.75f, 0.3f, 1.0f), "%s", w.c_str());
  }
  if (s.paused && !s.problem.empty()) {
    ImGui::TextColored(ImVec4(1.0f, 0.4f, 0.3f, 1.0f), "paused: %s", s.problem.c_str());
  }
  ImGui::End();
}

void timing_panel(const UiFrame& f) {
  if (!ImGui::Begin("Timing")) {
    ImGui::End();
    return;
  }
  const sim::Snapshot& s = *f.snapshot;
  const ImGuiTableFlags flags =
      ImGuiTableFlags_SizingStretchProp | ImGuiTableFlags_RowBg | ImGuiTableFlags_BordersInnerH;
  if (ImGui::BeginTable("stages", 3, flags)) {
    ImGui::TableSetupColumn("stage");
    ImGui::TableSetupColumn("ms");
    ImGui::TableSetupColumn("share");
    ImGui::TableHeadersRow();
    for (const auto& st : s.stages) {
      ImGui::TableNextRow();
      ImGui::TableNextColumn();
      ImGui::TextUnformatted(st.name);
      ImGui::TableNextColumn();
      ImGui::Text("%.2f", st.seconds / units::kMs);
      ImGui::TableNextColumn();
      ImGui::Text("%3.0f%%", s.step_seconds > 0.0 ? 100.0 * st.seconds / s.step_seconds : 0.0);
    }
    if (s.stages.empty()) {
      ImGui::TableNextRow();
      ImGui::TableNextColumn();
      ImGui::TextDisabled("(no step yet)");
    }
    ImGui::EndTable();
  }
  // the whole step, the step rate it would allow if nothing else ran, and the pace achieved
  const double ms = s.step_seconds / units::kMs;
  if (s.step_seconds >= 1e-5) {
    ImGui::Text("step %.2f ms: up to %.0f Hz", ms, 1.0 / s.step_seconds);
  } else {
    ImGui::TextUnformatted("step < 0.01 ms");
  }
  if (f.real_time_factor > 0.0) {
    ImGui::Text("real-time factor %.2f", f.real_time_factor);
  } else {
    ImGui::TextDisabled("real-time factor: not running");
  }
  ImGui::Text("constraints %d rows, %d sweeps%s", s.constraint_rows, s.constraint_iterations,
              s.constraint_converged ? "" : " (capped)");
  ImGui::Text("CG %d it., residual %.1e", s.cg_iterations, s.tissue_residual);
  ImGui::End();
}

void scene_panel(const UiFrame& f, const render::DrawOptions& options) {
  if (!ImGui::Begin("Scene")) {
    ImGui::End();
    return;
  }
  const sim::Snapshot& s = *f.snapshot;
  const sim::SurfaceTopology* topo = s.topology.get();
  const double height = s.box_max.z() - s.box_min.z();
  const std::vector<sim::Material>* materials =
      f.scenario ? &f.scenario->model.layers : nullptr;
  if (topo != nullptr && !topo->layer_names.empty()) {
    const ImGuiTableFlags flags = ImGuiTableFlags_SizingFixedFit | ImGuiTableFlags_RowBg;
    if (ImGui::BeginTable("layers", 4, flags)) {
      ImGui::TableSetupColumn("layer", ImGuiTableColumnFlags_WidthStretch);
      ImGui::TableSetupColumn("mm");
      ImGui::TableSetupColumn("E kPa");
      ImGui::TableSetupColumn("punct. N");
      ImGui::TableHeadersRow();
      const size_t n = topo->layer_names.size();
      for (size_t l = 0; l < n; ++l) {
        const double top = l < topo->layer_top_depth.size() ? topo->layer_top_depth[l] : 0.0;
        const double bottom =
            l < topo->layer_bottom_depth.size() ? topo->layer_bottom_depth[l] : height;
        ImGui::TableNextRow();
        ImGui::TableNextColumn();
        const Eigen::Vector3f c = render::layer_color(options, *topo, static_cast<int>(l));
        ImGui::PushID(static_cast<int>(l));
        ImGui::ColorButton("##swatch", ImVec4(c.x(), c.y(), c.z(), 1.0f),
                           ImGuiColorEditFlags_NoTooltip | ImGuiColorEditFlags_NoBorder,
                           ImVec2(ImGui::GetTextLineHeight(), ImGui::GetTextLineHeight()));
        ImGui::PopID();
        ImGui::SameLine();
        ImGui::TextUnformatted(topo->layer_names[l].c_str());
        ImGui::TableNextColumn();
        ImGui::Text("%.0f-%.0f", units::to_mm(top), units::to_mm(bottom));
        ImGui::TableNextColumn();
        if (materials && l < materials->size()) {
          ImGui::Text("%.0f", units::to_kpa((*materials)[l].young_modulus));
          ImGui::TableNextColumn();
          ImGui::Text("%.2f", (*materials)[l].puncture_force);
        } else {
          ImGui::TextDisabled("-");
          ImGui::TableNextColumn();
          ImGui::TextDisabled("-");
        }
      }
      ImGui::EndTable();
    }
  } else {
    ImGui::TextDisabled("no tissue");
  }
  const Eigen::Vector3d size = s.box_max - s.box_min;
  ImGui::Text("block %.0f x %.0f x %.0f mm, %zu nodes", units::to_mm(size.x()),
              units::to_mm(size.y()), units::to_mm(size.z()), s.nodes.size());
  if (topo != nullptr && options.max_surface_triangles > 0 &&
      topo->triangles.size() > options.max_surface_triangles) {
    // a huge mesh: the 3D view draws a vertex-clustered surface (render/decimate.h)
    ImGui::TextColored(ImVec4(1.0f, 0.8f, 0.3f, 1.0f), "3D view decimated (%zuk triangles)",
                       (topo->triangles.size() + 500) / 1000);
  }
  ImGui::Text("needle %.2f mm, %zu nodes", units::to_mm(2.0 * static_cast<double>(s.needle_radius)),
              s.needle.size());
  ImGui::End();
}

void log_panel(const SessionStatus& status) {
  if (!ImGui::Begin("Log")) {
    ImGui::End();
    return;
  }
  ImGui::BeginChild("lines");
  for (const auto& line : status.log) {
    const bool warning = line.rfind("warning", 0) == 0 || line.rfind("error", 0) == 0;
    if (warning) ImGui::PushStyleColor(ImGuiCol_Text, ImVec4(1.0f, 0.75f, 0.3f, 1.0f));
    ImGui::TextWrapped("%s", line.c_str());
    if (warning) ImGui::PopStyleColor();
  }
  // follow the newest line unless the user scrolled up
  if (ImGui::GetScrollY() >= ImGui::GetScrollMaxY() - 1.0f) ImGui::SetScrollHereY(1.0f);
  ImGui::EndChild();
  ImGui::End();
}

// ---------------------------------------------------------------------------------------------
// [SECTION] right column: Controls, Forces

// A line plot of y against x in the rectangle [p0, p1) with axis labels, and vertical markers
// at `marks` (labelled).
struct Series {
  std::vector<ImVec2> points;  // (x, y) in plot units
  ImU32 color = 0;
  const char* name = "";
};

void plot(ImDrawList* draw, ImVec2 p0, ImVec2 p1, const std::vector<Series>& series,
          const std::vector<std::pair<float, std::string>>& marks, float x_max, const char* x_unit,
          const char* y_unit) {
  const float left = 34.0f, bottom = 16.0f;  // room for the tick labels
  const ImVec2 a(p0.x + left, p0.y + 2.0f), b(p1.x - 4.0f, p1.y - bottom);
  draw->AddRectFilled(a, b, IM_COL32(20, 22, 26, 255));
  draw->AddRect(a, b, IM_COL32(90, 95, 105, 255));
  float y_lo = 0.0f, y_hi = 0.0f;
  for (const Series& s : series) {
    for (const ImVec2& p : s.points) {
      y_lo = std::min(y_lo, p.y);
      y_hi = std::max(y_hi, p.y);
    }
  }
  // float to double: a hair less, so that 0.1f rounds to the nice 0.1 and not to 0.15
  auto nice = [](float v) { return static_cast<float>(render::nice_ceiling(v * (1.0 - 1e-6))); };
  y_hi = nice(std::max(y_hi, 0.1f));
  if (y_lo < 0.0f) y_lo = -nice(-y_lo);
  x_max = nice(std::max(x_max, 1e-3f));
  auto to_px = [&](ImVec2 p) {
    return ImVec2(a.x + (b.x - a.x) * p.x / x_max,
                  b.y - (b.y - a.y) * (p.y - y_lo) / std::max(y_hi - y_lo, 1e-6f));
  };
  // grid and labels: zero line, the top, and the x range
  const ImU32 label = IM_COL32(170, 175, 185, 255);
  char text[32];
  if (y_lo < 0.0f) draw->AddLine(to_px({0, 0}), to_px({x_max, 0}), IM_COL32(70, 75, 85, 255));
  std::snprintf(text, sizeof(text), "%g", static_cast<double>(y_hi));
  draw->AddText(ImVec2(p0.x, a.y - 2.0f), label, text);
  std::snprintf(text, sizeof(text), "%g", static_cast<double>(y_lo));
  draw->AddText(ImVec2(p0.x, b.y - ImGui::GetFontSize()), label, text);
  draw->AddText(ImVec2(p0.x, 0.5f * (a.y + b.y) - 0.5f * ImGui::GetFontSize()), label, y_unit);
  draw->AddText(ImVec2(a.x, b.y + 1.0f), label, "0");
  std::snprintf(text, sizeof(text), "%g %s", static_cast<double>(x_max), x_unit);
  draw->AddText(ImVec2(b.x - ImGui::CalcTextSize(text).x, b.y + 1.0f), label, text);
  draw->PushClipRect(a, b, true);
  // puncture marks: dashed verticals, labels near the bottom (staggered so neighbours part)
  int index = 0;
  for (const auto& [x, name] : marks) {
    const ImVec2 top = to_px({x, y_hi}), low = to_px({x, y_lo});
    for (float y = top.y; y < low.y; y += 7.0f) {
      draw->AddLine(ImVec2(top.x, y), ImVec2(top.x, std::min(y + 4.0f, low.y)),
                    IM_COL32(255, 90, 70, 255), 2.0f);
    }
    const float ly = low.y - (2.0f + static_cast<float>(index % 2)) * ImGui::GetFontSize();
    const float tw = ImGui::CalcTextSize(name.c_str()).x;
    const float lx = top.x + 3.0f + tw <= b.x ? top.x + 3.0f : top.x - 3.0f - tw;
    draw->AddText(ImVec2(lx, ly), IM_COL32(255, 140, 120, 255), name.c_str());
    ++index;
  }
  for (const Series& s : series) {
    if (s.points.size() < 2) continue;
    std::vector<ImVec2> px(s.points.size());
    std::transform(s.points.begin(), s.points.end(), px.begin(), to_px);
    draw->AddPolyline(px.data(), static_cast<int>(px.size()), s.color, 0, 1.5f);
  }
  draw->PopClipRect();
  // legend, top right
  float x = b.x - 4.0f;
  for (auto it = series.rbegin(); it != series.rend(); ++it) {
    x -= ImGui::CalcTextSize(it->name).x;
    draw->AddText(ImVec2(x, a.y + 2.0f), it->color, it->name);
    x -= 10.0f;
  }
}

void forces_contents(const UiFrame& f) {
  const SessionStatus& status = *f.status;
  const sim::Snapshot& s = *f.snapshot;
  const Eigen::Vector3d& fb = s.base_force;
  ImGui::Text("base force %.2f N  (%.2f, %.2f, %.2f)", fb.norm(), fb.x(), fb.y(), fb.z());
  Series axial_t{{}, IM_COL32(250, 210, 80, 255), "axial"};
  Series lateral_t{{}, IM_COL32(90, 200, 250, 255), "lateral"};
  Series axial_d = axial_t, lateral_d = lateral_t;
  float t_max = 1.0f, d_max = 10.0f;  // [s], [mm]
  for (const ForceSample& fs : status.forces) {
    const float t = static_cast<float>(fs.time);
    const float d = static_cast<float>(units::to_mm(fs.depth));
    axial_t.points.push_back({t, static_cast<float>(fs.axial)});
    lateral_t.points.push_back({t, static_cast<float>(fs.lateral)});
    // against depth: only while inside (depth > 0), in the order they came
    if (fs.depth > 0.0) {
      axial_d.points.push_back({d, static_cast<float>(fs.axial)});
      lateral_d.points.push_back({d, static_cast<float>(fs.lateral)});
    }
    t_max = std::max(t_max, t);
    d_max = std::max(d_max, d);
  }
  std::vector<std::pair<float, std::string>> marks_t, marks_d;
  for (const sim::SimEvent& e : s.events) {
    if (e.kind != "puncture") continue;
    const std::string name = e.layer_name.empty() ? "P" : e.layer_name.substr(0, 12);
    marks_t.push_back({static_cast<float>(e.t_s), name});
    marks_d.push_back({static_cast<float>(units::to_mm(e.depth_m)), name});
  }
  ImDrawList* draw = ImGui::GetWindowDrawList();
  const float w = ImGui::GetContentRegionAvail().x;
  const float h = std::max(60.0f, 0.5f * (ImGui::GetContentRegionAvail().y - 2.0f * ImGui::GetTextLineHeightWithSpacing()));
  ImGui::TextDisabled("against time (puncture events dashed)");
  ImVec2 p = ImGui::GetCursorScreenPos();
  plot(draw, p, ImVec2(p.x + w, p.y + h), {axial_t, lateral_t}, marks_t, t_max, "s", "N");
  ImGui::Dummy(ImVec2(w, h));
  ImGui::TextDisabled("against insertion depth");
  p = ImGui::GetCursorScreenPos();
  plot(draw, p, ImVec2(p.x + w, p.y + h), {axial_d, lateral_d}, marks_d, d_max, "mm", "N");
  ImGui::Dummy(ImVec2(w, h));
}

// The simulated sensors (issue 6 item 5) and the device loop.
void devices_contents(const UiFrame& f) {
  const DevicesView& d = f.status->devices;
  const float wv = 150.0f;
  if (ImGui::BeginTable("devices", 2, ImGuiTableFlags_SizingFixedFit)) {
    ImGui::TableSetupColumn("what", ImGuiTableColumnFlags_WidthFixed, wv);
    ImGui::TableSetupColumn("value", ImGuiTableColumnFlags_WidthStretch);
    row("EM tracker", "%.0f Hz, noise %.2f mm RMS", d.em_rate, units::to_mm(d.em_noise_rms));
    if (d.em_last_time >= 0.0) {
      row("  frames", "%lld (tip missing in %lld)", static_cast<long long>(d.em_frames),
          static_cast<long long>(d.em_tip_missing));
      row("  last frame", "%.0f ms ago", 1e3 * std::max(0.0, f.status->time - d.em_last_time));
      row("  tip sensor", "%s", d.em_tip_status.c_str());
      std::string refs;
      for (const std::string& r : d.em_references) refs += (refs.empty() ? "" : ", ") + r;
      row("  references", "%s", refs.empty() ? "none" : refs.c_str());
    } else {
      row_missing("  frames", "none yet");
    }
    if (d.tip_source != DevicesView{}.tip_source) {
      // the ultrasound probe's detection, or an external tracker over OpenIGTLink
      // (app/igtl_session.h), measures the tip
      row("tip source", "%s", d.tip_source.c_str());
      if (d.us_frames > 0) {
        row("  frames", "%lld, tip found in %lld", static_cast<long long>(d.us_frames),
            static_cast<long long>(d.us_found));
        row("  error (truth)", "%.2f mm mean", units::to_mm(d.us_error_mean));
      } else if (d.external_tip_time >= 0.0) {
        row("  poses", "%lld, last %.0f ms ago", static_cast<long long>(d.external_tip_samples),
            1e3 * std::max(0.0, f.status->time - d.external_tip_time));
      } else if (d.tip_source.rfind("OpenIGTLink", 0) == 0) {
        row_missing("  poses", "none since the reset");
      }
    }
    row("force sensor", "%.0f Hz, %llu readings", d.ft_rate,
        static_cast<unsigned long long>(d.ft_samples));
    if (d.has_ft) {
      const Eigen::Vector3d& F = d.ft.force;
      row("  force", "%.2f N (%.2f, %.2f, %.2f)", F.norm(), F.x(), F.y(), F.z());
      row("  bias now", "%.3f N", d.ft_bias.norm());
      row("  saturated", "%llu readings", static_cast<unsigned long long>(d.ft_saturated));
    } else {
      row_missing("  force", "no reading yet");
    }
    const TeleopView& t = f.status->teleop;
    if (t.enabled) {
      row("device ticks", "%lld (%s, %s)", static_cast<long long>(t.ticks),
          d.device_thread ? "own thread" : "lock-step", t.robot.c_str());
      row("  commands", "%llu applied, %llu clamped", static_cast<unsigned long long>(t.commands_applied),
          static_cast<unsigned long long>(t.clamped_commands));
      row("  watchdog trips", "%llu", static_cast<unsigned long long>(t.watchdog_trips));
      if (d.device_thread) {
        // the 1 kHz loop's own period measurement (devices/device_loop.h)
        const devices::DeviceLoopStats& l = d.loop;
        row("  scheduler", "%s", l.realtime ? "SCHED_FIFO" : "normal (no SCHED_FIFO)");
        if (l.period.count > 0) {
          row("  period p50/p99", "%.3f / %.3f ms", 1e3 * l.period.p50, 1e3 * l.period.p99);
          row("  p99.9 / max", "%.3f / %.3f ms", 1e3 * l.period.p999, 1e3 * l.period.max);
          row("  late > 1 ms", "%llu / %llu (%llu skipped)",
              static_cast<unsigned long long>(l.late), static_cast<unsigned long long>(l.ticks),
              static_cast<unsigned long long>(l.skipped));
        } else {
          row_missing("  period", "no ticks yet");
        }
      }
    }
    ImGui::EndTable();
  }
  if (f.status->teleop.enabled && !d.device_thread) {
    ImGui::TextDisabled("Lock-step: the device ticks run with the simulation");
    ImGui::TextDisabled("steps (reproducible: recordings, headless runs);");
    ImGui::TextDisabled("the GUI window runs them on their own 1 kHz thread.");
  }
}

// The CT scans and the registration from them (issue 8), window/level, picking on slices.
void imaging_contents(const UiFrame& f, PanelRequests& r) {
  ImagingView& v = *f.imaging;
  if (v.can_scan) {
    const float bw = (ImGui::GetContentRegionAvail().x - ImGui::GetStyle().ItemSpacing.x) / 2.0f;
    if (v.busy) ImGui::BeginDisabled();
    if (ImGui::Button("scan pre-op", ImVec2(bw, 0.0f))) r.scan_preop = true;
    ImGui::SameLine();
    if (ImGui::Button("scan now", ImVec2(bw, 0.0f))) r.scan_now = true;
    if (v.busy) ImGui::EndDisabled();
    if (v.busy) {
      char overlay[64];
      std::snprintf(overlay, sizeof(overlay), "%s %.0f%%", v.stage.c_str(), 100.0 * v.progress);
      ImGui::ProgressBar(static_cast<float>(v.progress), ImVec2(-60.0f, 0.0f), overlay);
      ImGui::SameLine();
      if (ImGui::SmallButton("cancel")) r.cancel_scan = true;
    }
  }
  const CtImage* im = v.image.get();
  if (!im) {
    ImGui::TextDisabled("no CT yet: the slices show the FE section");
  } else {
    if (ImGui::BeginTable("ct", 2, ImGuiTableFlags_SizingFixedFit)) {
      ImGui::TableSetupColumn("what", ImGuiTableColumnFlags_WidthFixed, 110.0f);
      ImGui::TableSetupColumn("value", ImGuiTableColumnFlags_WidthStretch);
      row("scan", "%s (%.1f s)", im->label.c_str(), im->seconds);
      if (im->volume) {
        const devices::CtVolume& vol = *im->volume;
        row("  voxels", "%dx%dx%d, %.2f mm", vol.dims.x(), vol.dims.y(), vol.dims.z(),
            units::to_mm(vol.spacing.x()));
      }
      row("markers", "%d of %d", im->markers_found, im->markers_expected);
      if (im->registered) {
        row("ICP RMS (12)", "%.3f mm, %d it.", units::to_mm(im->icp_rms), im->icp_iterations);
      }
      ImGui::EndTable();
    }
    if (!im->error.empty()) {
      ImGui::PushStyleColor(ImGuiCol_Text, ImVec4(1.0f, 0.75f, 0.3f, 1.0f));
      ImGui::TextWrapped("%s", im->error.c_str());
      ImGui::PopStyleColor();
    }
  }
  ImGui::Separator();
  ImGui::PushItemWidth(ImGui::GetContentRegionAvail().x - 100.0f);
  float level = static_cast<float>(v.level), window = static_cast<float>(v.window);
  if (ImGui::SliderFloat("level HU", &level, -1000.0f, 3000.0f, "%.0f")) v.level = level;
  if (ImGui::SliderFloat("window HU", &window, 10.0f, 4000.0f, "%.0f", ImGuiSliderFlags_Logarithmic)) {
    v.window = window;
  }
  ImGui::PopItemWidth();
  if (ImGui::SmallButton("soft tissue")) {
    v.level = 40.0;
    v.window = 400.0;
  }
  ImGui::SameLine();
  if (ImGui::SmallButton("bone")) {
    v.level = 500.0;
    v.window = 2000.0;
  }
  ImGui::SameLine();
  ImGui::Checkbox("truth (debug)", &v.show_truth);
  int pick = static_cast<int>(v.pick);
  ImGui::TextUnformatted("click");
  ImGui::SameLine();
  ImGui::RadioButton("off", &pick, 0);
  ImGui::SameLine();
  ImGui::RadioButton("target", &pick, 1);
  ImGui::SameLine();
  ImGui::RadioButton("obstacle", &pick, 2);
  v.pick = static_cast<PickMode>(pick);
  float radius = static_cast<float>(units::to_mm(v.obstacle_radius));
  ImGui::PushItemWidth(ImGui::GetContentRegionAvail().x - 130.0f);
  if (ImGui::SliderFloat("radius mm", &radius, 0.5f, 15.0f, "%.1f")) v.obstacle_radius = radius * units::kMm;
  ImGui::PopItemWidth();
  ImGui::SameLine();
  if (ImGui::SmallButton("clear")) r.clear_obstacles = true;
  ImGui::TextDisabled("Ctrl/Shift+click: target/obstacle");
}

void forces_panel(const UiFrame& f, PanelRequests& r) {
  if (!ImGui::Begin("Forces")) {
    ImGui::End();
    return;
  }
  if (ImGui::BeginTabBar("right tabs")) {
    if (ImGui::BeginTabItem("Forces")) {
      forces_contents(f);
      ImGui::EndTabItem();
    }
    if (ImGui::BeginTabItem("Devices", nullptr,
                            f.devices_tab ? ImGuiTabItemFlags_SetSelected : ImGuiTabItemFlags_None)) {
      devices_contents(f);
      ImGui::EndTabItem();
    }
    if (f.imaging &&
        ImGui::BeginTabItem("Imaging", nullptr,
                            f.imaging_tab ? ImGuiTabItemFlags_SetSelected : ImGuiTabItemFlags_None)) {
      imaging_contents(f, r);
      ImGui::EndTabItem();
    }
    ImGui::EndTabBar();
  }
  ImGui::End();
}

}  // namespace

// Below this size (a minimised or tiny window) the panels are not drawn [px].
constexpr float kMinDisplay = 120.0f;

PanelRequests draw_panels(const UiFrame& f, const render::DrawOptions& options, PanelLayout& layout) {
  PanelRequests requests;
  const ImVec2 display = ImGui::GetIO().DisplaySize;
  if (display.x < kMinDisplay || display.y < kMinDisplay) return requests;
  const UiLayout l = compute_layout(display.x, display.y);
  const sim::Snapshot& s = *f.snapshot;
  PanelLayout now;
  now.stages = std::max<size_t>(s.stages.size(), 1);
  now.layers = s.topology ? s.topology->layer_names.size() : 1;
  now.warnings = f.status->assistance.warnings.size();
  now.teleop = f.status->teleop.enabled;
  const auto& as = f.status->assistance;
  now.assisting = (as.valid && (as.stale || !as.suggestion.text.empty())) ||
                  f.status->mode == DriveMode::Autonomous || f.status->mode == DriveMode::Assisted;
  const bool ct = f.imaging && f.imaging->has_ct();
  now.ct_views = ct;
  now.display_width = display.x;
  now.display_height = display.y;
  const ImGuiCond cond = now == layout ? ImGuiCond_FirstUseEver : ImGuiCond_Always;
  layout = now;

  // left column, heights fitted to the content; the Log takes the rest
  const float procedure = panel_height(kProcedureLines + static_cast<float>(now.warnings) +
                                       (now.teleop ? kTeleopLines : 0.0f) +
                                       (now.assisting ? kAssistLines : 0.0f));
  const float timing = panel_height(5.5f + static_cast<float>(now.stages));
  const float scene = panel_height(3.5f + static_cast<float>(now.layers));
  float y = l.left_min.y;
  const float x = l.left_min.x, w = l.column;
  place(x, y, w, procedure, cond);
  procedure_panel(f);
  y += procedure + l.gap;
  place(x, y, w, timing, cond);
  timing_panel(f);
  y += timing + l.gap;
  place(x, y, w, scene, cond);
  scene_panel(f, options);
  y += scene + l.gap;
  place(x, y, w, std::max(panel_height(2.0f), l.left_max.y - y), cond);
  log_panel(*f.status);

  // right column: Forces under Controls
  const float controls = panel_height(kControlsLines + (f.igtl ? 2.0f : 0.0f));
  const float fy = l.right_min.y + controls + l.gap;
  place(l.right_min.x, fy, l.column, std::max(panel_height(6.0f), l.right_max.y - fy), cond);
  forces_panel(f, requests);

  // bottom strip: the slice views through the target (or the entry point's axis)
  Eigen::Vector3d centre = s.needle_tip;
  if (f.scenario) {
    centre = f.status->target_moved       ? f.status->target
             : f.scenario->targets.empty() ? f.scenario->procedure.entry_point
                                           : f.scenario->targets.front().position;
  }
  // without CT the simulation's fiducials; with it what the devices measured (slice_view.h)
  const std::vector<render::Marker> markers =
      !f.scenario ? std::vector<render::Marker>{}
      : ct        ? measured_markers(*f.scenario, *f.status, s)
                  : session_markers(*f.scenario, *f.status, s);
  const std::vector<render::PathOverlay> paths =
      f.scenario ? session_paths(*f.scenario, *f.status) : std::vector<render::PathOverlay>{};
  const int views = ct ? 3 : 2;
  const float sw = (l.strip_max.x - l.strip_min.x - static_cast<float>(views - 1) * l.gap) / views;
  const float sh = l.strip_max.y - l.strip_min.y;
  char axis[48];
  auto take = [&](std::optional<SlicePick> pick) {
    if (!pick) return;
    if (pick->mode == PickMode::Target) requests.target = pick->point;
    if (pick->mode == PickMode::Obstacle) {
      requests.obstacle = guidance::ObstacleSphere{pick->point, f.imaging ? f.imaging->obstacle_radius : 3e-3};
    }
  };
  place(l.strip_min.x, l.strip_min.y, sw, sh, cond);
  std::snprintf(axis, sizeof(axis), "y = %.1f mm", units::to_mm(centre.y()));
  take(draw_slice_view("Axial", axis, f, options, axis_plane(1, centre), 0, markers, paths));
  place(l.strip_min.x + sw + l.gap, l.strip_min.y, sw, sh, cond);
  std::snprintf(axis, sizeof(axis), "x = %.1f mm", units::to_mm(centre.x()));
  take(draw_slice_view("Sagittal", axis, f, options, axis_plane(0, centre), 1, markers, paths));
  if (ct && f.scenario) {
    // the plane of the insertion axis and the measured needle (entry to the EM tip)
    const ProcedureParams& p = f.scenario->procedure;
    const SlicePlane plane =
        needle_plane(p.entry_point, p.direction, f.status->em_tip, s.needle_base.linear().col(0));
    const double azimuth = units::to_deg(std::atan2(plane.right.y(), plane.right.x()));
    std::snprintf(axis, sizeof(axis), "%.0f deg", azimuth);
    place(l.strip_min.x + 2.0f * (sw + l.gap), l.strip_min.y, sw, sh, cond);
    take(draw_slice_view("Needle", axis, f, options, plane, 2, markers, paths));
  }
  return requests;
}

void slice_content_rects(const UiLayout& l, int views, float font_size, ImVec2* min, ImVec2* max) {
  const ImGuiStyle style;  // the defaults (the app changes roundings only)
  const float sw = (l.strip_max.x - l.strip_min.x - static_cast<float>(views - 1) * l.gap) / views;
  const float title = font_size + 2.0f * style.FramePadding.y;
  for (int v = 0; v < views; ++v) {
    const float x = l.strip_min.x + static_cast<float>(v) * (sw + l.gap);
    min[v] = ImVec2(x + style.WindowPadding.x, l.strip_min.y + title + style.WindowPadding.y);
    max[v] = ImVec2(x + sw - style.WindowPadding.x, l.strip_max.y - style.WindowPadding.y);
  }
}

ControlRequests draw_controls(const UiFrame& f, render::DrawOptions& options) {
  ControlRequests r;
  const ImVec2 display = ImGui::GetIO().DisplaySize;
  if (display.x < kMinDisplay || display.y < kMinDisplay) return r;
  const UiLayout l = compute_layout(display.x, display.y);
  place(l.right_min.x, l.right_min.y, l.column, panel_height(kControlsLines + (f.igtl ? 2.0f : 0.0f)),
        ImGuiCond_Always);
  if (!ImGui::Begin("Controls", nullptr, ImGuiWindowFlags_NoResize)) {
    ImGui::End();
    return r;
  }
  const float bw = (ImGui::GetContentRegionAvail().x - 2.0f * ImGui::GetStyle().ItemSpacing.x) / 3.0f;
  if (ImGui::Button(f.running ? "Pause" : "Start", ImVec2(bw, 0.0f))) r.toggle_running = true;
  ImGui::SameLine();
  if (f.running) ImGui::BeginDisabled();
  if (ImGui::Button("Step", ImVec2(bw, 0.0f))) r.step = true;
  if (f.running) ImGui::EndDisabled();
  ImGui::SameLine();
  if (ImGui::Button("Reset", ImVec2(bw, 0.0f))) r.reset = true;
  ImGui::Text("%s, UI %.0f Hz", f.running ? "running" : "paused",
              static_cast<double>(ImGui::GetIO().Framerate));
  const DriveMode dm = f.status->mode;
  int mode = dm == DriveMode::Manual       ? 1
             : dm == DriveMode::Teleop     ? 2
             : dm == DriveMode::Assisted   ? 3
             : dm == DriveMode::Autonomous ? 4
                                           : 0;
  ImGui::TextUnformatted("drive");
  ImGui::SameLine();
  if (ImGui::RadioButton("demo", &mode, 0)) r.mode = DriveMode::Scripted;
  ImGui::SameLine();
  if (ImGui::RadioButton("manual", &mode, 1)) r.mode = DriveMode::Manual;
  ImGui::SameLine();
  if (ImGui::RadioButton("assisted", &mode, 3)) r.mode = DriveMode::Assisted;
  ImGui::Dummy(ImVec2(ImGui::CalcTextSize("drive").x, 0.0f));
  if (ImGui::RadioButton("auto", &mode, 4)) r.mode = DriveMode::Autonomous;
  const TeleopView& tv = f.status->teleop;
  if (tv.enabled) {
    // teleoperation starts from the start pose: only at step 0 (after Reset)
    ImGui::SameLine();
    const bool can = f.status->step == 0 || f.status->mode == DriveMode::Teleop;
    if (!can) ImGui::BeginDisabled();
    if (ImGui::RadioButton("teleop", &mode, 2)) r.mode = DriveMode::Teleop;
    if (!can) ImGui::EndDisabled();
  }
  // the steering assistant (issue 7): picking another one restarts the session
  const std::vector<std::string>& methods = assistant_methods();
  int method = 0;
  for (size_t i = 0; i < methods.size(); ++i) {
    if (methods[i] == f.status->assistant_method) method = static_cast<int>(i);
  }
  ImGui::PushItemWidth(ImGui::GetContentRegionAvail().x - 75.0f);
  const auto getter = [](void* data, int i, const char** out) {
    *out = (*static_cast<const std::vector<std::string>*>(data))[static_cast<size_t>(i)].c_str();
    return true;
  };
  if (ImGui::Combo("assistant", &method, getter,
                   const_cast<void*>(static_cast<const void*>(&methods)),
                   static_cast<int>(methods.size())) &&
      methods[static_cast<size_t>(method)] != f.status->assistant_method) {
    r.assistant = methods[static_cast<size_t>(method)];
  }
  ImGui::PopItemWidth();
  if (dm == DriveMode::Assisted || dm == DriveMode::Manual) {
    const auto& sug = f.status->assistance.suggestion;
    const bool can = f.status->assistance.valid && !f.status->assistance.stale && sug.any &&
                     !f.status->execution.active;
    if (!can) ImGui::BeginDisabled();
    if (ImGui::Button("apply suggestion (Enter)")) r.apply_suggestion = true;
    if (!can) ImGui::EndDisabled();
  }
  if (tv.enabled) {
    // recording of the teleoperated session (issue 6 item 6; `acus replay FILE` plays it)
    if (tv.recording.empty()) {
      if (ImGui::SmallButton("record")) r.record = true;
    } else {
      if (ImGui::SmallButton("stop recording")) r.record = false;
      ImGui::SameLine();
      ImGui::TextDisabled("%s", tv.recording.c_str());
    }
  }
  if (f.igtl) {
    // OpenIGTLink server for 3D Slicer (issue 8 item 6): two lines
    const IgtlView& g = *f.igtl;
    if (ImGui::SmallButton(g.running ? "stop OpenIGTLink" : "start OpenIGTLink")) r.igtl = !g.running;
    ImGui::SameLine();
    ImGui::TextDisabled("%s", g.address.c_str());
    if (g.running) {
      ImGui::TextDisabled("%d client%s, %lld frames dropped", g.clients, g.clients == 1 ? "" : "s",
                          static_cast<long long>(g.frames_dropped));
    } else {
      ImGui::TextDisabled("%s", g.error.empty() ? "off (Slicer: OpenIGTLinkIF, client)" : g.error.c_str());
    }
  }
  if (tv.enabled && f.status->mode == DriveMode::Teleop && tv.operator_kind == "virtual") {
    bool pedal = tv.pedal;
    if (ImGui::Checkbox("pedal (P): engage", &pedal)) r.pedal = pedal;
    ImGui::TextDisabled("W/S, arrows, Q/E move the master");
  } else {
    ImGui::TextDisabled("W/S insert/retract, arrows lateral,");
    ImGui::TextDisabled("Q/E rotate (any of them: manual)");
  }
  ImGui::Separator();
  static const std::pair<const char*, render::CameraPreset> kPresets[] = {
      {"front", render::CameraPreset::Front}, {"side", render::CameraPreset::Side},
      {"top", render::CameraPreset::Top},     {"needle", render::CameraPreset::Needle},
      {"3/4", render::CameraPreset::Oblique},
  };
  for (const auto& [label, preset] : kPresets) {
    if (ImGui::SmallButton(label)) r.preset = preset;
    ImGui::SameLine();
  }
  if (ImGui::SmallButton("frame")) r.frame_view = true;
  int cut = static_cast<int>(options.cut);
  ImGui::PushItemWidth(ImGui::GetContentRegionAvail().x - 75.0f);
  if (ImGui::Combo("cut plane", &cut, "off\0auto\0sagittal\0axial\0facing camera\0")) {
    options.cut = static_cast<render::CutPlane>(cut);
  }
  int coloring = options.coloring == render::TissueColoring::Layer ? 0 : 1;
  ImGui::TextUnformatted("surface");
  ImGui::SameLine();
  ImGui::RadioButton("layers", &coloring, 0);
  ImGui::SameLine();
  ImGui::RadioButton("von Mises", &coloring, 1);
  options.coloring =
      coloring == 0 ? render::TissueColoring::Layer : render::TissueColoring::VonMises;
  float max_kpa = options.von_mises_max / static_cast<float>(units::kKPa);
  if (options.von_mises_auto) ImGui::BeginDisabled();
  ImGui::PushItemWidth(ImGui::GetContentRegionAvail().x - 130.0f);
  if (ImGui::SliderFloat("kPa", &max_kpa, 0.1f, 200.0f, "%.1f",
                         ImGuiSliderFlags_Logarithmic)) {
    options.von_mises_max = max_kpa * static_cast<float>(units::kKPa);
  }
  if (options.von_mises_auto) ImGui::EndDisabled();
  ImGui::PopItemWidth();
  ImGui::SameLine();
  ImGui::Checkbox("auto", &options.von_mises_auto);
  ImGui::SliderFloat("opacity", &options.tissue_opacity, 0.1f, 1.0f, "%.2f");
  ImGui::PopItemWidth();
  ImGui::Checkbox("smooth", &options.smooth_shading);
  ImGui::SameLine();
  ImGui::Checkbox("tissue", &options.show_tissue);
  ImGui::SameLine();
  ImGui::Checkbox("driver", &options.show_driver);
  ImGui::Checkbox("markers", &options.show_markers);
  ImGui::SameLine();
  bool antialias = options.samples > 1;
  if (ImGui::Checkbox("antialias", &antialias)) options.samples = antialias ? 4 : 0;
  ImGui::TextDisabled("drag orbit, right pan, wheel zoom");
  ImGui::TextDisabled("F frame, 1-5 views, Space start/pause");
  ImGui::End();
  return r;
}

// ---------------------------------------------------------------------------------------------
// [SECTION] 3D view overlays: labels, colour bar

void draw_marker_labels(const std::vector<render::Marker>& markers,
                        const render::OrbitCamera& camera) {
  const ImVec2 display = ImGui::GetIO().DisplaySize;
  const int w = static_cast<int>(display.x);
  const int h = static_cast<int>(display.y);
  if (w <= 0 || h <= 0) return;
  ImDrawList* draw = ImGui::GetBackgroundDrawList();
  const Eigen::Vector3f eye = camera.eye();
  const Eigen::Vector3f forward = (camera.target - eye).normalized();
  for (const auto& m : markers) {
    if (m.label.empty()) continue;
    if ((m.position - eye).dot(forward) < 0.2f * camera.distance) continue;  // not drawn
    const auto p = camera.project(m.position, w, h);
    if (!p) continue;
    const ImVec2 at(std::round(p->x() + 8.0f), std::round(p->y() - 8.0f - ImGui::GetFontSize()));
    const Eigen::Vector3f light = (0.5f * (m.color + Eigen::Vector3f::Ones())).cwiseMin(1.0f);
    shadowed_text(draw, at, to_imgui(light), m.label.c_str());
  }
}

void colorbar_rect(const UiLayout& l, ImVec2* min, ImVec2* max) {
  const float height = std::clamp(0.6f * (l.view_max.y - l.view_min.y), 80.0f, 320.0f);
  const float x1 = l.view_max.x - 58.0f;
  const float y0 = l.view_min.y + 36.0f;
  *min = ImVec2(x1 - 16.0f, y0);
  *max = ImVec2(x1, y0 + height);
}

void draw_colorbar(const UiLayout& l, const render::DrawOptions& options) {
  const bool shown =
      options.cut != render::CutPlane::Off || options.coloring == render::TissueColoring::VonMises;
  if (!shown || !(options.von_mises_max > 0.0f)) return;
  ImDrawList* draw = ImGui::GetBackgroundDrawList();
  ImVec2 a, b;
  colorbar_rect(l, &a, &b);
  // a dark plate behind bar, ticks and title so they read on any background
  draw->AddRectFilled(ImVec2(a.x - 10.0f, a.y - 26.0f), ImVec2(b.x + 52.0f, b.y + 10.0f),
                      IM_COL32(10, 11, 14, 190), 4.0f);
  constexpr int kSegments = 48;
  for (int i = 0; i < kSegments; ++i) {
    // top = high stress
    const float t0 = 1.0f - static_cast<float>(i) / kSegments;
    const float t1 = 1.0f - static_cast<float>(i + 1) / kSegments;
    const float y0 = a.y + (b.y - a.y) * static_cast<float>(i) / kSegments;
    const float y1 = a.y + (b.y - a.y) * static_cast<float>(i + 1) / kSegments;
    const ImU32 c0 = to_imgui(render::viridis(t0)), c1 = to_imgui(render::viridis(t1));
    draw->AddRectFilledMultiColor(ImVec2(a.x, y0), ImVec2(b.x, y1), c0, c0, c1, c1);
  }
  draw->AddRect(a, b, IM_COL32(220, 220, 225, 255));
  const double max_kpa = units::to_kpa(options.von_mises_max);
  const ImU32 text = IM_COL32(230, 232, 236, 255);
  char label[32];
  for (double tick : render::colorbar_ticks(max_kpa)) {
    const float y = b.y - (b.y - a.y) * static_cast<float>(tick / max_kpa);
    draw->AddLine(ImVec2(b.x, y), ImVec2(b.x + 4.0f, y), text);
    std::snprintf(label, sizeof(label), "%g", tick);
    draw->AddText(ImVec2(b.x + 6.0f, y - 0.5f * ImGui::GetFontSize()), text, label);
  }
  draw->AddText(ImVec2(a.x - 4.0f, a.y - 22.0f), text, "VM kPa");
}

void draw_path_legend(const UiLayout& l, bool master) {
  ImDrawList* draw = ImGui::GetBackgroundDrawList();
  const struct {
    const char* name;
    Eigen::Vector3f color;
    bool dashed;
  } items[] = {{"planned", kPlannedColor, true},
               {"predicted", kPredictedColor, true},
               {"tip trail", kTrailColor, false},
               {"suggestion", kSuggestionColor, false},
               {"master", kMasterColor, true}};
  const int kItems = master ? 5 : 4;  // the master's command only under teleoperation
  const float line = ImGui::GetTextLineHeightWithSpacing();
  const ImVec2 at(l.view_min.x + 8.0f, l.view_max.y - kItems * line - 8.0f);
  draw->AddRectFilled(ImVec2(at.x - 4.0f, at.y - 4.0f), ImVec2(at.x + 110.0f, at.y + kItems * line + 2.0f),
                      IM_COL32(10, 11, 14, 170), 4.0f);
  for (int i = 0; i < kItems; ++i) {
    const float y = at.y + line * static_cast<float>(i) + 0.5f * ImGui::GetFontSize();
    const ImU32 c = to_imgui(items[i].color);
    if (items[i].dashed) {
      for (float x = 0.0f; x < 24.0f; x += 8.0f) {
        draw->AddLine(ImVec2(at.x + x, y), ImVec2(at.x + x + 5.0f, y), c, 2.5f);
      }
    } else {
      draw->AddLine(ImVec2(at.x, y), ImVec2(at.x + 24.0f, y), c, 2.5f);
    }
    shadowed_text(draw, ImVec2(at.x + 32.0f, y - 0.5f * ImGui::GetFontSize()),
                  IM_COL32(230, 232, 236, 255), items[i].name);
  }
}

// ---------------------------------------------------------------------------------------------
// [SECTION] manual mode

std::optional<Jog> manual_jog(const ManualKeys& k, double dt, const Eigen::Vector3d& axis,
                              const ManualSpeeds& speeds) {
  if (!k.any() || !(dt > 0.0)) return std::nullopt;
  dt = std::min(dt, 0.1);  // a stalled frame does not fling the needle
  auto sign = [](bool plus, bool minus) { return (plus ? 1.0 : 0.0) - (minus ? 1.0 : 0.0); };
  const Eigen::Vector3d a = axis.normalized();
  // lateral directions: world x and y made orthogonal to the axis
  Eigen::Vector3d ex = Eigen::Vector3d::UnitX() - a.x() * a;
  Eigen::Vector3d ey = Eigen::Vector3d::UnitY() - a.y() * a;
  if (ex.squaredNorm() < 1e-9) ex = a.cross(Eigen::Vector3d::UnitY());
  if (ey.squaredNorm() < 1e-9) ey = a.cross(Eigen::Vector3d::UnitX());
  Jog j;
  j.translation = dt * (speeds.insertion * sign(k.insert, k.retract) * a +
                        speeds.lateral * (sign(k.right, k.left) * ex.normalized() +
                                          sign(k.forward, k.back) * ey.normalized()));
  j.rotation = dt * speeds.rotation * sign(k.rotate_ccw, k.rotate_cw);
  return j;
}

}  // namespace acus::app
