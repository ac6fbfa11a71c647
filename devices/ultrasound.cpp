#include "devices/ultrasound.h"

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <string>

namespace acus::devices {

namespace {

constexpr double kPi = 3.14159265358979323846;

// The image plane's axes: n along the insertion axis, b the beam made ⊥ n, u = b × n (so that
// (u, b, n) is right-handed).
struct Axes {
  Eigen::Vector3d u, b, n;
};

Axes axes_of(const UltrasoundParams& p) {
  Axes a;
  a.n = p.axis.normalized();
  a.b = (p.beam_direction - p.beam_direction.dot(a.n) * a.n).normalized();
  a.u = a.b.cross(a.n);
  return a;
}

int image_cols(const UltrasoundParams& p) {
  return std::max(1, static_cast<int>(std::lround(p.width / p.pixel_size)));
}
int image_rows(const UltrasoundParams& p) {
  return std::max(1, static_cast<int>(std::lround(p.depth / p.pixel_size)));
}

// Odd kernel size covering ±3 standard deviations of `sigma_px` pixels (1: no blur).
int kernel_size(double sigma_px) {
  return sigma_px > 0.0 ? 2 * static_cast<int>(std::ceil(3.0 * sigma_px)) + 1 : 1;
}

// Σ w² of the separable Gaussian kernel GaussianBlur applies with these sizes and sigmas: the
// variance of a blurred unit-variance white field.
double kernel_energy(int kx, double sx, int ky, double sy) {
  auto energy = [](int k, double s) {
    if (k <= 1) return 1.0;
    const cv::Mat w = cv::getGaussianKernel(k, s, CV_64F);
    return w.dot(w);
  };
  return energy(kx, sx) * energy(ky, sy);
}

}  // namespace

double default_layer_echogenicity(const sim::Material& m) { return m.rigid ? 0.6 : 0.2; }

std::string check_ultrasound(const UltrasoundParams& p) {
  auto positive = [](double v) { return std::isfinite(v) && v > 0.0; };
  if (!positive(p.rate)) return "rate must be positive";
  if (!positive(p.pixel_size)) return "pixel size must be positive";
  if (!positive(p.width) || p.width < p.pixel_size) return "width must be at least one pixel";
  if (!positive(p.depth) || p.depth < p.pixel_size) return "depth must be at least one pixel";
  if (static_cast<double>(image_cols(p)) * image_rows(p) > 16e6) {
    return "the image would have more than 16 million pixels; use larger pixels";
  }
  if (!p.axis.allFinite() || p.axis.norm() < 1e-12) return "the insertion axis must be non-zero";
  const Eigen::Vector3d n = p.axis.normalized();
  const Eigen::Vector3d b = p.beam_direction - p.beam_direction.dot(n) * n;
  if (!p.beam_direction.allFinite() || b.norm() < 1e-6 * std::max(1.0, p.beam_direction.norm())) {
    return "the beam direction must not be parallel to the insertion axis";
  }
  if (!positive(p.slice_thickness)) return "slice thickness must be positive";
  if (!(p.psf_axial >= 0.0) || !(p.psf_lateral >= 0.0)) return "PSF widths must be >= 0";
  if (!(p.noise >= 0.0) || !(p.attenuation >= 0.0)) return "noise and attenuation must be >= 0";
  if (p.reverberations < 0) return "reverberations must be >= 0";
  return {};
}

Eigen::Vector2d pixel_to_image(const UltrasoundFrame& f, const Eigen::Vector2d& pixel) {
  const double px = f.image.pixel_size;
  return {(pixel.x() + 0.5) * px - 0.5 * f.width, (pixel.y() + 0.5) * px};
}

Eigen::Vector3d pixel_to_world(const UltrasoundFrame& f, const Eigen::Vector2d& pixel) {
  const Eigen::Vector2d q = pixel_to_image(f, pixel);
  return f.probe * Eigen::Vector3d(q.x(), q.y(), 0.0);
}

Eigen::Vector2d world_to_pixel(const UltrasoundFrame& f, const Eigen::Vector3d& p) {
  const Eigen::Vector3d q = f.probe.inverse() * p;
  const double px = f.image.pixel_size;
  return {(q.x() + 0.5 * f.width) / px - 0.5, q.y() / px - 0.5};
}

UltrasoundProbe::UltrasoundProbe(const UltrasoundParams& params)
    : params_(params), rng_(params.seed), placement_rng_(params.seed ^ 0x9E3779B97F4A7C15ULL) {}

Pose UltrasoundProbe::probe_pose(const sim::Snapshot& world) const {
  const UltrasoundParams& p = params_;
  const Axes a = axes_of(p);
  const double s =
      p.follow_tip ? (world.needle_tip - p.axis_origin).dot(a.n) - p.lag : p.plane_position;
  double standoff = 0.0;
  if (p.standoff) {
    standoff = *p.standoff;
  } else {
    // the rest box's face on the −b side: the largest distance of a corner behind the axis
    for (int c = 0; c < 8; ++c) {
      const Eigen::Vector3d w((c & 1) ? world.box_max.x() : world.box_min.x(),
                              (c & 2) ? world.box_max.y() : world.box_min.y(),
                              (c & 4) ? world.box_max.z() : world.box_min.z());
      standoff = std::max(standoff, -(w - p.axis_origin).dot(a.b));
    }
  }
  Pose pose = Pose::Identity();
  pose.linear().col(0) = a.u;
  pose.linear().col(1) = a.b;
  pose.linear().col(2) = a.n;
  pose.translation() = p.axis_origin + s * a.n - standoff * a.b;
  return pose;
}

UltrasoundFrame UltrasoundProbe::render(const sim::Snapshot& world) {
  const UltrasoundParams& p = params_;
  const int cols = image_cols(p), rows = image_rows(p);
  const double px = p.pixel_size;
  UltrasoundFrame f;
  f.time = world.time;
  f.probe = probe_pose(world);
  // the robot's error along the axis (its own stream: the speckle does not depend on it)
  const double placement = p.placement_noise * gauss_(placement_rng_);
  f.probe.translation() += placement * f.probe.linear().col(2);
  f.lag = p.follow_tip ? p.lag : 0.0;
  f.width = p.width;
  f.depth = p.depth;
  f.image.cols = cols;
  f.image.rows = rows;
  f.image.pixel_size = px;
  f.truth.tip = world.needle_tip;
  const Pose to_image = f.probe.inverse();
  // image coordinates (lateral, depth) → continuous pixel
  auto to_pixel = [&](double lat, double dep) {
    return Eigen::Vector2d((lat + 0.5 * p.width) / px - 0.5, dep / px - 0.5);
  };

  // echogenicity of the tissue under each pixel: the tetrahedra that the plane cuts, each
  // filling the pixels whose centre lies inside it (barycentric coordinates >= 0)
  cv::Mat echo(rows, cols, CV_32F, cv::Scalar(0.0f));
  if (world.topology) {
    const auto& tets = world.topology->tets;
    const auto& layer = world.topology->tet_layer;
    std::vector<Eigen::Vector3d> x(world.nodes.size());
    for (size_t i = 0; i < x.size(); ++i) x[i] = to_image * world.nodes[i].cast<double>();
    for (size_t e = 0; e < tets.size(); ++e) {
      const auto& t = tets[e];
      double zmin = x[t[0]].z(), zmax = zmin;
      for (int k = 1; k < 4; ++k) {
        zmin = std::min(zmin, x[t[k]].z());
        zmax = std::max(zmax, x[t[k]].z());
      }
      if (zmin > 0.0 || zmax < 0.0) continue;
      Eigen::Vector2d lo = x[t[0]].head<2>(), hi = lo;
      for (int k = 1; k < 4; ++k) {
        lo = lo.cwiseMin(x[t[k]].head<2>());
        hi = hi.cwiseMax(x[t[k]].head<2>());
      }
      const Eigen::Vector2d plo = to_pixel(lo.x(), lo.y()), phi = to_pixel(hi.x(), hi.y());
      const int c0 = std::max(0, static_cast<int>(std::ceil(plo.x())));
      const int c1 = std::min(cols - 1, static_cast<int>(std::floor(phi.x())));
      const int r0 = std::max(0, static_cast<int>(std::ceil(plo.y())));
      const int r1 = std::min(rows - 1, static_cast<int>(std::floor(phi.y())));
      if (c0 > c1 || r0 > r1) continue;
      const Eigen::Vector3d& a = x[t[0]];
      Eigen::Matrix3d m;
      m << x[t[1]] - a, x[t[2]] - a, x[t[3]] - a;
      Eigen::Matrix3d inv;
      bool invertible = false;
      m.computeInverseWithCheck(inv, invertible, 1e-30);
      if (!invertible) continue;
      const int lay = layer.empty() ? 0 : layer[e];
      const float value = static_cast<float>(
          lay < static_cast<int>(p.layer_echogenicity.size()) ? p.layer_echogenicity[lay] : 0.2);
      constexpr double eps = 1e-9;
      for (int r = r0; r <= r1; ++r) {
        float* row = echo.ptr<float>(r);
        for (int c = c0; c <= c1; ++c) {
          const Eigen::Vector3d q((c + 0.5) * px - 0.5 * p.width, (r + 0.5) * px, 0.0);
          const Eigen::Vector3d l = inv * (q - a);
          if (l.x() < -eps || l.y() < -eps || l.z() < -eps || l.sum() > 1.0 + eps) continue;
          row[c] = value;
        }
      }
    }
  }

  // the PSF in pixels (x: lateral = columns, y: axial = rows)
  const double sx = p.psf_lateral / px, sy = p.psf_axial / px;
  const int kx = kernel_size(sx), ky = kernel_size(sy);
  cv::RNG cv_rng(rng_());  // one draw of the probe's stream per frame

  // fully developed speckle: |h * w| for a circular complex Gaussian white field w, scaled to a
  // unit mean (Rayleigh: mean σ √(π/2) for σ² = Σ h² per component). The field has a margin of
  // half a kernel so that the blur never reads a border.
  cv::Mat speckle(rows, cols, CV_32F, cv::Scalar(1.0f));
  if (p.speckle) {
    const int mx = kx / 2, my = ky / 2;
    cv::Mat w(rows + 2 * my, cols + 2 * mx, CV_32FC2);
    cv_rng.fill(w, cv::RNG::NORMAL, cv::Scalar(0.0, 0.0), cv::Scalar(1.0, 1.0));
    cv::Mat h;
    if (kx > 1 || ky > 1) {
      cv::GaussianBlur(w, h, cv::Size(kx, ky), std::max(sx, 1e-3), std::max(sy, 1e-3),
                       cv::BORDER_REFLECT);
    } else {
      h = w;
    }
    cv::Mat parts[2];
    cv::split(h(cv::Rect(mx, my, cols, rows)), parts);
    cv::magnitude(parts[0], parts[1], speckle);
    const double sigma = std::sqrt(kernel_energy(kx, std::max(sx, 1e-3), ky, std::max(sy, 1e-3)));
    speckle *= 1.0 / (sigma * std::sqrt(0.5 * kPi));
  }

  // the needle: discs of its radius around the axis points within ±3σ of the plane in
  // elevation (σ from the slice thickness's FWHM), weighted by the elevation profile, with the
  // comet tail's copies below; then the PSF
  cv::Mat needle(rows, cols, CV_32F, cv::Scalar(0.0f));
  const double sigma_e = p.slice_thickness / (2.0 * std::sqrt(2.0 * std::log(2.0)));
  const double r = world.needle_radius;
  std::vector<Eigen::Vector3d> axis(world.needle.size());
  for (size_t i = 0; i < axis.size(); ++i) axis[i] = to_image * world.needle[i].cast<double>();
  auto splat = [&](double lat, double dep, double weight) {
    // a disc with an anti-aliased edge (coverage ≈ r − distance + ½ pixel)
    const Eigen::Vector2d c = to_pixel(lat, dep);
    const double rp = r / px;
    const int c0 = std::max(0, static_cast<int>(std::floor(c.x() - rp - 1)));
    const int c1 = std::min(cols - 1, static_cast<int>(std::ceil(c.x() + rp + 1)));
    const int r0 = std::max(0, static_cast<int>(std::floor(c.y() - rp - 1)));
    const int r1 = std::min(rows - 1, static_cast<int>(std::ceil(c.y() + rp + 1)));
    for (int rr = r0; rr <= r1; ++rr) {
      float* row = needle.ptr<float>(rr);
      for (int cc = c0; cc <= c1; ++cc) {
        const double d = std::hypot(cc - c.x(), rr - c.y());
        const double cover = std::clamp(rp - d + 0.5, 0.0, 1.0) * weight;
        row[cc] = std::max(row[cc], static_cast<float>(cover));
      }
    }
  };
  if (axis.size() >= 2 && r > 0.0) {
    const double reach = 3.0 * sigma_e;
    const double step = 0.25 * std::min(px, sigma_e);
    for (size_t s = 0; s + 1 < axis.size(); ++s) {
      const Eigen::Vector3d& a = axis[s];
      const Eigen::Vector3d& b = axis[s + 1];
      if (std::min(a.z(), b.z()) > reach || std::max(a.z(), b.z()) < -reach) continue;
      const double len = (b - a).norm();
      const int n = std::max(1, static_cast<int>(std::ceil(len / step)));
      for (int i = 0; i <= n; ++i) {
        const Eigen::Vector3d q = a + (b - a) * (static_cast<double>(i) / n);
        if (std::abs(q.z()) > reach) continue;
        const double g = std::exp(-0.5 * q.z() * q.z() / (sigma_e * sigma_e));
        double amp = 1.0;
        for (int k = 0; k <= p.reverberations; ++k, amp *= p.reverberation_decay) {
          splat(q.x(), q.y() + k * 2.0 * r, g * amp);
        }
      }
      // the truth: where the axis crosses the plane (the crossing nearest the tip wins)
      if ((a.z() <= 0.0) != (b.z() <= 0.0)) {
        const double t = a.z() / (a.z() - b.z());
        const Eigen::Vector3d c = a + t * (b - a);
        f.truth.crossing = f.probe * Eigen::Vector3d(c.x(), c.y(), 0.0);
        f.truth.crossing_pixel = to_pixel(c.x(), c.y());
        const Eigen::Vector2d& cp = f.truth.crossing_pixel;
        f.truth.needle_crosses =
            cp.x() >= -0.5 && cp.x() <= cols - 0.5 && cp.y() >= -0.5 && cp.y() <= rows - 0.5;
      }
    }
    if (kx > 1 || ky > 1) {
      cv::GaussianBlur(needle, needle, cv::Size(kx, ky), std::max(sx, 1e-3), std::max(sy, 1e-3),
                       cv::BORDER_CONSTANT);
    }
  }

  // amplitude → gray: tissue × speckle + needle, × the depth attenuation, + noise
  cv::Mat noise(rows, cols, CV_32F, cv::Scalar(0.0f));
  if (p.noise > 0.0) cv_rng.fill(noise, cv::RNG::NORMAL, cv::Scalar(0.0), cv::Scalar(p.noise));
  f.image.gray.resize(static_cast<size_t>(rows) * cols);
  const float e_needle = static_cast<float>(p.needle_echogenicity);
  for (int rr = 0; rr < rows; ++rr) {
    const double dep_cm = (rr + 0.5) * px * 100.0;
    const float att = static_cast<float>(std::pow(10.0, -p.attenuation * dep_cm / 20.0));
    const float* e = echo.ptr<float>(rr);
    const float* s = speckle.ptr<float>(rr);
    const float* nd = needle.ptr<float>(rr);
    const float* ns = noise.ptr<float>(rr);
    uint8_t* out = &f.image.gray[static_cast<size_t>(rr) * cols];
    for (int cc = 0; cc < cols; ++cc) {
      const float amp = (e[cc] * s[cc] + (e[cc] > 0.0f ? e_needle * nd[cc] : 0.0f)) * att;
      const float v = 255.0f * amp + ns[cc];
      out[cc] = static_cast<uint8_t>(std::clamp(std::lround(v), 0L, 255L));
    }
  }
  return f;
}

std::optional<UltrasoundFrame> UltrasoundProbe::sample(const sim::Snapshot& world) {
  // a small epsilon keeps frames on the intended instants despite floating-point time sums
  if (world.time + 1e-9 < next_time_ || world.needle.size() < 2) return std::nullopt;
  const double period = 1.0 / params_.rate;
  next_time_ = (std::floor(world.time / period + 1e-9) + 1.0) * period;
  return render(world);
}

}  // namespace acus::devices
