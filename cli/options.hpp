#pragma once
// The command line's own value formats (WxH, AZ,EL[,proj], X,Y,Z,NX,NY,NZ, sizes, step counts,
// times) as CLI11 validators, each failing with a message that says what is allowed; and the
// parsers that turn a validated text into values.
#include <CLI/CLI.hpp> // (CLI/Validators.hpp alone misses its own includes in CLI11 2.1)

#include <array>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>

namespace actspline::cli {

/// A bad command line (exit status 2).
struct Usage : std::runtime_error {
  using std::runtime_error::runtime_error;
};

/// Joins the parts of a message (an ostringstream sidesteps a GCC 12 -Wrestrict false positive
/// on chains of std::string operator+).
template <class... T> std::string cat(const T&... parts) {
  std::ostringstream os;
  (os << ... << parts);
  return os.str();
}

/// A whole number from lo to hi, written in decimal digits only (no sign, no spaces).
CLI::Validator whole_number(long lo, long hi);
/// A finite number of seconds >= 0.
CLI::Validator seconds();
/// A size in bytes with an optional K, M, G or T suffix (app::parse_memory_size).
CLI::Validator memory_size();
/// WxH in pixels: 64 <= W <= 20000, H = 0 (from the body's shape) or 64 <= H <= 20000.
CLI::Validator size_check();
std::pair<int, int> parse_size(const std::string& text);
/// AZ,EL[,persp|ortho] in degrees, -360 <= AZ <= 360, -90 <= EL <= 90.
CLI::Validator view_check();
struct View {
  double azimuth = 0, elevation = 0;
  std::string projection; // empty: the scene's
};
View parse_view(const std::string& text);
/// X,Y,Z,NX,NY,NZ: a point of a plane [m] and its normal (not zero).
CLI::Validator section_check();
std::array<double, 6> parse_section(const std::string& text);

} // namespace actspline::cli
