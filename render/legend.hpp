// A legend that lays itself out: rows of marks with their explanation (wrapped to the panel's
// width), paragraphs, and widgets (colour bars, the arrow ruler) side by side where they fit.
// The same description measures (for a figure's automatic height) and draws. Internal to render/.
#pragma once

#include "render/canvas.hpp"
#include "render/style.hpp"

#include <functional>
#include <string>
#include <vector>

namespace actspline::render {

/// Lines of `text` no wider than `width` at `size` (words are kept whole).
std::vector<std::string> wrap(const std::string& text, double size, double width);

class Legend {
public:
  /// Draws a mark in a box `w` wide centred vertically on y_mid, starting at x.
  using Swatch = std::function<void(Canvas&, double x, double y_mid)>;
  struct Widget {
    double w = 0, h = 0;
    std::function<void(Canvas&, double x, double y)> draw; ///< top-left corner
  };

  /// `size`: text size [px]; `u`: the panel's length unit (gaps, swatch sizes).
  Legend(double size, double u) : size_(size), u_(u) {}

  /// A mark and what it means; consecutive items flow in rows.
  Legend& item(Swatch swatch, std::string text);
  /// A paragraph (wrapped).
  Legend& text(std::string text);
  /// Widgets in one row where they fit, else one under the other.
  Legend& widgets(std::vector<Widget> w);

  double height(double width) const { return layout(nullptr, 0, 0, width); }
  void draw(Canvas& c, double x, double y, double width) const { layout(&c, x, y, width); }
  double size() const { return size_; }
  double swatch_width() const { return 20 * u_; }

private:
  struct Item {
    Swatch swatch;
    std::string text;
  };
  struct Block {
    int kind = 0; // 0 items, 1 paragraph, 2 widgets
    std::vector<Item> items;
    std::string text;
    std::vector<Widget> widgets;
  };
  double layout(Canvas* c, double x, double y, double width) const;
  double size_, u_;
  std::vector<Block> blocks_;
};

// Marks and widgets shared by the 2D and 3D figures. `u` is the legend's length unit.

/// A rectangle 18 x 10 u filled with `fill` at `alpha`, outlined by `edge` (dashed when dash > 0).
Legend::Swatch rect_swatch(Rgb fill, double alpha, Rgb edge, double u, double dash = 0);
/// A spline point: a small white circle with the spline's colour.
Legend::Swatch point_swatch(double u);
/// A control point on a dashed control polygon.
Legend::Swatch control_swatch(double u);
/// Three neighbourhood vertices in the first point colours: opacity rising as weights do
/// (`by_weight`), or all at the light opacity of stage c.
Legend::Swatch neighbourhood_swatch(double u, bool by_weight);

constexpr double kRulerSize = 13; ///< arrow ruler label size (its tick labels: 0.86 of it), x u
constexpr double kBarSize = 11;   ///< colour bar label size, x u

/// The log arrow ruler of `a` (arrow_scale_bar) as a widget.
Legend::Widget ruler_widget(const ArrowScale& a, double u);
/// The alpha colour bar (alpha_bar), `width` wide.
Legend::Widget alpha_widget(double range, double u, double width);
/// The energy colour bar (energy_bar), `width` wide.
Legend::Widget energy_widget(double emax, double largest, double u, double width);

} // namespace actspline::render
