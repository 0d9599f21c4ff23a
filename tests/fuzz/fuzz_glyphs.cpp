// Fuzz target: glyph files (app/glyphs.cpp), the letters' centrelines. Every input is parsed or
// refused with a one-line error naming the file; a parsed glyph has at least 2 finite points.
#include "app/glyphs.hpp"
#include "app/strict_json.hpp"
#include "tests/fuzz/fuzz_support.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    const auto doc = actspline::app::parse_json_strictly(text, "glyphs.json");
    const auto glyphs = actspline::app::parse_glyphs(doc, "glyphs.json");
    for (const auto& [name, g] : glyphs)
      if (g.points.cols() < 2 || !g.points.allFinite()) std::abort();
  } catch (const std::runtime_error& e) {
    actspline::fuzz::check_message(e);
  }
  return 0;
}
