// The figure outputs a scene asks for (`outputs.figures`, `frames`, `timelapse`, `charts`),
// produced during and after `actspline run`. Nothing here runs unless some output asks for it:
// a scene without figure outputs never creates a Cairo surface or starts PLplot.
#pragma once

#include "app/output_spec.hpp"
#include "app/schema.hpp"
#include "render/stages.hpp"

#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

namespace actspline::app {

/// The render options of a scene's 3D view: its camera (`camera`, a figure's own or the outputs'),
/// the look (`look`, "" for the outputs' view/look) and the view's opacity, feature angle and
/// section plane. Format and size are left at their defaults.
render::FigureOptions view_options(const Outputs& o, const std::string& look,
                                   const CameraSpec& camera);

/// Writes a binary file atomically: `write(tmp)` writes a temporary file in the same directory
/// (with the same extension), which is then renamed to `path`. On an exception the temporary is
/// removed and the exception passes on.
void write_file_atomically(const std::string& path,
                           const std::function<void(const std::string& tmp)>& write);

/// A self-contained HTML flipbook: every PNG embedded as a base64 data URI, a slider, a play
/// button and the time of each frame; no network access. Returns the HTML.
std::string flipbook_html(const std::string& title, const std::vector<std::string>& png_files,
                          const std::vector<double>& times, double fps);

/// Base64 (RFC 4648, with padding).
std::string base64(const std::string& bytes);

/// True when `ffmpeg` is on the PATH.
bool have_ffmpeg();

template <int D> class OutputRenderer {
public:
  OutputRenderer(const LoadedScene<D>& scene, const std::string& file, const std::string& out_dir);
  ~OutputRenderer();
  OutputRenderer(const OutputRenderer&) = delete;
  OutputRenderer& operator=(const OutputRenderer&) = delete;

  bool active() const { return active_; }
  /// Looks at the state after a step (and once before the first, at step 0): draws the figures
  /// due now, keeps snapshots for frames and the time-lapse, samples the charts' series.
  void observe(const Simulation<D>& sim);
  /// Seconds observe() has taken so far (the run loop leaves them out of its stage times).
  double loop_seconds() const { return loop_s_; }
  /// Draws what waited for the end of the run (frames with one camera, the time-lapse, charts,
  /// video, flipbook) and describes it all in report["rendering"]; adds to `skipped` what was
  /// not rendered and why.
  void finish(const Simulation<D>& sim, json& report, json& skipped);

private:
  void finish_frames(json& r, json& ms, json& skipped);
  void finish_timelapse(const Simulation<D>& sim, json& r, json& ms);
  void finish_figure1(json& r, json& ms, json& skipped);
  void finish_charts(const Simulation<D>& sim, json& r, json& ms, json& skipped);
  struct State;
  const LoadedScene<D>& scene_;
  std::string file_, dir_;
  bool active_ = false;
  double loop_s_ = 0;
  long scene_steps_ = 0; // steps the run made (set by finish)
  std::unique_ptr<State> st_;
};

extern template class OutputRenderer<2>;
extern template class OutputRenderer<3>;

} // namespace actspline::app
