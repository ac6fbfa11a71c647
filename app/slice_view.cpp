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

// The CT slice as a texture covering the picture, resampled only when something changed.
void draw_ct(ImDrawList* draw, ImagingView& view, int slot, const SlicePlane& plane,
             const SliceGeometry& g) {
  const CtImage& image = *view.image;
  SliceCache& c = view.cache[std::clamp(slot, 0, 2)];
  const int width = std::max(1, static_cast<int>(std::lround(g.pic1.x - g.pic0.x)));
  const int height = std::max(1, static_cast<int>(std::lround(g.pic1.y - g.pic0.y)));
  const bool same = c.texture && c.image == &image && c.width == width && c.height == height &&
                    c.level == view.level && c.window == view.window && c.x0 == g.x_lo &&
                    c.x1 == g.x_hi && c.y0 == g.y_lo && c.y1 == g.y_hi &&
                    c.plane.origin == plane.origin && c.plane.right == plane.right &&
                    c.plane.up == plane.up;
  if (!same && view.upload) {
    const std::vector<uint8_t> grey = slice_grey(*image.volume, image.T_c_tracker, plane, g.x_lo,
                                                 g.x_hi, g.y_lo, g.y_hi, width, height,
                                                 view.level, view.window);
    c.texture = view.upload(slot, width, height, grey);
    c.image = &image;
    c.plane = plane;
    c.x0 = g.x_lo;
    c.x1 = g.x_hi;
    c.y0 = g.y_lo;
    c.y1 = g.y_hi;
    c.level = view.level;
    c.window = view.window;
    c.width = width;
    c.height = height;
  }
  if (c.texture) draw->AddImage(c.texture, g.pic0, g.pic1);
}

}  // namespace

SliceGeometry slice_geometry(ImVec2 content_min, ImVec2 content_max, float text_h,
                             const Eigen::Vector3d& box_min, const Eigen::Vector3d& box_max,
                             const SlicePlane& plane) {
  SliceGeometry g;
  // picture area: left margin for depth ticks, right margin for layer names, a line below
  const float left = 40.0f, right = 8.0f;
  const ImVec2 area0(content_min.x + left, content_min.y + 2.0f);
  const ImVec2 area1(content_max.x - right, content_max.y - text_h - 2.0f);
  if (area1.x - area0.x < 60.0f || area1.y - area0.y < 60.0f) return g;
  // the rest box's corners in plane coordinates
  double x_min = 1e9, x_max = -1e9, y_min = 1e9, y_max = -1e9;
  for (int k = 0; k < 8; ++k) {
    const Eigen::Vector3d c((k & 1) ? box_max.x() : box_min.x(), (k & 2) ? box_max.y() : box_min.y(),
                            (k & 4) ? box_max.z() : box_min.z());
    const Eigen::Vector2d q = plane.to_plane(c);
    x_min = std::min(x_min, q.x());
    x_max = std::max(x_max, q.x());
    y_min = std::min(y_min, q.y());
    y_max = std::max(y_max, q.y());
  }
  g.top = y_max;
  g.x_lo = x_min - 2e-3;
  g.x_hi = x_max + 2e-3;
  g.y_lo = y_min - 2e-3;
  g.y_hi = y_max + 12e-3;
  g.scale = std::min((area1.x - area0.x) / (g.x_hi - g.x_lo), (area1.y - area0.y) / (g.y_hi - g.y_lo));
  const float pic_w = static_cast<float>(g.scale * (g.x_hi - g.x_lo));
  g.pic0 = ImVec2(area0.x + 0.5f * (area1.x - area0.x - pic_w), area0.y);
  g.pic1 = ImVec2(g.pic0.x + pic_w, g.pic0.y + static_cast<float>(g.scale * (g.y_hi - g.y_lo)));
  g.ok = true;
  return g;
}

std::vector<render::Marker> measured_markers(const Scenario& sc, const SessionStatus& status,
                                             const sim::Snapshot& s) {
  std::vector<render::Marker> markers;
  auto add = [&](const Eigen::Vector3d& p, const Eigen::Vector3f& color, const std::string& label) {
    markers.push_back({p.cast<float>(), color, 0.001f, label});
  };
  add(sc.procedure.entry_point, {0.25f, 0.85f, 0.40f}, "E");
  for (size_t i = 0; i < sc.targets.size(); ++i) {
    const Target& t = sc.targets[i];
    add(i == 0 && status.target_moved ? status.target : t.position, {0.95f, 0.25f, 0.70f},
        t.name.empty() ? "T" : t.name);
  }
  if (sc.targets.empty() && status.target_moved) add(status.target, {0.95f, 0.25f, 0.70f}, "T");
  for (size_t i = 0; i < status.em_tip_history.size(); ++i) {
    std::string label = "N";
    label.append(std::to_string(i + 1));
    add(status.em_tip_history[i], {0.95f, 0.60f, 0.20f}, label);
  }
  if (status.assistance.valid && status.assistance.suggested_entry) {
    add(*status.assistance.suggested_entry, kSuggestionColor, "S");
  }
  if (status.em_tip) add(*status.em_tip, {1.0f, 0.85f, 0.20f}, "N");
  add(s.needle_base.translation(), {0.35f, 0.60f, 1.0f}, "B");  // the robot's reading
  return markers;
}

std::optional<SlicePick> draw_slice_view(const char* title, const char* axis_name,
                                         const UiFrame& f, const render::DrawOptions& options,
                                         const SlicePlane& plane, int slot,
                                         const std::vector<render::Marker>& markers,
                                         const std::vector<render::PathOverlay>& paths) {
  const sim::Snapshot& s = *f.snapshot;
  ImagingView* view = f.imaging;
  const bool ct = view && view->has_ct();
  char name[128];
  std::snprintf(name, sizeof(name), "%s%s  (%s)###%s", title, ct ? " CT" : "", axis_name, title);
  if (!ImGui::Begin(name)) {
    ImGui::End();
    return std::nullopt;
  }
  ImDrawList* draw = ImGui::GetWindowDrawList();
  const ImVec2 avail = ImGui::GetContentRegionAvail();
  const ImVec2 origin = ImGui::GetCursorScreenPos();
  const float text_h = ImGui::GetTextLineHeightWithSpacing();
  const float right = 8.0f;
  const SliceGeometry g = slice_geometry(origin, ImVec2(origin.x + avail.x, origin.y + avail.y),
                                         text_h, s.box_min, s.box_max, plane);
  if (!g.ok) {
    ImGui::TextDisabled("(enlarge the window to see the slice)");
    ImGui::End();
    return std::nullopt;
  }
  const ImVec2 pic0 = g.pic0, pic1 = g.pic1;
  auto to_px = [&](const Eigen::Vector3f& p) { return g.to_px(plane.to_plane(p.cast<double>())); };
  draw->AddRectFilled(pic0, pic1, IM_COL32(14, 15, 18, 255));
  draw->PushClipRect(pic0, pic1, true);

  if (ct) {
    draw_ct(draw, *view, slot, plane, g);
  } else {
    // the section, stress-coloured, each vertex its own colour
    render::Plane cut;
    cut.normal = plane.normal.cast<float>();
    cut.point = plane.origin.cast<float>() + 1e-5f * cut.normal;  // off grid planes (see cut_plane)
    // one cache per view: recomputed (through the mesh's spatial index) only when the
    // snapshot or the plane changed
    thread_local render::SectionCache caches[3];
    const render::Section& section = caches[std::clamp(slot, 0, 2)].cut(s, cut);
    const float stress_scale = options.von_mises_max > 0.0f ? 1.0f / options.von_mises_max : 0.0f;
    const ImVec2 white_uv = ImGui::GetFontTexUvWhitePixel();
    // in batches that keep ImGui's 16-bit indices in range (it starts a new vertex offset at
    // a reservation that would overflow them)
    constexpr int kBatch = 8192;  // triangles
    size_t next = 0;
    while (next < section.polygons.size()) {
      int triangles = 0;
      size_t end = next;
      while (end < section.polygons.size() && triangles < kBatch) {
        triangles += section.polygons[end++].count - 2;
      }
      draw->PrimReserve(3 * triangles, 3 * triangles);
      for (; next < end; ++next) {
        const auto& poly = section.polygons[next];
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
  }
  // overlays: planned and predicted paths (and, without CT, the trail), projected orthogonally
  for (const auto& path : paths) {
    if (ct && path.color == kTrailColor) continue;  // the true tip's trail: not measured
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
  std::vector<render::Marker> shown = markers;
  if (!ct && s.needle.size() >= 2) {
    std::vector<ImVec2> px;
    for (const auto& p : s.needle) px.push_back(to_px(p));
    draw->AddPolyline(px.data(), static_cast<int>(px.size()), IM_COL32(20, 20, 24, 255), 0, 4.0f);
    draw->AddPolyline(px.data(), static_cast<int>(px.size()), IM_COL32(215, 220, 230, 255), 0,
                      2.0f);
  } else if (ct && view->show_truth && s.needle.size() >= 2) {
    // debug: the true needle and tip, carried into the picture through the true CT pose and
    // the estimated chain's inverse (where the CT shows them, not where the devices say)
    const Pose to_picture = view->image->T_c_tracker.inverse() * view->image->scanner_frame.inverse();
    std::vector<ImVec2> px;
    for (const auto& p : s.needle) px.push_back(to_px((to_picture * p.cast<double>()).cast<float>()));
    draw->AddPolyline(px.data(), static_cast<int>(px.size()), IM_COL32(255, 80, 80, 200), 0, 1.0f);
    shown.push_back({(to_picture * s.needle_tip).cast<float>(), {1.0f, 0.3f, 0.3f}, 0.001f,
                     "truth"});
  }
  // planning obstacles: their section where the plane cuts them, else hollow at the projection
  if (f.status) {
    for (size_t i = 0; i < f.status->obstacles.size(); ++i) {
      const guidance::ObstacleSphere& o = f.status->obstacles[i];
      const double d = plane.distance(o.centre);
      const ImVec2 c = g.to_px(plane.to_plane(o.centre));
      const ImU32 col = to_imgui(kObstacleColor);
      char label[32];
      if (std::abs(d) < o.radius) {
        const float r = static_cast<float>(g.scale * std::sqrt(o.radius * o.radius - d * d));
        draw->AddCircleFilled(c, r, to_imgui(kObstacleColor, 0.25f), 32);
        draw->AddCircle(c, r, col, 32, 2.0f);
        std::snprintf(label, sizeof(label), "O%zu", i + 1);
      } else {
        draw->AddCircle(c, static_cast<float>(g.scale * o.radius), to_imgui(kObstacleColor, 0.6f), 32, 1.0f);
        std::snprintf(label, sizeof(label), "O%zu %+.1f", i + 1, units::to_mm(d));
      }
      shadowed_text(draw, ImVec2(c.x + 4.0f, c.y - 6.0f), IM_COL32(170, 190, 255, 255), label);
    }
  }
  draw->PopClipRect();

  // fiducials: every one projected, clamped to the picture with an arrow when outside it;
  // hollow when more than 1 mm out of the plane (the label then says by how much)
  for (const auto& m : shown) {
    ImVec2 p = to_px(m.position);
    const bool inside = p.x >= pic0.x && p.x <= pic1.x && p.y >= pic0.y && p.y <= pic1.y;
    const ImU32 c = to_imgui(m.color);
    const float off_plane = static_cast<float>(plane.distance(m.position.cast<double>()));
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
                    units::to_mm(plane.to_plane(m.position.cast<double>()).y() - g.top));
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
  char text[96];
  for (int mm = 0; mm <= static_cast<int>(units::to_mm(g.top - g.y_lo)); mm += 10) {
    const float y = pic0.y + static_cast<float>(g.scale * (g.y_hi - (g.top - mm * units::kMm)));
    draw->AddLine(ImVec2(pic0.x - 4.0f, y), ImVec2(pic0.x, y), label_color);
    std::snprintf(text, sizeof(text), "%d", mm);
    draw->AddText(ImVec2(pic0.x - 6.0f - ImGui::CalcTextSize(text).x, y - 0.5f * ImGui::GetFontSize()),
                  label_color, text);
  }
  draw->AddText(ImVec2(origin.x, pic0.y), label_color, "mm");
  // layer names inside the picture, under the top of each layer (not over the CT: the image
  // shows what is there); a label that would overlap the one above, in a thin layer, goes to
  // the right edge
  if (s.topology && !ct) {
    const auto& t = *s.topology;
    float left_bottom = -1e9f, right_bottom = -1e9f;
    for (size_t l = 0; l < t.layer_names.size() && l < t.layer_top_depth.size(); ++l) {
      const float y =
          pic0.y + static_cast<float>(g.scale * (g.y_hi - (g.top - t.layer_top_depth[l]))) + 2.0f;
      const Eigen::Vector3f c = render::layer_color(options, t, static_cast<int>(l));
      const char* layer = t.layer_names[l].c_str();
      const float margin = static_cast<float>(g.scale * 2e-3) + 3.0f;
      ImVec2 at(pic0.x + margin, y);
      if (y < left_bottom) {
        if (y < right_bottom) continue;  // no room on either side
        at.x = pic1.x - margin - ImGui::CalcTextSize(layer).x;
        right_bottom = y + ImGui::GetFontSize();
      } else {
        left_bottom = y + ImGui::GetFontSize();
      }
      shadowed_text(draw, at, to_imgui((0.35f * c + 0.65f * Eigen::Vector3f::Ones()).cwiseMin(1.0f)),
                    layer);
    }
  }
  // picking: a button over the picture takes the clicks (and keeps the window from moving)
  std::optional<SlicePick> pick;
  ImGui::SetCursorScreenPos(pic0);
  ImGui::InvisibleButton("picture", ImVec2(pic1.x - pic0.x, pic1.y - pic0.y));
  const bool hovered = ImGui::IsItemHovered();
  if (ImGui::IsItemClicked(ImGuiMouseButton_Left)) {
    const ImGuiIO& io = ImGui::GetIO();
    const PickMode mode = io.KeyCtrl    ? PickMode::Target
                          : io.KeyShift ? PickMode::Obstacle
                          : view        ? view->pick
                                        : PickMode::Off;
    if (mode != PickMode::Off) {
      const Eigen::Vector2d q = g.to_plane(io.MousePos);
      pick = SlicePick{plane.to_world(q.x(), q.y()), mode};
    }
  }
  // the line below: the cursor's position (and CT number) when hovered, else the in-plane
  // tip-target error (seed 001, eq. 9: each slice gives one component)
  ImGui::SetCursorScreenPos(ImVec2(origin.x, origin.y + avail.y - text_h));
  const char* across = plane.right.x() > 0.99 ? "x" : plane.right.y() > 0.99 ? "y" : "lat";
  if (hovered) {
    const Eigen::Vector2d q = g.to_plane(ImGui::GetIO().MousePos);
    if (ct) {
      const Eigen::Vector3d p_c = view->image->T_c_tracker * plane.to_world(q.x(), q.y());
      ImGui::Text("%s%+.1f, depth %.1f mm, %.0f HU", across, units::to_mm(q.x()),
                  units::to_mm(g.top - q.y()), sample_hu(*view->image->volume, p_c, -1000.0));
    } else {
      ImGui::Text("%s%+.1f, depth %.1f mm", across, units::to_mm(q.x()), units::to_mm(g.top - q.y()));
    }
  } else if (f.status && (f.status->target_moved || (f.scenario && !f.scenario->targets.empty()))) {
    const Eigen::Vector3d target =
        f.status->target_moved ? f.status->target : f.scenario->targets.front().position;
    if (ct) {
      // the measured tip (the truth is not on these views), short: three views share the strip
      if (f.status->em_tip) {
        const Eigen::Vector3d d = *f.status->em_tip - target;
        ImGui::Text("N-T %s%+.1f, depth%+.1f mm", across, units::to_mm(d.dot(plane.right)),
                    units::to_mm(-d.dot(plane.up)));
      } else {
        ImGui::TextDisabled("no EM tip sample yet");
      }
    } else {
      const Eigen::Vector3d d = s.needle_tip - target;
      ImGui::Text("tip - T: %s %+.1f mm, depth %+.1f mm", across, units::to_mm(d.dot(plane.right)),
                  units::to_mm(-d.dot(plane.up)));
    }
  } else {
    ImGui::TextDisabled("no target");
  }
  ImGui::End();
  return pick;
}

}  // namespace acus::app
