#include "render/stages.hpp"

#include "render/canvas.hpp"
#include "render/style.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>

namespace actspline::render {

Stage parse_stage(const std::string& s) {
  if (s == "a" || s == "binding") return Stage::Binding;
  if (s == "b" || s == "forces") return Stage::Forces;
  if (s == "c" || s == "transfer") return Stage::Transfer;
  if (s == "d" || s == "update") return Stage::Update;
  if (s == "all") return Stage::All;
  throw std::invalid_argument("--stage must be a, b, c, d or all (got " + s + ")");
}

Format parse_format(const std::string& s) {
  if (s == "png") return Format::Png;
  if (s == "svg") return Format::Svg;
  if (s == "pdf") return Format::Pdf;
  throw std::invalid_argument("--format must be png, svg or pdf (got " + s + ")");
}

Look parse_look(const std::string& s) {
  if (s == "auto") return Look::Auto;
  if (s == "surface") return Look::Surface;
  if (s == "see-through") return Look::SeeThrough;
  if (s == "section") return Look::Section;
  throw std::invalid_argument("the view must be auto, surface, see-through or section (got " + s +
                              ")");
}

const char* stage_letter(Stage s) {
  switch (s) {
  case Stage::Binding:
    return "a";
  case Stage::Forces:
    return "b";
  case Stage::Transfer:
    return "c";
  case Stage::Update:
    return "d";
  case Stage::All:
    return "all";
  }
  return "";
}

const char* stage_title(Stage s) {
  switch (s) {
  case Stage::Binding:
    return "binding";
  case Stage::Forces:
    return "spline forces";
  case Stage::Transfer:
    return "transfer to the mesh";
  case Stage::Update:
    return "update: deformed body";
  case Stage::All:
    return "the four stages";
  }
  return "";
}

const char* extension(Format f) {
  switch (f) {
  case Format::Png:
    return ".png";
  case Format::Svg:
    return ".svg";
  case Format::Pdf:
    return ".pdf";
  }
  return "";
}

double ArrowScale::length(double f) const {
  if (!(f_max > 0) || !(f0 > 0)) return 0;
  return L_max * std::log10(1 + std::abs(f) / f0) / std::log10(1 + f_max / f0);
}

namespace {

// ---- Layout ----------------------------------------------------------------------------------

struct Box {
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  void add(double x, double y) {
    x0 = std::min(x0, x), y0 = std::min(y0, y), x1 = std::max(x1, x), y1 = std::max(y1, y);
  }
  void add(const Points2& P) {
    for (Eigen::Index j = 0; j < P.cols(); ++j) add(P(0, j), P(1, j));
  }
  double w() const { return std::max(x1 - x0, 1e-12); }
  double h() const { return std::max(y1 - y0, 1e-12); }
};

Box world_box(const Snapshot2& s, const FigureOptions& opt) {
  Box b;
  if (opt.world[2] > opt.world[0] && opt.world[3] > opt.world[1]) {
    b.add(opt.world[0], opt.world[1]);
    b.add(opt.world[2], opt.world[3]);
    return b;
  }
  b.add(s.X0);
  b.add(s.x);
  for (const auto& o : s.outlines) {
    if (o.shape == Outline<2>::Shape::Circle) {
      b.add(o.centre[0] - o.radius, o.centre[1] - o.radius);
      b.add(o.centre[0] + o.radius, o.centre[1] + o.radius);
    } else
      b.add(o.points);
  }
  for (const auto& sp : s.splines) {
    b.add(sp.p);
    for (const auto& c : sp.control) b.add(c[0], c[1]);
  }
  return b;
}

// Sizes of one panel in device units; u scales fonts, lines and margins with the panel width.
struct PanelMetrics {
  double u, title, legend, pad, margin, L_max;
};

PanelMetrics metrics(double panel_width) {
  PanelMetrics m;
  m.u = std::clamp(panel_width / 1000.0, 0.55, 2.5);
  m.title = 30 * m.u;
  m.legend = 78 * m.u;
  m.pad = 8 * m.u;
  m.L_max = std::min(0.07 * panel_width, 80 * m.u);
  m.margin = 0.5 * m.L_max + 10 * m.u;
  return m;
}

double auto_panel_height(const Snapshot2& s, double panel_width, const FigureOptions& opt) {
  const PanelMetrics m = metrics(panel_width);
  const Box b = world_box(s, opt);
  const double plot_w = panel_width - 2 * m.pad - 2 * m.margin;
  double plot_h = plot_w * b.h() / b.w();
  plot_h = std::clamp(plot_h, 60 * m.u, 1.2 * panel_width);
  return m.title + plot_h + 2 * m.margin + m.legend;
}

bool stacked(const Snapshot2& s, const FigureOptions& opt) {
  const Box b = world_box(s, opt);
  return b.w() / b.h() > 2.0; // wide bodies: four panels in one column
}

View fit(const Box& b, const Rect& r, double margin) {
  View v;
  const double aw = std::max(r.w - 2 * margin, 1.0), ah = std::max(r.h - 2 * margin, 1.0);
  v.scale = std::min(aw / b.w(), ah / b.h());
  const double cx = 0.5 * (b.x0 + b.x1), cy = 0.5 * (b.y0 + b.y1);
  v.ox = r.x + 0.5 * r.w - v.scale * cx;
  v.oy = r.y + 0.5 * r.h + v.scale * cy;
  return v;
}

Rect plot_rect(const Rect& panel, const PanelMetrics& m) {
  return {panel.x + m.pad, panel.y + m.title, panel.w - 2 * m.pad, panel.h - m.title - m.legend};
}

// ---- Colours -----------------------------------------------------------------------------------

// ---- Drawing pieces ----------------------------------------------------------------------------

void triangles_path(Canvas& c, const View& v, const Points2& X, const Simplex<2>::Elements& T) {
  for (Eigen::Index e = 0; e < T.cols(); ++e) {
    c.move_to(v.px(X(0, T(0, e))), v.py(X(1, T(0, e))));
    c.line_to(v.px(X(0, T(1, e))), v.py(X(1, T(1, e))));
    c.line_to(v.px(X(0, T(2, e))), v.py(X(1, T(2, e))));
    c.close();
  }
}

void boundary_path(Canvas& c, const View& v, const Points2& X,
                   const std::vector<std::array<int, 2>>& edges) {
  for (const auto& e : edges) {
    c.move_to(v.px(X(0, e[0])), v.py(X(1, e[0])));
    c.line_to(v.px(X(0, e[1])), v.py(X(1, e[1])));
  }
}

// Rigid walls and obstacles in dark grey, props in sand, with a spoke on circles so that their
// rotation shows.
void draw_outlines(Canvas& c, const View& v, const std::vector<Outline<2>>& outlines, double u,
                   double fade = 1.0) {
  for (const auto& o : outlines) {
    const Rgb fill = hex(o.dynamic ? 0xE8C07A : 0x9A9A9A),
              edge = hex(o.dynamic ? 0x8A5A00 : 0x4D4D4D);
    switch (o.shape) {
    case Outline<2>::Shape::Circle: {
      c.circle(v.px(o.centre[0]), v.py(o.centre[1]), o.radius * v.scale);
      c.fill(fill, fade, true);
      c.stroke(edge, fade, 1.2 * u);
      c.move_to(v.px(o.centre[0]), v.py(o.centre[1]));
      c.line_to(v.px(o.centre[0] + o.radius * std::cos(o.angle)),
                v.py(o.centre[1] + o.radius * std::sin(o.angle)));
      c.stroke(edge, fade, 1.2 * u);
      break;
    }
    case Outline<2>::Shape::Polygon:
    case Outline<2>::Shape::Segment: {
      for (Eigen::Index k = 0; k < o.points.cols(); ++k) {
        const double x = v.px(o.points(0, k)), y = v.py(o.points(1, k));
        k == 0 ? c.move_to(x, y) : c.line_to(x, y);
      }
      if (o.shape == Outline<2>::Shape::Polygon) {
        c.close();
        c.fill(fill, fade, true);
        c.stroke(edge, fade, 1.2 * u);
      } else
        c.stroke(edge, fade, 2.5 * u);
      break;
    }
    }
  }
}

void draw_mesh(Canvas& c, const View& v, const Snapshot2& s, const Points2& X, double u,
               unsigned fill, double fill_alpha) {
  triangles_path(c, v, X, s.T);
  c.fill(hex(fill), fill_alpha);
  triangles_path(c, v, X, s.T);
  c.stroke(hex(kMeshEdge), 1.0, 0.6 * u);
  boundary_path(c, v, X, s.boundary);
  c.stroke(hex(kBoundary), 1.0, 1.3 * u);
}

void polyline(Canvas& c, const View& v, const Points2& P) {
  for (Eigen::Index i = 0; i < P.cols(); ++i) {
    if (i == 0)
      c.move_to(v.px(P(0, i)), v.py(P(1, i)));
    else
      c.line_to(v.px(P(0, i)), v.py(P(1, i)));
  }
}

void spline_by_alpha(Canvas& c, const View& v, const SplineSnapshot2& sp, double range, double u) {
  for (Eigen::Index i = 0; i + 1 < sp.p.cols(); ++i) {
    c.move_to(v.px(sp.p(0, i)), v.py(sp.p(1, i)));
    c.line_to(v.px(sp.p(0, i + 1)), v.py(sp.p(1, i + 1)));
    const double a = i < sp.alpha.size() ? sp.alpha[i] : 1.0;
    c.stroke(alpha_colour(a, range), 1.0, 3.5 * u);
  }
}

void spline_points(Canvas& c, const View& v, const Points2& P, double u) {
  for (Eigen::Index i = 0; i < P.cols(); ++i) {
    c.circle(v.px(P(0, i)), v.py(P(1, i)), 2.6 * u);
    c.fill(hex(0xFFFFFF), 1.0, true);
    c.stroke(hex(kSpline), 1.0, 1.0 * u);
  }
}

// Force arrows (one filled path each, or a dot when the force is below the scale's f0).
void force_arrows(Canvas& c, const View& v, const Points2& at, const Points2& F,
                  const ArrowScale& a, double u, unsigned colour, double skip_below = -1) {
  for (Eigen::Index i = 0; i < at.cols(); ++i) {
    const double f = F.col(i).norm();
    if (f <= skip_below) continue;
    force_arrow(c, v.px(at(0, i)), v.py(at(1, i)), F(0, i) / f, -F(1, i) / f, a.length(f), u,
                hex(colour));
  }
}

// ---- The four stages
// -----------------------------------------------------------------------------

struct Panel {
  const Snapshot2& s;
  Rect rect;
  PanelMetrics m;
  View view;
  ArrowScale arrows;
  double range;
  const FigureOptions& opt;
};

void title(Canvas& c, const Panel& P, Stage st) {
  const double u = P.m.u;
  const std::string t = std::string("(") + stage_letter(st) + ") " + stage_title(st);
  c.text(P.rect.x + P.m.pad, P.rect.y + 21 * u, t, 16 * u, 0.0, true);
  const std::string when =
      st == Stage::Binding ? "at rest, once before the run" : "t = " + fmt("%.3f s", P.s.time);
  c.text(P.rect.x + P.rect.w - P.m.pad, P.rect.y + 21 * u, when, 12 * u, 1.0);
}

double legend_y(const Panel& P) {
  return P.rect.y + P.rect.h - P.m.legend;
}

void stage_binding(Canvas& c, const Panel& P) {
  const Snapshot2& s = P.s;
  const View& v = P.view;
  const double u = P.m.u;
  draw_mesh(c, v, s, s.X0, u, 0xF4F4F4, 1.0);
  // Neighbourhoods: each point's vertices in its colour, opacity by weight; its element outlined.
  int colour_index = 0;
  for (const auto& sp : s.splines) {
    for (int i = 0; i < sp.W.rows(); ++i, ++colour_index) {
      const Rgb col = hex(kPointPalette[colour_index % kPalette]);
      double wmax = 0;
      for (int k = sp.W.offset[i]; k < sp.W.offset[i + 1]; ++k)
        wmax = std::max(wmax, std::abs(sp.W.weight[k]));
      for (int k = sp.W.offset[i]; k < sp.W.offset[i + 1]; ++k) {
        const int j = sp.W.vertex[k];
        const double a = wmax > 0 ? 0.15 + 0.75 * std::abs(sp.W.weight[k]) / wmax : 0.5;
        c.circle(v.px(s.X0(0, j)), v.py(s.X0(1, j)), 4.2 * u);
        c.fill(col, a);
      }
      const int e = sp.element[i];
      if (e >= 0) {
        for (int k = 0; k < 3; ++k) {
          const int j = s.T(k, e);
          if (k == 0)
            c.move_to(v.px(s.X0(0, j)), v.py(s.X0(1, j)));
          else
            c.line_to(v.px(s.X0(0, j)), v.py(s.X0(1, j)));
        }
        c.close();
        c.stroke(col, 1.0, 1.6 * u);
      }
    }
  }
  for (const auto& sp : s.splines) {
    if (!sp.control.empty()) {
      for (size_t k = 0; k < sp.control.size(); ++k) {
        const double x = v.px(sp.control[k][0]), y = v.py(sp.control[k][1]);
        k == 0 ? c.move_to(x, y) : c.line_to(x, y);
      }
      c.stroke(hex(0x555555), 1.0, 1.0 * u, false, 5 * u);
      for (const auto& g : sp.control) {
        const double x = v.px(g[0]), y = v.py(g[1]);
        c.rect(x - 3.5 * u, y - 3.5 * u, 7 * u, 7 * u);
        c.fill(hex(0x555555), 1.0);
      }
    }
    polyline(c, v, sp.p0);
    c.stroke(hex(kSpline), 1.0, 1.6 * u);
    spline_points(c, v, sp.p0, u);
  }
  // Legend.
  const double y = legend_y(P) + 22 * u, x = P.rect.x + P.m.pad + 6 * u;
  c.circle(x + 4 * u, y - 4 * u, 2.6 * u);
  c.fill(hex(0xFFFFFF), 1.0, true);
  c.stroke(hex(kSpline), 1.0, 1.0 * u);
  c.text(x + 12 * u, y, "spline point", 11 * u);
  c.rect(x + 105 * u, y - 7.5 * u, 7 * u, 7 * u);
  c.fill(hex(0x555555), 1.0);
  c.text(x + 118 * u, y, "control point, - - control polygon", 11 * u);
  double xx = x + 330 * u;
  for (int k = 0; k < 3; ++k) {
    c.circle(xx + 9 * u * k, y - 4 * u, 4.2 * u);
    c.fill(hex(kPointPalette[k]), 0.15 + 0.375 * k);
  }
  c.text(xx + 26 * u, y,
         "neighbourhood vertices (one colour per spline point, opacity by weight); "
         "containing element outlined",
         11 * u);
  std::string info;
  for (const auto& sp : s.splines) {
    const char* scheme = sp.scheme == Transfer::Average      ? "average"
                         : sp.scheme == Transfer::Consistent ? "consistent"
                                                             : "barycentric";
    int nmin = 1 << 30, nmax = 0;
    for (int i = 0; i < sp.W.rows(); ++i)
      nmin = std::min(nmin, sp.W.offset[i + 1] - sp.W.offset[i]),
      nmax = std::max(nmax, sp.W.offset[i + 1] - sp.W.offset[i]);
    if (!info.empty()) info += ";  ";
    info += sp.name + ": " + std::to_string(sp.p0.cols()) + " points, " + scheme;
    if (sp.scheme != Transfer::Barycentric) info += " r = " + num(sp.radius) + " m";
    info += ", " + std::to_string(nmin) + "-" + std::to_string(nmax) + " vertices each";
    if (sp.fallbacks > 0) info += ", " + std::to_string(sp.fallbacks) + " fallbacks";
    if (sp.control.empty()) info += " (control polygon not known)";
  }
  c.text(x, y + 22 * u, info, 10.5 * u);
}

void stage_forces(Canvas& c, const Panel& P) {
  const Snapshot2& s = P.s;
  const View& v = P.view;
  const double u = P.m.u;
  draw_mesh(c, v, s, s.x, u, 0xF4F4F4, 1.0);
  for (const auto& sp : s.splines) spline_by_alpha(c, v, sp, P.range, u);
  for (const auto& sp : s.splines) spline_points(c, v, sp.p, u * 0.8);
  for (const auto& sp : s.splines) force_arrows(c, v, sp.p, sp.f, P.arrows, u, kArrowColour);
  const double y = legend_y(P) + 20 * u, x = P.rect.x + P.m.pad + 6 * u;
  arrow_scale_bar(c, x, y, P.arrows, u);
  c.text(x, y + 36 * u,
         "spline-point force f_i (eq. 6): length = L log10(1 + |f|/f0) / log10(1 + f_max/f0), f0 "
         "= " +
             num(P.arrows.f0) + " N; dot: |f| < f0",
         10.5 * u);
  const double bw = std::min(260 * u, 0.3 * P.rect.w);
  alpha_bar(c, P.rect.x + P.rect.w - P.m.pad - bw - 40 * u, y - 4 * u, bw, 10 * u, P.range, u);
}

void stage_transfer(Canvas& c, const Panel& P) {
  const Snapshot2& s = P.s;
  const View& v = P.view;
  const double u = P.m.u;
  draw_mesh(c, v, s, s.x, u, 0xF4F4F4, 1.0);
  // Neighbourhood vertices, lightly, in the colours of stage a.
  int colour_index = 0;
  for (const auto& sp : s.splines)
    for (int i = 0; i < sp.W.rows(); ++i, ++colour_index)
      for (int k = sp.W.offset[i]; k < sp.W.offset[i + 1]; ++k) {
        const int j = sp.W.vertex[k];
        c.circle(v.px(s.x(0, j)), v.py(s.x(1, j)), 4.2 * u);
        c.fill(hex(kPointPalette[colour_index % kPalette]), 0.25);
      }
  for (const auto& sp : s.splines) {
    polyline(c, v, sp.p);
    c.stroke(hex(0x777777), 1.0, 1.2 * u);
  }
  // Vertex forces: only vertices in some neighbourhood carry F_act.
  std::vector<char> in(s.x.cols(), 0);
  for (const auto& sp : s.splines)
    for (int j : sp.W.vertex) in[j] = 1;
  Points2 at(2, 0), F(2, 0);
  for (Eigen::Index j = 0; j < s.x.cols(); ++j)
    if (in[j]) {
      at.conservativeResize(2, at.cols() + 1), F.conservativeResize(2, F.cols() + 1);
      at.col(at.cols() - 1) = s.x.col(j), F.col(F.cols() - 1) = s.F_act.col(j);
    }
  force_arrows(c, v, at, F, P.arrows, u, kArrowColour);
  const double y = legend_y(P) + 20 * u, x = P.rect.x + P.m.pad + 6 * u;
  arrow_scale_bar(c, x, y, P.arrows, u);
  const Vec2 net = s.F_act.rowwise().sum();
  c.text(x, y + 36 * u,
         "vertex force F_act = W^T f (eq. 7), same arrow rule as (b); sum over vertices = (" +
             num(net[0]) + ", " + num(net[1]) + ") N",
         10.5 * u);
}

void stage_update(Canvas& c, const Panel& P) {
  const Snapshot2& s = P.s;
  const View& v = P.view;
  const double u = P.m.u;
  // Ghost of the rest shape: filled, outline dashed, no inner edges.
  triangles_path(c, v, s.X0, s.T);
  c.fill(hex(kGhostColour), 1.0);
  boundary_path(c, v, s.X0, s.boundary);
  c.stroke(hex(0x8C8C8C), 1.0, 1.0 * u, false, 4 * u);
  for (const auto& sp : s.splines) {
    polyline(c, v, sp.p0);
    c.stroke(hex(0x8C8C8C), 1.0, 1.4 * u, false, 4 * u);
  }
  const bool energy = P.opt.energy && s.energy_density.size() == s.T.cols();
  double emax = 0;
  if (energy) emax = P.opt.energy_max > 0 ? P.opt.energy_max : s.energy_density.maxCoeff();
  // Deformed body: per-element colour by sqrt of energy density (it spans a wide range near the
  // spline ends), or a flat fill.
  for (Eigen::Index e = 0; e < s.T.cols(); ++e) {
    for (int k = 0; k < 3; ++k) {
      const int j = s.T(k, e);
      k == 0 ? c.move_to(v.px(s.x(0, j)), v.py(s.x(1, j)))
             : c.line_to(v.px(s.x(0, j)), v.py(s.x(1, j)));
    }
    c.close();
    const Rgb col = energy && emax > 0
                        ? viridis(std::min(1.0, std::sqrt(s.energy_density[e] / emax)))
                        : hex(0x56B4E9);
    // Fill and a hairline of the same colour: no seams between neighbouring triangles.
    c.fill(col, 1.0, true);
    c.stroke(col, 1.0, 0.5 * u);
  }
  triangles_path(c, v, s.x, s.T);
  c.stroke(hex(0xFFFFFF), 0.35, 0.5 * u);
  boundary_path(c, v, s.x, s.boundary);
  c.stroke(hex(kBoundary), 1.0, 1.3 * u);
  for (const auto& sp : s.splines) {
    polyline(c, v, sp.p);
    c.stroke(hex(0xFFFFFF), 1.0, 5.5 * u);
    spline_by_alpha(c, v, sp, P.range, u);
  }
  const double y = legend_y(P) + 20 * u, x = P.rect.x + P.m.pad + 6 * u;
  c.rect(x, y - 9 * u, 18 * u, 10 * u);
  c.fill(hex(kGhostColour), 1.0);
  c.text(x + 24 * u, y, "rest shape (ghost), - - rest spline", 11 * u);
  c.text(x, y + 20 * u,
         "deformed mesh; the spline moves with it (p = B x), coloured by alpha as in (b)", 11 * u);
  const double bw = std::min(260 * u, 0.3 * P.rect.w);
  const double bx = P.rect.x + P.rect.w - P.m.pad - bw - 40 * u;
  if (energy) {
    energy_bar(c, bx, y - 4 * u, bw, 10 * u, emax, u);
  } else {
    alpha_bar(c, bx, y - 4 * u, bw, 10 * u, P.range, u);
  }
}

void draw_panel(Canvas& c, const Snapshot2& s, Stage st, const Rect& rect, const Box& world,
                const FigureOptions& opt) {
  const PanelMetrics m = metrics(rect.w);
  Panel P{s,
          rect,
          m,
          fit(world, plot_rect(rect, m), m.margin),
          arrow_scale(s, m.L_max, opt.decades),
          alpha_range(s),
          opt};
  title(c, P, st);
  c.save_clip(rect.x, rect.y, rect.w, rect.h);
  draw_outlines(c, P.view, s.outlines, m.u);
  switch (st) {
  case Stage::Binding:
    stage_binding(c, P);
    break;
  case Stage::Forces:
    stage_forces(c, P);
    break;
  case Stage::Transfer:
    stage_transfer(c, P);
    break;
  case Stage::Update:
    stage_update(c, P);
    break;
  case Stage::All:
    break;
  }
  c.restore();
}

constexpr double kHeader = 40; // figure title band of the four-panel figure, times u

} // namespace

std::pair<int, int> figure_size(const Snapshot2& s, Stage stage, const FigureOptions& opt) {
  const int W = std::max(opt.width, 64);
  if (opt.height > 0) return {W, std::max(opt.height, 64)};
  if (stage != Stage::All) return {W, int(std::lround(auto_panel_height(s, W, opt)))};
  const bool col = stacked(s, opt);
  const double pw = col ? W : W / 2.0;
  const double u = metrics(W).u;
  const double ph = auto_panel_height(s, pw, opt);
  return {W, int(std::lround(kHeader * u + (col ? 4 : 2) * ph))};
}

View stage_view(const Snapshot2& s, Stage stage, const FigureOptions& opt) {
  const auto [W, H] = figure_size(s, stage, opt);
  const PanelMetrics m = metrics(W);
  return fit(world_box(s, opt), plot_rect({0, 0, double(W), double(H)}, m), m.margin);
}

void render_figure(const Snapshot2& s, Stage stage, const FigureOptions& opt,
                   const std::string& path) {
  const auto [W, H] = figure_size(s, stage, opt);
  Canvas c(opt.format, W, H, path);
  c.rect(0, 0, W, H);
  c.fill(hex(0xFFFFFF), 1.0);
  const Box world = world_box(s, opt);
  if (stage != Stage::All) {
    draw_panel(c, s, stage, {0, 0, double(W), double(H)}, world, opt);
  } else {
    const double u = metrics(W).u;
    const bool col = stacked(s, opt);
    const int cols = col ? 1 : 2, rows = col ? 4 : 2;
    const double top = kHeader * u, pw = double(W) / cols, ph = (H - top) / rows;
    std::string t = "Figure 2: " + (s.scene.empty() ? std::string("scene") : s.scene) +
                    " at t = " + fmt("%.3f s", s.time) + " (step " + std::to_string(s.steps) + ")";
    c.text(12 * u, 27 * u, t, 19 * u, 0.0, true);
    const Stage order[] = {Stage::Binding, Stage::Forces, Stage::Transfer, Stage::Update};
    for (int k = 0; k < 4; ++k) {
      const Rect r{(k % cols) * pw, top + (k / cols) * ph, pw, ph};
      draw_panel(c, s, order[k], r, world, opt);
      panel_rules(c, r, k, cols, u);
    }
  }
  c.finish();
}

} // namespace actspline::render

namespace actspline::render {

std::array<double, 4> world_bounds(const Snapshot2& s) {
  const Box b = world_box(s, FigureOptions{});
  return {b.x0, b.y0, b.x1, b.y1};
}

void render_timelapse(const std::vector<Snapshot2>& moments, Stage stage, const FigureOptions& opt,
                      const std::string& path) {
  if (moments.empty()) throw std::runtime_error(path + ": a time-lapse needs at least one moment");
  const Snapshot2& first = moments.front();
  const int n = int(moments.size());
  // One box for every moment (unless the caller fixed one), and one arrow scale.
  FigureOptions o = opt;
  if (!(o.world[2] > o.world[0] && o.world[3] > o.world[1])) {
    Box b;
    for (const auto& m : moments) {
      const Box mb = world_box(m, FigureOptions{});
      b.add(mb.x0, mb.y0), b.add(mb.x1, mb.y1);
    }
    o.world = {b.x0, b.y0, b.x1, b.y1};
  }
  const Box world = world_box(first, o);
  const int W = std::max(o.width, 64);
  const PanelMetrics m = metrics(W);
  const int H = o.height > 0 ? std::max(o.height, 64)
                             : int(std::lround(auto_panel_height(first, W, o) + 14 * m.u));
  const double u = m.u;
  Canvas c(o.format, W, H, path);
  c.rect(0, 0, W, H);
  c.fill(hex(0xFFFFFF), 1.0);
  const Rect rect{0, 0, double(W), double(H) - 14 * u};
  const View v = fit(world, plot_rect(rect, m), m.margin);
  ArrowScale arrows;
  double range = 0.05;
  for (const auto& s : moments) {
    const ArrowScale a = arrow_scale(s, m.L_max, o.decades);
    arrows.f_max = std::max(arrows.f_max, a.f_max);
    range = std::max(range, alpha_range(s));
  }
  arrows.f0 = arrows.f_max * std::pow(10.0, -o.decades);
  arrows.L_max = m.L_max;

  const std::string t =
      "time-lapse: " + (first.scene.empty() ? std::string("scene") : first.scene) + ", " +
      std::to_string(n) + " moments from t = " + fmt("%.3f", first.time) + " to " +
      fmt("%.3f s", moments.back().time);
  c.text(m.pad, 21 * u, t, 16 * u, 0.0, true);
  c.text(W - m.pad, 21 * u, stage == Stage::Forces ? "outlines and spline forces" : "bodies",
         12 * u, 1.0);

  c.save_clip(rect.x, rect.y, rect.w, rect.h);
  // Rest shape, as in stage d: a dashed ghost outline.
  boundary_path(c, v, first.X0, first.boundary);
  c.stroke(hex(0x8C8C8C), 1.0, 1.0 * u, false, 4 * u);
  const Rgb dark = hex(0x0072B2), white = hex(0xFFFFFF);
  // Oldest first, so that newer moments lie on top; w runs from 0 (oldest) to 1 (newest).
  // Static outlines once; props at every moment, older ones fainter.
  std::vector<Outline<2>> fixed;
  for (const auto& o : moments.back().outlines)
    if (!o.dynamic) fixed.push_back(o);
  draw_outlines(c, v, fixed, u);
  for (int k = 0; k < n; ++k) {
    std::vector<Outline<2>> props;
    for (const auto& o : moments[k].outlines)
      if (o.dynamic) props.push_back(o);
    draw_outlines(c, v, props, u, n > 1 ? 0.25 + 0.75 * double(k) / (n - 1) : 1.0);
  }
  for (int k = 0; k < n; ++k) {
    const Snapshot2& s = moments[k];
    const double w = n > 1 ? double(k) / (n - 1) : 1.0;
    const Rgb line = mix(hex(0xC8C8C8), hex(0x1A1A1A), w);
    if (stage != Stage::Forces) {
      triangles_path(c, v, s.x, first.T);
      c.fill(mix(white, dark, 0.12 + 0.55 * w), 0.45 + 0.55 * w);
    }
    boundary_path(c, v, s.x, first.boundary);
    c.stroke(line, 1.0, (0.8 + 0.7 * w) * u);
    for (const auto& sp : s.splines) {
      if (k == n - 1) {
        polyline(c, v, sp.p);
        c.stroke(hex(0xFFFFFF), 1.0, 5.5 * u);
        spline_by_alpha(c, v, sp, range, u);
      } else {
        for (Eigen::Index i = 0; i + 1 < sp.p.cols(); ++i) {
          c.move_to(v.px(sp.p(0, i)), v.py(sp.p(1, i)));
          c.line_to(v.px(sp.p(0, i + 1)), v.py(sp.p(1, i + 1)));
          const double a = i < sp.alpha.size() ? sp.alpha[i] : 1.0;
          c.stroke(mix(white, alpha_colour(a, range), 0.3 + 0.6 * w), 1.0, 2.2 * u);
        }
      }
    }
    if (stage == Stage::Forces) {
      const unsigned col = [&] {
        const Rgb r = mix(white, hex(kArrowColour), 0.25 + 0.75 * w);
        return (unsigned(std::lround(r.r * 255)) << 16) | (unsigned(std::lround(r.g * 255)) << 8) |
               unsigned(std::lround(r.b * 255));
      }();
      for (const auto& sp : s.splines) force_arrows(c, v, sp.p, sp.f, arrows, u, col);
    }
  }
  c.restore();

  // Legend: one swatch per moment (thinned to at most 12 labels), then the rule.
  const double y = rect.y + rect.h - m.legend + 20 * u, x0 = m.pad + 6 * u;
  const int label_every = std::max(1, (n + 11) / 12);
  double x = x0;
  for (int k = 0; k < n; ++k) {
    const double w = n > 1 ? double(k) / (n - 1) : 1.0;
    const bool label = k % label_every == 0 || k == n - 1;
    if (!label) continue;
    c.rect(x, y - 9 * u, 16 * u, 10 * u);
    if (stage != Stage::Forces) c.fill(mix(white, dark, 0.12 + 0.55 * w), 0.45 + 0.55 * w, true);
    c.stroke(mix(hex(0xC8C8C8), hex(0x1A1A1A), w), 1.0, 1.0 * u);
    const std::string lab = fmt("%.2f s", moments[k].time);
    c.text(x + 20 * u, y, lab, 10 * u);
    x += 20 * u + c.text_width(lab, 10 * u) + 12 * u;
    if (x > W - 120 * u) break;
  }
  c.text(x0, y + 22 * u,
         "older moments fainter; dashed: rest shape; newest spline coloured by alpha (purple "
         "contracting, grey neutral, orange extending; range 1 +- " +
             num(range) + ")",
         10.5 * u);
  if (stage == Stage::Forces) arrow_scale_bar(c, x0, y + 48 * u, arrows, u);
  c.finish();
}

} // namespace actspline::render

namespace actspline::render {

void render_moments(const std::vector<Snapshot2>& moments, const FigureOptions& opt,
                    const std::string& path, const SheetText& text) {
  if (moments.empty()) throw std::runtime_error(path + ": Figure 1 needs at least one moment");
  const int n = int(moments.size());
  // One box and one energy scale for every panel.
  FigureOptions o = opt;
  if (!(o.world[2] > o.world[0] && o.world[3] > o.world[1])) {
    Box b;
    for (const auto& m : moments) {
      const Box mb = world_box(m, FigureOptions{});
      b.add(mb.x0, mb.y0), b.add(mb.x1, mb.y1);
    }
    o.world = {b.x0, b.y0, b.x1, b.y1};
  }
  for (const auto& m : moments)
    if (m.energy_density.size() > 0)
      o.energy_max = std::max(o.energy_max, m.energy_density.maxCoeff());
  const int W = std::max(o.width, 64);
  // Wide bodies one under the other (as Figure 2 stacks its panels), so that each panel keeps
  // the figure's width and its text its size; others side by side, at most four in a row.
  const int cols = stacked(moments.front(), o) ? 1 : std::min(n, 4), rows = (n + cols - 1) / cols;
  const double pw = double(W) / cols;
  const double u = metrics(W).u;
  const double top = kHeader * u;
  const double ph = o.height > 0 ? (std::max(o.height, 64) - top) / rows
                                 : auto_panel_height(moments.front(), pw, o);
  const int H = o.height > 0 ? std::max(o.height, 64) : int(std::lround(top + rows * ph));
  const Box world = world_box(moments.front(), o);
  Canvas c(o.format, W, H, path);
  c.rect(0, 0, W, H);
  c.fill(hex(0xFFFFFF), 1.0);
  const std::string t =
      !text.title.empty()
          ? text.title
          : "Figure 1: " +
                (moments.front().scene.empty() ? std::string("scene") : moments.front().scene) +
                ", " + std::to_string(n) + " moments of one run (one box, one energy scale)";
  c.text(12 * u, 27 * u, t, 19 * u, 0.0, true);
  for (int k = 0; k < n; ++k) {
    const Rect r{(k % cols) * pw, top + (k / cols) * ph, pw, ph};
    draw_panel(c, moments[k], Stage::Update, r, world, o);
    if (size_t(k) < text.captions.size()) {
      const PanelMetrics pm = metrics(r.w);
      c.text(r.x + pm.pad, r.y + 40 * pm.u, text.captions[size_t(k)], 13 * pm.u, 0.0, true);
    }
    if (k % cols > 0) {
      c.move_to(r.x, r.y + 6 * u);
      c.line_to(r.x, r.y + r.h - 6 * u);
      c.stroke(hex(0xCCCCCC), 1.0, 1.0 * u);
    }
  }
  c.finish();
}

} // namespace actspline::render
