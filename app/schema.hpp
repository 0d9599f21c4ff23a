// Parameter descriptions: every scene parameter's name, type, default, unit and allowed range,
// written once and read by the scene validator, its error messages and the docs (`actspline
// params`).
#pragma once

#include <nlohmann/json.hpp>

#include <limits>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace actspline::app {

using nlohmann::json;

/// A bad scene: file, JSON pointer of the field, and what is allowed. what() is the one line.
struct SceneError : std::runtime_error {
  SceneError(const std::string& file, const std::string& pointer, const std::string& message)
      : std::runtime_error(file + ": " + (pointer.empty() ? "" : pointer + ": ") + message),
        pointer(pointer) {}
  std::string pointer; ///< the field ("" for the file as a whole; "--time" for an option)
};

enum class Kind {
  Number,  ///< a finite real number, with a range
  Integer, ///< a whole number, with a range
  Bool,
  String,
  Enum,     ///< one of `choices`
  Numbers,  ///< a number or a non-empty array of numbers, each in range
  Vector,   ///< an array of exactly `dimension` numbers
  Integers, ///< an array of whole numbers in range
  Object,   ///< a nested object described by `object`
  Objects,  ///< an array of objects, each described by `object`
  Matrix,   ///< an array of arrays of numbers (inline vertices / elements)
};

struct Schema;

struct Field {
  std::string key;
  Kind kind = Kind::Number;
  json def;         ///< default; null means: no default (optional unless `required`)
  std::string unit; ///< "" for dimensionless
  double lo = -std::numeric_limits<double>::infinity();
  double hi = std::numeric_limits<double>::infinity();
  bool lo_open = false, hi_open = false; ///< exclusive bounds
  std::vector<std::string> choices;      ///< for Enum
  std::string doc;
  const Schema* object = nullptr; ///< for Object / Objects
  bool required = false;
  int min_items = 0; ///< for arrays
};

/// An object's fields. With a discriminator (e.g. "type"), the allowed fields are the common
/// ones plus those of the variant the discriminator names.
struct Schema {
  std::string name;
  std::vector<Field> fields;
  std::string discriminator;
  std::map<std::string, std::vector<Field>> variants;
  std::map<std::string, std::string> variant_docs;
};

/// Checks `j` against `schema`, fills in defaults, and throws SceneError for the first problem:
/// unknown key, wrong type, value out of range, missing required field. `dimension` sizes
/// Vector fields.
void validate(json& j, const Schema& schema, const std::string& file, const std::string& pointer,
              int dimension);

/// "must be > 0 and <= 1", "one of: a, b", ...: the allowed values of a field, in words.
std::string allowed(const Field& f);

/// Markdown table of every parameter below `schema` (pointer, type, default, unit, allowed, doc).
std::string document(const Schema& schema);

} // namespace actspline::app
