#include "render/charts.hpp"

#include "render/canvas.hpp"

#include <plplot.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <mutex>
#include <stdexcept>
#include <vector>

namespace actspline::render {

unsigned chart_colour(int i) {
  static const unsigned palette[] = {0x0072B2, 0xD55E00, 0x009E73, 0xCC79A7,
                                     0xE69F00, 0x56B4E9, 0x000000};
  return palette[((i % 7) + 7) % 7];
}

namespace {

const char* device(Format f) {
  switch (f) {
  case Format::Png:
    return "pngcairo";
  case Format::Svg:
    return "svgcairo";
  case Format::Pdf:
    return "pdfcairo";
  }
  return "pngcairo";
}

struct Range {
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  void add(double v) { lo = std::min(lo, v), hi = std::max(hi, v); }
  bool empty() const { return !(hi >= lo); }
};

// The drawable points of a line in plot coordinates (log10 on a log axis).
void points(const Line& l, const ChartOptions& o, std::vector<PLFLT>& x, std::vector<PLFLT>& y) {
  x.clear(), y.clear();
  const size_t n = std::min(l.x.size(), l.y.size());
  for (size_t i = 0; i < n; ++i) {
    double a = l.x[i], b = l.y[i];
    if (!std::isfinite(a) || !std::isfinite(b)) continue;
    if ((o.log_x && !(a > 0)) || (o.log_y && !(b > 0))) continue;
    x.push_back(o.log_x ? std::log10(a) : a);
    y.push_back(o.log_y ? std::log10(b) : b);
  }
}

// The power of ten a linear axis's numbers are divided by (0: none), so that its labels need at
// most a few digits and PLplot draws no "(x10^k)" marker of its own in the corner, where it
// collides with the title; the factor goes into the axis label instead.
int axis_exponent(const Range& r) {
  const double m = std::max(std::abs(r.lo), std::abs(r.hi));
  if (!(m > 0) || (m >= 1e-2 && m < 1e4)) return 0;
  return int(std::floor(std::log10(m)));
}

// Pads a data range: 4% each side on a linear axis, a tenth of a decade on a log axis; a range
// of one value grows around it.
void pad(Range& r, bool log) {
  if (r.hi - r.lo <= 1e-300 + 1e-12 * std::max(std::abs(r.lo), std::abs(r.hi))) {
    const double d = log ? 0.5 : (r.lo == 0 ? 1.0 : 0.1 * std::abs(r.lo));
    r.lo -= d, r.hi += d;
    return;
  }
  const double d = log ? 0.1 : 0.04 * (r.hi - r.lo);
  r.lo -= d, r.hi += d;
}

} // namespace

void render_chart(const std::vector<Line>& lines, const ChartOptions& o, const std::string& path) {
  Range rx, ry;
  std::vector<PLFLT> x, y;
  for (const auto& l : lines) {
    points(l, o, x, y);
    for (size_t i = 0; i < x.size(); ++i) rx.add(x[i]), ry.add(y[i]);
  }
  if (rx.empty()) throw std::runtime_error(path + ": a chart needs at least one drawable point");
  pad(rx, o.log_x), pad(ry, o.log_y);
  const int ex = o.log_x ? 0 : axis_exponent(rx), ey = o.log_y ? 0 : axis_exponent(ry);
  const double sx = std::pow(10.0, -ex), sy = std::pow(10.0, -ey);
  rx.lo *= sx, rx.hi *= sx, ry.lo *= sy, ry.hi *= sy;
  auto scaled_label = [](const std::string& label, int e) {
    return e == 0 ? label : label + " (x10#u" + std::to_string(e) + "#d)";
  };
  // PLplot ends the process on its own errors: make sure the file can be written first.
  if (std::FILE* f = std::fopen(path.c_str(), "wb"))
    std::fclose(f);
  else
    throw std::runtime_error(path + ": cannot write the chart");

  const int W = std::max(o.width, 64), H = std::max(o.height, 64);
  const double scale = std::clamp(std::min(W / 900.0, H / 500.0), 0.9, 3.0);
  // PLplot keeps one current stream in global state: one chart at a time in this process (the
  // studio's jobs of different scenes finish on threads of their own).
  static std::mutex plplot;
  const std::lock_guard<std::mutex> lock(plplot);
  count_surface();
  plsdev(device(o.format));
  plsfnam(path.c_str());
  const std::string geometry = std::to_string(W) + "x" + std::to_string(H);
  plsetopt("geometry", geometry.c_str());
  // Colour map 0: 0 background, 1 axes and text, 2 grid, 3.. one per line.
  // Set before plinit: the background is fixed when the device starts.
  std::vector<unsigned> colours = {0xFFFFFF, 0x222222, 0xDDDDDD};
  int next = 0;
  for (const auto& l : lines) colours.push_back(l.colour ? l.colour : chart_colour(next++));
  std::vector<PLINT> r, g, b;
  for (unsigned c : colours)
    r.push_back((c >> 16) & 0xFF), g.push_back((c >> 8) & 0xFF), b.push_back(c & 0xFF);
  plscmap0(r.data(), g.data(), b.data(), PLINT(colours.size()));
  plinit();
  pladv(0);
  plschr(0, 0.95 * scale);
  // Room below the plot for the x label and the legend's rows (at most three entries a row,
  // two when there are four), so that a second row does not cover the x label.
  int n_labels = 0;
  size_t longest = 0;
  for (const auto& l : lines)
    if (!l.label.empty()) ++n_labels, longest = std::max(longest, l.label.size());
  // ... and fewer a row when the labels are long: a row holds about 72 characters at 900 px,
  // each entry its label and about 8 for the line sample (PLplot centres the legend and would
  // clip it on both sides).
  const int fit = std::max(1, int(72.0 * o.width / 900 / double(longest + 8)));
  const int legend_cols = std::min(fit, n_labels <= 3   ? std::max(n_labels, 1)
                                        : n_labels == 4 ? 2
                                                        : 3);
  const int legend_rows = (n_labels + legend_cols - 1) / legend_cols;
  const double extra = 0.07 * std::max(0, legend_rows - 1);
  // A log axis that holds fewer than three powers of ten would show one or two "10^k" labels
  // (perf3d's 2,000..50,000 tets showed only 10^4): it is labelled at 1, 2 and 5 times the
  // powers of ten instead, in plain numbers (on y, wider than "10^k": more room on the left).
  auto decades = [](const Range& r) { return std::floor(r.hi) - std::ceil(r.lo) + 1; };
  const bool short_x = o.log_x && decades(rx) < 3, short_y = o.log_y && decades(ry) < 3;
  plvpor(short_y ? 0.14 : 0.11, 0.97, 0.28 + extra, 0.91);
  plwind(rx.lo, rx.hi, ry.lo, ry.hi);
  const std::string xl = std::string("g") + (o.log_x ? "l" : ""),
                    yl = std::string("g") + (o.log_y ? "l" : "");
  plcol0(2);
  plwidth(0.8 * scale);
  // Up to 5 digits a label before PLplot would switch to its own exponent marker.
  plsxax(5, 0), plsyax(5, 0);
  plbox(xl.c_str(), 0, 0, yl.c_str(), 0, 0); // grid
  plcol0(1);
  plwidth(1.2 * scale);
  const std::string xa = std::string("bcst") + (short_x ? "" : "n") + (o.log_x ? "l" : ""),
                    ya = std::string("bcst") + (short_y ? "" : "nv") + (o.log_y ? "l" : "");
  plbox(xa.c_str(), 0, 0, ya.c_str(), 0, 0);
  auto short_labels = [](double lo, double hi, const char* side, double disp, double just) {
    std::vector<double> at;
    for (int k = int(std::floor(lo)) - 1; k <= int(std::ceil(hi)); ++k)
      for (double m : {1.0, 2.0, 5.0})
        if (const double v = std::log10(m) + k; v >= lo && v <= hi) at.push_back(v);
    const bool between = at.size() < 2; // within one step of 1, 2, 5: a fifth and four fifths
    if (between) at = {lo + 0.2 * (hi - lo), lo + 0.8 * (hi - lo)};
    for (double v : at) {
      char text[32];
      std::snprintf(text, sizeof text, between ? "%.4g" : "%g", std::pow(10.0, v));
      plmtex(side, disp, (v - lo) / (hi - lo), just, text);
    }
  };
  if (short_x) short_labels(rx.lo, rx.hi, "b", 1.6, 0.5);
  if (short_y) short_labels(ry.lo, ry.hi, "lv", 0.8, 1.0);
  plschr(0, 1.05 * scale);
  pllab(scaled_label(o.x_label, ex).c_str(), "", o.title.c_str());
  // Log axes' labels (10^k) are narrower than a linear axis's numbers: the label comes closer;
  // a short log axis's plain numbers (0.0002, 5e-05) are wider than both.
  plmtex("l", short_y ? 5.4 : o.log_y ? 4.6 : 5.2, 0.5, 0.5, scaled_label(o.y_label, ey).c_str());
  plschr(0, 0.95 * scale);
  const PLINT marks[] = {4000}, gaps[] = {2500}; // dashes [micrometres]
  const PLINT dots[] = {1000}, dot_gaps[] = {1000};
  for (size_t i = 0; i < lines.size(); ++i) {
    points(lines[i], o, x, y);
    if (x.empty()) continue;
    for (auto& v : x) v *= sx;
    for (auto& v : y) v *= sy;
    plcol0(3 + int(i));
    plwidth(2.0 * scale);
    if (lines[i].dotted)
      plstyl(1, dots, dot_gaps);
    else if (lines[i].dashed)
      plstyl(1, marks, gaps);
    else
      plstyl(0, nullptr, nullptr);
    if (lines[i].line && x.size() > 1) plline(PLINT(x.size()), x.data(), y.data());
    plstyl(0, nullptr, nullptr);
    if (lines[i].markers) {
      plwidth(1.5 * scale);
      plschr(0, 1.0 * scale);
      plstring(PLINT(x.size()), x.data(), y.data(), "\u25CF");
    }
  }
  // Legend in one row below the x label.
  std::vector<PLINT> opt, text_colours, box_colours, box_patterns, line_colours, line_styles,
      symbol_colours, symbol_numbers;
  std::vector<PLFLT> box_scales, box_widths, line_widths, symbol_scales;
  std::vector<const char*> text, symbols;
  for (size_t i = 0; i < lines.size(); ++i) {
    if (lines[i].label.empty()) continue;
    opt.push_back((lines[i].line ? PL_LEGEND_LINE : 0) | (lines[i].markers ? PL_LEGEND_SYMBOL : 0));
    text_colours.push_back(1);
    text.push_back(lines[i].label.c_str());
    box_colours.push_back(0), box_patterns.push_back(0);
    box_scales.push_back(1), box_widths.push_back(1);
    line_colours.push_back(3 + int(i));
    // PLplot's line styles: 3 long dashes (as `marks` above), 2 short ones (as `dots`).
    line_styles.push_back(lines[i].dotted ? 2 : lines[i].dashed ? 3 : 1);
    line_widths.push_back(2.0 * scale);
    symbol_colours.push_back(3 + int(i));
    // With a line sample as well, a small marker, so that solid and dashed stay visible.
    symbol_scales.push_back((lines[i].line ? 0.55 : 1.1) * scale);
    symbol_numbers.push_back(1);
    symbols.push_back("\u25CF");
  }
  if (!opt.empty()) {
    // At most three entries a row (two when there are four).
    const int cols = legend_cols, rows = legend_rows;
    PLFLT lw = 0, lh = 0;
    plwidth(1.0);
    pllegend(&lw, &lh, PL_LEGEND_BACKGROUND, PL_POSITION_BOTTOM | PL_POSITION_OUTSIDE, 0.0,
             0.19 + 0.5 * extra / (0.91 - 0.28 - extra), 0.09, 0, 1, 1, rows, cols,
             PLINT(opt.size()), opt.data(), 0.8, 0.85, 1.6, 0.0, text_colours.data(), text.data(),
             box_colours.data(), box_patterns.data(), box_scales.data(), box_widths.data(),
             line_colours.data(), line_styles.data(), line_widths.data(), symbol_colours.data(),
             symbol_scales.data(), symbol_numbers.data(), symbols.data());
  }
  plend();
}

void render_loglog(std::vector<Line> lines, ChartOptions opt, const std::string& path) {
  opt.log_x = opt.log_y = true;
  for (auto& l : lines) l.markers = true;
  render_chart(lines, opt, path);
}

} // namespace actspline::render
