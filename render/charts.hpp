// Line charts of time series and log-log charts (run time against error), drawn with PLplot
// through its Cairo driver (pngcairo, svgcairo, pdfcairo): real log axes with decade labels,
// markers and a legend, in DejaVu Sans via Pango.
#pragma once

#include "render/stages.hpp"

#include <string>
#include <vector>

namespace actspline::render {

struct Line {
  std::string label; ///< legend entry ("" : none)
  std::vector<double> x,
      y;               ///< same length; non-finite points (and <= 0 on a log axis) are left out
  unsigned colour = 0; ///< 0xRRGGBB; 0: the next colour of the Okabe-Ito palette
  bool dashed = false;
  bool markers = false; ///< a marker at every point
  bool line = true;     ///< false: markers only
  bool dotted = false;  ///< finer dashes than `dashed` (a reference line)
};

struct ChartOptions {
  std::string title, x_label, y_label;
  bool log_x = false, log_y = false;
  int width = 900, height = 500; ///< pixels (PNG) or points (SVG, PDF)
  Format format = Format::Png;
};

/// Draws `lines` in one chart to `path`. Throws std::runtime_error when no point is drawable or
/// the file cannot be written (checked before PLplot starts: PLplot exits on its own errors).
void render_chart(const std::vector<Line>& lines, const ChartOptions& opt, const std::string& path);

/// A log-log chart with markers on every line: for benchmarks, e.g. run time against error.
void render_loglog(std::vector<Line> lines, ChartOptions opt, const std::string& path);

/// The Okabe-Ito colour `i` (cyclic, black and yellow left out): the chart palette.
unsigned chart_colour(int i);

} // namespace actspline::render
