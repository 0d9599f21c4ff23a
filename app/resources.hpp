// What a scene will cost before anything is built: vertices, elements, spline points and peak
// memory estimated from the resolved parameters alone, so that a mesh too large for the machine
// is refused with the field that asks for it instead of running into std::bad_alloc.
#pragma once

#include "app/schema.hpp"

#include <cstdint>
#include <string>

namespace actspline::app {

/// The size of a resolved scene, from its parameters.
struct ResourceEstimate {
  double vertices = 0, elements = 0; ///< of every body (all letters' snakes together)
  double spline_points = 0;          ///< sum over splines of segments + 1
  double bytes = 0;                  ///< peak resident memory of a run, estimated
  std::string pointer;      ///< the field that sets the size ("/mesh", "/letters", "/splines")
  std::string advice;       ///< what to change, for the message ("lower /mesh/nx or /mesh/ny")
  bool exact_counts = true; ///< false where counts are estimates (Gmsh files, the arm)
};

/// Estimates a resolved scene (resolve() has filled every default). `file` is the scene file, for
/// a mesh file relative to it (a Gmsh file counts by its size: a bound, not a count).
///
/// The memory model (bytes per element, growing like E^(1/4) in 3D with the factor's fill) was
/// fitted to the peak resident size of implicit co-rotational steps on squares and boxes from
/// 2e3 to 1e6 elements (the numbers are in resources.cpp); it is meant to be right to within a
/// factor of about 2: enough to refuse a scene that cannot run, not to budget one that can.
ResourceEstimate estimate_resources(const json& scene, int dim, const std::string& file);

/// Physical memory of this machine in bytes (sysconf), 0 when unknown.
std::uint64_t physical_memory();

/// The default of --max-memory: half of physical_memory() (8 GiB when that is unknown).
std::uint64_t default_memory_limit();

/// Parses a --max-memory value: a whole number of bytes with an optional suffix K, M, G or T
/// (powers of 1024, "GiB"/"GB" spelled out accepted too), e.g. "512M", "8G". Throws
/// std::invalid_argument with a one-line message naming the option and what is allowed.
std::uint64_t parse_memory_size(const std::string& text);

/// "3.2 GiB", "512 MiB", "900 KiB": a size for messages.
std::string format_bytes(double bytes);

/// The most vertices, elements or spline points a scene may have: 2^28, well inside the ints
/// that index meshes and inside the generators' int arithmetic (6 nx ny nz, ...).
inline constexpr long long kMaxCount = 1LL << 28;

/// Throws SceneError at the estimate's pointer when a count exceeds kMaxCount or its bytes exceed
/// `limit`: the message names
/// the estimated elements, vertices and memory, and what to lower or --max-memory.
void check_resources(const ResourceEstimate& estimate, std::uint64_t limit,
                     const std::string& file);

} // namespace actspline::app
