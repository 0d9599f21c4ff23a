// Stage figures of Figure 2 (a binding, b spline forces, c transfer, d update), drawn with Cairo
// from a Snapshot. PNG, SVG or PDF; the same snapshot and options give the same file.
#pragma once

#include "render/camera.hpp"
#include "render/snapshot.hpp"

#include <array>
#include <string>
#include <vector>

namespace actspline::render {

enum class Stage { Binding, Forces, Transfer, Update, All };
enum class Format { Png, Svg, Pdf };
/// How a 3D body is drawn. Auto: see-through in stages a-c (the splines are inside), the opaque
/// surface in stage d. Section: stage d (and Figure 1, the time-lapse) cut by a plane, the cut
/// filled by strain-energy density; stages a-c stay see-through.
enum class Look { Auto, Surface, SeeThrough, Section };

/// Parses "a".."d" / "binding", "forces", "transfer", "update" / "all"; throws
/// std::invalid_argument.
Stage parse_stage(const std::string& s);
/// Parses "png", "svg", "pdf"; throws std::invalid_argument.
Format parse_format(const std::string& s);
/// Parses "auto", "surface", "see-through", "section"; throws std::invalid_argument.
Look parse_look(const std::string& s);
const char* stage_letter(Stage s); ///< "a".."d", "all"
const char* stage_title(Stage s);  ///< "binding", "spline forces", ...
const char* extension(Format f);   ///< ".png", ".svg", ".pdf"

struct FigureOptions {
  int width = 1200; ///< pixels (PNG) or points (SVG, PDF)
  int height = 0;   ///< 0: chosen from the body's aspect ratio
  Format format = Format::Png;
  /// Arrow lengths are log-scaled over this many decades below the largest force (see legend).
  double decades = 3;
  bool energy = true; ///< stage d: colour elements by strain-energy density
  /// Top of the energy colour bar [J/m^3]; 0: the snapshot's own maximum. Frames of one
  /// animation share one value, so colours mean the same in every frame.
  double energy_max = 0;
  /// World box [x0, y0, x1, y1] the panels fit; empty (x1 <= x0): the snapshot's own (rest and
  /// current shape). Frames of one animation share one box, so the camera stays still.
  std::array<double, 4> world{0, 0, 0, 0};
  /// 2D: the legend band at the foot of each panel is at least this tall [px]. Frames of one
  /// animation share the tallest (legend_band), so that their plot areas, and views, agree.
  double min_band = 0;

  // ---- 3D figures (ignored in 2D) ----
  Camera camera; ///< one camera for every panel (and every frame of an animation)
  Look look = Look::Auto;
  double opacity = 0.3;      ///< see-through: opacity of the body's surface, 0.05 .. 1
  double feature_angle = 40; ///< [deg] edges whose faces meet at a larger angle are drawn
  /// Section plane: through cut_point (unless cut_point_set is false: the centre of the body's
  /// current box) with normal cut_normal; the half in front of the plane (seen from the camera)
  /// is removed.
  Vec3 cut_point = Vec3::Zero();
  bool cut_point_set = false;
  Vec3 cut_normal = Vec3::UnitZ();
  /// What the camera fits; invalid (the default): the snapshot's own (world_fit: rest and
  /// current surface, splines, control points). Frames of one animation share one.
  Fit world3;
};

/// The box [x0, y0, x1, y1] a figure of `s` fits by default: rest and current mesh, splines and
/// control points.
std::array<double, 4> world_bounds(const Snapshot2& s);

/// A top for the 3D energy colour bar of densities `e` that a few extreme elements (at a pin's
/// edge, next to a joint) do not set: their 99th percentile, or the largest where that is zero.
double energy_top(const Eigen::VectorXd& e);

/// How arrow lengths follow forces: L(f) = L_max log10(1 + |f|/f0) / log10(1 + f_max/f0) pixels,
/// with f0 = f_max 10^-decades. A force 10^k times smaller than the largest is still drawn with
/// (decades - k)/decades of the largest length, roughly, so forces over `decades` orders of
/// magnitude stay visible; forces below f0 are drawn as dots.
struct ArrowScale {
  double f_max = 0, f0 = 0, L_max = 0;
  double length(double f) const;
};

/// World-to-device transform of a panel: device = (ox + scale x, oy - scale y).
struct View {
  double scale = 1, ox = 0, oy = 0;
  double px(double x) const { return ox + scale * x; }
  double py(double y) const { return oy - scale * y; }
};

/// The size a figure of `stage` gets with `opt` (resolves height = 0).
std::pair<int, int> figure_size(const Snapshot2& s, Stage stage, const FigureOptions& opt);

/// The view of the plot area of a single-stage figure (not All): what test and callers use to
/// find a world point in the image.
View stage_view(const Snapshot2& s, Stage stage, const FigureOptions& opt);

/// Renders one stage (or All: the four-panel Figure 2) to `path`. Throws std::runtime_error when
/// Cairo cannot write the file.
void render_figure(const Snapshot2& s, Stage stage, const FigureOptions& opt,
                   const std::string& path);

/// The moments a time-lapse draws (indices into `moments`): the first, then each one that has
/// a vertex more than 2 px (at the time-lapse's scale with its automatic height) from the last
/// one kept, and always the last, which replaces a look-alike kept before it (the first only if
/// nothing else was kept). Moments drawn on top of each other cannot be told apart.
std::vector<int> distinct_moments(const std::vector<Snapshot2>& moments, const FigureOptions& opt);

/// 2D: the height of the legend band a figure of `s` at `stage` draws with `opt` (at least
/// opt.min_band).
double legend_band(const Snapshot2& s, Stage stage, const FigureOptions& opt);

/// A time-lapse (the paper's Figure 3): the moments of one run overlaid in one panel, older ones
/// fainter, the last drawn in full, with a legend of their times; only distinct_moments() are
/// drawn. `stage` Update draws the bodies (spline coloured by alpha), Forces their outlines and the
/// spline forces. The mesh topology and rest shape are taken from moments.front(); later moments
/// need only x, time and splines.
void render_timelapse(const std::vector<Snapshot2>& moments, Stage stage, const FigureOptions& opt,
                      const std::string& path);

/// Figure 1 of a 2D run (the paper's Figure 1 shows two moments of one run): stage d panels side
/// by side (at most four in a row; one under the other for wide bodies), one box and one energy
/// scale for all.
/// `text` replaces Figure 1's titles: a sweep's contact sheet (app/sweep.cpp) is the same grid,
/// one run per panel, captioned by its parameter values.
struct SheetText {
  std::string title; ///< "": "Figure 1: <scene>, n moments of one run ..."
  /// One per panel (2D: under the panel's title; 3D: instead of its time); empty: none.
  std::vector<std::string> captions;
};
void render_moments(const std::vector<Snapshot2>& moments, const FigureOptions& opt,
                    const std::string& path, const SheetText& text = {});

/// How many Cairo surfaces render/ has created in this process (figures, time-lapses, charts):
/// lets a test see that a run without outputs never drew.
long surfaces_created();

/// The smallest text size [px, or pt in SVG/PDF] the figures drawn on this thread used since the
/// last call, which starts the count again; +infinity when none drew text. (Readability: the
/// figures keep text at 11 px or more at their default sizes.)
double smallest_text_drawn();

/// Colours the figures use, exposed so tests can look for them (0xRRGGBB).
inline constexpr unsigned kArrowColour = 0x009E73; ///< Okabe-Ito bluish green
inline constexpr unsigned kGhostColour = 0xDDDDDD; ///< rest shape behind the deformed mesh

} // namespace actspline::render
