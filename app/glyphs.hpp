// Glyph files: single-stroke letter centrelines as data (lessons/03-sca-snakes/glyphs.json).
//
// Format (a JSON object):
//   {
//     "description": "...",                       optional, any string
//     "glyphs": {                                  required, non-empty object: name -> glyph
//       "S": {
//         "description": "...",                   optional
//         "basis": "linear" | "catmull-rom",      optional, default "linear": points are the
//                                                 polyline, or control points of a Catmull-Rom
//                                                 curve through them
//         "points": [[x, y], ...]                 required, >= 2 points in glyph units, no two
//                                                 consecutive points equal; the stroke runs from
//                                                 the body's tail to its head
//       }, ...
//     }
//   }
// Glyph units are arbitrary: a pose controller scales the stroke to the body's centreline length.
// Every error is one line: "FILE: /json/pointer: what is allowed (got ...)".
#pragma once

#include "app/schema.hpp"
#include "src2d/letters.hpp"

#include <map>
#include <string>

namespace actspline::app {

/// Parses one glyph object found at `pointer` of `file`. Throws SceneError.
src2d::Glyph parse_glyph(const json& j, const std::string& name, const std::string& file,
                         const std::string& pointer);

/// Parses a whole glyph document (see the format above). Throws SceneError.
std::map<std::string, src2d::Glyph> parse_glyphs(const json& doc, const std::string& file);

/// Reads and parses a glyph file. Throws SceneError (a missing file or a JSON syntax error too).
std::map<std::string, src2d::Glyph> read_glyphs(const std::string& path);

/// The glyph `name` of a glyph map read from `file`; SceneError listing the glyphs it has.
const src2d::Glyph& find_glyph(const std::map<std::string, src2d::Glyph>& glyphs,
                               const std::string& name, const std::string& file);

} // namespace actspline::app
