// What the 2D and the 3D figures share, so that a legend, a colour or an arrow means the same in
// both: number formatting, the palettes and colour maps, the log arrow rule and the legend
// widgets (arrow ruler, alpha bar, energy bar). Internal to render/.
#pragma once

#include "render/canvas.hpp"
#include "render/stages.hpp"

#include <algorithm>
#include <cmath>
#include <string>

namespace actspline::render {

/// printf-style formatting of one number.
std::string fmt(const char* f, double v);
/// Compact number: 3 significant digits, scientific outside [1e-3, 1e4).
std::string num(double v);

/// Okabe-Ito, without black and yellow (too light on white), as a cyclic palette per spline point.
inline constexpr unsigned kPointPalette[] = {0x0072B2, 0xE69F00, 0x009E73,
                                             0xCC79A7, 0x56B4E9, 0xD55E00};
inline constexpr int kPalette = 6;
inline constexpr unsigned kMeshEdge = 0x9A9A9A, kBoundary = 0x4D4D4D, kSpline = 0x111111;

/// Diverging alpha map (PuOr end colours): contracting purple, neutral grey, extending orange;
/// `range` is the half-width of the bar around 1.
Rgb alpha_colour(double alpha, double range);

/// The alpha bar's half-width for the splines of `s`: the largest |alpha - 1| rounded up to a
/// multiple of 0.05 (at least 0.05).
template <int D> double alpha_range(const Snapshot<D>& s) {
  double d = 0;
  for (const auto& sp : s.splines)
    if (sp.alpha.size() > 0) d = std::max(d, (sp.alpha.array() - 1).abs().maxCoeff());
  d = std::max(d, 0.05);
  return std::ceil(d * 20 - 1e-9) / 20; // a round range: 0.05, 0.1, 0.15, ...
}

/// One spline's binding in words for stage a: points, scheme and radius, neighbourhood sizes,
/// fallbacks ("centre: 41 points, consistent r = 0.03 m, 4-5 vertices each").
template <int D> std::string binding_line(const SplineSnapshot<D>& sp) {
  const char* scheme = sp.scheme == Transfer::Average      ? "average"
                       : sp.scheme == Transfer::Consistent ? "consistent"
                                                           : "barycentric";
  int nmin = 1 << 30, nmax = 0;
  for (int i = 0; i < sp.W.rows(); ++i)
    nmin = std::min(nmin, sp.W.offset[i + 1] - sp.W.offset[i]),
    nmax = std::max(nmax, sp.W.offset[i + 1] - sp.W.offset[i]);
  if (sp.W.rows() == 0) nmin = 0;
  std::string info = sp.name + ": " + std::to_string(sp.p0.cols()) + " points, " + scheme;
  if (sp.scheme != Transfer::Barycentric) info += " r = " + num(sp.radius) + " m";
  info += ", " + std::to_string(nmin) + "-" + std::to_string(nmax) + " vertices each";
  if (sp.fallbacks > 0) info += ", " + std::to_string(sp.fallbacks) + " fallbacks";
  if (sp.control.empty()) info += " (control polygon not known)";
  return info;
}

/// Viridis (matplotlib), 9 stops: perceptually uniform and colour-blind safe; t in [0, 1].
Rgb viridis(double t);
/// The energy colour of density e with the bar's top at emax: viridis of sqrt(e / emax) (the
/// density spans a wide range near the spline ends).
inline Rgb energy_colour(double e, double emax) {
  return viridis(emax > 0 ? std::min(1.0, std::sqrt(std::max(e, 0.0) / emax)) : 0.0);
}

/// The arrow rule of `s` (ArrowScale): f_max over the spline-point forces and W^T f.
template <int D> ArrowScale arrow_scale(const Snapshot<D>& s, double L_max, double decades) {
  ArrowScale a;
  for (const auto& sp : s.splines)
    if (sp.f.cols() > 0) a.f_max = std::max(a.f_max, sp.f.colwise().norm().maxCoeff());
  if (s.F_act.cols() > 0) a.f_max = std::max(a.f_max, s.F_act.colwise().norm().maxCoeff());
  a.f0 = a.f_max * std::pow(10.0, -decades);
  a.L_max = L_max;
  return a;
}

/// One force arrow in device units from (x, y) along the unit direction (ux, uy), `L` long, with
/// a white halo; a dot when L < 3 u (a force below the rule's f0).
void force_arrow(Canvas& c, double x, double y, double ux, double uy, double L, double u,
                 Rgb colour);

/// A log ruler for arrow lengths: ticks at decades of force, labelled in newtons; `size` is the
/// label size (the tick labels are 0.86 of it).
void arrow_scale_bar(Canvas& c, double x, double y, const ArrowScale& a, double u,
                     double size = 11);
/// The alpha colour bar, `w` x `h` at (x, y), with its title above and labels below in `size`.
void alpha_bar(Canvas& c, double x, double y, double w, double h, double range, double u,
               double size = 10);
/// The energy colour bar (viridis, sqrt scale up to emax), title above and labels below; with
/// `largest` > emax the top label reads ">= emax" (densities above it take the top colour).
void energy_bar(Canvas& c, double x, double y, double w, double h, double emax, double u,
                double size = 10, double largest = 0);

/// A panel of a figure in device units.
struct Rect {
  double x, y, w, h;
};
/// The thin grey rules between the panels of a grid: above panel k when it is not in the first
/// row, left of it when it is not in the first column (`cols` panels a row).
void panel_rules(Canvas& c, const Rect& r, int k, int cols, double u);

} // namespace actspline::render
