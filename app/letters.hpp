// Letters scenes (the paper's Figure 3): snakes that crawl to their places and curl into letters.
//
// A scene with a "letters" section (2D) gets its mesh and splines from it: one snake body per
// letter (src2d::snake, side splines at +-offset of the half-width), each placed at its start
// with its heading. Before the run, the pose controller (src2d/pose.hpp) computes per-segment
// alpha on both sides for each letter's glyph (lessons/.../glyphs.json, app/glyphs.hpp) by
// static solves of one free snake. During the run a controller (Scene::control) sets alpha every
// step: a travelling wave on alternating sides (src2d/crawl.hpp) plus a steering contraction
// proportional to the heading error towards the snake's place; when the body centre is within
// `arrive` of its place, the wave blends into the letter's pose over `blend` seconds. The report
// ("letters") holds per snake the pose controller's errors and iterations, the crawl speed, the
// final pose error of the dynamic run and the smallest distance to the other snakes.
#pragma once

#include "app/schema.hpp"
#include "core/scene.hpp"

#include <Eigen/Core>

#include <functional>
#include <memory>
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

/// Builds the bodies, splines and controller of a resolved scene's "letters" section; the
/// material is the scene's. Runs the pose controller for every distinct letter. Throws
/// SceneError naming the field.
LettersSetup build_letters(const json& scene, const std::string& file, const Material& material);

} // namespace actspline::app
