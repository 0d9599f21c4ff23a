#include "cli/options.hpp"

#include "app/resources.hpp"

#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>

namespace actspline::cli {

namespace {

/// A validator from a check that returns "" when the text is allowed, else what is allowed.
/// (No description: the option's help says what is allowed.)
CLI::Validator validator(std::string (*check)(const std::string&)) {
  return CLI::Validator(
      [check](std::string& text) {
        const std::string allowed = check(text);
        return allowed.empty() ? std::string() : cat("must be ", allowed, " (got ", text, ")");
      },
      "");
}

} // namespace

CLI::Validator whole_number(long lo, long hi) {
  return CLI::Validator(
      [lo, hi](std::string& v) {
        char* end = nullptr;
        errno = 0;
        const long n = std::strtol(v.c_str(), &end, 10);
        if (v.empty() || !std::isdigit(static_cast<unsigned char>(v[0])) || *end != '\0' ||
            errno == ERANGE || n < lo || n > hi)
          return cat("must be a whole number from ", lo, " to ", hi, " (got ", v, ")");
        return std::string();
      },
      "");
}

CLI::Validator seconds() {
  return validator([](const std::string& v) {
    char* end = nullptr;
    const double t = std::strtod(v.c_str(), &end);
    const bool ok = !v.empty() && !std::isspace(static_cast<unsigned char>(v[0])) && *end == '\0' &&
                    t >= 0 && std::isfinite(t);
    return ok ? std::string() : std::string("a number of seconds >= 0");
  });
}

CLI::Validator memory_size() {
  return CLI::Validator(
      [](std::string& v) {
        try {
          (void)app::parse_memory_size(v);
        } catch (const std::invalid_argument& e) {
          std::string what = e.what();
          const std::string prefix = "--max-memory ";
          if (what.rfind(prefix, 0) == 0) what = what.substr(prefix.size()); // CLI11 names it
          return what;
        }
        return std::string();
      },
      "");
}

std::pair<int, int> parse_size(const std::string& v) {
  int w = 0, h = 0;
  char tail = 0;
  if (std::sscanf(v.c_str(), "%dx%d%c", &w, &h, &tail) != 2 || w < 64 || w > 20000 || h < 0 ||
      h > 20000 || (h > 0 && h < 64))
    throw Usage(cat("--size: must be WxH with 64 <= W <= 20000 and H = 0 (automatic) or ",
                    "64 <= H <= 20000 (got ", v, ")"));
  return {w, h};
}

CLI::Validator size_check() {
  return validator([](const std::string& v) {
    try {
      parse_size(v);
    } catch (const Usage&) {
      return std::string("WxH with 64 <= W <= 20000 and H = 0 (automatic) or 64 <= H <= 20000");
    }
    return std::string();
  });
}

View parse_view(const std::string& v) {
  View out;
  char proj[16] = "", tail = 0;
  const int got =
      std::sscanf(v.c_str(), "%lf,%lf,%15[a-z]%c", &out.azimuth, &out.elevation, proj, &tail);
  if ((got != 2 && got != 3) || !(out.azimuth >= -360 && out.azimuth <= 360) ||
      !(out.elevation >= -90 && out.elevation <= 90) ||
      (got == 3 && std::strcmp(proj, "persp") != 0 && std::strcmp(proj, "ortho") != 0))
    throw Usage(cat("--view: must be AZ,EL or AZ,EL,persp or AZ,EL,ortho in degrees with ",
                    "-360 <= AZ <= 360 and -90 <= EL <= 90 (got ", v, ")"));
  if (got == 3) out.projection = proj;
  return out;
}

CLI::Validator view_check() {
  return validator([](const std::string& v) {
    try {
      parse_view(v);
    } catch (const Usage&) {
      return std::string("AZ,EL or AZ,EL,persp or AZ,EL,ortho in degrees with "
                         "-360 <= AZ <= 360 and -90 <= EL <= 90");
    }
    return std::string();
  });
}

std::array<double, 6> parse_section(const std::string& v) {
  std::array<double, 6> p{};
  char tail = 0;
  if (std::sscanf(v.c_str(), "%lf,%lf,%lf,%lf,%lf,%lf%c", &p[0], &p[1], &p[2], &p[3], &p[4], &p[5],
                  &tail) != 6 ||
      !(p[3] * p[3] + p[4] * p[4] + p[5] * p[5] > 0))
    throw Usage(cat("--section: must be X,Y,Z,NX,NY,NZ: a point of the cut plane [m] and its ",
                    "normal (not zero) (got ", v, ")"));
  return p;
}

CLI::Validator section_check() {
  return validator([](const std::string& v) {
    try {
      parse_section(v);
    } catch (const Usage&) {
      return std::string("X,Y,Z,NX,NY,NZ: a point of the cut plane [m] and its normal (not zero)");
    }
    return std::string();
  });
}

} // namespace actspline::cli
