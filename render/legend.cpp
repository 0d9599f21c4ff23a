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

} // namespace actspline::render
