// Scene files: JSON in, validated against the parameter schema, out as a Scene<D>.
#pragma once

#include "app/output_spec.hpp"
#include "app/schema.hpp"

#include <cstdint>
#include <string>
#include <vector>

namespace actspline::app {

/// Reads a JSON file; a syntax error names the file, line and column.
json read_json(const std::string& path);

/// Applies `--set /json/pointer=value` overrides (value parsed as JSON, else taken as a string).
void apply_overrides(json& scene, const std::vector<std::string>& sets, const std::string& file);

/// Validates the scene against scene_schema() and fills every default. Returns the dimension.
int resolve(json& scene, const std::string& file);

/// What every command does first: the scene file read strictly, its --set overrides applied,
/// validated with every default filled in (returns its dimension in `dim`), and refused before
/// anything is built when its estimated memory exceeds `max_memory` (0: half the machine's).
json load_scene(const std::string& file, const std::vector<std::string>& sets,
                std::uint64_t max_memory, int& dim);

/// Builds the mesh, splines, pins and loads of a resolved scene. Throws SceneError with the
/// JSON pointer of the offending field (a spline outside the mesh, an inverted element, ...).
template <int D> LoadedScene<D> build_scene(const json& scene, const std::string& file);

/// The binding options of a resolved "transfer" object (scheme, radius, unit, snap).
BindOptions bind_options(const json& transfer);

/// The most steps a run (or a figure's run up to its time) may take.
inline constexpr long kMaxSteps = 1000000000;
/// round(time / dt) in checked arithmetic: throws SceneError at `pointer` when the quotient is
/// not finite or exceeds kMaxSteps (instead of an overflowing conversion).
long step_count(double time, double dt, const std::string& file, const std::string& pointer);

/// Builds the Simulation of a scene (binding happens here), mapping core errors to SceneError.
template <int D> Simulation<D> make_simulation(const Scene<D>& scene, const std::string& file);

} // namespace actspline::app
