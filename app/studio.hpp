// The studio (`actspline studio`, issue 16): a local web server (cpp-httplib) whose pages list
// the lessons and their scenes and show a scene with a control for every parameter of the one
// table (app/scene_schema.cpp). A change of a control re-runs the scene on the server, which
// renders the stage figures (SVG), charts and summary; the browser only shows them.
//
// Jobs: at most one per scene (a newer run cancels the running one: the step loop reads a flag,
// RunOptions::cancel), at most `max_jobs` over all scenes, and each within limits of steps,
// elements and wall time, so that a browser cannot exhaust the machine. Bad input gets the
// command line's one-line message (`file: /pointer: what is allowed`) with its pointer.
#pragma once

#include "app/schema.hpp"

#include <memory>
#include <string>

namespace actspline::app {

struct StudioOptions {
  std::string root = "lessons/";  ///< the lessons folder (NN-name/ with README.md, checks.json)
  std::string host = "127.0.0.1"; ///< the address the server binds (loopback unless told)
  int port = 8080;                ///< 0: a free port (Studio::port() says which)
  long max_steps = 100000;        ///< a run of more steps is refused (at /duration)
  long max_elements = 50000;      ///< a mesh of more elements is refused (at the mesh's pointer)
  double max_wall_s = 60;         ///< a run is stopped after this long [s]
  int max_jobs = 2;               ///< jobs running at once, over every scene
  int frames = 40;                ///< snapshots a run keeps (evenly spaced) for the figures
  std::string work_dir;           ///< the jobs' files ("": a folder under the temp directory)
  bool log = false;               ///< a line per run on stdout
};

/// The controls of a resolved scene: one per number, integer, boolean and enum the parameter
/// table allows there (arrays of objects by index, variants by their type), each with its JSON
/// pointer, kind, the scene's value, the table's default, unit, range (lo, hi, open ends; null
/// when unbounded), choices and doc. Leaves out /outputs (the studio draws its own) and
/// /dimension.
json scene_controls(const json& resolved);

/// The one-line message of an exception as the command line prints it after "actspline: ", and
/// its JSON pointer ("" when it names none): {"error": ..., "pointer": ...}.
json error_json(const std::exception& e);

class Studio {
public:
  explicit Studio(StudioOptions opt);
  ~Studio(); ///< stops the server, cancels and joins every job, removes its work folder
  Studio(const Studio&) = delete;
  Studio& operator=(const Studio&) = delete;

  /// Binds host:port (port 0: any free one) and returns the port. Throws std::runtime_error
  /// when it cannot.
  int bind();
  /// Answers requests until stop() (call bind() first).
  void serve();
  /// Makes serve() return (from any thread).
  void stop();
  int port() const;
  std::string url() const; ///< http://host:port/

private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// `actspline studio`: binds, prints the URL and serves until SIGINT or SIGTERM.
void studio(const StudioOptions& opt);

/// The page assets (app/studio_assets.cpp): the scene page's HTML, its script and style sheet.
extern const char* const kStudioScenePage;
extern const char* const kStudioScript;
extern const char* const kStudioStyle;

} // namespace actspline::app
