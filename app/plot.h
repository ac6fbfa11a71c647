#pragma once
// Simple 2-D plots written as PNG (OpenCV drawing and its Hershey fonts): axes with ticks,
// labels, a legend, lines or markers. For the experiments' figures (issue 7); not a plotting
// library, just enough to read a curve.

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace acus::app {

/// One curve or point set.
struct PlotSeries {
  enum class Style { Line, Dashed, Points };
  std::string label;                    // legend text; empty: not in the legend
  std::vector<double> x, y;             // same length; non-finite points are skipped
  std::array<uint8_t, 3> rgb{31, 119, 180};
  Style style = Style::Line;
};

/// A whole figure.
struct PlotSpec {
  std::string title, x_label, y_label;
  std::vector<PlotSeries> series;
  int width = 900, height = 560;        // [px]
  bool equal_axes = false;              // one unit on x is as long as one on y (paths)
};

/// A qualitative colour of index i (a colour-blind-safe cycle of 8).
std::array<uint8_t, 3> plot_colour(int i);

/// Draws `spec` and writes it to `path`; false with `error` set when it cannot (no finite
/// point, unwritable file).
bool write_plot_png(const PlotSpec& spec, const std::string& path, std::string* error);

}  // namespace acus::app
