// Letters scenes (the paper's Figure 3): snakes that crawl to their places and curl into letters.
//
// A scene with a "letters" section (2D) gets its mesh and splines from it: one snake body per
// letter (src2d::snake, side splines at +-offset of the half-width), each placed at its start
// with its heading. Before the run, the pose controller (src2d/pose.hpp) computes per-segment
// alpha on both sides for each letter's glyph (lessons/.../glyphs.json, app/glyphs.hpp) by
// static solves of one free snake. During the run a controller (Scene::control) sets alpha every
// step: a travelling wave on alternating sides (src2d/crawl.hpp) plus a steering contraction
// proportional to the heading error towards a point on the snake's approach line. When the body
// centre is `arrive` before its place along that line, the snake crawls on to the next moment
// the wave is at phase `curl_phase` (every curl starts at the same phase of the wave), and the
// wave then blends into the letter's pose over `blend` seconds.
//
// Each snake's heading is calibrated before the run (`calibrate`; snakes without heading and
// start): it crawls and curls alone (same integrator, friction and number of steps; no rigid
// world, no other snakes) from the heading the static pose suggests, and its heading is turned
// back by the tilt its letter came out with, until that is below 0.2 degrees (at most three
// solo runs; the ground is the same in every direction, so one correction is enough to
// round-off). One thread per snake; snakes of the same letter and approach share the runs.
//
// The report ("letters") holds per snake the pose controller's errors and iterations, the crawl
// speed, the final pose error of the dynamic run (after a rigid fit: the shape; after a
// translation only: the letter as a reader sees it, turned or not), the calibration's solo runs
// and the smallest distance to the other snakes.
#pragma once

#include "app/schema.hpp"
#include "core/force_field.hpp"
#include "core/scene.hpp"

#include <Eigen/Core>

#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace actspline::app {

struct LettersSetup {
  std::shared_ptr<const Mesh<2>> mesh;
  std::vector<SplineSpec<2>> splines;
  Eigen::Matrix2Xd axis; ///< rest body axis (tail to head) of each vertex, for ground friction
  std::function<void(Simulation<2>&)> control;
  /// The "letters" report section as JSON text.
  std::function<std::string(const Simulation<2>&)> report;
};

/// What a snake's solo run (the upright calibration) steps with: the scene's integrator, its
/// ground friction (the axis is set per snake) and its number of steps.
struct LettersSolo {
  SimulationSpec<2> spec;
  std::optional<GroundFriction<2>::Options> friction;
  long steps = 0;
};

/// Builds the bodies, splines and controller of a resolved scene's "letters" section; the
/// material is the scene's. Runs the pose controller for every distinct letter and, where the
/// scene leaves a snake's heading and start open and /letters/calibrate is true, the snake's
/// solo runs that find its upright heading. Throws SceneError naming the field.
LettersSetup build_letters(const json& scene, const std::string& file, const Material& material,
                           const LettersSolo& solo);

} // namespace actspline::app
