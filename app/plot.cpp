#include "app/plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace acus::app {

namespace {

// A "nice" tick spacing (1, 2 or 5 × 10^k) giving about `target` intervals over `span`.
double nice_step(double span, int target) {
  const double raw = span / std::max(1, target);
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  const double f = raw / mag;
  const double nice = f < 1.5 ? 1.0 : f < 3.5 ? 2.0 : f < 7.5 ? 5.0 : 10.0;
  return nice * mag;
}

std::string tick_label(double v, double step) {
  // enough decimals to tell neighbouring ticks apart
  const int decimals = std::max(0, static_cast<int>(std::ceil(-std::log10(step) - 1e-9)));
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.*f", std::min(decimals, 6), std::abs(v) < 1e-12 * step ? 0.0 : v);
  return buf;
}

cv::Scalar bgr(const std::array<uint8_t, 3>& c) { return cv::Scalar(c[2], c[1], c[0]); }

constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;

// Hershey fonts draw ASCII only: the few non-ASCII signs our labels use are spelled out,
// any other byte beyond ASCII becomes '?'
std::string ascii(const std::string& in) {
  static const std::pair<const char*, const char*> kMap[] = {
      {"\u2212", "-"}, {"\u00b1", "+/-"}, {"\u00b0", " deg"}, {"\u00f4", "o"},
      {"\u00e9", "e"}, {"\u03bc", "mu"}, {"\u03b7", "eta"}, {"\u2013", "-"}, {"\u2014", "-"}};
  std::string out;
  for (size_t i = 0; i < in.size();) {
    bool done = false;
    for (const auto& [from, to] : kMap) {
      const size_t n = std::char_traits<char>::length(from);
      if (in.compare(i, n, from) == 0) {
        out += to;
        i += n;
        done = true;
        break;
      }
    }
    if (done) continue;
    const unsigned char c = static_cast<unsigned char>(in[i]);
    if (c < 0x80) {
      out += in[i++];
      continue;
    }
    // skip one UTF-8 sequence
    size_t n = (c >> 5) == 0x6 ? 2 : (c >> 4) == 0xE ? 3 : (c >> 3) == 0x1E ? 4 : 1;
    out += '?';
    i += n;
  }
  return out;
}

void text(cv::Mat& img, const std::string& raw, cv::Point at, double scale, int align_x,
          int align_y) {
  const std::string s = ascii(raw);
  int base = 0;
  const cv::Size sz = cv::getTextSize(s, kFont, scale, 1, &base);
  at.x -= align_x == 0 ? sz.width / 2 : align_x > 0 ? sz.width : 0;
  at.y += align_y == 0 ? sz.height / 2 : align_y < 0 ? sz.height : 0;
  cv::putText(img, s, at, kFont, scale, cv::Scalar(20, 20, 20), 1, cv::LINE_AA);
}

}  // namespace

std::array<uint8_t, 3> plot_colour(int i) {
  // Okabe–Ito palette (colour-blind safe), black last
  static const std::array<uint8_t, 3> kColours[8] = {
      {0, 114, 178}, {213, 94, 0}, {0, 158, 115}, {204, 121, 167},
      {230, 159, 0}, {86, 180, 233}, {240, 228, 66}, {0, 0, 0}};
  return kColours[((i % 8) + 8) % 8];
}

bool write_plot_png(const PlotSpec& spec, const std::string& path, std::string* error) {
  double x0 = std::numeric_limits<double>::infinity(), x1 = -x0, y0 = x0, y1 = -x0;
  for (const PlotSeries& s : spec.series) {
    const size_t n = std::min(s.x.size(), s.y.size());
    for (size_t i = 0; i < n; ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) continue;
      x0 = std::min(x0, s.x[i]);
      x1 = std::max(x1, s.x[i]);
      y0 = std::min(y0, s.y[i]);
      y1 = std::max(y1, s.y[i]);
    }
  }
  if (!(x0 <= x1) || !(y0 <= y1)) {
    if (error) *error = path + ": the plot '" + spec.title + "' has no finite point";
    return false;
  }
  const int w = std::max(200, spec.width), h = std::max(150, spec.height);
  const int left = 80, right = 20, top = 40, bottom = 60;
  const int pw = w - left - right, ph = h - top - bottom;
  // ranges with a margin; a flat range gets a unit span
  auto pad = [](double& a, double& b) {
    if (b - a < 1e-12 * std::max(1.0, std::abs(a))) {
      a -= 0.5;
      b += 0.5;
    } else {
      const double m = 0.05 * (b - a);
      a -= m;
      b += m;
    }
  };
  pad(x0, x1);
  pad(y0, y1);
  if (spec.equal_axes) {
    // widen the shorter range so that both axes have the same scale [unit/px]
    const double sx = (x1 - x0) / pw, sy = (y1 - y0) / ph;
    if (sx > sy) {
      const double c = 0.5 * (y0 + y1), half = 0.5 * sx * ph;
      y0 = c - half;
      y1 = c + half;
    } else {
      const double c = 0.5 * (x0 + x1), half = 0.5 * sy * pw;
      x0 = c - half;
      x1 = c + half;
    }
  }
  auto px = [&](double x, double y) {
    return cv::Point2d(left + (x - x0) / (x1 - x0) * pw, top + (y1 - y) / (y1 - y0) * ph);
  };

  cv::Mat img(h, w, CV_8UC3, cv::Scalar(255, 255, 255));
  // grid and ticks
  const double xs = nice_step(x1 - x0, 8), ys = nice_step(y1 - y0, 6);
  for (double x = std::ceil(x0 / xs) * xs; x <= x1 + 1e-9 * xs; x += xs) {
    const cv::Point2d a = px(x, y0), b = px(x, y1);
    cv::line(img, a, b, cv::Scalar(230, 230, 230), 1, cv::LINE_AA);
    text(img, tick_label(x, xs), cv::Point(static_cast<int>(a.x), top + ph + 8), 0.4, 0, -1);
  }
  for (double y = std::ceil(y0 / ys) * ys; y <= y1 + 1e-9 * ys; y += ys) {
    const cv::Point2d a = px(x0, y), b = px(x1, y);
    cv::line(img, a, b, cv::Scalar(230, 230, 230), 1, cv::LINE_AA);
    text(img, tick_label(y, ys), cv::Point(left - 6, static_cast<int>(a.y)), 0.4, 1, 0);
  }
  cv::rectangle(img, cv::Point(left, top), cv::Point(left + pw, top + ph), cv::Scalar(60, 60, 60),
                1);
  text(img, spec.title, cv::Point(w / 2, 12), 0.55, 0, -1);
  text(img, spec.x_label, cv::Point(left + pw / 2, h - 22), 0.45, 0, -1);
  // the y label horizontally above the axis (Hershey text does not rotate)
  text(img, spec.y_label, cv::Point(8, top - 16), 0.45, -1, -1);

  // series, clipped to the plot rectangle
  cv::Mat plot = img(cv::Rect(left, top, pw + 1, ph + 1));
  auto local = [&](double x, double y) {
    const cv::Point2d p = px(x, y);
    return cv::Point(static_cast<int>(std::lround(p.x - left)),
                     static_cast<int>(std::lround(p.y - top)));
  };
  for (const PlotSeries& s : spec.series) {
    const size_t n = std::min(s.x.size(), s.y.size());
    const cv::Scalar c = bgr(s.rgb);
    bool have_prev = false;
    cv::Point prev;
    double dash_phase = 0.0;
    for (size_t i = 0; i < n; ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) {
        have_prev = false;
        continue;
      }
      const cv::Point p = local(s.x[i], s.y[i]);
      if (s.style == PlotSeries::Style::Points) {
        cv::circle(plot, p, 3, c, cv::FILLED, cv::LINE_AA);
      } else if (have_prev) {
        if (s.style == PlotSeries::Style::Line) {
          cv::line(plot, prev, p, c, 2, cv::LINE_AA);
        } else {
          // dashes of 8 px on, 6 px off, continuous across segments
          const cv::Point2d d = cv::Point2d(p - prev);
          const double len = std::hypot(d.x, d.y);
          for (double t = 0.0; t < len;) {
            const double period = std::fmod(dash_phase + t, 14.0);
            const double run = period < 8.0 ? 8.0 - period : 14.0 - period;
            const double t2 = std::min(len, t + run);
            if (period < 8.0) {
              cv::line(plot, cv::Point2d(prev) + d * (t / len), cv::Point2d(prev) + d * (t2 / len),
                       c, 2, cv::LINE_AA);
            }
            t = t2;
          }
          dash_phase = std::fmod(dash_phase + len, 14.0);
        }
      }
      prev = p;
      have_prev = true;
    }
  }
  // legend, top right inside the plot
  int row = 0;
  for (const PlotSeries& s : spec.series) {
    if (s.label.empty()) continue;
    const int y = top + 14 + 18 * row++;
    const int xl = left + pw - 190;
    if (s.style == PlotSeries::Style::Points) {
      cv::circle(img, cv::Point(xl + 12, y), 3, bgr(s.rgb), cv::FILLED, cv::LINE_AA);
    } else {
      cv::line(img, cv::Point(xl, y), cv::Point(xl + 24, y), bgr(s.rgb), 2, cv::LINE_AA);
    }
    text(img, s.label, cv::Point(xl + 30, y), 0.4, -1, 0);
  }
  try {
    if (!cv::imwrite(path, img)) {
      if (error) *error = "cannot write " + path;
      return false;
    }
  } catch (const cv::Exception& e) {
    if (error) *error = "cannot write " + path + ": " + e.what();
    return false;
  }
  return true;
}

}  // namespace acus::app
