#include "app/resources.hpp"

#include <cctype>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <stdexcept>
#include <unistd.h>

namespace actspline::app {

namespace {

double num(const json& j, const char* key) {
  return j.at(key).get<double>();
}

// Vertex and element counts of a generated or given mesh (the formulas of the generators'
// documentation in src2d/generators.hpp and src3d/generators.hpp).
void count_mesh(const json& mesh, int dim, const std::string& file, ResourceEstimate& e) {
  const std::string type = mesh.at("type").get<std::string>();
  // What to change when the scene is too large, by the fields that set its size.
  static const std::map<std::string, std::string> advice = {
      {"rectangle", "lower /mesh/nx or /mesh/ny"},
      {"capsule", "lower /mesh/nx or /mesh/ny"},
      {"snake", "lower /mesh/n_along or /mesh/n_across"},
      {"box", "lower /mesh/nx, /mesh/ny or /mesh/nz"},
      {"cylinder", "lower /mesh/n_along or /mesh/n_radial"},
      {"arm", "raise /mesh/size or /mesh/torso_size"}};
  const auto a = advice.find(type);
  e.advice = a != advice.end() ? a->second : "use a coarser mesh"; // inline, file
  if (type == "rectangle") {
    const double nx = num(mesh, "nx"), ny = num(mesh, "ny");
    e.vertices += (nx + 1) * (ny + 1), e.elements += 2 * nx * ny;
  } else if (type == "capsule") {
    const double nx = num(mesh, "nx"), ny = num(mesh, "ny"), m = std::floor((ny + 1) / 2);
    e.vertices += (nx + 1 + 2 * m) * (ny + 1), e.elements += 2 * ny * (nx + 2 * m);
  } else if (type == "snake") {
    const double na = num(mesh, "n_along"), nc = num(mesh, "n_across");
    e.vertices += (na + 1) * (nc + 1), e.elements += 2 * na * nc;
  } else if (type == "box") {
    const double nx = num(mesh, "nx"), ny = num(mesh, "ny"), nz = num(mesh, "nz");
    e.vertices += (nx + 1) * (ny + 1) * (nz + 1), e.elements += 6 * nx * ny * nz;
  } else if (type == "cylinder") {
    const double na = num(mesh, "n_along"), nr = num(mesh, "n_radial");
    e.vertices += (na + 1) * (nr + 1) * (nr + 1), e.elements += 6 * na * nr * nr;
  } else if (type == "arm") {
    // About 7000 tets at the default sizes (src3d/arm.hpp), most of them in the arm and shoulder
    // at `size`; the count grows as the inverse cube of the element size.
    const double s = 0.026 / num(mesh, "size"), t = 0.07 / num(mesh, "torso_size");
    e.elements += 5000 * s * s * s + 2000 * t * t * t;
    e.vertices += e.elements / 5;
    e.exact_counts = false;
  } else if (type == "inline") {
    e.vertices += double(mesh.at("vertices").size()),
        e.elements += double(mesh.at("elements").size());
  } else if (type == "file") {
    // A Gmsh ASCII line per element holds at least D + 2 numbers and a node line D + 1; about 32
    // bytes per element in the files Gmsh writes (lower-dimensional elements and nodes
    // included), so the file size bounds the count from above for any realistic file.
    namespace fs = std::filesystem;
    fs::path p = mesh.at("path").get<std::string>();
    if (p.is_relative()) p = fs::path(file).parent_path() / p;
    std::error_code ec;
    const auto size = fs::file_size(p, ec);
    if (!ec) {
      e.elements += double(size) / (dim == 2 ? 24 : 32);
      e.vertices += e.elements / (dim == 2 ? 2 : 5);
    }
    e.exact_counts = false;
  }
}

} // namespace

ResourceEstimate estimate_resources(const json& scene, int dim, const std::string& file) {
  ResourceEstimate e;
  if (scene.contains("mesh") && scene["mesh"].is_object()) {
    count_mesh(scene["mesh"], dim, file, e);
    e.pointer = "/mesh";
  }
  if (scene.contains("splines") && scene["splines"].is_array())
    for (const auto& s : scene["splines"])
      if (s.contains("segments")) e.spline_points += num(s, "segments") + 1;
  if (scene.contains("letters") && scene["letters"].is_object()) {
    const json& l = scene["letters"];
    const double snakes = double(l.at("snakes").size());
    const double na = num(l, "n_along"), nc = num(l, "n_across");
    e.vertices += snakes * (na + 1) * (nc + 1), e.elements += snakes * 2 * na * nc;
    e.spline_points += snakes * 2 * (num(l, "segments") + 1); // two side splines per snake
    if (e.pointer.empty()) e.pointer = "/letters", e.advice = "lower n_along or n_across";
  }
  // Peak resident bytes of an implicit co-rotational step (the largest of the integrators: the
  // per-element arrays, the stored linear K, the system matrix and its Cholesky factor), fitted
  // to /usr/bin/time's maximum resident size of two steps of a unit square (rectangle n x n,
  // lesson 01's material and spline) and a unit box (n^3 cubes, one spline), 2026-12-18:
  //   2D  E = 1.8e3, 2e4, 1.8e5, 9.8e5 triangles:  16, 47, 340, 1647 MB (1.8 - 2.5 kB each)
  //   3D  E = 6e3, 4.8e4, 1.6e5, 5.5e5 tets:        35, 223, 899, 4308 MB (4.0 - 8.2 kB each)
  // The 3D cost per tet grows like E^(1/4) (the factor's fill); 2D stays flat over this range.
  const double E = e.elements;
  if (dim == 2)
    e.bytes = 2.2e3 * E;
  else
    e.bytes = 4.5e3 * E * std::max(1.0, std::pow(E / 4.8e4, 0.25));
  const double spline_bytes = 1e3 * e.spline_points; // points, neighbourhood weights, pairs
  if (spline_bytes > e.bytes) {                      // the splines are the larger part: name them
    const bool letters = scene.contains("letters");
    e.pointer = letters ? "/letters/segments" : "/splines";
    e.advice = letters ? "lower /letters/segments" : "lower the splines' segments";
  }
  e.bytes += spline_bytes;
  e.bytes += 15e6; // the program, its libraries and fonts
  return e;
}

std::uint64_t physical_memory() {
  const long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGESIZE);
  if (pages <= 0 || page <= 0) return 0;
  return std::uint64_t(pages) * std::uint64_t(page);
}

std::uint64_t default_memory_limit() {
  const std::uint64_t phys = physical_memory();
  return phys > 0 ? phys / 2 : (std::uint64_t(8) << 30);
}

std::uint64_t parse_memory_size(const std::string& text) {
  const std::string what =
      "--max-memory must be a size in bytes with an optional K, M, G or T suffix (powers of "
      "1024), e.g. 512M or 8G (got '" +
      text.substr(0, 60) + "')";
  size_t i = 0;
  while (i < text.size() && std::isdigit(static_cast<unsigned char>(text[i]))) ++i;
  if (i == 0 || i > 15) throw std::invalid_argument(what);
  const std::uint64_t n = std::stoull(text.substr(0, i));
  std::string unit = text.substr(i);
  for (auto& c : unit) c = char(std::toupper(static_cast<unsigned char>(c)));
  int shift = 0;
  if (unit.empty() || unit == "B")
    shift = 0;
  else if (unit == "K" || unit == "KB" || unit == "KIB")
    shift = 10;
  else if (unit == "M" || unit == "MB" || unit == "MIB")
    shift = 20;
  else if (unit == "G" || unit == "GB" || unit == "GIB")
    shift = 30;
  else if (unit == "T" || unit == "TB" || unit == "TIB")
    shift = 40;
  else
    throw std::invalid_argument(what);
  if (n == 0 || n > (std::uint64_t(1) << (62 - shift))) throw std::invalid_argument(what);
  return n << shift;
}

std::string format_bytes(double bytes) {
  const char* units[] = {"B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"};
  int u = 0;
  while (bytes >= 1024 && u < 6) bytes /= 1024, ++u;
  char buf[48];
  std::snprintf(buf, sizeof buf, bytes < 10 && u > 0 ? "%.1f %s" : "%.0f %s", bytes, units[u]);
  return buf;
}

void check_resources(const ResourceEstimate& e, std::uint64_t limit, const std::string& file) {
  char counts[160];
  // Vertex, element and point indices are ints (Eigen's index types in the meshes): whatever
  // the memory, more than that is refused (the generators would overflow computing the count).
  const double most = double(kMaxCount);
  if (e.vertices > most || e.elements > most || e.spline_points > most) {
    std::snprintf(counts, sizeof counts, "%.3g elements, %.3g vertices and %.3g spline points",
                  e.elements, e.vertices, e.spline_points);
    throw SceneError(file, e.pointer,
                     std::string("the scene would have ") + counts + "; at most " +
                         std::to_string(kMaxCount) + " of each are allowed; " + e.advice);
  }
  if (e.bytes <= double(limit)) return;
  std::snprintf(counts, sizeof counts, "%s%.3g elements, %.3g vertices and %.3g spline points",
                e.exact_counts ? "" : "about ", e.elements, e.vertices, e.spline_points);
  throw SceneError(file, e.pointer,
                   std::string("the scene would have ") + counts + " and need about " +
                       format_bytes(e.bytes) + " of memory, more than --max-memory " +
                       format_bytes(double(limit)) + "; " + e.advice + " or raise --max-memory");
}

} // namespace actspline::app
