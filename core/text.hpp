// Quoting input text in one-line error messages.
#pragma once

#include <string>
#include <string_view>

namespace actspline {

/// Text from an input file or the command line as an error message may quote it: control
/// characters (bytes below 0x20, and 0x7f) written as \xNN, so that a message stays one line on
/// any terminal, and cut to about `max` bytes ("..." at the end).
inline std::string printable(std::string_view text, std::size_t max = 60) {
  static constexpr char hex[] = "0123456789abcdef";
  std::string out;
  for (const char c : text.substr(0, max)) {
    const auto u = static_cast<unsigned char>(c);
    if (u < 0x20 || u == 0x7f)
      out += std::string("\\x") + hex[u >> 4] + hex[u & 15];
    else
      out += c;
  }
  if (text.size() > max) out += "...";
  return out;
}

} // namespace actspline
