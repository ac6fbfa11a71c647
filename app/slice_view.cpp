#include "app/slice_view.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include "render/colormap.h"
#include "render/section.h"
#include "sim/core/units.h"

namespace acus::app {

namespace {

ImU32 to_imgui(const Eigen::Vector3f& c, float alpha = 1.0f) {
  return ImGui::GetColorU32(ImVec4(c.x(), c.y(), c.z(), alpha));
}

// Text with a dark shadow, for labels drawn over pictures.
void shadowed_text(ImDrawList* draw, ImVec2 at, ImU32 color, const char* text) {
  draw->AddText(ImVec2(at.x + 1.0f, at.y + 1.0f), IM_COL32(0, 0, 0, 220), text);
  draw->AddText(at, color, text);
}

}  // namespace

void draw_slice_view(const char* title, const UiFrame& f, const render::DrawOptions& options,
                int normal_axis, const Eigen::Vector3d& centre,
                const std::vector<render::Marker>& markers, const std::vector<render::PathOverlay>& paths) {
  const sim::Snapshot& s = *f.snapshot;
  const int h_axis = normal_axis == 0 ? 1 : 0;
  char name[96];
  std::snprintf(name, sizeof(name), "%s  (%c = %.1f mm)###%s", title, "xy"[normal_axis],
                units::to_mm(centre[normal_axis]), title);
  if (!ImGui::Begin(name)) {
    ImGui::End();
    return;
  }
  ImDrawList* draw = ImGui::GetWindowDrawList();
  const ImVec2 avail = ImGui::GetContentRegionAvail();
  const ImVec2 origin = ImGui::GetCursorScreenPos();
  const float text_h = ImGui::GetTextLineHeightWithSpacing();
  // picture area: left margin for depth ticks, right margin for layer names, a line below
  const float left = 40.0f, right = 8.0f;
  const ImVec2 area0(origin.x + left, origin.y + 2.0f);
  const ImVec2 area1(origin.x + avail.x - right, origin.y + avail.y - text_h - 2.0f);
  if (area1.x - area0.x < 60.0f || area1.y - area0.y < 60.0f) {
    ImGui::TextDisabled("(enlarge the window to see the slice)");
    ImGui::End();
    return;
  }
  const double top_z = s.box_max.z();
  const double h_lo = s.box_min[h_axis] - 2e-3, h_hi = s.box_max[h_axis] + 2e-3;
  const double z_lo = s.box_min.z() - 2e-3, z_hi = top_z + 12e-3;
  const double scale = std::min((area1.x - area0.x) / (h_hi - h_lo), (area1.y - area0.y) / (z_hi - z_lo));
  const float pic_w = static_cast<float>(scale * (h_hi - h_lo));
  const ImVec2 pic0(area0.x + 0.5f * (area1.x - area0.x - pic_w), area0.y);
  auto to_px = [&](const Eigen::Vector3f& p) {
    return ImVec2(pic0.x + static_cast<float>(scale * (p[h_axis] - h_lo)),
                  pic0.y + static_cast<float>(scale * (z_hi - p.z())));
  };
  const ImVec2 pic1(pic0.x + pic_w, pic0.y + static_cast<float>(scale * (z_hi - z_lo)));
  draw->AddRectFilled(pic0, pic1, IM_COL32(14, 15, 18, 255));
  draw->PushClipRect(pic0, pic1, true);

  // the section, stress-coloured, each vertex its own colour
  render::Plane plane;
  plane.normal = Eigen::Vector3f::Unit(normal_axis);
  plane.point = centre.cast<float>() + 1e-5f * plane.normal;  // off grid planes (see cut_plane)
  thread_local render::Section section;
  render::cut_section(s, plane, section);
  const float stress_scale = options.von_mises_max > 0.0f ? 1.0f / options.von_mises_max : 0.0f;
  const ImVec2 white_uv = ImGui::GetFontTexUvWhitePixel();
  int triangles = 0;
  for (const auto& poly : section.polygons) triangles += poly.count - 2;
  if (triangles > 0) {
    draw->PrimReserve(3 * triangles, 3 * triangles);
    for (const auto& poly : section.polygons) {
      for (int k = 1; k + 1 < poly.count; ++k) {
        for (int j : {0, k, k + 1}) {
          const render::SectionVertex& v = section.vertices[static_cast<size_t>(poly.first + j)];
          draw->PrimWriteIdx(static_cast<ImDrawIdx>(draw->_VtxCurrentIdx));
          draw->PrimWriteVtx(to_px(v.position), white_uv,
                             to_imgui(render::viridis(v.von_mises * stress_scale)));
        }
      }
    }
  }
  // layer interfaces (white) and the tissue outline (grey)
  for (const auto& seg : section.interfaces) {
    draw->AddLine(to_px(seg.a), to_px(seg.b), IM_COL32(255, 255, 255, 200), 1.5f);
  }
  for (const auto& seg : section.outline) {
    draw->AddLine(to_px(seg.a), to_px(seg.b), IM_COL32(200, 205, 215, 255), 1.5f);
  }
  // overlays: planned path, trail and the needle, projected orthogonally onto the plane
  for (const auto& path : paths) {
    const ImU32 c = to_imgui(path.color);
    for (size_t i = 1; i < path.points.size(); ++i) {
      const ImVec2 a = to_px(path.points[i - 1]), b = to_px(path.points[i]);
      if (path.dash > 0.0f) {
        // dashes of ~6 px
        const float len = std::hypot(b.x - a.x, b.y - a.y);
        for (float t = 0.0f; t < len; t += 10.0f) {
          const float t1 = std::min(t + 6.0f, len);
          draw->AddLine(ImVec2(a.x + (b.x - a.x) * t / len, a.y + (b.y - a.y) * t / len),
                        ImVec2(a.x + (b.x - a.x) * t1 / len, a.y + (b.y - a.y) * t1 / len), c,
                        1.5f);
        }
      } else {
        draw->AddLine(a, b, c, 2.0f);
      }
    }
  }
  if (s.needle.size() >= 2) {
    std::vector<ImVec2> px;
    for (const auto& p : s.needle) px.push_back(to_px(p));
    draw->AddPolyline(px.data(), static_cast<int>(px.size()), IM_COL32(20, 20, 24, 255), 0, 4.0f);
    draw->AddPolyline(px.data(), static_cast<int>(px.size()), IM_COL32(215, 220, 230, 255), 0,
                      2.0f);
  }
  draw->PopClipRect();

  // fiducials: every one projected, clamped to the picture with an arrow when outside it;
  // hollow when more than 1 mm out of the plane (the label then says by how much)
  for (const auto& m : markers) {
    ImVec2 p = to_px(m.position);
    const bool inside = p.x >= pic0.x && p.x <= pic1.x && p.y >= pic0.y && p.y <= pic1.y;
    const ImU32 c = to_imgui(m.color);
    const float off_plane = plane.distance(m.position) - 1e-5f;
    char label[48];
    if (inside) {
      const float r = m.label.size() > 1 && m.label[0] == 'N' ? 3.0f : 4.5f;
      if (std::abs(off_plane) > 1e-3f) {
        draw->AddCircle(p, r + 0.5f, c, 12, 2.0f);
        std::snprintf(label, sizeof(label), "%s %+.1f", m.label.c_str(),
                      units::to_mm(off_plane));
      } else {
        draw->AddCircleFilled(p, r, c);
        draw->AddCircle(p, r + 0.5f, IM_COL32(0, 0, 0, 200), 12, 1.0f);
        std::snprintf(label, sizeof(label), "%s", m.label.c_str());
      }
    } else {
      // an arrow at the border pointing towards the marker, with its distance above the surface
      const ImVec2 q(std::clamp(p.x, pic0.x + 6.0f, pic1.x - 6.0f),
                     std::clamp(p.y, pic0.y + 6.0f, pic1.y - 6.0f));
      const float dx = p.x - q.x, dy = p.y - q.y, n = std::max(std::hypot(dx, dy), 1e-3f);
      const ImVec2 u(dx / n, dy / n), v(-u.y, u.x);
      draw->AddTriangleFilled(ImVec2(q.x + 6.0f * u.x, q.y + 6.0f * u.y),
                              ImVec2(q.x - 4.0f * u.x + 4.0f * v.x, q.y - 4.0f * u.y + 4.0f * v.y),
                              ImVec2(q.x - 4.0f * u.x - 4.0f * v.x, q.y - 4.0f * u.y - 4.0f * v.y),
                              c);
      std::snprintf(label, sizeof(label), "%s %.0f mm", m.label.c_str(),
                    units::to_mm(static_cast<double>(m.position.z()) - top_z));
      p = q;
    }
    const ImVec2 size = ImGui::CalcTextSize(label);
    // in the picture: above right of the marker; at the border: beside the arrow
    ImVec2 at(p.x + 6.0f, inside ? p.y - size.y - 1.0f : p.y - 0.5f * size.y);
    if (at.x + size.x > pic1.x + right - 2.0f) at.x = p.x - 6.0f - size.x;
    if (at.y < pic0.y) at.y = p.y + 2.0f;
    shadowed_text(draw, at, to_imgui((0.5f * (m.color + Eigen::Vector3f::Ones())).cwiseMin(1.0f)),
                  label);
  }

  // depth ticks every 10 mm on the left, from the rest surface
  const ImU32 label_color = IM_COL32(190, 195, 205, 255);
  char text[48];
  for (int mm = 0; mm <= static_cast<int>(units::to_mm(top_z - z_lo)); mm += 10) {
    const float y = pic0.y + static_cast<float>(scale * (z_hi - (top_z - mm * units::kMm)));
    draw->AddLine(ImVec2(pic0.x - 4.0f, y), ImVec2(pic0.x, y), label_color);
    std::snprintf(text, sizeof(text), "%d", mm);
    draw->AddText(ImVec2(pic0.x - 6.0f - ImGui::CalcTextSize(text).x, y - 0.5f * ImGui::GetFontSize()),
                  label_color, text);
  }
  draw->AddText(ImVec2(origin.x, pic0.y), label_color, "mm");
  // layer names inside the picture, under the top of each layer
  // (a label that would overlap the one above, in a thin layer, goes to the right edge)
  if (s.topology) {
    const auto& t = *s.topology;
    float left_bottom = -1e9f, right_bottom = -1e9f;
    for (size_t l = 0; l < t.layer_names.size() && l < t.layer_top_depth.size(); ++l) {
      const float y =
          pic0.y + static_cast<float>(scale * (z_hi - (top_z - t.layer_top_depth[l]))) + 2.0f;
      const Eigen::Vector3f c = render::layer_color(options, t, static_cast<int>(l));
      const char* name = t.layer_names[l].c_str();
      const float margin = static_cast<float>(scale * 2e-3) + 3.0f;
      ImVec2 at(pic0.x + margin, y);
      if (y < left_bottom) {
        if (y < right_bottom) continue;  // no room on either side
        at.x = pic1.x - margin - ImGui::CalcTextSize(name).x;
        right_bottom = y + ImGui::GetFontSize();
      } else {
        left_bottom = y + ImGui::GetFontSize();
      }
      shadowed_text(draw, at, to_imgui((0.35f * c + 0.65f * Eigen::Vector3f::Ones()).cwiseMin(1.0f)),
                    name);
    }
  }
  // the in-plane tip-target error (seed 001, eq. 9: each slice gives one component)
  ImGui::SetCursorScreenPos(ImVec2(origin.x, area1.y + 2.0f));
  if (f.scenario && !f.scenario->targets.empty()) {
    const Eigen::Vector3d d = s.needle_tip - f.scenario->targets.front().position;
    ImGui::Text("tip - T: %c %+.1f mm, depth %+.1f mm", "xy"[h_axis], units::to_mm(d[h_axis]),
                units::to_mm(-d.z()));
  } else {
    ImGui::TextDisabled("no target");
  }
  ImGui::End();
}


}  // namespace acus::app
