// JSON text read strictly, for scenes, glyph files and --set values: nlohmann's parser does the
// parsing; a scan of the text around it rejects what that parser accepts silently or reports
// without a place (JSON allows all of these, the scene format does not):
//   - nesting deeper than kMaxJsonDepth arrays and objects (deeper values are not useful, and
//     printing one recursively would exhaust the stack);
//   - a key given twice in one object (the parser keeps the last one, so an invalid first value
//     would never be reported), with both places;
//   - a number outside the range of a double (the parser throws without a place);
//   - NaN and Infinity, which JSON does not have, get a message that says so.
// Every message is one line: `where:line:column: what` for files, `where: column C: what` for a
// one-line text such as a --set value.
#pragma once

#include <nlohmann/json.hpp>

#include <cstddef>
#include <stdexcept>
#include <string>

namespace actspline::app {

inline constexpr int kMaxJsonDepth = 256;

/// Text that is not JSON (what nlohmann's parser rejects); `literal`: it used NaN or Infinity.
/// The other strict checks throw std::runtime_error.
struct JsonSyntaxError : std::runtime_error {
  JsonSyntaxError(const std::string& what, bool literal)
      : std::runtime_error(what), literal(literal) {}
  bool literal;
};

/// Parses `text` strictly (see above). `where` names it in messages: a file path, or a
/// description such as "--set /a=[1]" for a one-line text (`one_line`).
nlohmann::json parse_json_strictly(const std::string& text, const std::string& where,
                                   bool one_line = false);

/// A value for a message: its JSON text, cut to about `max` characters ("..." at the end), built
/// without printing more of the value than that.
std::string brief(const nlohmann::json& v, std::size_t max = 60);

/// " (got <brief(v)>)", the end of a validation message.
std::string got(const nlohmann::json& v);

/// An object key as it appears in a JSON pointer of a message: '~' and '/' escaped as RFC 6901
/// says (~0, ~1), control characters as JSON escapes (\n, \u0001), so that a message stays one
/// line.
std::string pointer_token(const std::string& key);

} // namespace actspline::app
