// The 3D figures: the stages of Figure 2 (a binding, b spline forces, c transfer, d update) of a
// tetrahedral body, the time-lapse, and Figure 1 (moments of one run side by side), drawn with
// Cairo from a Snapshot<3> under one camera (render/camera.hpp). Legends, the arrow rule, the
// alpha bar and the energy bar are those of the 2D figures (render/style.hpp). PNG, SVG or PDF;
// the same snapshot and options give the same file.
#pragma once

#include "render/camera.hpp"
#include "render/stages.hpp"

#include <string>
#include <utility>
#include <vector>

namespace actspline::render {

/// The box a 3D figure of `s` fits by default: rest and current mesh, splines, control points.
Bounds3 world_bounds(const Snapshot<3>& s);

/// What a 3D figure of `s` fits by default: world_bounds(s) and the points of the rest and
/// current surface (the vertices of `boundary`: s.boundary, or a stored snapshot's first's),
/// the spline points and control points.
Fit world_fit(const Snapshot<3>& s, const std::vector<std::array<int, 3>>& boundary);
inline Fit world_fit(const Snapshot<3>& s) {
  return world_fit(s, s.boundary);
}

/// The size a figure of `stage` gets with `opt` (resolves height = 0).
std::pair<int, int> figure_size(const Snapshot<3>& s, Stage stage, const FigureOptions& opt);

/// The projector of the plot area of a single-stage figure (not All): where a world point lands
/// in the image (for tests and callers).
Projector stage_projector(const Snapshot<3>& s, Stage stage, const FigureOptions& opt);

/// One stage (or All: the four-panel Figure 2). Throws std::runtime_error when Cairo cannot
/// write the file.
void render_figure(const Snapshot<3>& s, Stage stage, const FigureOptions& opt,
                   const std::string& path);

/// A time-lapse: the moments overlaid in one panel, older ones fainter and the newest shaded,
/// with a legend of their times. `stage` Update draws the bodies, Forces their outlines and the
/// spline forces. Topology and rest shape come from moments.front().
void render_timelapse(const std::vector<Snapshot<3>>& moments, Stage stage,
                      const FigureOptions& opt, const std::string& path);

/// Figure 1: the moments side by side (at most four in a row), each panel under the same
/// camera and box, the body shaded (see-through by default, so that splines and bones show),
/// splines coloured by alpha, bones where the snapshot has them. Topology comes from
/// moments.front().
void render_moments(const std::vector<Snapshot<3>>& moments, const FigureOptions& opt,
                    const std::string& path, const SheetText& text = {});

/// The colours the 3D figures use for the body and bones (0xRRGGBB).
inline constexpr unsigned kBodyColour = 0xC4D3E0; ///< see-through surface (light steel blue)
inline constexpr unsigned kSkinColour = 0xEDBBA8; ///< Figure 1's body (rose: bones show)
inline constexpr unsigned kBoneColour = 0xE6D3A3; ///< bones (bone beige)

} // namespace actspline::render
