// Fuzz target: scene files with --set overrides, through the path `actspline run` takes: strict
// JSON, the overrides, validation against the parameter table, the resource estimate, and for
// small scenes the build (meshes, splines, bindings, bones, rigid worlds) and three steps.
//
// Input: the scene's JSON text; if a line "#set" follows it, every later line is one
// `--set /json/pointer=value` argument (the fuzzer mutates both). Every input must be accepted
// or refused with a one-line std::runtime_error (SceneError, actspline::Error, NumericalError);
// any other exception, a crash or a sanitizer report is a finding.
#include "app/resources.hpp"
#include "app/scene_io.hpp"
#include "app/strict_json.hpp"
#include "core/simulation.hpp"
#include "tests/fuzz/fuzz_support.hpp"

#include <sstream>

namespace {

using namespace actspline;
using namespace actspline::app;

// Where the scene "is": relative paths (a glyph file, a mesh file) resolve against the lessons.
const std::string kFile = std::string(ACTSPLINE_SOURCE_DIR) + "/lessons/fuzz-scene.json";

template <int D> void build_and_step(const json& j) {
  LoadedScene<D> scene = build_scene<D>(j, kFile);
  Simulation<D> sim = make_simulation(scene, kFile);
  for (int s = 0; s < 3; ++s) sim.step();
}

} // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::string text(reinterpret_cast<const char*>(data), size);
  std::vector<std::string> sets;
  if (const auto at = text.find("\n#set\n"); at != std::string::npos) {
    std::istringstream rest(text.substr(at + 6));
    for (std::string line; std::getline(rest, line);) sets.push_back(line);
    text.resize(at);
  }
  try {
    json j = parse_json_strictly(text, kFile);
    apply_overrides(j, sets, kFile);
    const int dim = resolve(j, kFile);
    const ResourceEstimate e = estimate_resources(j, dim, kFile);
    check_resources(e, std::uint64_t(1) << 28, kFile); // 256 MiB: a fuzzer's budget
    // Build and step only what is quick: small generated or inline meshes, no letters (their
    // pose controller runs static solves), no Gmsh arm, no mesh files.
    const std::string type = j.contains("mesh") ? j["mesh"].value("type", "") : "";
    if (e.elements > 2000 || e.spline_points > 2000 || j.contains("letters") || type == "arm" ||
        type == "file")
      return 0;
    j["integrator"]["threads"] = 1; // one thread: up to 256 OpenMP threads under ASan is slow
    if (dim == 2)
      build_and_step<2>(j);
    else
      build_and_step<3>(j);
  } catch (const std::runtime_error& e) {
    actspline::fuzz::check_message(e);
  }
  return 0;
}
