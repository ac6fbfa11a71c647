#include "guidance/us_tip_detection.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

namespace acus::guidance {

const char* to_string(UsTipStatus s) {
  switch (s) {
    case UsTipStatus::kFound:
      return "FOUND";
    case UsTipStatus::kNotFound:
      return "NOT_FOUND";
  }
  return "?";
}

UsTipDetection detect_us_tip(const devices::UltrasoundFrame& frame,
                             const UsTipDetectionParams& params) {
  UsTipDetection d;
  d.time = frame.time;
  const devices::UltrasoundImage& im = frame.image;
  if (im.cols <= 0 || im.rows <= 0 || im.gray.size() != static_cast<size_t>(im.cols) * im.rows) {
    return d;
  }
  // seed 004: median filter, threshold, erosion, dilation
  const cv::Mat src(im.rows, im.cols, CV_8U, const_cast<uint8_t*>(im.gray.data()));
  cv::Mat filtered, binary;
  const int k = std::max(3, params.median_kernel | 1);
  cv::medianBlur(src, filtered, k);
  cv::threshold(filtered, binary, params.threshold, 255, cv::THRESH_BINARY);
  cv::erode(binary, binary,
            cv::getStructuringElement(cv::MORPH_RECT, cv::Size(std::max(1, params.erosion),
                                                               std::max(1, params.erosion))));
  cv::dilate(binary, binary,
             cv::getStructuringElement(cv::MORPH_RECT, cv::Size(std::max(1, params.dilation),
                                                                std::max(1, params.dilation))));

  // the largest blob
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(binary, labels, stats, centroids, 8, CV_32S);
  d.blobs = n - 1;
  int best = -1, best_area = 0;
  for (int l = 1; l < n; ++l) {
    const int area = stats.at<int>(l, cv::CC_STAT_AREA);
    if (area > best_area) {
      best_area = area;
      best = l;
    }
  }
  if (best < 0 || best_area < params.min_area) return d;

  // centroid of the blob's head (within one needle diameter of its shallowest row)
  const int top = stats.at<int>(best, cv::CC_STAT_TOP);
  const int height = stats.at<int>(best, cv::CC_STAT_HEIGHT);
  const int left = stats.at<int>(best, cv::CC_STAT_LEFT);
  const int wide = stats.at<int>(best, cv::CC_STAT_WIDTH);
  const int head =
      params.needle_diameter > 0.0
          ? std::max(1, static_cast<int>(std::lround(params.needle_diameter / im.pixel_size)))
          : height;
  double sc = 0.0, sr = 0.0;
  int count = 0;
  for (int r = top; r < std::min(top + head, top + height); ++r) {
    const int* row = labels.ptr<int>(r);
    for (int c = left; c < left + wide; ++c) {
      if (row[c] != best) continue;
      sc += c;
      sr += r;
      ++count;
    }
  }
  if (count == 0) return d;
  d.status = UsTipStatus::kFound;
  d.area = best_area;
  d.pixel = Eigen::Vector2d(sc / count, sr / count);
  d.in_plane = devices::pixel_to_world(frame, d.pixel);
  d.tip = d.in_plane + frame.lag * frame.probe.linear().col(2);
  return d;
}

void UsTipErrorStats::add(const UsTipDetection& d, const Eigen::Vector3d& truth_tip) {
  ++frames;
  if (d.status != UsTipStatus::kFound) {
    ++not_found;
    return;
  }
  ++found;
  const Eigen::Vector3d e = d.tip - truth_tip;
  const double n = e.norm();
  sum += n;
  sum_sq += n * n;
  max = std::max(max, n);
  axis_sum += e.cwiseAbs();
}

double UsTipErrorStats::stddev() const {
  if (found == 0) return 0.0;
  const double m = mean();
  return std::sqrt(std::max(0.0, sum_sq / found - m * m));
}

std::optional<devices::EmSample> UsTipTracker::update(const UsTipDetection& d,
                                                      const Eigen::Vector3d& axis) {
  if (d.status != UsTipStatus::kFound) return std::nullopt;
  recent_.push_back(d.tip);
  while (static_cast<int>(recent_.size()) > std::max(2, window_)) recent_.pop_front();
  devices::EmSample s;
  s.time = d.time;
  s.position = d.tip;
  s.direction = axis;
  double lo = 0.0, hi = 0.0;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& p : recent_) {
    const double a = (p - d.tip).dot(axis);
    lo = std::min(lo, a);
    hi = std::max(hi, a);
    mean += p;
  }
  if (recent_.size() >= 3 && hi - lo >= min_span_) {
    mean /= static_cast<double>(recent_.size());
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (const Eigen::Vector3d& p : recent_) cov += (p - mean) * (p - mean).transpose();
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
    Eigen::Vector3d dir = eig.eigenvectors().col(2);  // largest eigenvalue last
    if (dir.dot(axis) < 0.0) dir = -dir;
    if (dir.allFinite()) s.direction = dir.normalized();
  }
  return s;
}

UsTipSource::UsTipSource(const devices::UltrasoundParams& probe,
                         const UsTipDetectionParams& detection)
    : probe_(std::make_unique<devices::UltrasoundProbe>(probe)), detection_(detection) {}
UsTipSource::~UsTipSource() = default;
UsTipSource::UsTipSource(UsTipSource&&) noexcept = default;
UsTipSource& UsTipSource::operator=(UsTipSource&&) noexcept = default;

std::optional<devices::EmSample> UsTipSource::sample(const sim::Snapshot& snap, const Pose& base,
                                                     double needle_length,
                                                     const Eigen::Vector3d& axis) {
  const std::optional<devices::UltrasoundFrame> f = probe_->sample(snap);
  if (!f) return std::nullopt;
  const UsTipDetection d = detect_us_tip(*f, detection_);
  errors_.add(d, f->truth.tip);
  if (std::optional<devices::EmSample> t = tracker_.update(d, axis)) {
    seen_ = true;
    return t;
  }
  if (seen_) return std::nullopt;
  // not in the image yet: the robot's kinematics (a straight needle along the base's z)
  devices::EmSample k;
  k.time = f->time;
  k.position = base * Eigen::Vector3d(0.0, 0.0, needle_length);
  k.direction = base.linear().col(2);
  return k;
}

}  // namespace acus::guidance
