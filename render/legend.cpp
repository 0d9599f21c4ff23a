#include "render/legend.hpp"

#include <algorithm>
#include <sstream>

namespace actspline::render {

std::vector<std::string> wrap(const std::string& text, double size, double width) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  std::string word, line;
  while (in >> word) {
    const std::string trial = line.empty() ? word : line + " " + word;
    if (!line.empty() && measure_text(trial, size) > width) {
      lines.push_back(line);
      line = word;
    } else
      line = trial;
  }
  if (!line.empty()) lines.push_back(line);
  return lines;
}

Legend& Legend::item(Swatch swatch, std::string text) {
  if (blocks_.empty() || blocks_.back().kind != 0) blocks_.push_back({});
  blocks_.back().items.push_back({std::move(swatch), std::move(text)});
  return *this;
}

Legend& Legend::text(std::string text) {
  Block b;
  b.kind = 1, b.text = std::move(text);
  blocks_.push_back(std::move(b));
  return *this;
}

Legend& Legend::widgets(std::vector<Widget> w) {
  Block b;
  b.kind = 2, b.widgets = std::move(w);
  blocks_.push_back(std::move(b));
  return *this;
}

double Legend::layout(Canvas* c, double x, double y, double width) const {
  const double line = 1.4 * size_, gap = 5 * u_, sw = swatch_width(), sgap = 6 * u_;
  const double ascent = 0.75 * size_; // baseline below a line's top
  double top = y;
  for (size_t b = 0; b < blocks_.size(); ++b) {
    const Block& B = blocks_[b];
    if (b > 0) top += gap;
    if (B.kind == 0) {
      double cx = 0; // cursor within the current row
      int row = 0;
      for (const Item& it : B.items) {
        const double tw = measure_text(it.text, size_);
        const double need = sw + sgap + tw;
        if (cx > 0 && cx + need > width) cx = 0, ++row;
        // An item longer than a whole row wraps its text after the mark.
        const std::vector<std::string> parts = cx + need > width
                                                   ? wrap(it.text, size_, width - cx - sw - sgap)
                                                   : std::vector<std::string>{it.text};
        if (c) {
          const double base = top + row * line + ascent;
          it.swatch(*c, x + cx, base - 0.35 * size_);
          for (size_t k = 0; k < parts.size(); ++k)
            c->text(x + cx + sw + sgap, base + k * line, parts[k], size_);
        }
        if (parts.size() > 1) {
          row += int(parts.size()) - 1;
          cx = width; // the next item starts a new row
        } else
          cx += need + 14 * u_;
      }
      top += (row + 1) * line;
    } else if (B.kind == 1) {
      const auto lines = wrap(B.text, size_, width);
      if (c)
        for (size_t k = 0; k < lines.size(); ++k)
          c->text(x, top + k * line + ascent, lines[k], size_);
      top += lines.size() * line;
    } else {
      double total = 0, hmax = 0;
      for (const Widget& w : B.widgets) total += w.w, hmax = std::max(hmax, w.h);
      total += 24 * u_ * (double(B.widgets.size()) - 1);
      if (total <= width) {
        double cx = x;
        for (const Widget& w : B.widgets) {
          if (c) w.draw(*c, cx, top);
          cx += w.w + 24 * u_;
        }
        top += hmax;
      } else
        for (size_t k = 0; k < B.widgets.size(); ++k) {
          if (k > 0) top += gap;
          if (c) B.widgets[k].draw(*c, x, top);
          top += B.widgets[k].h;
        }
    }
  }
  return top - y;
}

Legend::Swatch rect_swatch(Rgb fill, double alpha, Rgb edge, double u, double dash) {
  return [=](Canvas& c, double x, double y) {
    c.rect(x + 1 * u, y - 5 * u, 18 * u, 10 * u);
    c.fill(fill, alpha, true);
    c.stroke(edge, 1.0, 1.0 * u, false, dash * u);
  };
}

Legend::Swatch point_swatch(double u) {
  return [=](Canvas& c, double x, double y) {
    c.circle(x + 10 * u, y, 2.6 * u);
    c.fill(hex(0xFFFFFF), 1.0, true);
    c.stroke(hex(kSpline), 1.0, 1.0 * u);
  };
}

Legend::Swatch control_swatch(double u) {
  return [=](Canvas& c, double x, double y) {
    c.move_to(x + 1 * u, y);
    c.line_to(x + 19 * u, y);
    c.stroke(hex(0x555555), 1.0, 1.0 * u, false, 4 * u);
    c.rect(x + 6.5 * u, y - 3.5 * u, 7 * u, 7 * u);
    c.fill(hex(0x555555), 1.0);
  };
}

Legend::Swatch neighbourhood_swatch(double u, bool by_weight) {
  return [=](Canvas& c, double x, double y) {
    for (int k = 0; k < 3; ++k) {
      c.circle(x + 3 * u + 7 * u * k, y, 3.4 * u);
      c.fill(hex(kPointPalette[k]), by_weight ? 0.15 + 0.375 * k : 0.35);
    }
  };
}

Legend::Widget ruler_widget(const ArrowScale& a, double u) {
  const double k = kRulerSize / 11;
  Legend::Widget w;
  w.w = a.L_max + 6 * u + measure_text(num(a.f_max) + " N (largest)", kRulerSize * u);
  if (!(a.f_max > 0))
    w.w = measure_text("no force: all spline forces are zero at this moment", kRulerSize * u);
  w.h = 10 * u + 16 * u * k + 4 * u;
  w.draw = [a, u](Canvas& c, double x, double y) {
    arrow_scale_bar(c, x, y + 9 * u, a, u, kRulerSize);
  };
  return w;
}

Legend::Widget alpha_widget(double range, double u, double width) {
  const double k = kBarSize / 10;
  Legend::Widget w;
  w.w = width;
  w.h = 14 * u * k + 10 * u + 14 * u * k;
  w.draw = [=](Canvas& c, double x, double y) {
    alpha_bar(c, x, y + 13 * u * k, width, 10 * u, range, u, kBarSize);
  };
  return w;
}

Legend::Widget energy_widget(double emax, double largest, double u, double width) {
  const double k = kBarSize / 10;
  Legend::Widget w;
  w.w = width;
  w.h = 14 * u * k + 10 * u + 14 * u * k;
  w.draw = [=](Canvas& c, double x, double y) {
    energy_bar(c, x, y + 13 * u * k, width, 10 * u, emax, u, kBarSize, largest);
  };
  return w;
}

} // namespace actspline::render
