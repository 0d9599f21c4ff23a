// What a run writes besides its report: the figures, frames, time-lapse and charts a scene's
// `outputs` asks for. Plain data read from the scene by app/scene_io.cpp and acted on by
// app/outputs.cpp with render/; the core never draws and never sees these.
#pragma once

#include "core/scene.hpp"

#include <array>
#include <string>
#include <vector>

namespace actspline::app {

/// The camera of the 3D figures (render::Camera as a scene gives it); 2D figures ignore it.
struct CameraSpec {
  double azimuth = 30;   ///< [deg] about the up axis; 0 looks from +z (up y) or from -y (up z)
  double elevation = 20; ///< [deg] above the horizontal plane
  double distance = 0;   ///< [m] target to eye; 0: fit the body
  std::string projection = "ortho"; ///< ortho | persp
  std::string up = "y";             ///< y | z
  double fov = 30;                  ///< [deg] vertical opening angle (perspective, zoom)
};

/// How the 3D figures draw the body (render::Look and its settings).
struct ViewSpec {
  std::string look = "auto"; ///< auto | surface | see-through | section
  double opacity = 0.3;      ///< see-through surface opacity
  double feature_angle = 40; ///< [deg]
  bool cut_point_set = false;
  std::array<double, 3> cut_point{0, 0, 0};  ///< [m] (default: the body's centre)
  std::array<double, 3> cut_normal{0, 0, 1}; ///< the section plane's normal
};

/// A stage figure (or the four-panel Figure 2) at chosen times: DIR/figures/.
struct FigureOutput {
  std::string stage = "all";    ///< a|b|c|d|all (or binding, forces, transfer, update)
  std::vector<double> times;    ///< [s]; each drawn after round(t / dt) steps
  std::string format = "png";   ///< png | svg | pdf
  int width = 1200, height = 0; ///< pixels (PNG) or points; height 0: from the body's shape
  /// Scene window drawn [x0, y0, x1, y1] (all zero: the whole scene), e.g. one snake of many.
  std::array<double, 4> window{0, 0, 0, 0};
  std::string look;        ///< 3D: "" (the outputs' view) or a look of its own
  bool own_camera = false; ///< 3D: camera replaces the outputs' camera
  CameraSpec camera;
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
  std::string look;           ///< 3D: "" (the outputs' view) or a look of its own
};

/// Several moments of one run overlaid, older ones fading (the paper's Figure 3).
struct TimelapseOutput {
  double every_s = 0;           ///< [s] between moments; 0: no time-lapse
  std::string stage = "update"; ///< update (bodies) | forces (outlines and spline forces)
  std::string format = "png";
  int width = 1200, height = 0;
};

/// The paper's Figure 1: moments of one run side by side under one camera: DIR/figure1.<ext>.
struct Figure1Output {
  std::vector<double> times; ///< [s]; empty: no Figure 1
  std::string look = "see-through";
  std::string format = "png";
  int width = 1200, height = 0;
};

/// Files for ParaView every k steps: DIR/vtk/body_NNNNN.vtu (mesh, displacement, velocity,
/// energy density, inverted elements), DIR/vtk/splines_NNNNN.vtp (polylines, alpha per segment,
/// force per point), and the time series DIR/body.pvd, DIR/splines.pvd.
struct VtkOutput {
  int every = 0;                   ///< 0: none
  std::string encoding = "base64"; ///< base64 (binary, inline) | ascii
};

/// Line charts of the run's time series into DIR/charts/.
struct ChartOutput {
  int every = 0; ///< sample every k steps; 0: no charts
  bool lengths = true, energies = true, momentum = true;
  std::vector<double> strain_reference; ///< reference lines on charts/lengths (a prediction)
  bool joints = true;                   ///< joint angles over time (scenes with bones)
  bool alphas = true;                   ///< each spline's mean alpha over time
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
  Figure1Output figure1;
  VtkOutput vtk;
  CameraSpec camera; ///< 3D: one camera for every figure, frame and time-lapse
  ViewSpec view;     ///< 3D: how the body is drawn
  /// True when some output draws anything (otherwise a run never touches Cairo or PLplot).
  bool renders() const {
    return !figures.empty() || frames.every > 0 || timelapse.every_s > 0 || charts.every > 0 ||
           !figure1.times.empty();
  }
};

/// A scene as read from a file: the Scene<D> the core simulates, and what the run writes.
/// Where the body came from and how good its elements are (3D: tet quality).
struct MeshInfo {
  std::string generator;    ///< the mesh type
  double seconds = 0;       ///< generating (or reading) it [s]
  bool from_cache = false;  ///< read from the mesh cache (arm)
  std::string cache_file;   ///< the cache file (empty: not cached)
  bool has_quality = false; ///< 3D: the fields below are set
  double min_dihedral = 0, p01_dihedral = 0, max_dihedral = 0; ///< [deg]
  double worst_radius_ratio = 0;                               ///< 3 r_in / r_circ (1: regular)
  int worst_tet = -1;
  std::vector<int> region; ///< per element (0 where the mesh has none)
  /// A Gmsh file's skipped lower-dimensional elements: points, lines, triangles (3D).
  std::vector<long long> skipped;
};

template <int D> struct LoadedScene : Scene<D> {
  Outputs outputs;
  MeshInfo mesh_info;
};

} // namespace actspline::app
