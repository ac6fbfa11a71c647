#pragma once
// 2-D plots written as PNG by PLplot (Debian's libplplot-dev, through its Cairo driver
// plplot-driver-cairo, device pngcairo): axes with ticks, a grid, axis labels, a title, a
// legend placed where it covers no data, lines, dashed lines or points, and vertical markers
// for events. For the experiments' figures (issue 7) and `acus run --plots` (issue 8 item 7).

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace acus::app {

/// One curve or point set.
struct PlotSeries {
  enum class Style { Line, Dashed, Points };
  std::string label;         // legend text; empty: not in the legend
  std::vector<double> x, y;  // same length; non-finite points are skipped
  std::array<uint8_t, 3> rgb{31, 119, 180};
  Style style = Style::Line;
};

/// A vertical line across the plot at x, e.g. an event (puncture, layer exit).
struct PlotMarker {
  double x = 0.0;
  std::string label;  // written along the line near the top; may be empty
  std::array<uint8_t, 3> rgb{110, 110, 110};
};

/// A whole figure.
struct PlotSpec {
  std::string title, x_label, y_label;  // UTF-8; the labels should name their units
  std::vector<PlotSeries> series;
  std::vector<PlotMarker> markers;  // drawn dashed, behind the series
  int width = 900, height = 560;    // [px]
  bool equal_axes = false;          // one unit on x is as long as one on y (paths)
};

/// Where write_plot_png put the plot area, for tests and callers that annotate the PNG.
struct PlotFrame {
  double left = 0, right = 0, top = 0, bottom = 0;  // plot area in image pixels (y down)
  double x0 = 0, x1 = 0, y0 = 0, y1 = 0;            // the data range it spans
  bool legend_inside = true;  // the legend sits in a corner of the plot area (no data there),
                              // else below it
};

/// A qualitative colour of index i (a colour-blind-safe cycle of 8).
std::array<uint8_t, 3> plot_colour(int i);

/// Draws `spec` and writes it to `path`; false with `error` set when it cannot (no finite
/// point, unwritable file, PLplot's PNG device missing, an error inside PLplot). Never exits
/// the process (PLplot's own handlers would). Safe to call from several threads (PLplot keeps
/// global state: calls are serialised). `frame`, when given, receives the plot area.
bool write_plot_png(const PlotSpec& spec, const std::string& path, std::string* error,
                    PlotFrame* frame = nullptr);

}  // namespace acus::app
