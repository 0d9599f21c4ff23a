#include "render/stages3d.hpp"

#include "render/canvas.hpp"
#include "render/legend.hpp"
#include "render/mesh3d.hpp"
#include "render/style.hpp"

#include <algorithm>
#include <cmath>
#include <functional>
#include <stdexcept>

namespace actspline::render {

namespace {

using Snap3 = Snapshot<3>;

// Sizes of one 3D panel in device units. u scales lines, gaps and text with the panel width but
// never below 1, so that the smallest text (11 u) is at least 11 px at every size.
struct Metrics3 {
  double u, title, pad, margin, L_max, text;
};

Metrics3 metrics3(double panel_width) {
  Metrics3 m;
  m.u = std::clamp(panel_width / 800.0, 1.0, 2.5);
  m.title = 30 * m.u;
  m.pad = 8 * m.u;
  m.L_max = std::min(0.08 * panel_width, 70 * m.u);
  m.margin = 0.5 * m.L_max + 10 * m.u;
  m.text = 11 * m.u;
  return m;
}

constexpr double kHeader = 56; // figure title band (title and camera line), times u

Rgb scaled(Rgb c, double k) {
  return {c.r * k, c.g * k, c.b * k};
}

std::string deg(double a) {
  return fmt("%g", a) + "°";
}

std::string vec3(const Vec3& v) {
  // Appended piece by piece: a chain of operator+ starting at a literal trips GCC 12's
  // -Wrestrict false positive.
  std::string t = "(";
  t += num(v.x()), t += ", ", t += num(v.y()), t += ", ", t += num(v.z()), t += ")";
  return t;
}

std::string camera_text(const Camera& c) {
  std::string t = "view: azimuth " + deg(c.azimuth) + ", elevation " + deg(c.elevation) + ", " +
                  (c.projection == Projection::Persp ? "perspective" : "orthographic");
  if (c.distance > 0) t += ", distance " + num(c.distance) + " m";
  return t + ", " + c.up + " up";
}

Vec3 col3(const Points3& X, Eigen::Index j) {
  return X.col(j);
}

Bounds3 bounds_of(const Points3& X) {
  Bounds3 b;
  for (Eigen::Index j = 0; j < X.cols(); ++j) b.add(col3(X, j));
  return b;
}

Fit world_of(const Snap3& s, const FigureOptions& opt) {
  return opt.world3.valid() ? opt.world3 : world_fit(s);
}

// The look of a panel: see FigureOptions::look.
Look look_of(Stage st, const FigureOptions& o) {
  if (o.look == Look::Auto) return st == Stage::Update ? Look::Surface : Look::SeeThrough;
  if (o.look == Look::Section && st != Stage::Update) return Look::SeeThrough;
  return o.look;
}

// The top of the energy bar: the options' (one for all frames of an animation), else the
// snapshot's 99th percentile (energy_top).
double energy_max(const Snap3& s, const FigureOptions& opt) {
  if (opt.energy_max > 0) return opt.energy_max;
  return energy_top(s.energy_density);
}

double energy_largest(const Snap3& s) {
  return s.energy_density.size() > 0 ? s.energy_density.maxCoeff() : 0.0;
}

bool has_energy(const Snap3& s, const FigureOptions& opt) {
  return opt.energy && s.energy_density.size() == s.T.cols() && s.T.cols() > 0;
}

// ---- The body -------------------------------------------------------------------------------

// How draw_body fills and outlines a surface.
struct BodyStyle {
  std::function<Rgb(int facet)> colour;
  double alpha = 1;        // front faces
  double shade = 1;        // 0: flat colour, 1: full Lambert shading
  bool back = false;       // also draw the faces turned away (see-through), first
  double back_alpha = 0.3; //
  bool mesh_lines = false; // the surface triangles' edges, thinly
  Rgb mesh_colour = hex(kMeshEdge);
  double mesh_alpha = 0.6;
  Rgb edge = hex(kBoundary); // silhouette and feature edges
  double edge_alpha = 1;
  double silhouette_w = 1.3, feature_w = 0.9; // times u
  double dash = 0;                            // > 0: dashed silhouettes (a ghost), times u
  bool features = true;
};

// A plane that removes the half with (x - point) . normal > 0.
struct Clip {
  bool on = false;
  Vec3 point = Vec3::Zero(), normal = Vec3::UnitZ();
  double s(const Vec3& x) const { return (x - point).dot(normal); }
};

// Where spline sp passes through the plane of `k` (within eps of it): inside a segment, or at a
// spline point on the plane whose neighbours lie on either side.
std::vector<Vec3> crossings(const SplineSnapshot<3>& sp, const Clip& k, double eps) {
  std::vector<Vec3> out;
  const Eigen::Index n = sp.p.cols();
  for (Eigen::Index i = 0; i + 1 < n; ++i) {
    const Vec3 a = sp.p.col(i), b = sp.p.col(i + 1);
    const double sa = k.s(a), sb = k.s(b);
    if ((sa < -eps && sb > eps) || (sa > eps && sb < -eps))
      out.push_back(a + (sa / (sa - sb)) * (b - a));
  }
  for (Eigen::Index i = 1; i + 1 < n; ++i) {
    const double s0 = k.s(sp.p.col(i - 1)), s1 = k.s(sp.p.col(i)), s2 = k.s(sp.p.col(i + 1));
    if (std::abs(s1) <= eps && ((s0 < -eps && s2 > eps) || (s0 > eps && s2 < -eps)))
      out.push_back(sp.p.col(i));
  }
  return out;
}

class BodyPainter {
public:
  BodyPainter(Canvas& c, const Projector& P, const Surface& S, const Points3& X, double u,
              double feature_angle, Clip clip = {})
      : c_(c), P_(P), S_(S), X_(X), u_(u), clip_(clip), V_(view_surface(S, X, P)),
        K_(classify_edges(S, V_, feature_angle)) {}

  const SurfaceView& view() const { return V_; }

  // Back faces (if asked), then interior(), then front faces with their edges.
  void draw(const BodyStyle& st, const std::function<void()>& interior = {}) {
    const bool png = c_.format() == Format::Png;
    if (st.back) {
      for (int f : painter_order(V_, false)) {
        if (!face_path(f)) continue;
        fill(st.colour(f), st.back_alpha, st.shade, f, png, false);
      }
    }
    if (interior) interior();
    const std::vector<int> order = painter_order(V_, true);
    // Each edge is drawn with the later (nearer) of its drawn faces, so that nearer faces cover
    // the edges behind them.
    std::vector<int> rank(S_.tri.size(), -1), owner(S_.edges.size(), -1);
    for (int i = 0; i < int(order.size()); ++i) rank[order[i]] = i;
    for (size_t e = 0; e < S_.edges.size(); ++e) {
      const auto& ef = S_.edge_faces[e];
      int best = -1;
      for (int f : ef)
        if (f >= 0 && rank[f] >= 0 && (best < 0 || rank[f] > rank[best])) best = f;
      owner[e] = best;
    }
    for (int f : order) {
      if (!face_path(f)) continue;
      fill(st.colour(f), st.alpha, st.shade, f, png, st.alpha >= 1);
      edges_of(f, owner, st);
    }
  }

  // The silhouette alone (a ghost outline, a faint older moment).
  void silhouette(Rgb colour, double alpha, double width, double dash) {
    for (size_t e = 0; e < S_.edges.size(); ++e)
      if (K_[e] == EdgeKind::Silhouette || K_[e] == EdgeKind::Border) segment(int(e));
    c_.stroke(colour, alpha, width * u_, false, dash * u_);
  }

private:
  // The facet's path (clipped to the kept half); false when nothing of it is left.
  bool face_path(int f) {
    const auto& t = S_.tri[f];
    if (!clip_.on) {
      c_.move_to(V_.P[t[0]].x(), V_.P[t[0]].y());
      c_.line_to(V_.P[t[1]].x(), V_.P[t[1]].y());
      c_.line_to(V_.P[t[2]].x(), V_.P[t[2]].y());
      c_.close();
      return true;
    }
    std::array<Vec3, 4> q;
    const int n =
        clip_triangle(col3(X_, t[0]), col3(X_, t[1]), col3(X_, t[2]), clip_.point, clip_.normal, q);
    if (n < 3) return false;
    for (int k = 0; k < n; ++k) {
      const Vec3 d = P_.project(q[k]);
      k == 0 ? c_.move_to(d.x(), d.y()) : c_.line_to(d.x(), d.y());
    }
    c_.close();
    return true;
  }

  void fill(Rgb base, double alpha, double shade, int f, bool png, bool seams) {
    const Rgb col = scaled(base, 1 - shade + shade * V_.shade[f]);
    if (png) {
      c_.set_antialias(false);
      c_.fill(col, alpha);
      c_.set_antialias(true);
    } else if (seams) {
      c_.fill(col, alpha, true);
      c_.stroke(col, alpha, 0.5 * u_);
    } else
      c_.fill(col, alpha);
  }

  // Adds edge e (clipped) to the current path.
  void segment(int e) {
    Vec3 a = col3(X_, S_.edges[e][0]), b = col3(X_, S_.edges[e][1]);
    if (clip_.on) {
      const double sa = clip_.s(a), sb = clip_.s(b);
      if (sa > 0 && sb > 0) return;
      if (sa > 0) a = a + (sa / (sa - sb)) * (b - a);
      if (sb > 0) b = b + (sb / (sb - sa)) * (a - b);
    }
    if (P_.persp && (P_.project(a).z() <= 1e-3 * P_.dist || P_.project(b).z() <= 1e-3 * P_.dist))
      return;
    const Vec3 pa = P_.project(a), pb = P_.project(b);
    c_.move_to(pa.x(), pa.y());
    c_.line_to(pb.x(), pb.y());
  }

  void edges_of(int f, const std::vector<int>& owner, const BodyStyle& st) {
    bool any = false;
    if (st.mesh_lines) {
      for (int e : S_.face_edges[f])
        if (e >= 0 && owner[e] == f && K_[e] == EdgeKind::None) segment(e), any = true;
      if (any) c_.stroke(st.mesh_colour, st.mesh_alpha, 0.5 * u_);
    }
    any = false;
    if (st.features) {
      for (int e : S_.face_edges[f])
        if (e >= 0 && owner[e] == f && K_[e] == EdgeKind::Feature) segment(e), any = true;
      if (any) c_.stroke(st.edge, st.edge_alpha, st.feature_w * u_);
    }
    any = false;
    for (int e : S_.face_edges[f])
      if (e >= 0 && owner[e] == f && (K_[e] == EdgeKind::Silhouette || K_[e] == EdgeKind::Border))
        segment(e), any = true;
    if (any) c_.stroke(st.edge, st.edge_alpha, st.silhouette_w * u_, false, st.dash * u_);
  }

  Canvas& c_;
  const Projector& P_;
  const Surface& S_;
  const Points3& X_;
  double u_;
  Clip clip_;
  SurfaceView V_;
  std::vector<EdgeKind> K_;
};

// The spline points whose neighbourhoods stage a shows: in 3D the neighbourhoods of
// neighbouring points overlap in depth and would merge into one cloud, so points are taken
// along each spline (first, then each next point sharing no vertex with the last one taken).
// chosen[s][i] is true for point i of spline s.
std::vector<std::vector<char>> shown_points(const Snap3& s) {
  std::vector<std::vector<char>> chosen;
  std::vector<int> mark(s.x.cols(), -1);
  for (size_t k = 0; k < s.splines.size(); ++k) {
    const auto& W = s.splines[k].W;
    chosen.emplace_back(W.rows(), 0);
    int last = -1;
    for (int i = 0; i < W.rows(); ++i) {
      bool shares = false;
      if (last >= 0)
        for (int q = W.offset[i]; q < W.offset[i + 1] && !shares; ++q)
          shares = mark[W.vertex[q]] == last;
      if (shares) continue;
      chosen[k][i] = 1;
      last = int(k) * 1000000 + i;
      for (int q = W.offset[i]; q < W.offset[i + 1]; ++q) mark[W.vertex[q]] = last;
    }
  }
  return chosen;
}

int count_shown(const std::vector<std::vector<char>>& chosen, int* total) {
  int n = 0, t = 0;
  for (const auto& c : chosen)
    for (char k : c) n += k, ++t;
  if (total) *total = t;
  return n;
}

// ---- Marks ------------------------------------------------------------------------------------

void line3(Canvas& c, const Projector& P, const Vec3& a, const Vec3& b) {
  const Vec3 pa = P.project(a), pb = P.project(b);
  c.move_to(pa.x(), pa.y());
  c.line_to(pb.x(), pb.y());
}

void polyline3(Canvas& c, const Projector& P, const Points3& X) {
  for (Eigen::Index i = 0; i < X.cols(); ++i) {
    const Vec3 p = P.project(X.col(i));
    i == 0 ? c.move_to(p.x(), p.y()) : c.line_to(p.x(), p.y());
  }
}

void spline_by_alpha(Canvas& c, const Projector& P, const SplineSnapshot<3>& sp, double range,
                     double width, double fade = 1.0) {
  for (Eigen::Index i = 0; i + 1 < sp.p.cols(); ++i) {
    line3(c, P, sp.p.col(i), sp.p.col(i + 1));
    const double a = i < sp.alpha.size() ? sp.alpha[i] : 1.0;
    c.stroke(mix(hex(0xFFFFFF), alpha_colour(a, range), fade), 1.0, width);
  }
}

// A spline inside a see-through body: a dark casing under the segments coloured by alpha, so
// that the neutral grey of alpha = 1 still reads against the pale surface in front of it.
void spline_cased(Canvas& c, const Projector& P, const SplineSnapshot<3>& sp, double range,
                  double u) {
  polyline3(c, P, sp.p);
  c.stroke(hex(0x3A3A3A), 1.0, 5.0 * u);
  spline_by_alpha(c, P, sp, range, 3.2 * u);
}

// The spline over everything (x-ray): a white halo, then the segments coloured by alpha.
void spline_on_top(Canvas& c, const Projector& P, const SplineSnapshot<3>& sp, double range,
                   double u) {
  polyline3(c, P, sp.p);
  c.stroke(hex(0xFFFFFF), 1.0, 5.5 * u);
  spline_by_alpha(c, P, sp, range, 3.5 * u);
}

void spline_points(Canvas& c, const Projector& P, const Points3& X, double u) {
  for (Eigen::Index i = 0; i < X.cols(); ++i) {
    const Vec3 p = P.project(X.col(i));
    c.circle(p.x(), p.y(), 2.6 * u);
    c.fill(hex(0xFFFFFF), 1.0, true);
    c.stroke(hex(kSpline), 1.0, 1.0 * u);
  }
}

// Forces as 3D arrows seen in projection: an arrow of L(|f|) pixels (the 2D rule) along f at
// the target's depth, foreshortened by the view.
void force_arrows(Canvas& c, const Projector& P, const Points3& at, const Points3& F,
                  const ArrowScale& a, double u, Rgb colour) {
  for (Eigen::Index i = 0; i < at.cols(); ++i) {
    const double f = F.col(i).norm();
    if (!(f > 0) && !(a.f_max > 0)) continue;
    const Vec3 p = P.project(at.col(i));
    const double L = a.length(f);
    Eigen::Vector2d d(0, 0);
    if (f > 0) d = P.device_vector(at.col(i), Vec3(F.col(i) / f) * (L / P.scale));
    const double Ld = d.norm();
    if (Ld > 1e-9)
      force_arrow(c, p.x(), p.y(), d.x() / Ld, d.y() / Ld, Ld, u, colour);
    else
      force_arrow(c, p.x(), p.y(), 1, 0, 0, u, colour);
  }
}

// The bones' surfaces (opaque, shaded); their joints are marked by joint_marks().
void draw_bones(Canvas& c, const Projector& P, const Snap3& s, const Points3& X, double u,
                double feature_angle) {
  for (const auto& b : s.bones) {
    if (b.facets.empty()) continue;
    const Surface S = make_surface(b.facets, Elements3(4, 0));
    BodyPainter bp(c, P, S, X, u, feature_angle);
    BodyStyle st;
    st.colour = [](int) { return hex(kBoneColour); };
    st.shade = 0.5;
    st.edge = hex(0x8A7F62);
    st.silhouette_w = 1.0;
    st.feature_w = 0.6;
    bp.draw(st);
  }
}

// Joint centres (a dot) and hinge axes (dashed), over everything else; `rest`: where they are
// at rest (stage a draws the rest shape).
void joint_marks(Canvas& c, const Projector& P, const Snap3& s, double u, bool rest = false) {
  const double h = 0.06 * world_bounds(s).radius();
  for (const auto& b : s.bones) {
    const Vec3 pivot = rest ? b.pivot0 : b.pivot, axis = rest ? b.axis0 : b.axis;
    const Vec3 pv = P.project(pivot);
    if (axis.norm() > 0) {
      line3(c, P, pivot - h * axis, pivot + h * axis);
      c.stroke(hex(0x333333), 1.0, 1.4 * u, false, 3 * u);
    }
    if (b.joint != "fixed" && b.joint != "free") {
      c.circle(pv.x(), pv.y(), 3.2 * u);
      c.fill(hex(0x333333), 1.0, true);
      c.stroke(hex(0xFFFFFF), 1.0, 1.0 * u);
    }
  }
}

// ---- Swatches ---------------------------------------------------------------------------------

// halo: the light halo of a spline drawn over an opaque body; else the dark casing of one
// inside a see-through body (spline_cased).
Legend::Swatch alpha_line_swatch(double range, double u, bool halo) {
  return [=](Canvas& c, double x, double y) {
    c.move_to(x + 1 * u, y);
    c.line_to(x + 19 * u, y);
    c.stroke(hex(halo ? 0xCCCCCC : 0x3A3A3A), 1.0, (halo ? 5.5 : 5.0) * u);
    c.move_to(x + 1 * u, y);
    c.line_to(x + 10 * u, y);
    c.stroke(alpha_colour(1 - range, range), 1.0, 3.5 * u);
    c.move_to(x + 10 * u, y);
    c.line_to(x + 19 * u, y);
    c.stroke(alpha_colour(1, range), 1.0, 3.5 * u);
  };
}

Legend::Swatch bone_swatch(double u) {
  return [=](Canvas& c, double x, double y) {
    c.rect(x + 1 * u, y - 5 * u, 18 * u, 10 * u);
    c.fill(hex(kBoneColour), 1.0, true);
    c.stroke(hex(0x8A7F62), 1.0, 1.0 * u);
    c.circle(x + 10 * u, y, 3.0 * u);
    c.fill(hex(0x333333), 1.0);
  };
}

// ---- Panels -----------------------------------------------------------------------------------

// What one panel of one stage needs, computed before the canvas exists (layout) and again when
// it is drawn.
struct Plan {
  const Snap3& s;
  Stage stage;
  const FigureOptions& opt;
  Metrics3 m;
  Look look;
  ArrowScale arrows;
  double range, emax;
  bool energy;
  Legend legend;
  Plan(const Snap3& s, Stage st, const FigureOptions& opt, double panel_w)
      : s(s), stage(st), opt(opt), m(metrics3(panel_w)), look(look_of(st, opt)),
        arrows(arrow_scale(s, m.L_max, opt.decades)), range(alpha_range(s)),
        emax(energy_max(s, opt)), energy(has_energy(s, opt)), legend(m.text, m.u) {
    build_legend(panel_w);
  }
  double legend_width(double panel_w) const { return panel_w - 2 * m.pad - 12 * m.u; }
  double legend_height(double panel_w) const {
    return legend.height(legend_width(panel_w)) + 2 * m.pad;
  }

private:
  void build_legend(double panel_w);
};

std::string binding_info(const Snap3& s) {
  std::string info;
  for (const auto& sp : s.splines) info += (info.empty() ? "" : ";  ") + binding_line(sp);
  return info;
}

void Plan::build_legend(double panel_w) {
  const double u = m.u, lw = legend_width(panel_w);
  const double bar_w = std::min(280 * u, lw);
  const std::string body_see = "body surface " + fmt("%.0f", 100 * opt.opacity) +
                               "% opaque (see-through), edges where " + "faces meet at more than " +
                               deg(opt.feature_angle) + " and the outline";
  const std::string body_opaque = "body surface (opaque): marks inside are drawn over it";
  const Rgb body = hex(kBodyColour);
  // Stages a and c draw the surface triangles too (thin grey lines).
  const bool mesh_lines = stage == Stage::Binding || stage == Stage::Transfer;
  auto body_item = [&] {
    legend.item(
        rect_swatch(body, look == Look::SeeThrough ? opt.opacity + 0.2 : 1.0, hex(kBoundary), u),
        (look == Look::SeeThrough ? body_see : body_opaque) +
            (mesh_lines ? "; thin lines: the surface's triangles" : ""));
  };
  // Bones show through a see-through body and where a section cuts them; an opaque surface
  // hides them.
  auto bones_item = [&] {
    if (s.bones.empty() || look == Look::Surface) return;
    if (look == Look::Section)
      legend.item(rect_swatch(hex(kBoneColour), 1.0, hex(kBoundary), u),
                  "bone, where the plane cuts it (rigid: no strain energy)");
    else
      legend.item(bone_swatch(u), "bones (rigid); dot: joint centre, dashed: hinge axis");
  };
  switch (stage) {
  case Stage::Binding: {
    legend.item(
        [u](Canvas& c, double x, double y) {
          c.move_to(x + 1 * u, y);
          c.line_to(x + 19 * u, y);
          c.stroke(hex(kSpline), 1.0, 1.6 * u);
          c.circle(x + 10 * u, y, 2.6 * u);
          c.fill(hex(0xFFFFFF), 1.0, true);
          c.stroke(hex(kSpline), 1.0, 1.0 * u);
        },
        "spline and its points at rest; filled: a point whose neighbourhood is shown");
    bool any_control = false;
    for (const auto& sp : s.splines) any_control = any_control || !sp.control.empty();
    if (any_control) legend.item(control_swatch(u), "control point, - - control polygon");
    legend.item(neighbourhood_swatch(u, true), [&] {
      int total = 0;
      const int n = count_shown(shown_points(s), &total);
      return "neighbourhood vertices of " + std::to_string(n) + " of the " + std::to_string(total) +
             " spline points (taken along the spline so that they do not overlap): one "
             "colour per point, opacity by weight";
    }());
    legend.item(
        [u](Canvas& c, double x, double y) {
          c.move_to(x + 3 * u, y + 5 * u);
          c.line_to(x + 17 * u, y + 5 * u);
          c.line_to(x + 10 * u, y - 6 * u);
          c.close();
          c.move_to(x + 10 * u, y - 6 * u);
          c.line_to(x + 12 * u, y + 1 * u);
          c.stroke(hex(kPointPalette[0]), 1.0, 1.0 * u);
        },
        "containing tetrahedron, in the point's colour");
    body_item();
    bones_item();
    legend.text(binding_info(s));
    break;
  }
  case Stage::Forces:
    legend.widgets({ruler_widget(arrows, u), alpha_widget(range, u, bar_w)});
    legend.text("spline-point force f_i (eq. 6), a 3D arrow seen in projection (foreshortened): "
                "length = L log10(1 + |f|/f0) / log10(1 + f_max/f0), f0 = " +
                num(arrows.f0) + " N; dot: |f| < f0 or f along the line of sight");
    legend.item(point_swatch(0.8 * u), "spline point");
    body_item();
    bones_item();
    break;
  case Stage::Transfer: {
    legend.widgets({ruler_widget(arrows, u)});
    Eigen::Vector3d net = Eigen::Vector3d::Zero();
    if (s.F_act.cols() > 0) net = s.F_act.rowwise().sum();
    legend.text("vertex force F_act = W^T f (eq. 7), same arrow rule as (b), vertices with "
                "|F| < f0 = " +
                num(arrows.f0) + " N left out; sum over all vertices = " + vec3(net) + " N");
    legend.item(neighbourhood_swatch(u, false), "neighbourhood vertices (colours of (a))");
    legend.item(
        [u](Canvas& c, double x, double y) {
          c.move_to(x + 1 * u, y);
          c.line_to(x + 19 * u, y);
          c.stroke(hex(0x777777), 1.0, 1.2 * u);
        },
        "spline");
    body_item();
    bones_item();
    break;
  }
  case Stage::Update:
  case Stage::All: {
    // Two bars side by side where they fit at a readable width.
    const double two = std::max(std::min(bar_w, (lw - 24 * u) / 2), 200 * u);
    std::vector<Legend::Widget> w;
    const bool alpha = !s.splines.empty(); // (a body without splines has no alpha to show)
    if (energy) w.push_back(energy_widget(emax, energy_largest(s), u, alpha ? two : bar_w));
    if (alpha) w.push_back(alpha_widget(range, u, energy ? two : bar_w));
    legend.widgets(w);
    if (energy && energy_largest(s) > emax)
      legend.text("energy colours: the bar ends at " +
                  std::string(opt.energy_max > 0 ? "the animation's" : "this moment's") +
                  " 99th percentile of the elements' densities; those above it, up to " +
                  num(energy_largest(s)) + " J/m^3, take its top colour");
    legend.item(look == Look::SeeThrough ? rect_swatch(hex(0xFFFFFF), 1.0, hex(0x8C8C8C), u, 3)
                                         : rect_swatch(hex(kGhostColour), 1.0, hex(0x8C8C8C), u, 3),
                look == Look::SeeThrough ? "rest shape (ghost): its outline, dashed"
                : look == Look::Section  ? "rest shape (ghost), cut by the same plane"
                                         : "rest shape (ghost)");
    const std::string face = energy ? "coloured by its element's energy density" : "plain";
    if (look == Look::Section) {
      const std::string what = energy ? "filled by strain-energy density (unshaded, the bar's "
                                        "colours)"
                                      : "filled";
      legend.item(rect_swatch(energy ? viridis(0.6) : hex(0x56B4E9), 1.0, hex(kBoundary), u),
                  "cut through the deformed body: each cut tetrahedron " + what +
                      ", thin white lines between them");
      legend.item(
          rect_swatch(energy ? scaled(viridis(0.35), 0.8) : hex(0x56B4E9), 1.0, hex(kBoundary), u),
          "the part behind the plane: boundary faces " + face + ", shaded");
      Clip plane;
      plane.point = opt.cut_point_set ? opt.cut_point : bounds_of(s.x).centre();
      plane.normal = opt.cut_normal.norm() > 0 ? Vec3(opt.cut_normal.normalized()) : Vec3::UnitZ();
      size_t crossing = 0;
      for (const auto& sp : s.splines)
        crossing += crossings(sp, plane, 1e-6 * world_of(s, opt).box.radius()).size();
      if (crossing > 0)
        legend.item(
            [u](Canvas& c, double x, double y) {
              c.circle(x + 10 * u, y, 4.5 * u);
              c.fill(hex(0xFFFFFF), 1.0, true);
              c.stroke(hex(kSpline), 1.0, 1.6 * u);
              c.circle(x + 10 * u, y, 1.4 * u);
              c.fill(hex(kSpline), 1.0);
            },
            "where a spline crosses the cut plane");
      if (alpha)
        legend.item(alpha_line_swatch(range, u, true),
                    "spline (p = B x) on and in front of the plane, coloured by alpha");
      legend.text("cut plane through " +
                  vec3(opt.cut_point_set ? opt.cut_point : bounds_of(s.x).centre()) +
                  " m with normal " + vec3(opt.cut_normal.normalized()) +
                  "; the half nearer the camera is removed");
    } else {
      legend.item(rect_swatch(energy ? viridis(0.5) : hex(0x56B4E9),
                              look == Look::SeeThrough ? opt.opacity + 0.2 : 1.0, hex(kBoundary),
                              u),
                  "deformed body: each boundary face " + face + ", shaded" +
                      (look == Look::SeeThrough ? ", see-through"
                                                : "; thin white lines: the surface's triangles"));
      if (alpha)
        legend.item(alpha_line_swatch(range, u, look != Look::SeeThrough),
                    look == Look::SeeThrough
                        ? "spline (p = B x), moves with the mesh, coloured by alpha"
                        : "spline (p = B x), drawn through the body, coloured by alpha");
    }
    bones_item();
    break;
  }
  }
}

void title(Canvas& c, const Plan& P, const Rect& r) {
  const double u = P.m.u;
  const std::string t = std::string("(") + stage_letter(P.stage) + ") " + stage_title(P.stage);
  c.text(r.x + P.m.pad, r.y + 21 * u, t, 15 * u, 0.0, true);
  const std::string when =
      P.stage == Stage::Binding ? "at rest, once before the run" : "t = " + fmt("%.3f s", P.s.time);
  c.text(r.x + r.w - P.m.pad, r.y + 21 * u, when, 12 * u, 1.0);
}

Rect plot_rect(const Rect& panel, const Plan& P) {
  return {panel.x + P.m.pad, panel.y + P.m.title, panel.w - 2 * P.m.pad,
          std::max(panel.h - P.m.title - P.legend_height(panel.w), 20.0)};
}

double plot_height(const Snap3& s, const FigureOptions& opt, double panel_w, const Metrics3& m) {
  const double aspect = projected_aspect(opt.camera, world_of(s, opt));
  const double plot_w = panel_w - 2 * m.pad - 2 * m.margin;
  return std::clamp(plot_w / aspect, 80 * m.u, 1.2 * panel_w) + 2 * m.margin;
}

// Neighbourhood vertices of the spline points (`only`: those chosen; else all) as dots, one
// colour per point, opacity by weight or fixed, drawn far to near.
void neighbourhood_dots(Canvas& c, const Projector& P, const Snap3& s, const Points3& X, double u,
                        double fixed_alpha, const std::vector<std::vector<char>>* only = nullptr) {
  struct Dot {
    Vec3 p;
    Rgb colour;
    double alpha;
  };
  std::vector<Dot> dots;
  int colour_index = 0;
  for (size_t k = 0; k < s.splines.size(); ++k)
    for (int i = 0; i < s.splines[k].W.rows(); ++i) {
      const auto& sp = s.splines[k];
      if (only && !(*only)[k][i]) continue;
      ++colour_index;
      double wmax = 0;
      for (int q = sp.W.offset[i]; q < sp.W.offset[i + 1]; ++q)
        wmax = std::max(wmax, std::abs(sp.W.weight[q]));
      for (int q = sp.W.offset[i]; q < sp.W.offset[i + 1]; ++q) {
        const double a = fixed_alpha > 0 ? fixed_alpha
                         : wmax > 0      ? 0.15 + 0.75 * std::abs(sp.W.weight[q]) / wmax
                                         : 0.5;
        dots.push_back({P.project(X.col(sp.W.vertex[q])),
                        hex(kPointPalette[(colour_index - 1) % kPalette]), a});
      }
    }
  std::vector<double> depth(dots.size());
  for (size_t i = 0; i < dots.size(); ++i) depth[i] = dots[i].p.z();
  for (int i : back_to_front(depth)) {
    c.circle(dots[i].p.x(), dots[i].p.y(), 3.4 * u);
    c.fill(dots[i].colour, dots[i].alpha);
  }
}

// The see-through body at positions X with the interior drawn between its back and front faces.
void see_through(Canvas& c, const Projector& Pj, const Surface& S, const Points3& X, const Plan& P,
                 bool mesh_lines, const std::function<void()>& interior) {
  BodyPainter bp(c, Pj, S, X, P.m.u, P.opt.feature_angle);
  BodyStyle st;
  st.colour = [](int) { return hex(kBodyColour); };
  st.shade = 0.6;
  st.back = true;
  st.alpha = st.back_alpha = std::clamp(P.opt.opacity, 0.05, 1.0);
  st.mesh_lines = mesh_lines;
  st.mesh_alpha = 0.45;
  bp.draw(st, interior);
}

void opaque(Canvas& c, const Projector& Pj, const Surface& S, const Points3& X, const Plan& P,
            bool mesh_lines) {
  BodyPainter bp(c, Pj, S, X, P.m.u, P.opt.feature_angle);
  BodyStyle st;
  st.colour = [](int) { return hex(kBodyColour); };
  st.shade = 0.8;
  st.mesh_lines = mesh_lines;
  bp.draw(st);
}

void body_with(Canvas& c, const Projector& Pj, const Surface& S, const Points3& X, const Plan& P,
               bool mesh_lines, const std::function<void()>& interior) {
  if (P.look == Look::SeeThrough) {
    see_through(c, Pj, S, X, P, mesh_lines, interior);
  } else {
    opaque(c, Pj, S, X, P, mesh_lines);
    interior();
  }
}

void stage_binding(Canvas& c, const Projector& Pj, const Surface& S, const Plan& P) {
  const Snap3& s = P.s;
  const double u = P.m.u;
  body_with(c, Pj, S, s.X0, P, true, [&] {
    draw_bones(c, Pj, s, s.X0, u, P.opt.feature_angle);
    for (const auto& sp : s.splines) {
      polyline3(c, Pj, sp.p0);
      c.stroke(hex(kSpline), 1.0, 1.6 * u);
    }
  });
  // Containing tetrahedra, then the neighbourhoods (of the points shown_points() takes), the
  // control polygon and the points on top.
  const auto chosen = shown_points(s);
  int colour_index = 0;
  for (size_t k = 0; k < s.splines.size(); ++k)
    for (int i = 0; i < int(s.splines[k].element.size()); ++i) {
      if (i >= int(chosen[k].size()) || !chosen[k][i]) continue;
      ++colour_index;
      const int e = s.splines[k].element[i];
      if (e < 0 || e >= s.T.cols()) continue;
      for (int a = 0; a < 4; ++a)
        for (int b = a + 1; b < 4; ++b) line3(c, Pj, s.X0.col(s.T(a, e)), s.X0.col(s.T(b, e)));
      c.stroke(hex(kPointPalette[(colour_index - 1) % kPalette]), 0.9, 1.2 * u);
    }
  neighbourhood_dots(c, Pj, s, s.X0, u, 0, &chosen);
  for (const auto& sp : s.splines) {
    if (sp.control.empty()) continue;
    for (size_t k = 0; k < sp.control.size(); ++k) {
      const Vec3 p = Pj.project(sp.control[k]);
      k == 0 ? c.move_to(p.x(), p.y()) : c.line_to(p.x(), p.y());
    }
    c.stroke(hex(0x555555), 1.0, 1.0 * u, false, 5 * u);
    for (const auto& g : sp.control) {
      const Vec3 p = Pj.project(g);
      c.rect(p.x() - 3.5 * u, p.y() - 3.5 * u, 7 * u, 7 * u);
      c.fill(hex(0x555555), 1.0);
    }
  }
  for (const auto& sp : s.splines) spline_points(c, Pj, sp.p0, u);
  // The points whose neighbourhoods are shown, filled in their colour.
  colour_index = 0;
  for (size_t k = 0; k < s.splines.size(); ++k)
    for (int i = 0; i < int(chosen[k].size()); ++i) {
      if (!chosen[k][i]) continue;
      const Vec3 p = Pj.project(s.splines[k].p0.col(i));
      c.circle(p.x(), p.y(), 3.4 * u);
      c.fill(hex(kPointPalette[colour_index++ % kPalette]), 1.0, true);
      c.stroke(hex(kSpline), 1.0, 1.0 * u);
    }
  joint_marks(c, Pj, s, u, true);
}

void stage_forces(Canvas& c, const Projector& Pj, const Surface& S, const Plan& P) {
  const Snap3& s = P.s;
  const double u = P.m.u;
  body_with(c, Pj, S, s.x, P, false, [&] {
    draw_bones(c, Pj, s, s.x, u, P.opt.feature_angle);
    for (const auto& sp : s.splines) spline_cased(c, Pj, sp, P.range, u);
  });
  for (const auto& sp : s.splines) spline_points(c, Pj, sp.p, 0.8 * u);
  for (const auto& sp : s.splines) force_arrows(c, Pj, sp.p, sp.f, P.arrows, u, hex(kArrowColour));
  joint_marks(c, Pj, s, u);
}

void stage_transfer(Canvas& c, const Projector& Pj, const Surface& S, const Plan& P) {
  const Snap3& s = P.s;
  const double u = P.m.u;
  body_with(c, Pj, S, s.x, P, true, [&] {
    draw_bones(c, Pj, s, s.x, u, P.opt.feature_angle);
    for (const auto& sp : s.splines) {
      polyline3(c, Pj, sp.p);
      c.stroke(hex(0x777777), 1.0, 1.2 * u);
    }
  });
  neighbourhood_dots(c, Pj, s, s.x, u, 0.15);
  std::vector<char> in(s.x.cols(), 0);
  for (const auto& sp : s.splines)
    for (int j : sp.W.vertex) in[j] = 1;
  // Vertices whose force is below the rule's f0 would all be dots (a cloud along the spline,
  // where the neighbours' pulls cancel): they are left out, and the legend says so.
  for (Eigen::Index j = 0; j < s.x.cols(); ++j)
    if (in[j] && !(s.F_act.col(j).norm() >= P.arrows.f0)) in[j] = 0;
  int n = 0;
  for (char k : in) n += k;
  Points3 at(3, n), F(3, n);
  for (Eigen::Index j = 0, k = 0; j < s.x.cols(); ++j)
    if (in[j]) at.col(k) = s.x.col(j), F.col(k) = s.F_act.col(j), ++k;
  force_arrows(c, Pj, at, F, P.arrows, u, hex(kArrowColour));
  joint_marks(c, Pj, s, u);
}

// The cut plane of a section view, oriented so that its normal points at the camera (that half
// is removed).
Clip section_clip(const Snap3& s, const FigureOptions& opt, const Projector& Pj) {
  Clip k;
  k.on = true;
  k.point = opt.cut_point_set ? opt.cut_point : bounds_of(s.x).centre();
  k.normal = opt.cut_normal.norm() > 0 ? Vec3(opt.cut_normal.normalized()) : Vec3::UnitZ();
  if (k.normal.dot(Pj.to_eye(k.point)) < 0) k.normal = -k.normal;
  return k;
}

void stage_update(Canvas& c, const Projector& Pj, const Surface& S, const Plan& P) {
  const Snap3& s = P.s;
  const double u = P.m.u;
  const Clip clip = P.look == Look::Section ? section_clip(s, P.opt, Pj) : Clip{};
  std::vector<char> bone(s.T.cols(), 0);
  for (const auto& b : s.bones)
    for (int e : b.elements)
      if (e >= 0 && e < int(bone.size())) bone[e] = 1;
  auto element_colour = [&](int e) {
    if (e >= 0 && bone[e]) return hex(kBoneColour);
    return P.energy && e >= 0 ? energy_colour(s.energy_density[e], P.emax) : hex(0x56B4E9);
  };
  auto face_colour = [&](int f) { return element_colour(S.element[f]); };
  // The ghost of the rest shape.
  {
    BodyPainter ghost(c, Pj, S, s.X0, u, P.opt.feature_angle, clip);
    if (P.look == Look::SeeThrough) {
      ghost.silhouette(hex(0x8C8C8C), 1.0, 1.0, 4);
    } else {
      BodyStyle st;
      st.colour = [](int) { return hex(kGhostColour); };
      st.shade = 0;
      st.features = false;
      st.edge = hex(0x8C8C8C);
      st.silhouette_w = 1.0;
      st.dash = 4;
      ghost.draw(st);
    }
    if (clip.on) { // the ghost's own cut, flat, so that it reads as a solid cut in half
      std::vector<Face> faces;
      for (const auto& cp : section(s.X0, s.T, clip.point, clip.normal)) {
        Face f;
        f.n = cp.n;
        for (int k = 0; k < cp.n; ++k) {
          const Vec3 d = Pj.project(cp.p[k]);
          f.xy[2 * k] = d.x(), f.xy[2 * k + 1] = d.y();
        }
        f.colour = hex(kGhostColour);
        faces.push_back(f);
      }
      const bool png = c.format() == Format::Png;
      if (png) c.set_antialias(false);
      paint_faces(c, faces, !png, u);
      if (png) c.set_antialias(true);
    }
  }
  BodyPainter body(c, Pj, S, s.x, u, P.opt.feature_angle, clip);
  BodyStyle st;
  st.colour = face_colour;
  st.shade = 0.55;
  st.mesh_lines = true;
  st.mesh_colour = hex(0xFFFFFF);
  st.mesh_alpha = 0.35;
  if (P.look == Look::SeeThrough) {
    st.back = true;
    st.alpha = st.back_alpha = std::clamp(P.opt.opacity, 0.05, 1.0);
    st.mesh_lines = false;
  }
  body.draw(st, [&] {
    if (P.look != Look::SeeThrough) return;
    draw_bones(c, Pj, s, s.x, u, P.opt.feature_angle);
    for (const auto& sp : s.splines) spline_cased(c, Pj, sp, P.range, u);
  });
  if (P.look == Look::Section) {
    // The cut: each cut tetrahedron's cross-section filled by its energy density (unshaded, so
    // that the colours read on the bar), thin white mesh lines, and the outline of the cut.
    const auto cuts = section(s.x, s.T, clip.point, clip.normal);
    std::vector<Face> faces;
    for (const auto& cp : cuts) {
      Face f;
      f.n = cp.n;
      for (int k = 0; k < cp.n; ++k) {
        const Vec3 d = Pj.project(cp.p[k]);
        f.xy[2 * k] = d.x(), f.xy[2 * k + 1] = d.y();
      }
      f.colour = element_colour(cp.element);
      faces.push_back(f);
    }
    const bool png = c.format() == Format::Png;
    if (png) c.set_antialias(false);
    paint_faces(c, faces, !png, u);
    if (png) c.set_antialias(true);
    for (const auto& f : faces) {
      c.move_to(f.xy[0], f.xy[1]);
      for (int k = 1; k < f.n; ++k) c.line_to(f.xy[2 * k], f.xy[2 * k + 1]);
      c.close();
    }
    c.stroke(hex(0xFFFFFF), 0.35, 0.5 * u);
    for (const auto& t : S.tri) {
      std::array<Vec3, 4> q;
      const Vec3 a = s.x.col(t[0]), b = s.x.col(t[1]), cc = s.x.col(t[2]);
      const Vec3 P3[3] = {a, b, cc};
      Vec3 hit[2];
      int nh = 0;
      for (int k = 0; k < 3 && nh < 2; ++k) {
        const double sa = clip.s(P3[k]), sb = clip.s(P3[(k + 1) % 3]);
        if ((sa > 0) != (sb > 0)) hit[nh++] = P3[k] + (sa / (sa - sb)) * (P3[(k + 1) % 3] - P3[k]);
      }
      (void)q;
      if (nh == 2) line3(c, Pj, hit[0], hit[1]);
    }
    c.stroke(hex(kBoundary), 1.0, 1.3 * u);
    // Splines: what lies on the plane or in the removed half (in front of the cut) is drawn; a
    // crossing of the plane is ringed.
    const double eps = 1e-6 * world_of(s, P.opt).box.radius();
    for (const auto& sp : s.splines) {
      // The visible part of segment i (false: none of it).
      auto visible = [&](Eigen::Index i, Vec3& a, Vec3& b) {
        a = sp.p.col(i), b = sp.p.col(i + 1);
        const double sa = clip.s(a), sb = clip.s(b);
        if (sa < -eps && sb < -eps) return false;
        if (sa < -eps) a = a + ((sa + eps) / (sa - sb)) * (b - a);
        if (sb < -eps) b = b + ((sb + eps) / (sb - sa)) * (a - b);
        return true;
      };
      Vec3 a, b;
      for (Eigen::Index i = 0; i + 1 < sp.p.cols(); ++i) // the halo first, all of it
        if (visible(i, a, b)) line3(c, Pj, a, b);
      c.stroke(hex(0xFFFFFF), 1.0, 5.5 * u);
      for (Eigen::Index i = 0; i + 1 < sp.p.cols(); ++i) {
        if (!visible(i, a, b)) continue;
        line3(c, Pj, a, b);
        const double al = i < sp.alpha.size() ? sp.alpha[i] : 1.0;
        c.stroke(alpha_colour(al, P.range), 1.0, 3.5 * u);
      }
      for (const Vec3& x : crossings(sp, clip, eps)) {
        const Vec3 d = Pj.project(x);
        c.circle(d.x(), d.y(), 4.5 * u);
        c.fill(hex(0xFFFFFF), 1.0, true);
        c.stroke(hex(kSpline), 1.0, 1.6 * u);
        c.circle(d.x(), d.y(), 1.4 * u);
        c.fill(hex(kSpline), 1.0);
      }
    }
  } else if (P.look == Look::Surface) {
    for (const auto& sp : s.splines) spline_on_top(c, Pj, sp, P.range, u);
  }
  if (P.look == Look::SeeThrough) joint_marks(c, Pj, s, u);
}

void draw_panel(Canvas& c, const Snap3& s, const Surface& S, Stage st, const Rect& rect,
                const Fit& world, const FigureOptions& opt) {
  const Plan P(s, st, opt, rect.w);
  title(c, P, rect);
  const Rect pr = plot_rect(rect, P);
  const Projector Pj = fit_camera(opt.camera, world, pr.x, pr.y, pr.w, pr.h, P.m.margin);
  c.save_clip(rect.x, rect.y + P.m.title, rect.w, pr.h);
  switch (st) {
  case Stage::Binding:
    stage_binding(c, Pj, S, P);
    break;
  case Stage::Forces:
    stage_forces(c, Pj, S, P);
    break;
  case Stage::Transfer:
    stage_transfer(c, Pj, S, P);
    break;
  case Stage::Update:
  case Stage::All:
    stage_update(c, Pj, S, P);
    break;
  }
  c.restore();
  const double lh = P.legend_height(rect.w);
  P.legend.draw(c, rect.x + P.m.pad + 6 * P.m.u, rect.y + rect.h - lh + P.m.pad,
                P.legend_width(rect.w));
}

bool stacked(const Snap3& s, const FigureOptions& opt) {
  return projected_aspect(opt.camera, world_of(s, opt)) > 2.0;
}

constexpr Stage kOrder[] = {Stage::Binding, Stage::Forces, Stage::Transfer, Stage::Update};

double panel_height(const Snap3& s, Stage st, const FigureOptions& opt, double pw) {
  const Metrics3 m = metrics3(pw);
  double legend = 0;
  if (st == Stage::All)
    for (Stage k : kOrder) legend = std::max(legend, Plan(s, k, opt, pw).legend_height(pw));
  else
    legend = Plan(s, st, opt, pw).legend_height(pw);
  return m.title + plot_height(s, opt, pw, m) + legend;
}

} // namespace

Fit world_fit(const Snapshot<3>& s, const std::vector<std::array<int, 3>>& boundary) {
  Fit f;
  f.box = world_bounds(s);
  std::vector<char> on(std::max(s.x.cols(), s.X0.cols()), 0);
  for (const auto& t : boundary)
    for (int v : t)
      if (v >= 0 && v < int(on.size())) on[v] = 1;
  for (size_t v = 0; v < on.size(); ++v) {
    if (!on[v]) continue;
    if (Eigen::Index(v) < s.x.cols()) f.points.push_back(s.x.col(v));
    if (Eigen::Index(v) < s.X0.cols()) f.points.push_back(s.X0.col(v));
  }
  for (const auto& sp : s.splines) {
    for (Eigen::Index i = 0; i < sp.p.cols(); ++i) f.points.push_back(sp.p.col(i));
    for (const auto& g : sp.control) f.points.push_back(g);
  }
  return f;
}

Bounds3 world_bounds(const Snapshot<3>& s) {
  Bounds3 b = bounds_of(s.X0);
  b.add(bounds_of(s.x));
  for (const auto& sp : s.splines) {
    b.add(bounds_of(sp.p));
    for (const auto& g : sp.control) b.add(Vec3(g));
  }
  return b;
}

std::pair<int, int> figure_size(const Snapshot<3>& s, Stage stage, const FigureOptions& opt) {
  const int W = std::max(opt.width, 64);
  if (opt.height > 0) return {W, std::max(opt.height, 64)};
  if (stage != Stage::All) return {W, int(std::lround(panel_height(s, stage, opt, W)))};
  const bool col = stacked(s, opt);
  const double pw = col ? W : W / 2.0;
  const double u = metrics3(W).u;
  return {W, int(std::lround(kHeader * u + (col ? 4 : 2) * panel_height(s, Stage::All, opt, pw)))};
}

Projector stage_projector(const Snapshot<3>& s, Stage stage, const FigureOptions& opt) {
  const auto [W, H] = figure_size(s, stage, opt);
  const Plan P(s, stage, opt, W);
  const Rect pr = plot_rect({0, 0, double(W), double(H)}, P);
  return fit_camera(opt.camera, world_of(s, opt), pr.x, pr.y, pr.w, pr.h, P.m.margin);
}

void render_figure(const Snapshot<3>& s, Stage stage, const FigureOptions& opt,
                   const std::string& path) {
  const auto [W, H] = figure_size(s, stage, opt);
  const Surface S = make_surface(s.boundary, s.T);
  const Fit world = world_of(s, opt);
  Canvas c(opt.format, W, H, path);
  c.rect(0, 0, W, H);
  c.fill(hex(0xFFFFFF), 1.0);
  if (stage != Stage::All) {
    draw_panel(c, s, S, stage, {0, 0, double(W), double(H)}, world, opt);
  } else {
    const double u = metrics3(W).u;
    const bool col = stacked(s, opt);
    const int cols = col ? 1 : 2, rows = col ? 4 : 2;
    const double top = kHeader * u, pw = double(W) / cols, ph = (H - top) / rows;
    const std::string t = "Figure 2: " + (s.scene.empty() ? std::string("scene") : s.scene) +
                          " at t = " + fmt("%.3f s", s.time) + " (step " + std::to_string(s.steps) +
                          ")";
    c.text(12 * u, 27 * u, t, 19 * u, 0.0, true);
    c.text(12 * u, 47 * u, camera_text(opt.camera), 12 * u, 0.0);
    for (int k = 0; k < 4; ++k) {
      const Rect r{(k % cols) * pw, top + (k / cols) * ph, pw, ph};
      draw_panel(c, s, S, kOrder[k], r, world, opt);
      panel_rules(c, r, k, cols, u);
    }
  }
  c.finish();
}

// ---- Time-lapse -------------------------------------------------------------------------------

void render_timelapse(const std::vector<Snapshot<3>>& moments, Stage stage,
                      const FigureOptions& opt, const std::string& path) {
  if (moments.empty()) throw std::runtime_error(path + ": a time-lapse needs at least one moment");
  const Snap3& first = moments.front();
  const int n = int(moments.size());
  FigureOptions o = opt;
  if (!o.world3.valid())
    for (const auto& m : moments)
      o.world3.add(world_fit(m, m.boundary.empty() ? first.boundary : m.boundary));
  const Surface S = make_surface(first.boundary, first.T);
  const int W = std::max(o.width, 64);
  const Metrics3 m = metrics3(W);
  const double u = m.u;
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
  auto fill_of = [&](double w) { return mix(white, dark, 0.12 + 0.55 * w); };
  auto line_of = [&](double w) { return mix(hex(0xC8C8C8), hex(0x1A1A1A), w); };

  Legend legend(m.text, u);
  const int label_every = std::max(1, (n + 11) / 12);
  for (int k = 0; k < n; ++k) {
    if (k % label_every != 0 && k != n - 1) continue;
    const double w = n > 1 ? double(k) / (n - 1) : 1.0;
    legend.item(
        rect_swatch(fill_of(w), stage == Stage::Forces ? 0.0 : 0.45 + 0.55 * w, line_of(w), u),
        fmt("%.2f s", moments[k].time));
  }
  legend.text("older moments fainter (outline and fill), the newest shaded; dashed: rest "
              "shape; newest spline coloured by alpha, older ones faded");
  if (stage == Stage::Forces)
    legend.widgets({ruler_widget(arrows, u), alpha_widget(range, u, std::min(280 * u, W - 40.0))});
  else
    legend.widgets({alpha_widget(range, u, std::min(280 * u, W - 40.0))});
  const double lw = W - 2 * m.pad - 12 * u;
  const double lh = legend.height(lw) + 2 * m.pad;
  const int H = o.height > 0 ? std::max(o.height, 64)
                             : int(std::lround(m.title + plot_height(first, o, W, m) + lh));
  Canvas c(o.format, W, H, path);
  c.rect(0, 0, W, H);
  c.fill(white, 1.0);
  const std::string t =
      "time-lapse: " + (first.scene.empty() ? std::string("scene") : first.scene) + ", " +
      std::to_string(n) + " moments from t = " + fmt("%.3f", first.time) + " to " +
      fmt("%.3f s", moments.back().time);
  c.text(m.pad, 21 * u, t, 15 * u, 0.0, true);
  c.text(W - m.pad, 21 * u, stage == Stage::Forces ? "outlines and spline forces" : "bodies",
         12 * u, 1.0);
  const Rect pr{m.pad, m.title, W - 2 * m.pad, std::max(H - m.title - lh, 20.0)};
  const Projector Pj = fit_camera(o.camera, o.world3, pr.x, pr.y, pr.w, pr.h, m.margin);
  c.save_clip(0, m.title, W, pr.h);
  {
    BodyPainter rest(c, Pj, S, first.X0, u, o.feature_angle);
    rest.silhouette(hex(0x8C8C8C), 1.0, 1.0, 4);
  }
  for (int k = 0; k < n; ++k) {
    const Snap3& s = moments[k];
    const double w = n > 1 ? double(k) / (n - 1) : 1.0;
    BodyPainter bp(c, Pj, S, s.x, u, o.feature_angle);
    const bool newest = k == n - 1;
    if (stage == Stage::Forces) {
      bp.silhouette(line_of(w), 1.0, 0.8 + 0.7 * w, 0);
    } else {
      BodyStyle st;
      const Rgb f = fill_of(w);
      st.colour = [f](int) { return f; };
      st.alpha = newest ? 1.0 : 0.45 + 0.55 * w;
      st.shade = newest ? 0.7 : 0.25;
      st.edge = line_of(w);
      st.features = newest;
      st.silhouette_w = 0.8 + 0.7 * w;
      bp.draw(st);
    }
    for (const auto& sp : s.splines) {
      if (newest)
        spline_on_top(c, Pj, sp, range, u);
      else
        spline_by_alpha(c, Pj, sp, range, 2.2 * u, 0.3 + 0.6 * w);
    }
    if (stage == Stage::Forces)
      for (const auto& sp : s.splines)
        force_arrows(c, Pj, sp.p, sp.f, arrows, u, mix(white, hex(kArrowColour), 0.25 + 0.75 * w));
  }
  c.restore();
  legend.draw(c, m.pad + 6 * u, H - lh + m.pad, lw);
  c.finish();
}

// ---- Figure 1 ---------------------------------------------------------------------------------

void render_moments(const std::vector<Snapshot<3>>& moments, const FigureOptions& opt,
                    const std::string& path, const SheetText& text) {
  if (moments.empty()) throw std::runtime_error(path + ": Figure 1 needs at least one moment");
  const Snap3& first = moments.front();
  const int n = int(moments.size());
  FigureOptions o = opt;
  if (!o.world3.valid())
    for (const auto& m : moments)
      o.world3.add(world_fit(m, m.boundary.empty() ? first.boundary : m.boundary));
  const Look look = o.look == Look::Auto ? Look::SeeThrough : o.look;
  const Surface S = make_surface(first.boundary, first.T);
  const int W = std::max(o.width, 64);
  const int cols = std::min(n, 4), rows = (n + cols - 1) / cols;
  const double pw = double(W) / cols;
  const Metrics3 m = metrics3(W);
  const Metrics3 pm = metrics3(std::max(pw, 400.0)); // panel sizes: never below the 11 px text
  const double u = m.u;
  double range = 0.05, emax = o.energy_max;
  for (const auto& s : moments) {
    range = std::max(range, alpha_range(s));
    if (s.energy_density.size() > 0) emax = std::max(emax, s.energy_density.maxCoeff());
  }
  bool bones = false;
  for (const auto& s : moments) bones = bones || !s.bones.empty();

  Legend legend(m.text, u);
  legend.item(rect_swatch(hex(kSkinColour), look == Look::SeeThrough ? o.opacity + 0.2 : 1.0,
                          hex(kBoundary), u),
              look == Look::SeeThrough
                  ? "body, see-through (" + fmt("%.0f", 100 * o.opacity) + "% opaque), shaded"
                  : "body, shaded");
  legend.item(alpha_line_swatch(range, u, look != Look::SeeThrough),
              look == Look::SeeThrough ? "activation splines, coloured by alpha"
                                       : "activation splines, drawn through the body, coloured "
                                         "by alpha");
  if (bones) legend.item(bone_swatch(u), "bones; dot: joint centre, dashed: hinge axis");
  legend.widgets({alpha_widget(range, u, std::min(280 * u, W - 40.0))});
  legend.text("every panel: the same camera (" + camera_text(o.camera) + ") and the same box");
  const double lw = W - 2 * m.pad - 12 * u;
  const double lh = legend.height(lw) + 2 * m.pad;
  const double header = kHeader * u;
  const double caption = 24 * pm.u;
  double ph = 0;
  for (const auto& s : moments) ph = std::max(ph, plot_height(s, o, pw, pm) + caption);
  const int H = o.height > 0 ? std::max(o.height, 64) : int(std::lround(header + rows * ph + lh));
  ph = (H - header - lh) / rows;

  Canvas c(o.format, W, H, path);
  c.rect(0, 0, W, H);
  c.fill(hex(0xFFFFFF), 1.0);
  c.text(12 * u, 27 * u,
         !text.title.empty()
             ? text.title
             : "Figure 1: " + (first.scene.empty() ? std::string("scene") : first.scene) + ", " +
                   std::to_string(n) + " moments of one run",
         19 * u, 0.0, true);
  for (int k = 0; k < n; ++k) {
    const Snap3& s = moments[k];
    const Rect r{(k % cols) * pw, header + (k / cols) * ph, pw, ph};
    const std::string when = "t = " + fmt("%.3f s", s.time);
    c.text(r.x + r.w / 2, r.y + 18 * pm.u,
           size_t(k) < text.captions.size() ? text.captions[size_t(k)] : when, 14 * pm.u, 0.5,
           true);
    const Rect pr{r.x + pm.pad, r.y + caption, r.w - 2 * pm.pad, r.h - caption};
    const Projector Pj = fit_camera(o.camera, o.world3, pr.x, pr.y, pr.w, pr.h, pm.margin);
    c.save_clip(r.x, r.y + caption, r.w, r.h - caption);
    // Moments of one run share the first's topology (later snapshots may carry none); runs of
    // a sweep may differ in their mesh: each then brings its own.
    const bool own = s.T.cols() > 0 && s.T.cols() != first.T.cols();
    const Surface own_surface = own ? make_surface(s.boundary, s.T) : Surface{};
    Snap3 view = s; // bones and splines of this moment over its topology
    if (!own) view.T = first.T, view.boundary = first.boundary;
    BodyPainter bp(c, Pj, own ? own_surface : S, s.x, pm.u, o.feature_angle);
    BodyStyle st;
    st.colour = [](int) { return hex(kSkinColour); };
    st.shade = 0.85;
    auto interior = [&] {
      draw_bones(c, Pj, view, s.x, pm.u, o.feature_angle);
      for (const auto& sp : s.splines) spline_cased(c, Pj, sp, range, pm.u);
    };
    if (look == Look::SeeThrough) {
      st.back = true;
      st.alpha = st.back_alpha = std::clamp(o.opacity, 0.05, 1.0);
      bp.draw(st, interior);
      joint_marks(c, Pj, view, pm.u);
    } else {
      bp.draw(st);
      for (const auto& sp : s.splines) spline_on_top(c, Pj, sp, range, pm.u);
    }
    c.restore();
    if (k % cols > 0) {
      c.move_to(r.x, r.y + 6 * u);
      c.line_to(r.x, r.y + r.h - 6 * u);
      c.stroke(hex(0xCCCCCC), 1.0, 1.0 * u);
    }
  }
  (void)emax;
  legend.draw(c, m.pad + 6 * u, H - lh + m.pad, lw);
  c.finish();
}

} // namespace actspline::render
