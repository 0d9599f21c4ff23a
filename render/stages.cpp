#include "render/stages.hpp"

#include "render/canvas.hpp"
#include "render/legend.hpp"
#include "render/style.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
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
  for (const auto* list : {&s.outlines, &s.outlines0})
    for (const auto& o : *list) {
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

// Sizes of one panel in device units: u scales lines, marks and margins with the panel width;
// t scales text and legends and is never below 1, so that the smallest text (11 t) stays at
// least 11 px however small the panel (a 2 x 2 figure 1200 px wide has 600 px panels).
struct PanelMetrics {
  double u, t, text, title, pad, margin, L_max;
};

PanelMetrics metrics(double panel_width) {
  PanelMetrics m;
  m.u = std::clamp(panel_width / 1000.0, 0.55, 2.5);
  m.t = std::max(m.u, 1.0);
  m.text = 11 * m.t;
  m.title = 30 * m.t;
  m.pad = 8 * m.u;
  m.L_max = std::min(0.07 * panel_width, 80 * m.u);
  m.margin = 0.5 * m.L_max + 10 * m.u;
  return m;
}

double legend_width(const PanelMetrics& m, double panel_width) {
  return panel_width - 2 * m.pad - 12 * m.t;
}

double auto_panel_height(const Snapshot2& s, double panel_width, const FigureOptions& opt,
                         double band) {
  const PanelMetrics m = metrics(panel_width);
  const Box b = world_box(s, opt);
  const double plot_w = panel_width - 2 * m.pad - 2 * m.margin;
  double plot_h = plot_w * b.h() / b.w();
  plot_h = std::clamp(plot_h, 60 * m.u, 1.2 * panel_width);
  return m.title + plot_h + 2 * m.margin + band;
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

// The part of a panel the scene is drawn in: below the title, above the legend band.
Rect plot_rect(const Rect& panel, const PanelMetrics& m, double band) {
  return {panel.x + m.pad, panel.y + m.title, panel.w - 2 * m.pad,
          std::max(panel.h - m.title - band, 20.0)};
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

// What a panel draws with: its rectangle, metrics, view, arrow rule, alpha range and energy scale,
// and its legend (laid out, measured and drawn by Legend, wrapped to the panel's width).
struct Panel {
  const Snapshot2& s;
  Rect rect;
  PanelMetrics m;
  View view;
  ArrowScale arrows;
  double range;
  const FigureOptions& opt;
  bool energy;
  double emax;
  double band; ///< height of the legend band at the panel's foot
};

bool has_energy(const Snapshot2& s, const FigureOptions& opt) {
  return opt.energy && s.energy_density.size() == s.T.cols() && s.T.cols() > 0;
}
double energy_max(const Snapshot2& s, const FigureOptions& opt) {
  if (!has_energy(s, opt)) return 0;
  return opt.energy_max > 0 ? opt.energy_max : s.energy_density.maxCoeff();
}

// The splines a figure shows: all of them, or with a window those with a point inside it.
bool in_view(const SplineSnapshot2& sp, const Box& world) {
  for (const Points2* P : {&sp.p0, &sp.p})
    for (Eigen::Index i = 0; i < P->cols(); ++i) {
      const double x = (*P)(0, i), y = (*P)(1, i);
      if (x >= world.x0 && x <= world.x1 && y >= world.y0 && y <= world.y1) return true;
    }
  return false;
}

// One line a spline for stage a: points, scheme, radius, neighbourhood sizes, fallbacks; the
// splines outside the view are counted, not named.
std::string binding_info(const Snapshot2& s, const Box& world) {
  std::string info;
  int hidden = 0;
  for (const auto& sp : s.splines) {
    if (!in_view(sp, world)) {
      ++hidden;
      continue;
    }
    info += (info.empty() ? "" : "; ") + binding_line(sp);
  }
  if (hidden > 0)
    info += (info.empty() ? "" : "; ") + std::to_string(hidden) + " more spline" +
            (hidden > 1 ? "s" : "") + " outside this view";
  return info;
}

Legend stage_legend(const Snapshot2& s, Stage st, const FigureOptions& opt, const PanelMetrics& m,
                    double panel_w, const Box& world, const ArrowScale& arrows, double range) {
  const double t = m.t, lw = legend_width(m, panel_w);
  const double bar_w = std::min(280 * t, lw);
  Legend legend(m.text, t);
  switch (st) {
  case Stage::Binding:
    legend.item(point_swatch(t), "spline point");
    legend.item(control_swatch(t), "control point and control polygon (dashed)");
    legend.item(neighbourhood_swatch(t, true),
                "neighbourhood vertices: one colour per spline point, opacity by weight; the "
                "containing triangle outlined in the point's colour");
    if (!s.outlines0.empty())
      legend.item(rect_swatch(hex(0xE8C07A), 1.0, hex(0x8A5A00), t),
                  "rigid bodies where they start (grey: fixed)");
    legend.text(binding_info(s, world));
    break;
  case Stage::Forces:
    legend.widgets({ruler_widget(arrows, t), alpha_widget(range, t, bar_w)});
    legend.text("spline-point force f_i (eq. 6): length = L log10(1 + |f|/f0) / log10(1 + "
                "f_max/f0), f0 = " +
                num(arrows.f0) + " N; dot: |f| < f0");
    break;
  case Stage::Transfer: {
    legend.widgets({ruler_widget(arrows, t)});
    const Vec2 net = s.F_act.cols() > 0 ? Vec2(s.F_act.rowwise().sum()) : Vec2::Zero();
    legend.text("vertex force F_act = W^T f (eq. 7), same arrow rule as (b); sum over vertices = "
                "(" +
                num(net[0]) + ", " + num(net[1]) + ") N");
    break;
  }
  case Stage::Update:
  case Stage::All: {
    const bool energy = has_energy(s, opt);
    const double two = std::max(std::min(bar_w, (lw - 24 * t) / 2), 200 * t);
    std::vector<Legend::Widget> w;
    const bool alpha = !s.splines.empty(); // (a body without splines has no alpha to show)
    if (energy) w.push_back(energy_widget(energy_max(s, opt), 0, t, alpha ? two : bar_w));
    if (alpha) w.push_back(alpha_widget(range, t, energy ? two : bar_w));
    legend.widgets(w);
    legend.item(rect_swatch(hex(kGhostColour), 1.0, hex(0x8C8C8C), t, 3),
                alpha ? "rest shape (ghost), - - rest spline" : "rest shape (ghost)");
    legend.item(rect_swatch(energy ? viridis(0.5) : hex(0x56B4E9), 1.0, hex(kBoundary), t),
                std::string("deformed mesh") +
                    (energy ? ", each triangle coloured by its strain-energy density" : ""));
    const std::string energy_text =
        !energy              ? ""
        : opt.energy_max > 0 ? "energy colours: one scale for all the panels or frames drawn "
                               "with this one, its top their largest density"
                             : "energy colours: the bar's top is this moment's largest density "
                               "(a figure at another time has its own scale)";
    if (alpha)
      legend.text("the spline moves with the mesh (p = B x), coloured by alpha as in (b)" +
                  (energy ? "; " + energy_text : std::string()));
    else if (energy)
      legend.text(energy_text);
    break;
  }
  }
  return legend;
}

// The height of the legend band of a panel `panel_w` wide: its own legend's, or for the
// four-panel figure the tallest of the four (one band for all, so that the panels share a view).
double legend_band(const Snapshot2& s, Stage stage, const FigureOptions& opt, double panel_w,
                   const Box& world) {
  const PanelMetrics m = metrics(panel_w);
  const ArrowScale arrows = arrow_scale(s, m.L_max, opt.decades);
  const double range = alpha_range(s);
  double band = 0;
  for (Stage st : {Stage::Binding, Stage::Forces, Stage::Transfer, Stage::Update})
    if (stage == Stage::All || stage == st)
      band = std::max(band, stage_legend(s, st, opt, m, panel_w, world, arrows, range)
                                .height(legend_width(m, panel_w)));
  return band + 2 * m.pad + 8 * m.t;
}

void title(Canvas& c, const Panel& P, Stage st) {
  const double t = P.m.t;
  const std::string text = std::string("(") + stage_letter(st) + ") " + stage_title(st);
  c.text(P.rect.x + P.m.pad, P.rect.y + 21 * t, text, 16 * t, 0.0, true);
  const std::string when =
      st == Stage::Binding ? "at rest, once before the run" : "t = " + fmt("%.3f s", P.s.time);
  c.text(P.rect.x + P.rect.w - P.m.pad, P.rect.y + 21 * t, when, 12 * t, 1.0);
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
}

void stage_forces(Canvas& c, const Panel& P) {
  const Snapshot2& s = P.s;
  const View& v = P.view;
  const double u = P.m.u;
  draw_mesh(c, v, s, s.x, u, 0xF4F4F4, 1.0);
  for (const auto& sp : s.splines) spline_by_alpha(c, v, sp, P.range, u);
  for (const auto& sp : s.splines) spline_points(c, v, sp.p, u * 0.8);
  for (const auto& sp : s.splines) force_arrows(c, v, sp.p, sp.f, P.arrows, u, kArrowColour);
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
  // Deformed body: per-element colour by sqrt of energy density (it spans a wide range near the
  // spline ends), or a flat fill.
  for (Eigen::Index e = 0; e < s.T.cols(); ++e) {
    for (int k = 0; k < 3; ++k) {
      const int j = s.T(k, e);
      k == 0 ? c.move_to(v.px(s.x(0, j)), v.py(s.x(1, j)))
             : c.line_to(v.px(s.x(0, j)), v.py(s.x(1, j)));
    }
    c.close();
    const Rgb col = P.energy && P.emax > 0
                        ? viridis(std::min(1.0, std::sqrt(s.energy_density[e] / P.emax)))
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
}

// One stage in `rect`; `band` is the legend band's height (legend_band).
void draw_panel(Canvas& c, const Snapshot2& s, Stage st, const Rect& rect, const Box& world,
                const FigureOptions& opt, double band) {
  const PanelMetrics m = metrics(rect.w);
  const ArrowScale arrows = arrow_scale(s, m.L_max, opt.decades);
  const double range = alpha_range(s);
  Panel P{s,
          rect,
          m,
          fit(world, plot_rect(rect, m, band), m.margin),
          arrows,
          range,
          opt,
          has_energy(s, opt),
          energy_max(s, opt),
          band};
  title(c, P, st);
  c.save_clip(rect.x, rect.y, rect.w, rect.h);
  // Stage a is the scene at rest: the rigid bodies where they started, not where they are now.
  draw_outlines(c, P.view, st == Stage::Binding ? s.outlines0 : s.outlines, m.u);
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
  const Legend legend = stage_legend(s, st, opt, m, rect.w, world, arrows, range);
  legend.draw(c, rect.x + m.pad + 6 * m.t, rect.y + rect.h - band + m.pad + 4 * m.t,
              legend_width(m, rect.w));
  c.restore();
}

constexpr double kHeader = 40; // figure title band of the four-panel figure, times t

// The four-panel layout: one column for wide bodies, else 2 x 2.
struct Layout {
  int cols, rows;
  double pw, band, top;
};
Layout layout(const Snapshot2& s, Stage stage, const FigureOptions& opt, int W) {
  Layout l;
  const bool col = stage == Stage::All && stacked(s, opt);
  l.cols = stage != Stage::All ? 1 : col ? 1 : 2;
  l.rows = stage != Stage::All ? 1 : col ? 4 : 2;
  l.pw = double(W) / l.cols;
  l.band = std::max(legend_band(s, stage, opt, l.pw, world_box(s, opt)), opt.min_band);
  l.top = stage == Stage::All ? kHeader * metrics(W).t : 0.0;
  return l;
}

} // namespace

double legend_band(const Snapshot2& s, Stage stage, const FigureOptions& opt) {
  return layout(s, stage, opt, std::max(opt.width, 64)).band;
}

std::pair<int, int> figure_size(const Snapshot2& s, Stage stage, const FigureOptions& opt) {
  const int W = std::max(opt.width, 64);
  if (opt.height > 0) return {W, std::max(opt.height, 64)};
  const Layout l = layout(s, stage, opt, W);
  const double ph = auto_panel_height(s, l.pw, opt, l.band);
  return {W, int(std::lround(l.top + l.rows * ph))};
}

View stage_view(const Snapshot2& s, Stage stage, const FigureOptions& opt) {
  const auto [W, H] = figure_size(s, stage, opt);
  const Layout l = layout(s, stage, opt, W);
  const PanelMetrics m = metrics(l.pw);
  const Rect first{0, l.top, l.pw, (H - l.top) / l.rows};
  return fit(world_box(s, opt), plot_rect(first, m, l.band), m.margin);
}

void render_figure(const Snapshot2& s, Stage stage, const FigureOptions& opt,
                   const std::string& path) {
  const auto [W, H] = figure_size(s, stage, opt);
  Canvas c(opt.format, W, H, path);
  c.rect(0, 0, W, H);
  c.fill(hex(0xFFFFFF), 1.0);
  const Box world = world_box(s, opt);
  const Layout l = layout(s, stage, opt, W);
  if (stage != Stage::All) {
    draw_panel(c, s, stage, {0, 0, double(W), double(H)}, world, opt, l.band);
  } else {
    const double t = metrics(W).t, u = metrics(W).u;
    const double ph = (H - l.top) / l.rows;
    std::string title = "Figure 2: " + (s.scene.empty() ? std::string("scene") : s.scene) +
                        " at t = " + fmt("%.3f s", s.time) + " (step " + std::to_string(s.steps) +
                        ")";
    c.text(12 * t, 27 * t, title, 19 * t, 0.0, true);
    const Stage order[] = {Stage::Binding, Stage::Forces, Stage::Transfer, Stage::Update};
    for (int k = 0; k < 4; ++k) {
      const Rect r{(k % l.cols) * l.pw, l.top + (k / l.cols) * ph, l.pw, ph};
      draw_panel(c, s, order[k], r, world, opt, l.band);
      panel_rules(c, r, k, l.cols, u);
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

namespace {
// One box for every moment, unless the caller fixed one.
FigureOptions common_box(const std::vector<Snapshot2>& all, const FigureOptions& opt) {
  FigureOptions o = opt;
  if (!(o.world[2] > o.world[0] && o.world[3] > o.world[1])) {
    Box b;
    for (const auto& s : all) {
      const Box mb = world_box(s, FigureOptions{});
      b.add(mb.x0, mb.y0), b.add(mb.x1, mb.y1);
    }
    o.world = {b.x0, b.y0, b.x1, b.y1};
  }
  return o;
}
} // namespace

std::vector<int> distinct_moments(const std::vector<Snapshot2>& all, const FigureOptions& opt) {
  if (all.empty()) return {};
  const FigureOptions o = common_box(all, opt);
  const Box world = world_box(all.front(), o);
  const int W = std::max(o.width, 64);
  const PanelMetrics m = metrics(W);
  // The scale of the time-lapse's view (as auto_panel_height lays it out).
  const double plot_w = W - 2 * m.pad - 2 * m.margin;
  const double px_per_m =
      std::min(plot_w / world.w(),
               std::clamp(plot_w * world.h() / world.w(), 60 * m.u, 1.2 * W) / world.h());
  auto moved_px = [&](const Snapshot2& a, const Snapshot2& b) {
    if (a.x.cols() != b.x.cols()) return std::numeric_limits<double>::infinity();
    return a.x.cols() > 0 ? (a.x - b.x).colwise().norm().maxCoeff() * px_per_m : 0.0;
  };
  std::vector<int> keep = {0};
  const int N = int(all.size());
  for (int k = 1; k < N; ++k) {
    if (moved_px(all[k], all[keep.back()]) <= 2.0) {
      // The last moment replaces its look-alike; the first stays (the time-lapse always shows
      // where it starts and ends, even when nothing moved).
      if (k == N - 1) {
        if (keep.size() > 1)
          keep.back() = k;
        else
          keep.push_back(k);
      }
      continue;
    }
    keep.push_back(k);
  }
  return keep;
}

void render_timelapse(const std::vector<Snapshot2>& all, Stage stage, const FigureOptions& opt,
                      const std::string& path) {
  if (all.empty()) throw std::runtime_error(path + ": a time-lapse needs at least one moment");
  const FigureOptions o = common_box(all, opt);
  const Snapshot2& first = all.front();
  const Box world = world_box(first, o);
  const int W = std::max(o.width, 64);
  const PanelMetrics m = metrics(W);
  const double u = m.u, t = m.t;
  const int N = int(all.size());
  const std::vector<int> keep = distinct_moments(all, opt);
  std::vector<Snapshot2> kept;
  for (int k : keep) kept.push_back(all[size_t(k)]);
  const std::vector<Snapshot2>& moments = kept;
  const int n = int(moments.size());

  ArrowScale arrows;
  double range = 0.05;
  for (const auto& s : moments) {
    const ArrowScale a = arrow_scale(s, m.L_max, o.decades);
    arrows.f_max = std::max(arrows.f_max, a.f_max);
    range = std::max(range, alpha_range(s));
  }
  arrows.f0 = arrows.f_max * std::pow(10.0, -o.decades);
  arrows.L_max = m.L_max;

  const Rgb dark = hex(0x0072B2), white = hex(0xFFFFFF);
  auto weight = [&](int k) { return n > 1 ? double(k) / (n - 1) : 1.0; };
  auto fill_of = [&](double w) { return mix(white, dark, 0.12 + 0.55 * w); };
  auto line_of = [&](double w) { return mix(hex(0xC8C8C8), hex(0x1A1A1A), w); };

  // Legend: a swatch per moment (at most 16 labelled, evenly), then what is drawn and left out.
  Legend legend(m.text, t);
  const int label_every = std::max(1, (n + 15) / 16);
  for (int k = 0; k < n; ++k) {
    if (k % label_every != 0 && k != n - 1) continue;
    const double w = weight(k);
    legend.item(
        rect_swatch(fill_of(w), stage == Stage::Forces ? 0.0 : 0.45 + 0.55 * w, line_of(w), t),
        fmt("%.2f s", moments[k].time));
  }
  std::string note = "older moments fainter; dashed: rest shape; the newest spline coloured by "
                     "alpha (purple contracting, grey neutral, orange extending; range 1 +- " +
                     num(range) + ")";
  if (n < N)
    note += "; " + std::to_string(N - n) + " of the " + std::to_string(N) +
            " moments left out: no vertex had moved 2 px from a moment drawn";
  legend.text(note);
  if (stage == Stage::Forces) legend.widgets({ruler_widget(arrows, t)});
  const double lw = legend_width(m, W);
  const double band = legend.height(lw) + 2 * m.pad + 8 * t;

  const int H = o.height > 0 ? std::max(o.height, 64)
                             : int(std::lround(auto_panel_height(first, W, o, band)));
  Canvas c(o.format, W, H, path);
  c.rect(0, 0, W, H);
  c.fill(hex(0xFFFFFF), 1.0);
  const Rect rect{0, 0, double(W), double(H)};
  const View v = fit(world, plot_rect(rect, m, band), m.margin);

  const std::string title =
      "time-lapse: " + (first.scene.empty() ? std::string("scene") : first.scene) + ", " +
      std::to_string(n) + " moments from t = " + fmt("%.3f", moments.front().time) + " to " +
      fmt("%.3f s", moments.back().time);
  c.text(m.pad, 21 * t, title, 16 * t, 0.0, true);
  // What the moments show, in words (stage d: the bodies themselves, shaded).
  c.text(W - m.pad, 21 * t,
         stage == Stage::Forces ? "outlines and spline forces" : "the bodies at each moment",
         12 * t, 1.0);

  c.save_clip(rect.x, rect.y, rect.w, rect.h - band);
  // Rest shape, as in stage d: a dashed ghost outline.
  boundary_path(c, v, first.X0, first.boundary);
  c.stroke(hex(0x8C8C8C), 1.0, 1.0 * u, false, 4 * u);
  // Oldest first, so that newer moments lie on top; w runs from 0 (oldest) to 1 (newest).
  // Static outlines once; props at every moment, older ones fainter.
  std::vector<Outline<2>> fixed;
  for (const auto& ol : moments.back().outlines)
    if (!ol.dynamic) fixed.push_back(ol);
  draw_outlines(c, v, fixed, u);
  for (int k = 0; k < n; ++k) {
    std::vector<Outline<2>> props;
    for (const auto& ol : moments[k].outlines)
      if (ol.dynamic) props.push_back(ol);
    draw_outlines(c, v, props, u, 0.25 + 0.75 * weight(k));
  }
  for (int k = 0; k < n; ++k) {
    const Snapshot2& s = moments[k];
    const double w = weight(k);
    if (stage != Stage::Forces) {
      triangles_path(c, v, s.x, first.T);
      c.fill(fill_of(w), 0.45 + 0.55 * w);
    }
    boundary_path(c, v, s.x, first.boundary);
    c.stroke(line_of(w), 1.0, (0.8 + 0.7 * w) * u);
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
  legend.draw(c, m.pad + 6 * t, H - band + m.pad + 4 * t, lw);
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
  const double u = metrics(W).u, t = metrics(W).t;
  const double top = kHeader * t;
  const Box world = world_box(moments.front(), o);
  double band = 0; // one legend band for all panels: the tallest
  for (const auto& s : moments) band = std::max(band, legend_band(s, Stage::Update, o, pw, world));
  const double ph = o.height > 0 ? (std::max(o.height, 64) - top) / rows
                                 : auto_panel_height(moments.front(), pw, o, band);
  const int H = o.height > 0 ? std::max(o.height, 64) : int(std::lround(top + rows * ph));
  Canvas c(o.format, W, H, path);
  c.rect(0, 0, W, H);
  c.fill(hex(0xFFFFFF), 1.0);
  const std::string title =
      !text.title.empty()
          ? text.title
          : "Figure 1: " +
                (moments.front().scene.empty() ? std::string("scene") : moments.front().scene) +
                ", " + std::to_string(n) + " moments of one run (one box, one energy scale)";
  c.text(12 * t, 27 * t, title, 19 * t, 0.0, true);
  for (int k = 0; k < n; ++k) {
    const Rect r{(k % cols) * pw, top + (k / cols) * ph, pw, ph};
    draw_panel(c, moments[k], Stage::Update, r, world, o, band);
    if (size_t(k) < text.captions.size()) {
      const PanelMetrics pm = metrics(r.w);
      c.text(r.x + pm.pad, r.y + 40 * pm.t, text.captions[size_t(k)], 13 * pm.t, 0.0, true);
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
