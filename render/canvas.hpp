// A thin drawing surface over Cairo for the figures: one constructor for PNG, SVG and PDF, paths
// in device units, the toy text API with DejaVu Sans. Internal to render/.
#pragma once

#include "render/stages.hpp"

#include <string>
#include <utility>
#include <vector>

typedef struct _cairo cairo_t;
typedef struct _cairo_surface cairo_surface_t;

namespace actspline::render {

struct Rgb {
  double r = 0, g = 0, b = 0;
};
inline Rgb hex(unsigned c) {
  return {((c >> 16) & 0xFF) / 255.0, ((c >> 8) & 0xFF) / 255.0, (c & 0xFF) / 255.0};
}
inline Rgb mix(Rgb a, Rgb b, double t) {
  return {a.r + (b.r - a.r) * t, a.g + (b.g - a.g) * t, a.b + (b.b - a.b) * t};
}

/// Counts one drawing surface (Canvas or chart) for surfaces_created().
void count_surface();

/// The font every figure uses (Debian fonts-dejavu-core).
inline constexpr const char* kFont = "DejaVu Sans";

/// Advance width of `s` at `size` in the figures' font, without a figure (for layouts made
/// before the canvas exists). The first call creates one small measuring surface.
double measure_text(const std::string& s, double size, bool bold = false);

class Canvas {
public:
  /// A W x H surface that writes `path` on finish(). Throws std::runtime_error on failure.
  Canvas(Format format, int width, int height, std::string path);
  ~Canvas();
  Canvas(const Canvas&) = delete;
  Canvas& operator=(const Canvas&) = delete;

  void move_to(double x, double y);
  void line_to(double x, double y);
  void close();
  void circle(double x, double y, double r);
  void rect(double x, double y, double w, double h);
  /// One closed path: shaft of half-width `hw` from (x, y) along the unit direction (ux, uy),
  /// `length` long in total, ending in a head `head` long and `head_hw` half-wide.
  void arrow(double x, double y, double ux, double uy, double length, double hw, double head,
             double head_hw);
  void fill(Rgb c, double alpha, bool preserve = false);
  /// Strokes the path; `dash` > 0 draws it dashed with that on/off length.
  void stroke(Rgb c, double alpha, double width, bool preserve = false, double dash = 0);
  /// Left (align 0), centred (0.5) or right (1) text with its baseline at y.
  void text(double x, double y, const std::string& s, double size, double align = 0,
            bool bold = false);
  /// Advance width of `s` at `size`.
  double text_width(const std::string& s, double size, bool bold = false);
  /// A horizontal colour bar with a thin outline.
  void gradient_rect(double x, double y, double w, double h,
                     const std::vector<std::pair<double, Rgb>>& stops);
  /// Antialiasing of later fills and strokes (on by default). Off for the faces of a 3D body in
  /// PNG: neighbouring faces then tile without seams.
  void set_antialias(bool on);
  void save_clip(double x, double y, double w, double h);
  void restore();
  /// Writes the file (PNG) or finishes the document (SVG, PDF). Throws on failure.
  void finish();
  Format format() const { return format_; }

private:
  Format format_;
  std::string path_;
  cairo_surface_t* surface_ = nullptr;
  cairo_t* cr_ = nullptr;
  bool finished_ = false;
};

} // namespace actspline::render
