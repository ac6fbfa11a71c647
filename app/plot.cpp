#include "app/plot.h"

#include <plplot.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <limits>
#include <mutex>

namespace acus::app {

namespace {

// PLplot keeps one global state (the current stream, the exit and abort handlers): every use
// holds this mutex.
std::mutex g_plplot;

// PLplot's error paths. plexit() (fatal: out of memory, a driver that cannot be loaded, a
// file it cannot open after retries) calls the exit handler and then exit() whatever the
// handler returns, so the handler jumps back into write_plot_png instead; the calls between
// setjmp and longjmp (draw_pass) hold no object with a destructor. plabort() (a bad argument
// to one call; that call is skipped) is recorded and reported as a failure.
std::jmp_buf g_exit_jump;
char g_exit_message[512];
char g_abort_message[512];
bool g_aborted = false;
char g_errmsg[1024];  // plsError's buffer (set: plabort() prints nothing to stderr)
PLINT g_errcode = 0;

extern "C" int on_plexit(const char* message) {
  std::snprintf(g_exit_message, sizeof(g_exit_message), "%s", message ? message : "");
  std::longjmp(g_exit_jump, 1);
}

extern "C" void on_plabort(const char* message) {
  if (!g_aborted) {
    std::snprintf(g_abort_message, sizeof(g_abort_message), "%s", message ? message : "");
  }
  g_aborted = true;
}

constexpr const char* kDevice = "pngcairo";

// Whether PLplot lists the PNG device (its driver is a plug-in, plplot-driver-cairo). Asking
// plsdev() for a missing device would prompt on stdin for another one.
bool have_png_device() {
  static int known = -1;  // under g_plplot
  if (known < 0) {
    PLCHAR_VECTOR menu[256];
    PLCHAR_VECTOR names[256];
    const char** pm = menu;
    const char** pn = names;
    int n = 256;
    plgDevs(&pm, &pn, &n);
    known = 0;
    for (int i = 0; i < n; ++i) {
      if (pn[i] && std::strcmp(pn[i], kDevice) == 0) known = 1;
    }
  }
  return known == 1;
}

// '#' starts PLplot's text escapes; everything else (UTF-8) is drawn as it is by Cairo.
std::string escape(const std::string& s) {
  std::string out;
  out.reserve(s.size());
  for (char c : s) {
    out += c;
    if (c == '#') out += '#';
  }
  return out;
}

// Colour map 0 indices.
constexpr PLINT kBackground = 0, kInk = 1, kGrid = 2, kFirstFree = 3;

// One polyline (a finite run of a line series) or a point set, in the order drawn.
struct Run {
  std::vector<PLFLT> x, y;
};

struct DrawSeries {
  PLINT colour = 0;
  PlotSeries::Style style = PlotSeries::Style::Line;
  std::vector<Run> runs;
};

struct DrawMarker {
  PLINT colour = 0;
  PLFLT x = 0;
  std::string label;  // escaped; empty: no label (or suppressed: too close to another)
};

// Everything one pass draws, prepared beforehand (the pass itself makes no C++ object).
struct Pass {
  bool measure = false;  // pass 1: only the viewport and the legend's size
  std::string path;
  int width = 0, height = 0;
  std::vector<std::array<uint8_t, 3>> colours;  // cmap0 from kFirstFree on
  std::string title, x_label, y_label;
  PLFLT title_scale = 1.0;  // < 1: a long title in smaller characters, to fit the page
  std::vector<DrawSeries> series;
  std::vector<DrawMarker> markers;
  // legend
  std::vector<std::string> legend_text;
  std::vector<PLINT> legend_opt, legend_colour, legend_style, legend_symbol_number;
  std::vector<PLFLT> legend_width, legend_symbol_scale;
  std::vector<std::string> legend_symbol;
  std::vector<PLCHAR_VECTOR> legend_text_ptr, legend_symbol_ptr;
  std::vector<PLINT> legend_text_colour, legend_box_colour, legend_box_pattern;
  std::vector<PLFLT> legend_box_scale, legend_box_width;
  PLINT legend_position = PL_POSITION_INSIDE | PL_POSITION_TOP | PL_POSITION_RIGHT;
  PLFLT legend_x = 0.02, legend_y = 0.02;
  PLINT legend_columns = 1;  // > 1: one row of that many entries per line (below the plot)
  // the viewport (normalised device coordinates; < 0: PLplot's standard one) and the window
  PLFLT vx0 = -1, vx1 = -1, vy0 = -1, vy1 = -1;
  PLFLT x0 = 0, x1 = 1, y0 = 0, y1 = 1;
  // results
  PLFLT out_vx0 = 0, out_vx1 = 0, out_vy0 = 0, out_vy1 = 0;  // the viewport used
  PLFLT page_w_mm = 0, page_h_mm = 0;                        // the page
  PLFLT char_mm = 0;                                         // character height
  PLFLT legend_w = 0, legend_h = 0;  // the legend's size, in viewport fractions
  // pass 1 also measures the legend laid out in 1..kMaxColumns columns
  static constexpr int kMaxColumns = 6;
  PLFLT column_w[kMaxColumns + 1] = {}, column_h[kMaxColumns + 1] = {};
};

constexpr PLFLT kSeriesWidth = 2.0, kAxisWidth = 1.0;
constexpr const char* kPointSymbol = "\u25cf";  // ●
constexpr PLFLT kPointScale = 0.55;

void draw_legend(Pass& p) {
  if (p.legend_text.empty()) return;
  PLFLT w = 0, h = 0;
  plcol0(kInk);
  pllsty(1);
  plwidth(kAxisWidth);
  const PLINT n = static_cast<PLINT>(p.legend_text.size());
  const PLINT columns = std::min(p.legend_columns, n);
  const PLINT rows = columns > 1 ? (n + columns - 1) / columns : 0;
  pllegend(&w, &h,
           PL_LEGEND_BACKGROUND | PL_LEGEND_BOUNDING_BOX | (columns > 1 ? PL_LEGEND_ROW_MAJOR : 0),
           p.legend_position, p.legend_x, p.legend_y, 0.07, kBackground, kGrid, 1, rows,
           columns > 1 ? columns : 0, n, p.legend_opt.data(), 0.8, 0.9, 2.0, 0.0,
           p.legend_text_colour.data(), p.legend_text_ptr.data(), p.legend_box_colour.data(),
           p.legend_box_pattern.data(), p.legend_box_scale.data(), p.legend_box_width.data(),
           p.legend_colour.data(), p.legend_style.data(), p.legend_width.data(),
           p.legend_colour.data(), p.legend_symbol_scale.data(), p.legend_symbol_number.data(),
           p.legend_symbol_ptr.data());
  p.legend_w = w;
  p.legend_h = h;
}

// One PLplot session: init, draw, end. Only plain data is made here (see on_plexit).
void draw_pass(Pass& p) {
  plsdev(kDevice);
  plsfnam(p.path.c_str());
  plspage(0, 0, p.width, p.height, 0, 0);
  plscmap0n(kFirstFree + static_cast<PLINT>(p.colours.size()));
  plscolbg(255, 255, 255);
  plsError(&g_errcode, g_errmsg);
  plinit();
  plscol0(kBackground, 255, 255, 255);
  plscol0(kInk, 40, 40, 40);
  plscol0(kGrid, 220, 220, 220);
  for (size_t i = 0; i < p.colours.size(); ++i) {
    plscol0(kFirstFree + static_cast<PLINT>(i), p.colours[i][0], p.colours[i][1], p.colours[i][2]);
  }
  pladv(0);
  if (p.vx0 < 0) {
    plvsta();
  } else {
    plvpor(p.vx0, p.vx1, p.vy0, p.vy1);
  }
  plgvpd(&p.out_vx0, &p.out_vx1, &p.out_vy0, &p.out_vy1);
  PLFLT sx0 = 0, sx1 = 0, sy0 = 0, sy1 = 0;
  plgspa(&sx0, &sx1, &sy0, &sy1);
  p.page_w_mm = sx1 - sx0;
  p.page_h_mm = sy1 - sy0;
  PLFLT def = 0, ht = 0;
  plgchr(&def, &ht);
  p.char_mm = ht;
  plwind(p.x0, p.x1, p.y0, p.y1);
  if (p.measure) {
    for (int c = Pass::kMaxColumns; c >= 1; --c) {
      p.legend_columns = c;
      draw_legend(p);
      p.column_w[c] = p.legend_w;
      p.column_h[c] = p.legend_h;
    }
    plend1();
    return;
  }
  // grid, then the event markers, then the data, then the frame and labels on top
  plcol0(kGrid);
  plwidth(kAxisWidth);
  pllsty(1);
  plbox("g", 0, 0, "g", 0, 0);
  {
    // marker labels: text along the line (upwards), its right edge a little left of it
    const PLFLT vp_w_mm = (p.out_vx1 - p.out_vx0) * p.page_w_mm;
    const PLFLT vp_h_mm = (p.out_vy1 - p.out_vy0) * p.page_h_mm;
    const PLFLT dx_world = vp_w_mm > 0 ? 0.9 * ht / vp_w_mm * (p.x1 - p.x0) : 0;
    const PLFLT dy_world = vp_h_mm > 0 ? 0.8 * ht / vp_h_mm * (p.y1 - p.y0) : 0;
    for (const DrawMarker& m : p.markers) {
      plcol0(m.colour);
      pllsty(2);
      plwidth(kAxisWidth);
      pljoin(m.x, p.y0, m.x, p.y1);
      if (!m.label.empty()) {
        pllsty(1);
        plschr(0, 0.75);
        plptex(m.x - 0.5 * dx_world, p.y1 - dy_world, 0, 1, 1.0, m.label.c_str());
        plschr(0, 1.0);
      }
    }
  }
  for (const DrawSeries& s : p.series) {
    plcol0(s.colour);
    plwidth(kSeriesWidth);
    pllsty(s.style == PlotSeries::Style::Dashed ? 2 : 1);
    for (const Run& r : s.runs) {
      const PLINT n = static_cast<PLINT>(r.x.size());
      if (s.style == PlotSeries::Style::Points) {
        plschr(0, kPointScale);
        plstring(n, r.x.data(), r.y.data(), kPointSymbol);
        plschr(0, 1.0);
      } else if (n >= 2) {
        plline(n, r.x.data(), r.y.data());
      } else if (n == 1) {
        plschr(0, 0.4);
        plstring(n, r.x.data(), r.y.data(), kPointSymbol);
        plschr(0, 1.0);
      }
    }
  }
  plcol0(kInk);
  plwidth(kAxisWidth);
  pllsty(1);
  plbox("bcnst", 0, 0, "bcnstv", 0, 0);
  pllab(p.x_label.c_str(), p.y_label.c_str(), "");
  plschr(0, p.title_scale);
  plmtex("t", 2.0 / p.title_scale, 0.5, 0.5, p.title.c_str());  // where pllab puts it
  plschr(0, 1.0);
  draw_legend(p);
  plend1();
}

// Runs one pass with PLplot's fatal errors caught; false with `error` set when it exited.
bool guarded_pass(Pass& p, std::string* error) {
  if (setjmp(g_exit_jump) != 0) {
    // PLplot gave up inside a call: tidy the stream as plexit would have
    plsexit(nullptr);
    plend();
    plsexit(on_plexit);
    if (error) *error = p.path + ": PLplot: " + g_exit_message;
    return false;
  }
  draw_pass(p);
  return true;
}

// Pads a range by 5% (a flat one gets a unit span).
void pad(double& a, double& b) {
  if (b - a < 1e-12 * std::max(1.0, std::abs(a))) {
    a -= 0.5;
    b += 0.5;
  } else {
    const double m = 0.05 * (b - a);
    a -= m;
    b += m;
  }
}

// Widens the shorter range so one unit is as long on x as on y, for a plot area of
// w_mm × h_mm.
void equalise(double& x0, double& x1, double& y0, double& y1, double w_mm, double h_mm) {
  if (!(w_mm > 0) || !(h_mm > 0)) return;
  const double sx = (x1 - x0) / w_mm, sy = (y1 - y0) / h_mm;
  if (sx > sy) {
    const double c = 0.5 * (y0 + y1), half = 0.5 * sx * h_mm;
    y0 = c - half;
    y1 = c + half;
  } else {
    const double c = 0.5 * (x0 + x1), half = 0.5 * sy * w_mm;
    x0 = c - half;
    x1 = c + half;
  }
}

// Whether the segment (ax, ay)-(bx, by) meets the box [bx0, bx1] × [by0, by1]
// (Liang–Barsky clipping).
bool segment_hits_box(double ax, double ay, double bx, double by, double x0, double x1, double y0,
                      double y1) {
  double t0 = 0.0, t1 = 1.0;
  const double dx = bx - ax, dy = by - ay;
  const double p[4] = {-dx, dx, -dy, dy};
  const double q[4] = {ax - x0, x1 - ax, ay - y0, y1 - ay};
  for (int i = 0; i < 4; ++i) {
    if (p[i] == 0.0) {
      if (q[i] < 0.0) return false;
    } else {
      const double t = q[i] / p[i];
      if (p[i] < 0.0) {
        t0 = std::max(t0, t);
      } else {
        t1 = std::min(t1, t);
      }
      if (t0 > t1) return false;
    }
  }
  return true;
}

}  // namespace

std::array<uint8_t, 3> plot_colour(int i) {
  // Okabe–Ito palette (colour-blind safe), black last
  static const std::array<uint8_t, 3> kColours[8] = {{0, 114, 178},   {213, 94, 0},  {0, 158, 115},
                                                     {204, 121, 167}, {230, 159, 0}, {86, 180, 233},
                                                     {240, 228, 66},  {0, 0, 0}};
  return kColours[((i % 8) + 8) % 8];
}

bool write_plot_png(const PlotSpec& spec, const std::string& path, std::string* error,
                    PlotFrame* frame) {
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
  // markers widen the x range only when they lie just outside it
  for (const PlotMarker& m : spec.markers) {
    if (std::isfinite(m.x)) {
      x0 = std::min(x0, m.x);
      x1 = std::max(x1, m.x);
    }
  }
  pad(x0, x1);
  pad(y0, y1);

  Pass pass;
  pass.path = path;
  pass.width = std::max(200, spec.width);
  pass.height = std::max(150, spec.height);
  pass.title = escape(spec.title);
  pass.x_label = escape(spec.x_label);
  pass.y_label = escape(spec.y_label);
  for (const PlotSeries& s : spec.series) {
    DrawSeries d;
    d.colour = kFirstFree + static_cast<PLINT>(pass.colours.size());
    pass.colours.push_back(s.rgb);
    d.style = s.style;
    const size_t n = std::min(s.x.size(), s.y.size());
    Run run;
    for (size_t i = 0; i < n; ++i) {
      if (std::isfinite(s.x[i]) && std::isfinite(s.y[i])) {
        run.x.push_back(s.x[i]);
        run.y.push_back(s.y[i]);
      } else if (!run.x.empty() && s.style != PlotSeries::Style::Points) {
        d.runs.push_back(std::move(run));  // a gap breaks the line
        run = Run{};
      }
    }
    if (!run.x.empty()) d.runs.push_back(std::move(run));
    if (!s.label.empty()) {
      pass.legend_text.push_back(escape(s.label));
      pass.legend_opt.push_back(s.style == PlotSeries::Style::Points ? PL_LEGEND_SYMBOL
                                                                     : PL_LEGEND_LINE);
      pass.legend_colour.push_back(d.colour);
      pass.legend_style.push_back(s.style == PlotSeries::Style::Dashed ? 2 : 1);
      pass.legend_width.push_back(kSeriesWidth);
      pass.legend_symbol.push_back(kPointSymbol);
      pass.legend_symbol_scale.push_back(kPointScale);
      pass.legend_symbol_number.push_back(1);
      pass.legend_text_colour.push_back(kInk);
      pass.legend_box_colour.push_back(kBackground);
      pass.legend_box_pattern.push_back(0);
      pass.legend_box_scale.push_back(1.0);
      pass.legend_box_width.push_back(1.0);
    }
    pass.series.push_back(std::move(d));
  }
  for (size_t i = 0; i < pass.legend_text.size(); ++i) {
    pass.legend_text_ptr.push_back(pass.legend_text[i].c_str());
    pass.legend_symbol_ptr.push_back(pass.legend_symbol[i].c_str());
  }
  std::vector<PlotMarker> markers;
  for (const PlotMarker& m : spec.markers) {
    if (std::isfinite(m.x)) markers.push_back(m);
  }
  std::stable_sort(markers.begin(), markers.end(),
                   [](const PlotMarker& a, const PlotMarker& b) { return a.x < b.x; });
  for (const PlotMarker& m : markers) {
    DrawMarker d;
    d.colour = kFirstFree + static_cast<PLINT>(pass.colours.size());
    pass.colours.push_back(m.rgb);
    d.x = m.x;
    d.label = escape(m.label);
    pass.markers.push_back(std::move(d));
  }

  std::lock_guard<std::mutex> lock(g_plplot);
  if (!have_png_device()) {
    if (error) {
      *error = path + ": PLplot has no '" + kDevice +
               "' device (install plplot-driver-cairo, tools/install-deps.sh)";
    }
    return false;
  }
  {
    // PLplot retries an unwritable file and then exits: check first
    std::FILE* f = std::fopen(path.c_str(), "wb");
    if (!f) {
      if (error) *error = "cannot write " + path + ": " + std::strerror(errno);
      return false;
    }
    std::fclose(f);
  }
  plsexit(on_plexit);
  plsabort(on_plabort);
  g_aborted = false;
  g_abort_message[0] = '\0';
  auto finish = [&](bool ok) {
    plsexit(nullptr);
    plsabort(nullptr);
    if (ok && g_aborted) {
      if (error) *error = path + ": PLplot: " + g_abort_message;
      return false;
    }
    return ok;
  };

  // pass 1: PLplot's standard viewport, the character height and the legend's size
  pass.measure = true;
  pass.x0 = 0;
  pass.x1 = 1;
  pass.y0 = 0;
  pass.y1 = 1;
  if (!guarded_pass(pass, error)) return finish(false);
  double vx0 = pass.out_vx0, vx1 = pass.out_vx1, vy0 = pass.out_vy0, vy1 = pass.out_vy1;
  const double page_w = pass.page_w_mm, page_h = pass.page_h_mm;
  if (spec.equal_axes) equalise(x0, x1, y0, y1, (vx1 - vx0) * page_w, (vy1 - vy0) * page_h);

  // the legend: the first corner of the plot area (top right, top left, bottom right, bottom
  // left) where it covers no data and no marker; else outside, right of a narrower plot
  bool inside = true;
  if (!pass.legend_text.empty()) {
    const double lw = pass.legend_w, lh = pass.legend_h;
    const double off = 0.02;
    struct Corner {
      PLINT position;
      double bx0, bx1, by0, by1;  // the legend box in viewport fractions
    };
    const Corner corners[4] = {
        {PL_POSITION_TOP | PL_POSITION_RIGHT, 1 - off - lw, 1 - off, 1 - off - lh, 1 - off},
        {PL_POSITION_TOP | PL_POSITION_LEFT, off, off + lw, 1 - off - lh, 1 - off},
        {PL_POSITION_BOTTOM | PL_POSITION_RIGHT, 1 - off - lw, 1 - off, off, off + lh},
        {PL_POSITION_BOTTOM | PL_POSITION_LEFT, off, off + lw, off, off + lh}};
    auto fx = [&](double x) { return (x - x0) / (x1 - x0); };
    auto fy = [&](double y) { return (y - y0) / (y1 - y0); };
    int chosen = -1;
    for (int c = 0; c < 4 && chosen < 0; ++c) {
      // a margin around the box for line widths and point symbols
      const double m = 0.01;
      const double bx0 = corners[c].bx0 - m, bx1 = corners[c].bx1 + m;
      const double by0 = corners[c].by0 - m, by1 = corners[c].by1 + m;
      bool hit = false;
      for (const DrawSeries& s : pass.series) {
        for (const Run& r : s.runs) {
          for (size_t i = 0; i < r.x.size() && !hit; ++i) {
            const double ax = fx(r.x[i]), ay = fy(r.y[i]);
            if (s.style == PlotSeries::Style::Points || r.x.size() == 1) {
              hit = ax >= bx0 && ax <= bx1 && ay >= by0 && ay <= by1;
            } else if (i + 1 < r.x.size()) {
              hit = segment_hits_box(ax, ay, fx(r.x[i + 1]), fy(r.y[i + 1]), bx0, bx1, by0, by1);
            }
          }
        }
      }
      // a marker's label is at the top, left of its line; the line itself may pass behind a
      // legend in a bottom corner
      for (const DrawMarker& mk : pass.markers) {
        const double mx = fx(mk.x);
        const bool top = (corners[c].position & PL_POSITION_TOP) != 0;
        hit = hit || (top && !mk.label.empty() && mx >= bx0 - 0.03 && mx <= bx1 + 0.01);
      }
      if (!hit) chosen = c;
    }
    if (chosen >= 0) {
      pass.legend_position = PL_POSITION_INSIDE | PL_POSITION_VIEWPORT | corners[chosen].position;
      pass.legend_x = off;
      pass.legend_y = off;
    } else {
      // below the plot, at the bottom of the page, in as many columns as fit its width; the
      // plot area moves up by the legend's height
      inside = false;
      int columns = 1;
      for (int c = std::min<int>(Pass::kMaxColumns, static_cast<int>(pass.legend_text.size()));
           c >= 1; --c) {
        if (pass.column_w[c] * (vx1 - vx0) <= 0.96) {
          columns = c;
          break;
        }
      }
      const double legend_page_h = pass.column_h[columns] * (vy1 - vy0);  // of the page height
      pass.legend_columns = columns;
      pass.legend_position = PL_POSITION_SUBPAGE | PL_POSITION_INSIDE | PL_POSITION_BOTTOM;
      pass.legend_x = 0.0;
      pass.legend_y = 0.015;
      const double lift = legend_page_h + 0.015;
      vy0 = std::min(vy0 + lift, vy1 - 0.3);
      if (spec.equal_axes) {
        // the lower plot area: recompute from the padded data range
        double ex0 = std::numeric_limits<double>::infinity(), ex1 = -ex0, ey0 = ex0, ey1 = -ex0;
        for (const DrawSeries& s : pass.series) {
          for (const Run& r : s.runs) {
            for (size_t i = 0; i < r.x.size(); ++i) {
              ex0 = std::min(ex0, r.x[i]);
              ex1 = std::max(ex1, r.x[i]);
              ey0 = std::min(ey0, r.y[i]);
              ey1 = std::max(ey1, r.y[i]);
            }
          }
        }
        for (const DrawMarker& mk : pass.markers) {
          ex0 = std::min(ex0, mk.x);
          ex1 = std::max(ex1, mk.x);
        }
        pad(ex0, ex1);
        pad(ey0, ey1);
        x0 = ex0, x1 = ex1, y0 = ey0, y1 = ey1;
        equalise(x0, x1, y0, y1, (vx1 - vx0) * page_w, (vy1 - vy0) * page_h);
      }
    }
  }
  {
    // DejaVu Sans through Cairo: about 0.66 character heights per character on average
    size_t chars = 0;
    for (unsigned char c : pass.title) chars += (c & 0xC0) != 0x80;
    const double est_mm = 0.7 * pass.char_mm * static_cast<double>(chars);
    if (est_mm > 0.96 * page_w) pass.title_scale = std::max(0.5, 0.96 * page_w / est_mm);
  }
  // marker labels closer than 1.5 character heights to the previous label are left out
  {
    const double vp_w_mm = (vx1 - vx0) * page_w;
    double last_mm = -std::numeric_limits<double>::infinity();
    for (DrawMarker& m : pass.markers) {
      if (m.label.empty()) continue;
      const double at_mm = (m.x - x0) / (x1 - x0) * vp_w_mm;
      if (at_mm - last_mm < 1.5 * pass.char_mm * 0.75) {
        m.label.clear();
      } else {
        last_mm = at_mm;
      }
    }
  }

  // pass 2: the plot
  pass.measure = false;
  pass.vx0 = vx0;
  pass.vx1 = vx1;
  pass.vy0 = vy0;
  pass.vy1 = vy1;
  pass.x0 = x0;
  pass.x1 = x1;
  pass.y0 = y0;
  pass.y1 = y1;
  if (!guarded_pass(pass, error)) return finish(false);
  if (frame) {
    frame->left = pass.out_vx0 * pass.width;
    frame->right = pass.out_vx1 * pass.width;
    frame->top = (1.0 - pass.out_vy1) * pass.height;
    frame->bottom = (1.0 - pass.out_vy0) * pass.height;
    frame->x0 = x0;
    frame->x1 = x1;
    frame->y0 = y0;
    frame->y1 = y1;
    frame->legend_inside = inside;
  }
  return finish(true);
}

}  // namespace acus::app
