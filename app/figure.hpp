// `actspline figure`: run a 2D scene up to a time and draw the stages of Figure 2 there.
#pragma once

#include "app/schema.hpp"
#include "core/scene.hpp"
#include "render/stages.hpp"

#include <string>
#include <vector>

namespace actspline::app {

struct FigureRequest {
  render::Stage stage = render::Stage::All;
  double time = -1; ///< [s]; < 0: the scene's duration
  render::FigureOptions options;
  std::string out_dir; ///< figures go to DIR/<scene>-<stage><ext>
};

/// Runs `scene` (built from the resolved JSON `j`) for round(time / dt) steps, takes a snapshot
/// and renders what `req` asks for. Returns the paths written. Throws NumericalError if the run
/// fails, SceneError for a 3D scene.
std::vector<std::string> figure(const Scene<2>& scene, const std::string& file,
                                const FigureRequest& req);

} // namespace actspline::app
