#include "app/glyphs.hpp"
#include "app/strict_json.hpp"

#include "app/scene_io.hpp"

#include <cmath>
#include <sstream>

namespace actspline::app {

namespace {

/// A JSON pointer reference token (RFC 6901: ~ -> ~0, / -> ~1).
std::string token(const std::string& key) {
  std::string out;
  for (char c : key) {
    if (c == '~')
      out += "~0";
    else if (c == '/')
      out += "~1";
    else
      out += c;
  }
  return out;
}

} // namespace

src2d::Glyph parse_glyph(const json& j, const std::string& name, const std::string& file,
                         const std::string& ptr) {
  if (!j.is_object())
    throw SceneError(file, ptr, "a glyph must be an object with \"points\"" + got(j));
  for (const auto& [key, value] : j.items())
    if (key != "description" && key != "basis" && key != "points")
      throw SceneError(file, ptr + "/" + token(key),
                       "unknown key; a glyph allows: description, basis, points");
  src2d::Glyph g;
  g.name = name;
  g.basis = src2d::Glyph::Basis::Linear;
  if (j.contains("description") && !j["description"].is_string())
    throw SceneError(file, ptr + "/description", "must be a string" + got(j["description"]));
  if (j.contains("basis")) {
    const json& b = j["basis"];
    if (b == "linear")
      g.basis = src2d::Glyph::Basis::Linear;
    else if (b == "catmull-rom")
      g.basis = src2d::Glyph::Basis::CatmullRom;
    else
      throw SceneError(file, ptr + "/basis", "must be one of: linear, catmull-rom" + got(b));
  }
  if (!j.contains("points")) throw SceneError(file, ptr + "/points", "is required");
  const json& P = j["points"];
  if (!P.is_array() || P.size() < 2)
    throw SceneError(file, ptr + "/points",
                     "must be an array of at least 2 points [x, y] in glyph units" + got(P));
  g.points.resize(2, Eigen::Index(P.size()));
  for (size_t k = 0; k < P.size(); ++k) {
    const std::string pk = ptr + "/points/" + std::to_string(k);
    const json& p = P[k];
    if (!p.is_array() || p.size() != 2 || !p[0].is_number() || !p[1].is_number())
      throw SceneError(file, pk, "must be a point [x, y] of two numbers" + got(p));
    const double x = p[0].get<double>(), y = p[1].get<double>();
    if (!std::isfinite(x) || !std::isfinite(y))
      throw SceneError(file, pk, "must be a point [x, y] of two finite numbers" + got(p));
    g.points.col(Eigen::Index(k)) = Eigen::Vector2d(x, y);
    if (k > 0 && g.points.col(Eigen::Index(k)) == g.points.col(Eigen::Index(k) - 1))
      throw SceneError(file, pk,
                       "must differ from the previous point (a stroke has no zero-length part)" +
                           got(p));
  }
  return g;
}

std::map<std::string, src2d::Glyph> parse_glyphs(const json& doc, const std::string& file) {
  if (!doc.is_object())
    throw SceneError(file, "", "a glyph file must be a JSON object with \"glyphs\"");
  for (const auto& [key, value] : doc.items())
    if (key != "description" && key != "glyphs")
      throw SceneError(file, "/" + token(key),
                       "unknown key; a glyph file allows: description, glyphs");
  if (!doc.contains("glyphs")) throw SceneError(file, "/glyphs", "is required");
  const json& G = doc["glyphs"];
  if (!G.is_object() || G.empty())
    throw SceneError(file, "/glyphs", "must be a non-empty object: name -> glyph" + got(G));
  std::map<std::string, src2d::Glyph> out;
  for (const auto& [name, g] : G.items()) {
    if (name.empty()) throw SceneError(file, "/glyphs/", "a glyph name must not be empty");
    out.emplace(name, parse_glyph(g, name, file, "/glyphs/" + token(name)));
  }
  return out;
}

std::map<std::string, src2d::Glyph> read_glyphs(const std::string& path) {
  return parse_glyphs(read_json(path), path);
}

const src2d::Glyph& find_glyph(const std::map<std::string, src2d::Glyph>& glyphs,
                               const std::string& name, const std::string& file) {
  const auto it = glyphs.find(name);
  if (it != glyphs.end()) return it->second;
  std::string names;
  for (const auto& [k, v] : glyphs) names += (names.empty() ? "" : ", ") + k;
  throw SceneError(file, "/glyphs/" + token(name), "no such glyph; the file has: " + names);
}

} // namespace actspline::app
