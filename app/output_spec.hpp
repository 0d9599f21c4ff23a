// What a run writes besides its report: the figures, frames, time-lapse and charts a scene's
// `outputs` asks for. Plain data read from the scene by app/scene_io.cpp and acted on by
// app/outputs.cpp with render/; the core never draws and never sees these.
#pragma once

#include "core/scene.hpp"

#include <array>
#include <string>
#include <vector>

namespace actspline::app {

/// A stage figure (or the four-panel Figure 2) at chosen times: DIR/figures/.
struct FigureOutput {
  std::string stage = "all";    ///< a|b|c|d|all (or binding, forces, transfer, update)
  std::vector<double> times;    ///< [s]; each drawn after round(t / dt) steps
  std::string format = "png";   ///< png | svg | pdf
  int width = 1200, height = 0; ///< pixels (PNG) or points; height 0: from the body's shape
  /// Scene window drawn [x0, y0, x1, y1] (all zero: the whole scene), e.g. one snake of many.
  std::array<double, 4> window{0, 0, 0, 0};
};

/// One image every k steps (step 0 included) into DIR/frames/, then a video and a flipbook.
struct FrameOutput {
  int every = 0; ///< 0: no frames
  std::string stage = "update";
  std::string format = "png";
  int width = 800, height = 0;
  std::string video = "none"; ///< none | mp4 | gif (needs ffmpeg and PNG frames)
  double fps = 10;            ///< frames per second of the video and the flipbook
  bool flipbook = false;      ///< DIR/flipbook.html (needs PNG frames)
};

/// Several moments of one run overlaid, older ones fading (the paper's Figure 3).
struct TimelapseOutput {
  double every_s = 0;           ///< [s] between moments; 0: no time-lapse
  std::string stage = "update"; ///< update (bodies) | forces (outlines and spline forces)
  std::string format = "png";
  int width = 1200, height = 0;
};

/// Line charts of the run's time series into DIR/charts/.
struct ChartOutput {
  int every = 0; ///< sample every k steps; 0: no charts
  bool lengths = true, energies = true, momentum = true;
  std::string format = "png";
  int width = 900, height = 500;
};

/// What a run writes besides its report. Plain data: app/ reads it from the scene, app/ and
/// render/ act on it; core never draws.
struct Outputs {
  bool state = true;    ///< final positions, velocities and spline points (state.json)
  int series_every = 0; ///< record metrics every k steps into the report (0: off)
  std::vector<FigureOutput> figures;
  FrameOutput frames;
  TimelapseOutput timelapse;
  ChartOutput charts;
  /// True when some output draws anything (otherwise a run never touches Cairo or PLplot).
  bool renders() const {
    return !figures.empty() || frames.every > 0 || timelapse.every_s > 0 || charts.every > 0;
  }
};

/// A scene as read from a file: the Scene<D> the core simulates, and what the run writes.
/// Where the body came from and how good its elements are (3D: tet quality).
struct MeshInfo {
  std::string generator;     ///< the mesh type
  double seconds = 0;        ///< generating (or reading) it [s]
  bool from_cache = false;   ///< read from the mesh cache (arm)
  std::string cache_file;    ///< the cache file (empty: not cached)
  bool has_quality = false;  ///< 3D: the fields below are set
  double min_dihedral = 0, p01_dihedral = 0, max_dihedral = 0; ///< [deg]
  double worst_radius_ratio = 0; ///< 3 r_in / r_circ (1: regular)
  int worst_tet = -1;
  std::vector<int> region; ///< per element (0 where the mesh has none)
};

template <int D> struct LoadedScene : Scene<D> {
  Outputs outputs;
  MeshInfo mesh_info;
};

} // namespace actspline::app
