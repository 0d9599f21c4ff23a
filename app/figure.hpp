// `actspline figure`: run a scene up to a time and draw the stages of Figure 2 there (2D, or 3D
// under the scene's camera and view, which the request may override).
#pragma once

#include "app/output_spec.hpp"
#include "app/schema.hpp"
#include "render/stages.hpp"

#include <optional>
#include <string>
#include <vector>

namespace actspline::app {

struct FigureRequest {
  render::Stage stage = render::Stage::All;
  double time = -1;              ///< [s]; < 0: the scene's duration
  render::FigureOptions options; ///< format and size (the 3D view comes from the scene)
  std::string out_dir;           ///< figures go to DIR/<scene>-<stage><ext>
  // 3D overrides of the scene's outputs.camera / outputs.view (--view, --look, --section).
  std::optional<double> azimuth, elevation; ///< [deg]
  std::optional<std::string> projection;    ///< ortho | persp
  std::string look;                         ///< "" : the scene's
  bool section = false;                     ///< cut_point / cut_normal below are set
  render::Vec3 cut_point = render::Vec3::Zero(), cut_normal = render::Vec3::UnitZ();
};

/// Runs `scene` for round(time / dt) steps, takes a snapshot and renders what `req` asks for.
/// Returns the paths written. Throws NumericalError if the run fails.
template <int D>
std::vector<std::string> figure(const LoadedScene<D>& scene, const std::string& file,
                                const FigureRequest& req);

} // namespace actspline::app
