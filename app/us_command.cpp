#include "app/us_command.h"

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>

#include "app/commands.h"
#include "app/session.h"
#include "devices/ultrasound.h"
#include "guidance/us_tip_detection.h"
#include "sim/core/units.h"

namespace acus::app {

namespace {

using Clock = std::chrono::steady_clock;

// The frame as a colour image: the detection as a green circle, the truth (where the needle's
// axis crosses the plane) as a small red cross, a caption, and a 10 mm scale bar.
cv::Mat draw(const devices::UltrasoundFrame& f, const guidance::UsTipDetection& d) {
  const cv::Mat gray(f.image.rows, f.image.cols, CV_8U, const_cast<uint8_t*>(f.image.gray.data()));
  cv::Mat bgr;
  cv::cvtColor(gray, bgr, cv::COLOR_GRAY2BGR);
  const double px = f.image.pixel_size;
  if (f.truth.needle_crosses) {
    const cv::Point c(static_cast<int>(std::lround(f.truth.crossing_pixel.x())),
                      static_cast<int>(std::lround(f.truth.crossing_pixel.y())));
    cv::drawMarker(bgr, c, cv::Scalar(0, 0, 255), cv::MARKER_CROSS, 5, 1);
  }
  char caption[160];
  if (d.status == guidance::UsTipStatus::kFound) {
    const cv::Point c(static_cast<int>(std::lround(d.pixel.x())),
                      static_cast<int>(std::lround(d.pixel.y())));
    cv::circle(bgr, c, static_cast<int>(std::lround(1.5e-3 / px)), cv::Scalar(0, 255, 0), 1,
               cv::LINE_AA);
    std::snprintf(caption, sizeof caption, "t = %.2f s  tip FOUND  error %.2f mm", f.time,
                  units::to_mm((d.tip - f.truth.tip).norm()));
  } else {
    std::snprintf(caption, sizeof caption, "t = %.2f s  tip NOT FOUND", f.time);
  }
  cv::putText(bgr, caption, cv::Point(4, 14), cv::FONT_HERSHEY_SIMPLEX, 0.4,
              cv::Scalar(0, 255, 255), 1, cv::LINE_AA);
  const int bar = static_cast<int>(std::lround(10e-3 / px));
  const cv::Point a(bgr.cols - bar - 8, bgr.rows - 10), b(bgr.cols - 8, bgr.rows - 10);
  cv::line(bgr, a, b, cv::Scalar(255, 255, 255), 1);
  cv::putText(bgr, "10 mm", cv::Point(a.x, a.y - 4), cv::FONT_HERSHEY_SIMPLEX, 0.35,
              cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  return bgr;
}

}  // namespace

int cmd_us(const UsOptions& o) {
  namespace fs = std::filesystem;
  if (!o.out.empty() && fs::path(o.out).extension() != ".png") {
    std::cerr << "acus: us: --out must be a .png file, got '" << o.out << "'\n";
    return kExitBadInput;
  }
  const ScenarioLoad load = load_scenario(o.scenario);
  if (!load.ok()) {
    std::cerr << "acus: " << load.error << "\n";
    return kExitBadInput;
  }
  const std::string bad = devices::check_ultrasound(load.scenario->ultrasound);
  if (!bad.empty()) {
    std::cerr << "acus: us: " << o.scenario << ": [devices.ultrasound]: " << bad << "\n";
    return kExitBadInput;
  }
  std::string error;
  auto session = Session::create(*load.scenario, &error);
  if (!session) {
    std::cerr << "acus: " << error << "\n";
    return kExitBadInput;
  }
  devices::UltrasoundProbe probe(load.scenario->ultrasound);
  guidance::UsTipDetectionParams detector;
  detector.needle_diameter = load.scenario->model.needle.outer_diameter;
  guidance::UsTipErrorStats stats;
  std::optional<devices::UltrasoundFrame> last;
  guidance::UsTipDetection last_detection;
  double image_seconds = 0.0, detect_seconds = 0.0;
  auto frame = [&](const sim::Snapshot& s) {
    const auto t0 = Clock::now();
    std::optional<devices::UltrasoundFrame> f = probe.sample(s);
    if (!f) return;
    const auto t1 = Clock::now();
    last_detection = guidance::detect_us_tip(*f, detector);
    image_seconds += std::chrono::duration<double>(t1 - t0).count();
    detect_seconds += std::chrono::duration<double>(Clock::now() - t1).count();
    stats.add(last_detection, f->truth.tip);
    last = std::move(f);
  };
  frame(session->snapshot());
  const double h = session->simulation().model().solver.time_step;
  while (session->snapshot().time + 0.5 * h < o.seconds && !session->simulation().paused()) {
    session->wait_for_assistant();
    session->step();
    frame(session->snapshot());
  }
  if (!last) last = probe.render(session->snapshot());

  const devices::UltrasoundParams& p = probe.params();
  char plane[96];
  if (p.follow_tip) {
    std::snprintf(plane, sizeof plane, "following the tip %.2f mm behind it", units::to_mm(p.lag));
  } else {
    std::snprintf(plane, sizeof plane, "fixed %.2f mm along the axis from the entry point",
                  units::to_mm(p.plane_position));
  }
  std::printf("ultrasound: %d x %d pixels of %.3g mm (%.0f x %.0f mm), %.0f Hz, plane %s\n",
              last->image.cols, last->image.rows, units::to_mm(p.pixel_size), units::to_mm(p.width),
              units::to_mm(p.depth), p.rate, plane);
  std::printf("  %d frames in %.2f s: tip found in %d, not found in %d\n", stats.frames,
              session->snapshot().time, stats.found, stats.not_found);
  if (stats.found > 0) {
    const Eigen::Vector3d ax = stats.axis_mean();
    std::printf(
        "  detection error |tip - truth|: mean %.3f mm, std %.3f mm, max %.3f mm; mean "
        "|error| per axis x %.3f, y %.3f, z %.3f mm\n",
        units::to_mm(stats.mean()), units::to_mm(stats.stddev()), units::to_mm(stats.max),
        units::to_mm(ax.x()), units::to_mm(ax.y()), units::to_mm(ax.z()));
  }
  if (stats.frames > 0) {
    std::printf("  per frame: image %.2f ms, detection %.2f ms (wall)\n",
                1e3 * image_seconds / stats.frames, 1e3 * detect_seconds / stats.frames);
  }
  const Eigen::Vector3d tip = session->snapshot().needle_tip;
  std::printf("  last frame t = %.3f s: %s", last->time,
              guidance::to_string(last_detection.status));
  if (last_detection.status == guidance::UsTipStatus::kFound) {
    std::printf(" at pixel (%.1f, %.1f), tip (%.2f, %.2f, %.2f) mm, truth (%.2f, %.2f, %.2f) mm",
                last_detection.pixel.x(), last_detection.pixel.y(),
                units::to_mm(last_detection.tip.x()), units::to_mm(last_detection.tip.y()),
                units::to_mm(last_detection.tip.z()), units::to_mm(tip.x()), units::to_mm(tip.y()),
                units::to_mm(tip.z()));
  }
  if (last_detection.status != guidance::UsTipStatus::kFound) {
    std::printf(" (truth: tip (%.2f, %.2f, %.2f) mm, the needle %s the image plane)",
                units::to_mm(tip.x()), units::to_mm(tip.y()), units::to_mm(tip.z()),
                last->truth.needle_crosses ? "crosses" : "does not cross");
  }
  std::printf("\n");
  if (!o.out.empty()) {
    bool written = false;
    try {
      written = cv::imwrite(o.out, draw(*last, last_detection));
    } catch (const cv::Exception& e) {
      std::cerr << "acus: us: " << e.what() << "\n";
    }
    if (!written) {
      std::cerr << "acus: us: cannot write " << o.out << "\n";
      return kExitFailure;
    }
    std::printf("%s: B-mode frame at t = %.3f s (green: detection, red: truth)\n", o.out.c_str(),
                last->time);
  }
  return session->simulation().paused() ? kExitFailure : kExitOk;
}

}  // namespace acus::app
