// HTML escaping for the pages the tool writes or serves (course index, watch, studio).
#pragma once

#include <string>
#include <string_view>

namespace actspline::app {

/// s with &, <, > and " replaced by their entities: safe as element text and as a quoted
/// attribute value.
inline std::string html(std::string_view s) {
  std::string o;
  o.reserve(s.size());
  for (char c : s) switch (c) {
    case '&':
      o += "&amp;";
      break;
    case '<':
      o += "&lt;";
      break;
    case '>':
      o += "&gt;";
      break;
    case '"':
      o += "&quot;";
      break;
    default:
      o += c;
    }
  return o;
}

} // namespace actspline::app
