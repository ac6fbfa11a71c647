#include "app/run_export.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>

#include "app/csv.h"
#include "app/plot.h"
#include "devices/teleop_safety.h"
#include "sim/core/units.h"

namespace acus::app {

namespace {

namespace fs = std::filesystem;

std::string mm(double v) { return csv_number(units::to_mm(v)); }
std::string num(double v) { return csv_number(v); }
std::string integer(int64_t v) { return std::to_string(v); }

std::string join(const std::string& dir, const std::string& name) {
  return (fs::path(dir) / name).string();
}

// Writes one CSV file: `header`, then `rows`; records the path.
bool write_table(const std::string& path, const std::vector<std::string>& header,
                 const std::vector<std::vector<std::string>>& rows,
                 std::vector<std::string>* written, std::string* error) {
  CsvWriter w;
  if (!w.open(path, error)) return false;
  w.row(header);
  for (const auto& r : rows) w.row(r);
  if (!w.close(error)) return false;
  if (written) written->push_back(path);
  return true;
}

std::vector<std::string> event_header() {
  return {"t_s", "kind", "layer", "depth_mm", "material_depth_mm", "rupture"};
}

std::vector<std::vector<std::string>> event_rows(const std::vector<sim::SimEvent>& events) {
  std::vector<std::vector<std::string>> rows;
  for (const sim::SimEvent& e : events) {
    rows.push_back({num(e.t_s), e.kind, e.layer >= 0 ? e.layer_name : std::string(), mm(e.depth_m),
                    mm(e.material_depth_m), e.rupture ? "1" : "0"});
  }
  return rows;
}

// The event markers of the force plots: at the event's depth or time.
std::vector<PlotMarker> event_markers(const std::vector<sim::SimEvent>& events, bool by_depth) {
  std::vector<PlotMarker> out;
  for (const sim::SimEvent& e : events) {
    PlotMarker m;
    m.x = by_depth ? units::to_mm(e.depth_m) : e.t_s;
    std::string what = e.kind == "layer_exit" ? "exit" : e.kind;
    if (e.rupture) what += " (rupture)";
    m.label = e.layer_name.empty() ? what : what + ": " + e.layer_name;
    if (e.kind == "puncture") {
      m.rgb = {213, 94, 0};
    } else if (e.kind == "layer_exit") {
      m.rgb = {0, 114, 178};
    } else {
      m.rgb = {120, 120, 120};
    }
    out.push_back(std::move(m));
  }
  return out;
}

bool plot(const PlotSpec& spec, const std::string& path, std::vector<std::string>* written,
          std::string* error) {
  if (!write_plot_png(spec, path, error)) return false;
  if (written) written->push_back(path);
  return true;
}

// Unit vectors across the insertion axis: `u` in the insertion plane (towards the target, or
// where the tip went when the target is on the axis), `w` out of it.
// Returns what the plane holds besides the axis.
std::string plane_axes(const RunSeries& run, Eigen::Vector3d* u, Eigen::Vector3d* w) {
  const Eigen::Vector3d a = run.axis.normalized();
  auto across = [&](const Eigen::Vector3d& v) { return Eigen::Vector3d(v - v.dot(a) * a); };
  Eigen::Vector3d v = Eigen::Vector3d::Zero();
  std::string what = "the target";
  if (!run.samples.empty()) v = across(run.samples.front().target - run.entry);
  if (v.norm() < 1e-6 && !run.samples.empty()) {
    v = across(run.samples.back().tip - run.entry);
    what = "the final tip";
  }
  if (v.norm() < 1e-6) {
    v = a.unitOrthogonal();
    what = "an axis across it";
  }
  *u = v.normalized();
  *w = a.cross(*u).normalized();
  return what;
}

}  // namespace

bool prepare_output_dir(const std::string& dir, const std::string& option, std::string* error) {
  auto fail = [&](const std::string& why) {
    if (error) *error = option + " " + dir + ": " + why;
    return false;
  };
  if (dir.empty()) return fail("empty directory name");
  std::error_code ec;
  if (fs::exists(dir, ec) && !fs::is_directory(dir, ec))
    return fail("exists and is not a directory");
  fs::create_directories(dir, ec);
  if (ec) return fail("cannot create the directory: " + ec.message());
  // can files be made in it?
  const fs::path probe = fs::path(dir) / ".acus-write-test";
  {
    std::ofstream f(probe);
    if (!f) return fail(std::string("cannot write in the directory: ") + std::strerror(errno));
  }
  fs::remove(probe, ec);
  return true;
}

bool write_run_csv(const RunSeries& run, const std::string& dir, std::vector<std::string>* written,
                   std::string* error) {
  std::vector<std::vector<std::string>> tip, force;
  for (const RunSample& s : run.samples) {
    tip.push_back({num(s.time), mm(s.tip.x()), mm(s.tip.y()), mm(s.tip.z())});
    force.push_back(
        {num(s.time), num(s.force.x()), num(s.force.y()), num(s.force.z()), mm(s.depth)});
  }
  if (!write_table(join(dir, "tip_trajectory.csv"), {"t_s", "x_mm", "y_mm", "z_mm"}, tip, written,
                   error) ||
      !write_table(join(dir, "base_force.csv"), {"t_s", "fx_n", "fy_n", "fz_n", "depth_mm"}, force,
                   written, error) ||
      !write_table(join(dir, "events.csv"), event_header(), event_rows(run.events), written,
                   error)) {
    return false;
  }
  if (!run.curvature.empty()) {
    std::vector<std::vector<std::string>> rows;
    for (const guidance::moreira::CurvatureRecord& c : run.curvature) {
      rows.push_back({num(c.time), mm(c.depth), mm(c.r_offline), mm(c.r_online),
                      c.online_used ? "1" : "0", mm(c.r_fused)});
    }
    if (!write_table(
            join(dir, "curvature.csv"),
            {"t_s", "depth_mm", "r_offline_mm", "r_online_mm", "online_used", "r_fused_mm"}, rows,
            written, error)) {
      return false;
    }
  }
  return true;
}

bool write_run_plots(const RunSeries& run, const std::string& dir,
                     std::vector<std::string>* written, std::string* error) {
  if (run.samples.empty()) {
    if (error) *error = "--plots " + dir + ": the run has no step to plot";
    return false;
  }
  const std::string name = run.name.empty() ? std::string("run") : run.name;

  // base force against insertion depth, the events marked at their depth
  {
    PlotSpec spec;
    spec.title = name + ": base force against insertion depth";
    spec.x_label = "insertion depth [mm]";
    spec.y_label = "base force [N]";
    PlotSeries axial, lateral;
    axial.label = "axial (against the insertion)";
    axial.rgb = plot_colour(0);
    lateral.label = "lateral (magnitude)";
    lateral.rgb = plot_colour(1);
    lateral.style = PlotSeries::Style::Dashed;
    for (const RunSample& s : run.samples) {
      const Eigen::Vector3d& a = s.needle_axis;
      axial.x.push_back(units::to_mm(s.depth));
      axial.y.push_back(-s.force.dot(a));
      lateral.x.push_back(units::to_mm(s.depth));
      lateral.y.push_back((s.force - s.force.dot(a) * a).norm());
    }
    spec.series = {axial, lateral};
    spec.markers = event_markers(run.events, true);
    if (!plot(spec, join(dir, "force_depth.png"), written, error)) return false;
  }
  // base force against time
  {
    PlotSpec spec;
    spec.title = name + ": base force against time";
    spec.x_label = "time [s]";
    spec.y_label = "base force [N]";
    PlotSeries c[4];
    const char* labels[4] = {"Fx", "Fy", "Fz", "|F|"};
    for (int i = 0; i < 4; ++i) {
      c[i].label = labels[i];
      c[i].rgb = plot_colour(i == 3 ? 7 : i);
      if (i == 3) c[i].style = PlotSeries::Style::Dashed;
    }
    for (const RunSample& s : run.samples) {
      for (int i = 0; i < 4; ++i) {
        c[i].x.push_back(s.time);
        c[i].y.push_back(i < 3 ? s.force[i] : s.force.norm());
      }
    }
    spec.series = {c[0], c[1], c[2], c[3]};
    spec.markers = event_markers(run.events, false);
    if (!plot(spec, join(dir, "force_time.png"), written, error)) return false;
  }
  // tip-target distance against time
  {
    PlotSpec spec;
    spec.title = name + ": tip-target distance against time";
    spec.x_label = "time [s]";
    spec.y_label = "|tip - target| [mm]";
    PlotSeries truth, tracked;
    truth.label = "needle tip (simulation)";
    truth.rgb = plot_colour(0);
    tracked.label =
        "tracked tip (" + (run.assistant.empty() ? std::string("assistant") : run.assistant) + ")";
    tracked.rgb = plot_colour(1);
    tracked.style = PlotSeries::Style::Dashed;
    for (const RunSample& s : run.samples) {
      truth.x.push_back(s.time);
      truth.y.push_back(units::to_mm((s.tip - s.target).norm()));
      tracked.x.push_back(s.time);
      tracked.y.push_back(s.tracked ? units::to_mm(s.tracked_distance)
                                    : std::numeric_limits<double>::quiet_NaN());
    }
    spec.series = {truth};
    if (std::any_of(run.samples.begin(), run.samples.end(),
                    [](const RunSample& s) { return s.tracked; })) {
      spec.series.push_back(tracked);
    }
    if (!plot(spec, join(dir, "tip_target_time.png"), written, error)) return false;
  }
  // the tip path in the insertion plane, with the target
  {
    Eigen::Vector3d u, w;
    const std::string what = plane_axes(run, &u, &w);
    const Eigen::Vector3d a = run.axis.normalized();
    PlotSpec spec;
    spec.title = name + ": tip path in the plane of the insertion axis and " + what;
    spec.x_label = "depth along the insertion axis from the entry point [mm]";
    spec.y_label = "offset from the insertion axis [mm]";
    PlotSeries in_plane, out_of_plane, target, entry;
    in_plane.label = "tip, in the plane";
    in_plane.rgb = plot_colour(0);
    out_of_plane.label = "tip, out of the plane";
    out_of_plane.rgb = plot_colour(2);
    out_of_plane.style = PlotSeries::Style::Dashed;
    for (const RunSample& s : run.samples) {
      const Eigen::Vector3d d = s.tip - run.entry;
      in_plane.x.push_back(units::to_mm(d.dot(a)));
      in_plane.y.push_back(units::to_mm(d.dot(u)));
      out_of_plane.x.push_back(units::to_mm(d.dot(a)));
      out_of_plane.y.push_back(units::to_mm(d.dot(w)));
    }
    target.label = "target";
    target.rgb = plot_colour(1);
    target.style = PlotSeries::Style::Points;
    const Eigen::Vector3d t = run.samples.back().target - run.entry;
    target.x = {units::to_mm(t.dot(a))};
    target.y = {units::to_mm(t.dot(u))};
    entry.label = "entry point";
    entry.rgb = plot_colour(7);
    entry.style = PlotSeries::Style::Points;
    entry.x = {0.0};
    entry.y = {0.0};
    spec.series = {in_plane, out_of_plane, target, entry};
    if (!plot(spec, join(dir, "tip_path.png"), written, error)) return false;
  }
  // seed 004's radius estimates against depth (Fig. 8 of the seed)
  if (!run.curvature.empty()) {
    PlotSpec spec;
    spec.title = name + ": radius of curvature estimates (moreira-curvature)";
    spec.x_label = "tip depth along the axis [mm]";
    spec.y_label = "radius of curvature [mm]";
    PlotSeries offline, online, fused;
    offline.label = "offline r(E), eq. (4)";
    offline.rgb = plot_colour(7);
    offline.style = PlotSeries::Style::Dashed;
    online.label = "online fit";
    online.rgb = plot_colour(1);
    online.style = PlotSeries::Style::Points;
    fused.label = "fused (Kalman)";
    fused.rgb = plot_colour(0);
    for (const guidance::moreira::CurvatureRecord& c : run.curvature) {
      const double d = units::to_mm(c.depth);
      offline.x.push_back(d);
      offline.y.push_back(units::to_mm(c.r_offline));
      online.x.push_back(d);
      online.y.push_back(std::isfinite(c.r_online) ? units::to_mm(c.r_online)
                                                   : std::numeric_limits<double>::quiet_NaN());
      fused.x.push_back(d);
      fused.y.push_back(units::to_mm(c.r_fused));
    }
    spec.series = {fused, offline, online};  // the dashed offline radius over the fused one
    if (!plot(spec, join(dir, "curvature.png"), written, error)) return false;
  }
  return true;
}

bool write_recording_csv(const Recording& rec, const std::string& dir,
                         std::vector<std::string>* written, std::string* error) {
  const RecordingHeader& h = rec.header;
  const SessionScore& sc = rec.end.score;
  const std::vector<std::vector<std::string>> meta = {
      {"acus_version", h.acus_version, ""},
      {"scenario_path", h.scenario_path, ""},
      {"robot", h.robot, ""},
      {"operator", h.operator_kind, ""},
      {"device_period", num(h.device_period), "s"},
      {"time_step", num(h.time_step), "s"},
      {"joint_count", integer(h.joint_count), ""},
      {"ticks", integer(rec.end.ticks), ""},
      {"steps", integer(rec.end.steps), ""},
      {"events", integer(rec.end.events), ""},
      {"score_valid", sc.valid ? "1" : "0", ""},
      {"targeting_error", mm(sc.targeting_error), "mm"},
      {"lateral_targeting_error", mm(sc.lateral_targeting_error), "mm"},
      {"score_time", num(sc.time), "s"},
      {"peak_force", num(sc.peak_force), "N"},
      {"peak_force_time", num(sc.peak_force_time), "s"},
      {"lateral_tissue_displacement", mm(sc.lateral_displacement), "mm"},
      {"scored_steps", integer(sc.steps), ""}};
  if (!write_table(join(dir, "recording.csv"), {"key", "value", "unit"}, meta, written, error)) {
    return false;
  }

  std::vector<std::vector<std::string>> steps;
  for (const StepRecord& s : rec.steps) {
    const Eigen::Vector3d b = s.needle_base.translation();
    const Eigen::Vector3d ax = s.needle_base.linear().col(2);
    std::vector<std::string> r = {integer(s.step),
                                  num(s.time),
                                  mm(b.x()),
                                  mm(b.y()),
                                  mm(b.z()),
                                  num(ax.x()),
                                  num(ax.y()),
                                  num(ax.z()),
                                  mm(s.tip.x()),
                                  mm(s.tip.y()),
                                  mm(s.tip.z()),
                                  num(s.base_force.x()),
                                  num(s.base_force.y()),
                                  num(s.base_force.z()),
                                  num(s.base_torque.x()),
                                  num(s.base_torque.y()),
                                  num(s.base_torque.z()),
                                  mm(s.insertion_depth),
                                  integer(s.tip_layer)};
    for (int i = 0; i < 3; ++i) r.push_back(s.has_em ? mm(s.em_tip[i]) : std::string());
    steps.push_back(std::move(r));
  }
  if (!write_table(
          join(dir, "steps.csv"),
          {"step",      "t_s",     "base_x_mm", "base_y_mm", "base_z_mm", "axis_x",
           "axis_y",    "axis_z",  "tip_x_mm",  "tip_y_mm",  "tip_z_mm",  "fx_n",
           "fy_n",      "fz_n",    "tx_nm",     "ty_nm",     "tz_nm",     "insertion_depth_mm",
           "tip_layer", "em_x_mm", "em_y_mm",   "em_z_mm"},
          steps, written, error)) {
    return false;
  }

  std::vector<std::string> tick_header = {
      "tick",      "t_s",       "master_t_s",  "master_x_mm", "master_y_mm", "master_z_mm",
      "master_qw", "master_qx", "master_qy",   "master_qz",   "grasp_mm",    "pedal",
      "estop",     "reinit",    "master_fx_n", "master_fy_n", "master_fz_n", "safety",
      "flags",     "tool_x_mm", "tool_y_mm",   "tool_z_mm",   "tool_qw",     "tool_qx",
      "tool_qy",   "tool_qz"};
  for (uint32_t j = 0; j < h.joint_count; ++j)
    tick_header.push_back("q" + std::to_string(j) + "_si");
  for (const char* c : {"env_fx_n", "env_fy_n", "env_fz_n", "ft_fx_n", "ft_fy_n", "ft_fz_n",
                        "ft_tx_nm", "ft_ty_nm", "ft_tz_nm"}) {
    tick_header.push_back(c);
  }
  std::vector<std::vector<std::string>> ticks;
  ticks.reserve(rec.ticks.size());
  for (const TickRecord& t : rec.ticks) {
    const Eigen::Vector3d mp = t.master.pose.translation();
    const Eigen::Quaterniond mq(t.master.pose.linear());
    const Eigen::Vector3d tp = t.tool.translation();
    const Eigen::Quaterniond tq(t.tool.linear());
    const auto safety = static_cast<devices::SafetyState>(t.safety_state);
    std::vector<std::string> r = {
        integer(t.tick),
        num(t.time),
        num(t.master.time),
        mm(mp.x()),
        mm(mp.y()),
        mm(mp.z()),
        num(mq.w()),
        num(mq.x()),
        num(mq.y()),
        num(mq.z()),
        mm(t.master.grasp),
        t.master.buttons.pedal ? "1" : "0",
        t.master.buttons.estop ? "1" : "0",
        t.master.buttons.reinit ? "1" : "0",
        num(t.master_force.x()),
        num(t.master_force.y()),
        num(t.master_force.z()),
        t.safety_state <= 4 ? std::string(devices::to_string(safety)) : integer(t.safety_state),
        integer(t.flags),
        mm(tp.x()),
        mm(tp.y()),
        mm(tp.z()),
        num(tq.w()),
        num(tq.x()),
        num(tq.y()),
        num(tq.z())};
    for (uint32_t j = 0; j < h.joint_count; ++j) {
      r.push_back(j < t.joints.size() ? num(t.joints[j]) : std::string());
    }
    for (int i = 0; i < 3; ++i) r.push_back(num(t.environment_force[i]));
    for (int i = 0; i < 6; ++i) r.push_back(t.has_ft ? num(t.ft[i]) : std::string());
    ticks.push_back(std::move(r));
  }
  if (!write_table(join(dir, "ticks.csv"), tick_header, ticks, written, error)) return false;
  return write_table(join(dir, "events.csv"), event_header(), event_rows(rec.events), written,
                     error);
}

}  // namespace acus::app
