#include "app/ct_imaging.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

#include "guidance/ct_registration.h"
#include "guidance/ct_segmentation.h"
#include "sim/core/units.h"

namespace acus::app {

namespace {

using Clock = std::chrono::steady_clock;

// Thrown by the progress callback of a cancelled job: CtScanner::scan holds only standard
// containers, so unwinding through it is safe.
struct Cancelled {};

}  // namespace

std::vector<Pose> measured_references(const DevicesView& d) {
  std::vector<Pose> refs;
  for (size_t i = 0; i < d.em_reference_poses.size() && i < d.em_reference_seen.size(); ++i) {
    if (!d.em_reference_seen[i]) break;
    refs.push_back(d.em_reference_poses[i]);
  }
  return refs;
}

CtImage scan_and_register(const sim::Snapshot& scene, const Scenario& scenario,
                          const std::vector<Pose>& references, const std::string& label,
                          const devices::CtProgress& progress) {
  const auto t0 = Clock::now();
  CtImage out;
  out.label = label;
  out.scene_time = scene.time;
  out.scanner_frame = scenario.ct.frame;
  const devices::CtScanner scanner(scenario.ct);
  devices::CtScan scan = scanner.scan(scene, progress);
  if (!scan.volume) {
    out.error = "scan failed: " + scan.error;
    out.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
    return out;
  }
  out.volume = std::make_shared<const devices::CtVolume>(std::move(*scan.volume));
  if (progress) progress(1.0, "segmentation");
  // seed 003, section III-B: threshold, connected components, volume filter, sphericity
  guidance::MarkerSegmentationParams sp;
  sp.diameter = scenario.ct.marker_diameter;
  sp.threshold = static_cast<int>(std::lround(0.7 * scenario.ct.marker_hu));  // 14000 by default
  const guidance::MarkerSegmentation seg = guidance::segment_markers(*out.volume, sp);
  out.markers_found = static_cast<int>(seg.markers.size());
  std::vector<std::vector<Eigen::Vector3d>> layouts;
  for (const devices::CtMarkerHolder& h : scenario.ct.holders) {
    layouts.push_back(h.markers);
    out.markers_expected += static_cast<int>(h.markers.size());
  }
  auto finish = [&] {
    out.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
    return out;
  };
  if (references.size() < layouts.size() || references.empty()) {
    char line[160];
    std::snprintf(line, sizeof(line),
                  "no registration: %zu of %zu EM reference poses measured (needed: every holder's)",
                  references.size(), layouts.size());
    out.error = line;
    return finish();
  }
  std::vector<Eigen::Vector3d> ct_markers;
  for (const guidance::SegmentedMarker& m : seg.markers) ct_markers.push_back(m.centre);
  // the markers in F_w from the measured reference poses and the holders' layouts
  const std::vector<Eigen::Vector3d> em_markers = guidance::markers_in_reference0(references, layouts);
  const guidance::IcpResult icp = guidance::register_ct_to_em(ct_markers, em_markers);
  out.icp_rms = icp.rms;
  out.icp_iterations = icp.iterations;
  if (!icp.converged) {
    out.error = "no registration: " + (icp.error.empty() ? std::string("ICP did not converge") : icp.error);
    return finish();
  }
  out.registered = true;
  out.T_w_c = icp.transform;
  // tracker -> F_w by reference 0 as measured, then F_w -> F_c by the inverse of ICP's T_w_c
  out.T_c_tracker = icp.transform.inverse() * references.front().inverse();
  return finish();
}

// ---------------------------------------------------------------------------------------------

CtScanJob::~CtScanJob() {
  cancel_ = true;
  join();
}

void CtScanJob::join() {
  if (worker_.joinable()) worker_.join();
}

bool CtScanJob::start(const sim::Snapshot& scene, const Scenario& scenario,
                      const std::vector<Pose>& references, const std::string& label) {
  if (busy_) return false;
  join();  // the last one has finished: reclaim its thread
  busy_ = true;
  cancel_ = false;
  progress_ = 0.0;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stage_ = "starting";
  }
  // copies: the worker owns what it reads (the scenario outlives the job, but copy it anyway,
  // it is small next to the snapshot)
  worker_ = std::thread([this, scene, scenario, references, label] {
    std::shared_ptr<const CtImage> result;
    try {
      CtImage image = scan_and_register(scene, scenario, references, label,
                                        [this](double f, std::string_view stage) {
                                          if (cancel_) throw Cancelled{};
                                          progress_ = f;
                                          std::lock_guard<std::mutex> lock(mutex_);
                                          stage_.assign(stage);
                                        });
      if (!cancel_) result = std::make_shared<const CtImage>(std::move(image));
    } catch (const Cancelled&) {
    } catch (const std::exception& e) {
      CtImage failed;
      failed.label = label;
      failed.error = std::string("scan failed: ") + e.what();
      result = std::make_shared<const CtImage>(std::move(failed));
    }
    {
      std::lock_guard<std::mutex> lock(mutex_);
      done_ = std::move(result);
    }
    busy_ = false;
  });
  return true;
}

std::string CtScanJob::stage() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stage_;
}

bool CtScanJob::poll() {
  std::shared_ptr<const CtImage> done;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    done.swap(done_);
  }
  if (!done) return false;
  image_ = std::move(done);
  return true;
}

// ---------------------------------------------------------------------------------------------

SlicePlane axis_plane(int normal_axis, const Eigen::Vector3d& centre) {
  SlicePlane p;
  p.origin = centre;
  p.normal = Eigen::Vector3d::Unit(normal_axis);
  p.right = Eigen::Vector3d::Unit(normal_axis == 0 ? 1 : 0);
  p.up = Eigen::Vector3d::UnitZ();
  return p;
}

SlicePlane needle_plane(const Eigen::Vector3d& entry, const Eigen::Vector3d& direction,
                        const std::optional<Eigen::Vector3d>& tip, const Eigen::Vector3d& bevel_side) {
  const Eigen::Vector3d a = direction.normalized();
  Eigen::Vector3d side = bevel_side - bevel_side.dot(a) * a;
  if (tip) {
    const Eigen::Vector3d off = (*tip - entry) - (*tip - entry).dot(a) * a;
    if (off.norm() > 1e-3) side = off;  // the needle's own bending plane
  }
  if (side.norm() < 1e-9) side = a.unitOrthogonal();
  SlicePlane p;
  p.origin = entry;
  p.up = -a;
  p.right = side.normalized();
  p.normal = p.right.cross(p.up).normalized();
  return p;
}

double sample_hu(const devices::CtVolume& v, const Eigen::Vector3d& p_c, double outside) {
  const Eigen::Vector3d g = (p_c - v.origin).cwiseQuotient(v.spacing);
  const double gx = std::floor(g.x()), gy = std::floor(g.y()), gz = std::floor(g.z());
  const int i = static_cast<int>(gx), j = static_cast<int>(gy), k = static_cast<int>(gz);
  if (!(g.allFinite()) || i < 0 || j < 0 || k < 0 || i + 1 >= v.dims.x() || j + 1 >= v.dims.y() ||
      k + 1 >= v.dims.z()) {
    return outside;
  }
  const double fx = g.x() - gx, fy = g.y() - gy, fz = g.z() - gz;
  auto at = [&](int di, int dj, int dk) { return static_cast<double>(v.at(i + di, j + dj, k + dk)); };
  const double c00 = at(0, 0, 0) * (1 - fx) + at(1, 0, 0) * fx;
  const double c10 = at(0, 1, 0) * (1 - fx) + at(1, 1, 0) * fx;
  const double c01 = at(0, 0, 1) * (1 - fx) + at(1, 0, 1) * fx;
  const double c11 = at(0, 1, 1) * (1 - fx) + at(1, 1, 1) * fx;
  const double c0 = c00 * (1 - fy) + c10 * fy, c1 = c01 * (1 - fy) + c11 * fy;
  return c0 * (1 - fz) + c1 * fz;
}

std::vector<uint8_t> slice_grey(const devices::CtVolume& v, const Pose& T_c_tracker,
                                const SlicePlane& plane, double x0, double x1, double y0,
                                double y1, int width, int height, double level, double window) {
  std::vector<uint8_t> grey(static_cast<size_t>(std::max(width, 0)) * std::max(height, 0), 0);
  if (width <= 0 || height <= 0 || v.hu.empty()) return grey;
  window = std::max(window, 1.0);
  const double lo = level - 0.5 * window;
  const double outside = -1000.0;  // air
  for (int r = 0; r < height; ++r) {
    // row 0 at the top (y1), pixel centres
    const double y = y1 - (y1 - y0) * (r + 0.5) / height;
    for (int c = 0; c < width; ++c) {
      const double x = x0 + (x1 - x0) * (c + 0.5) / width;
      const double hu = sample_hu(v, T_c_tracker * plane.to_world(x, y), outside);
      const double g = std::clamp(255.0 * (hu - lo) / window, 0.0, 255.0);
      grey[static_cast<size_t>(r) * width + c] = static_cast<uint8_t>(std::lround(g));
    }
  }
  return grey;
}

}  // namespace acus::app
