#include "app/strict_json.hpp"

#include "core/text.hpp"

#include <cctype>
#include <cmath>
#include <cstdlib>
#include <map>
#include <stdexcept>
#include <string_view>
#include <vector>

namespace actspline::app {

using nlohmann::json;

namespace {

/// Where a byte of the text is, for messages.
struct Place {
  std::size_t line = 1, col = 1;
};

class Scanner {
public:
  Scanner(const std::string& text, const std::string& where, bool one_line)
      : t_(text), where_(where), one_line_(one_line) {}

  /// Any text: the first place where the nesting passes kMaxJsonDepth (strings skipped).
  void check_depth() {
    int depth = 0;
    bool in_string = false, escaped = false;
    for (i_ = 0, at_ = {}; i_ < t_.size(); advance()) {
      const char c = t_[i_];
      if (in_string) {
        if (escaped)
          escaped = false;
        else if (c == '\\')
          escaped = true;
        else if (c == '"')
          in_string = false;
      } else if (c == '"') {
        in_string = true;
      } else if (c == '[' || c == '{') {
        if (++depth > kMaxJsonDepth)
          fail(at_, "arrays and objects nested more than " + std::to_string(kMaxJsonDepth) +
                        " levels deep");
      } else if (c == ']' || c == '}') {
        --depth;
      }
    }
  }

  /// Syntactically valid JSON text: duplicate keys and numbers out of range.
  void check_values() {
    i_ = 0, at_ = {};
    if (t_.compare(0, 3, "\xEF\xBB\xBF") == 0) i_ = 3; // a UTF-8 byte-order mark, as nlohmann skips
    value();
  }

  std::string located(const Place& p, const std::string& what) const {
    return where_ +
           (one_line_ ? ": column " + std::to_string(p.col)
                      : ":" + std::to_string(p.line) + ":" + std::to_string(p.col)) +
           ": " + what;
  }
  [[noreturn]] void fail(const Place& p, const std::string& what) const {
    throw std::runtime_error(located(p, what));
  }
  /// The JSON pointer of the value being scanned (built only for a message).
  std::string pointer() const {
    std::string p;
    for (const auto& t : path_) p += "/" + t;
    return p;
  }
  std::string place(const Place& p) const {
    return one_line_ ? "column " + std::to_string(p.col)
                     : std::to_string(p.line) + ":" + std::to_string(p.col);
  }

private:
  void advance() {
    if (t_[i_] == '\n')
      ++at_.line, at_.col = 1;
    else
      ++at_.col;
    ++i_;
  }
  void skip_space() {
    while (i_ < t_.size() && (t_[i_] == ' ' || t_[i_] == '\t' || t_[i_] == '\n' || t_[i_] == '\r'))
      advance();
  }
  /// A string token starting at i_; returns its decoded text.
  std::string string_token() {
    const std::size_t start = i_;
    bool escapes = false;
    advance(); // "
    while (i_ < t_.size() && t_[i_] != '"') {
      if (t_[i_] == '\\') escapes = true, advance();
      advance();
    }
    advance(); // "
    const std::string raw = t_.substr(start, i_ - start);
    if (!escapes) return raw.substr(1, raw.size() - 2);
    return json::parse(raw).get<std::string>();
  }
  /// A child value under `token` of the pointer.
  void child(std::string token) {
    path_.push_back(std::move(token));
    value();
    path_.pop_back();
  }
  /// After an item: true at ',' (another follows), false at the closing bracket; either is
  /// consumed.
  bool another() {
    skip_space();
    const bool comma = t_[i_] == ',';
    advance();
    return comma;
  }
  void value() {
    skip_space();
    const char c = t_[i_];
    if (c == '{') {
      advance();
      std::map<std::string, Place> seen;
      skip_space();
      if (t_[i_] == '}') return advance();
      while (true) {
        skip_space();
        const Place kp = at_;
        const std::string key = string_token();
        auto [it, fresh] = seen.emplace(key, kp);
        if (!fresh) {
          const std::string ptr = pointer();
          fail(kp, "duplicate key \"" + pointer_token(key) + "\" in " +
                       (ptr.empty() ? std::string("the top-level object") : ptr) + " (first at " +
                       place(it->second) + "); give each key once");
        }
        skip_space();
        advance(); // :
        child(pointer_token(key));
        if (!another()) return; // }
      }
    }
    if (c == '[') {
      advance();
      skip_space();
      if (t_[i_] == ']') return advance();
      for (long k = 0;; ++k) {
        child(std::to_string(k));
        if (!another()) return; // ]
      }
    }
    if (c == '"') {
      string_token();
      return;
    }
    // A literal or a number.
    const Place p = at_;
    const std::size_t start = i_;
    while (i_ < t_.size() && !std::isspace(static_cast<unsigned char>(t_[i_])) && t_[i_] != ',' &&
           t_[i_] != ']' && t_[i_] != '}')
      advance();
    const std::string tok = t_.substr(start, i_ - start);
    if (c == '-' || std::isdigit(static_cast<unsigned char>(c))) {
      const double v = std::strtod(tok.c_str(), nullptr);
      if (!std::isfinite(v)) {
        const std::string ptr = pointer();
        fail(p, (ptr.empty() ? std::string() : ptr + ": ") + "the number " + printable(tok) +
                    " is outside the range of a double (magnitude at most 1.8e308)");
      }
    }
  }

  const std::string& t_;
  const std::string& where_;
  const bool one_line_;
  std::size_t i_ = 0;
  Place at_;
  std::vector<std::string> path_; // keys (escaped) and indices down to the value being scanned
};

/// The word of the text around byte `at` (letters, digits, '+', '-', '.').
std::string word_at(const std::string& t, std::size_t at) {
  auto part = [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '+' || c == '-' || c == '.';
  };
  std::size_t b = std::min(at, t.size()), e = b;
  while (b > 0 && part(t[b - 1])) --b;
  while (e < t.size() && part(t[e])) ++e;
  return t.substr(b, e - b);
}

} // namespace

json parse_json_strictly(const std::string& text, const std::string& where, bool one_line) {
  Scanner scan(text, where, one_line);
  scan.check_depth();
  json j;
  try {
    j = json::parse(text);
  } catch (const json::parse_error& e) {
    // Byte offset -> line and column for the message.
    const std::size_t at =
        std::min(text.size(), e.byte == 0 ? std::size_t(0) : std::size_t(e.byte - 1));
    Place p;
    for (std::size_t i = 0; i < at; ++i) {
      if (text[i] == '\n')
        ++p.line, p.col = 1;
      else
        ++p.col;
    }
    std::string msg = e.what();
    // nlohmann: "[json.exception.parse_error.101] parse error at line L, column C: WHAT".
    const auto colon = msg.find(": ", msg.find("column"));
    if (colon != std::string::npos) msg = msg.substr(colon + 2);
    std::string word = word_at(text, at);
    for (char& c : word) c = char(std::tolower(static_cast<unsigned char>(c)));
    const bool literal = word == "nan" || word == "-nan" || word == "infinity" ||
                         word == "-infinity" || word == "inf" || word == "-inf";
    if (literal) msg = "JSON has no NaN or Infinity: give a finite number";
    // A comment: nlohmann stops at its '/' (the byte it read last).
    const bool comment = at < text.size() && text[at] == '/' && at + 1 < text.size() &&
                         (text[at + 1] == '/' || text[at + 1] == '*');
    if (comment)
      msg = "JSON has no comments (// or /* */): remove it, or say it in the scene's "
            "\"description\" string";
    throw JsonSyntaxError(scan.located(p, "malformed JSON: " + msg), literal);
  } catch (const json::out_of_range&) {
    scan.check_values(); // the number that overflowed, with its place
    throw;               // (not reached: the parser throws out_of_range for no other reason)
  }
  scan.check_values();
  return j;
}

std::string brief(const json& v, std::size_t max) {
  std::string out;
  // Depth-first, stopping as soon as the text is long enough (values are at most kMaxJsonDepth
  // deep once parsed strictly, so the recursion is bounded).
  auto put = [&](auto&& self, const json& x) -> void {
    if (out.size() > max) return;
    if (x.is_object()) {
      out += '{';
      bool first = true;
      for (auto it = x.begin(); it != x.end() && out.size() <= max; ++it) {
        if (!first) out += ',';
        first = false;
        out += json(it.key()).dump(-1, ' ', false, json::error_handler_t::replace) + ':';
        self(self, it.value());
      }
      out += '}';
    } else if (x.is_array()) {
      out += '[';
      for (std::size_t k = 0; k < x.size() && out.size() <= max; ++k) {
        if (k) out += ',';
        self(self, x[k]);
      }
      out += ']';
    } else if (x.is_string() && x.get_ref<const std::string&>().size() > max) {
      // Only the start of a long string (its escapes take at most 6 bytes per byte).
      const json head = x.get_ref<const std::string&>().substr(0, max + 1);
      out += head.dump(-1, ' ', false, json::error_handler_t::replace);
    } else {
      out += x.dump(-1, ' ', false, json::error_handler_t::replace);
    }
  };
  put(put, v);
  if (out.size() > max) {
    // Cut at a character boundary: never inside a UTF-8 sequence (continuation bytes 10xxxxxx).
    std::size_t cut = max - 3;
    while (cut > 0 && (static_cast<unsigned char>(out[cut]) & 0xC0) == 0x80) --cut;
    out = out.substr(0, cut) + "...";
  }
  return out;
}

std::string got(const json& v) {
  return " (got " + brief(v) + ")";
}

std::string pointer_token(const std::string& key) {
  std::string out;
  for (const char c : key) {
    if (c == '~')
      out += "~0";
    else if (c == '/')
      out += "~1";
    else if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) {
      const std::string e = json(std::string(1, c)).dump(); // "\n", "\u0001"
      out += e.substr(1, e.size() - 2);
    } else {
      out += c;
    }
  }
  return out;
}

} // namespace actspline::app
