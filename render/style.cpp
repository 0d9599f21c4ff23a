#include "render/style.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

namespace actspline::render {

std::string fmt(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

std::string num(double v) {
  const double a = std::abs(v);
  if (a != 0 && (a < 1e-3 || a >= 1e4)) return fmt("%.2e", v);
  return fmt("%.3g", v);
}

Rgb alpha_colour(double alpha, double range) {
  const Rgb lo = hex(0x5E3C99), mid = hex(0xB0B0B0), hi = hex(0xE66101);
  const double t = std::clamp((alpha - 1) / range, -1.0, 1.0);
  return t < 0 ? mix(mid, lo, -t) : mix(mid, hi, t);
}

Rgb viridis(double t) {
  static const unsigned stops[] = {0x440154, 0x472D7B, 0x3B528B, 0x2C728E, 0x21918C,
                                   0x28AE80, 0x5EC962, 0xADDC30, 0xFDE725};
  t = std::clamp(t, 0.0, 1.0) * 8;
  const int i = std::min(int(t), 7);
  return mix(hex(stops[i]), hex(stops[i + 1]), t - i);
}

void force_arrow(Canvas& c, double x, double y, double ux, double uy, double L, double u,
                 Rgb colour) {
  if (L < 3 * u) {
    c.circle(x, y, 2.0 * u);
    c.fill(colour, 1.0);
  } else {
    // A white halo under each arrow keeps overlapping arrows apart.
    c.arrow(x, y, ux, uy, L, 1.1 * u, std::min(9 * u, 0.5 * L), 3.6 * u);
    c.stroke(hex(0xFFFFFF), 0.9, 1.6 * u, true);
    c.fill(colour, 1.0);
  }
}

void arrow_scale_bar(Canvas& c, double x, double y, const ArrowScale& a, double u, double size) {
  const double big = size * u, small = size * u * (9.5 / 11), k = size / 11;
  if (!(a.f_max > 0)) {
    c.text(x, y, "no force: all spline forces are zero at this moment", big);
    return;
  }
  const unsigned dark = 0x333333;
  c.arrow(x, y, 1, 0, a.L_max, 1.3 * u, std::min(9 * u, 0.5 * a.L_max), 3.6 * u);
  c.fill(hex(dark), 1.0);
  c.text(x + a.L_max + 6 * u, y + 4 * u * k, num(a.f_max) + " N (largest)", big);
  const int k0 = int(std::ceil(std::log10(a.f0))), k1 = int(std::floor(std::log10(a.f_max)));
  double free_from = -1e300;       // labels that would overlap the previous one are left out
  for (int e = k1; e >= k0; --e) { // from the largest down: the long end is labelled first
    const double L = a.length(std::pow(10.0, e));
    c.move_to(x + L, y - 5 * u);
    c.line_to(x + L, y + 5 * u);
    c.stroke(hex(dark), 1.0, 1.0 * u);
    const std::string label = num(std::pow(10.0, e));
    const double w = c.text_width(label, small);
    if (e == k1 || x + L + w / 2 + 3 * u < free_from) {
      c.text(x + L, y + 16 * u * k, label, small, 0.5);
      free_from = x + L - w / 2;
    }
  }
}

namespace {
// A colour bar's title: centred over the bar, or from its left end where it is wider (a
// centred title wider than a bar at the panel's edge would be cut off).
void bar_title(Canvas& c, double x, double y, double w, const std::string& title, double size) {
  if (c.text_width(title, size) <= w)
    c.text(x + w / 2, y, title, size, 0.5);
  else
    c.text(x, y, title, size, 0.0);
}
} // namespace

void alpha_bar(Canvas& c, double x, double y, double w, double h, double range, double u,
               double size) {
  const double s = size * u, k = size / 10;
  std::vector<std::pair<double, Rgb>> stops;
  for (int i = 0; i <= 10; ++i) {
    const double t = i / 10.0;
    stops.push_back({t, alpha_colour(1 - range + 2 * range * t, range)});
  }
  c.gradient_rect(x, y, w, h, stops);
  // The three labels at the ends and the middle; on a narrow bar (a small panel) the words go
  // to the title, so that the labels never run into each other.
  const std::string lo = num(1 - range) + " contracting", hi = "extending " + num(1 + range);
  const double half = w / 2 - c.text_width("1 neutral", s) / 2 - 6 * u;
  const bool words = c.text_width(lo, s) <= half && c.text_width(hi, s) <= half;
  const double below = y + h + 12 * u * k;
  c.text(x, below, words ? lo : num(1 - range), s, 0.0);
  c.text(x + w / 2, below, words ? "1 neutral" : "1", s, 0.5);
  c.text(x + w, below, words ? hi : num(1 + range), s, 1.0);
  bar_title(c, x, y - 4 * u * k, w,
            words ? "segment colour: alpha" : "alpha: < 1 contracting, > 1 extending", 1.05 * s);
}

void energy_bar(Canvas& c, double x, double y, double w, double h, double emax, double u,
                double size, double largest) {
  const double s = size * u, k = size / 10;
  std::vector<std::pair<double, Rgb>> stops;
  for (int i = 0; i <= 10; ++i) stops.push_back({i / 10.0, viridis(i / 10.0)});
  c.gradient_rect(x, y, w, h, stops);
  bar_title(c, x, y - 4 * u * k, w, "strain-energy density [J/m^3], sqrt scale", 1.05 * s);
  c.text(x, y + h + 12 * u * k, "0", s, 0.0);
  c.text(x + w / 4, y + h + 12 * u * k, num(emax / 16), s, 0.5);
  c.text(x + w, y + h + 12 * u * k, (largest > emax ? "≥ " : "") + num(emax), s, 1.0);
}

double energy_top(const Eigen::VectorXd& e) {
  if (e.size() == 0) return 0;
  std::vector<double> v(e.data(), e.data() + e.size());
  const size_t k = std::min(v.size() - 1, size_t(std::floor(0.99 * double(v.size() - 1))));
  std::nth_element(v.begin(), v.begin() + std::ptrdiff_t(k), v.end());
  const double p = v[k];
  return p > 0 ? p : e.maxCoeff();
}

void panel_rules(Canvas& c, const Rect& r, int k, int cols, double u) {
  if (k >= cols) {
    c.move_to(r.x + 6 * u, r.y);
    c.line_to(r.x + r.w - 6 * u, r.y);
    c.stroke(hex(0xCCCCCC), 1.0, 1.0 * u);
  }
  if (k % cols > 0) {
    c.move_to(r.x, r.y + 6 * u);
    c.line_to(r.x, r.y + r.h - 6 * u);
    c.stroke(hex(0xCCCCCC), 1.0, 1.0 * u);
  }
}

} // namespace actspline::render
