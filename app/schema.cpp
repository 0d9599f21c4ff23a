#include "app/schema.hpp"
#include "app/strict_json.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace actspline::app {

namespace {

// Levenshtein distance (insertions, deletions, substitutions), for "did you mean" hints; keys
// longer than 64 characters are not compared.
std::size_t edit_distance(const std::string& a, const std::string& b) {
  if (a.size() > 64 || b.size() > 64) return SIZE_MAX;
  std::vector<std::size_t> row(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    std::size_t diag = row[0];
    row[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diag + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diag = up;
    }
  }
  return row[b.size()];
}

} // namespace

namespace {

std::string fmt(double v) {
  std::ostringstream os;
  os << v;
  return os.str();
}

std::string kind_name(const Field& f) {
  switch (f.kind) {
  case Kind::Number:
    return "number";
  case Kind::Integer:
    return "integer";
  case Kind::Bool:
    return "boolean";
  case Kind::String:
    return "string";
  case Kind::Enum:
    return "string";
  case Kind::Numbers:
    return "number or array of numbers";
  case Kind::Vector:
    return "array of D numbers";
  case Kind::Integers:
    return "array of integers";
  case Kind::Object:
    return "object";
  case Kind::Objects:
    return "array of objects";
  case Kind::Matrix:
    return "array of arrays";
  }
  return "value";
}

bool in_range(const Field& f, double v) {
  if (f.lo_open ? !(v > f.lo) : !(v >= f.lo)) return false;
  if (f.hi_open ? !(v < f.hi) : !(v <= f.hi)) return false;
  return true;
}

void check_number(const Field& f, const json& v, bool integer, const std::string& file,
                  const std::string& ptr) {
  if (!v.is_number() || (integer && !v.is_number_integer()))
    throw SceneError(file, ptr,
                     std::string("must be ") + (integer ? "an integer" : "a number") +
                         (std::isinf(f.lo) && std::isinf(f.hi) ? "" : allowed(f).substr(7)) +
                         got(v));
  const double x = v.get<double>();
  if (!std::isfinite(x) || !in_range(f, x)) throw SceneError(file, ptr, allowed(f) + got(v));
}

void check_field(const Field& f, json& v, const std::string& file, const std::string& ptr,
                 int dim) {
  switch (f.kind) {
  case Kind::Number:
    check_number(f, v, false, file, ptr);
    return;
  case Kind::Integer:
    check_number(f, v, true, file, ptr);
    return;
  case Kind::Bool:
    if (!v.is_boolean()) throw SceneError(file, ptr, "must be true or false" + got(v));
    return;
  case Kind::String:
    if (!v.is_string()) throw SceneError(file, ptr, "must be a string" + got(v));
    return;
  case Kind::Enum: {
    if (v.is_string())
      for (auto& c : f.choices)
        if (v.get<std::string>() == c) return;
    throw SceneError(file, ptr, allowed(f) + got(v));
  }
  case Kind::Numbers:
    if (v.is_number()) return check_number(f, v, false, file, ptr);
    if (!v.is_array() || v.empty())
      throw SceneError(file, ptr, "must be a number or a non-empty array of numbers" + got(v));
    for (size_t i = 0; i < v.size(); ++i)
      check_number(f, v[i], false, file, ptr + "/" + std::to_string(i));
    return;
  case Kind::Vector:
    if (!v.is_array() || int(v.size()) != dim)
      throw SceneError(file, ptr,
                       "must be an array of " + std::to_string(dim) +
                           " numbers (the scene's dimension)" + got(v));
    for (size_t i = 0; i < v.size(); ++i)
      check_number(f, v[i], false, file, ptr + "/" + std::to_string(i));
    return;
  case Kind::Integers:
    if (!v.is_array() || int(v.size()) < f.min_items)
      throw SceneError(file, ptr,
                       "must be an array of at least " + std::to_string(f.min_items) + " integers" +
                           got(v));
    for (size_t i = 0; i < v.size(); ++i)
      check_number(f, v[i], true, file, ptr + "/" + std::to_string(i));
    return;
  case Kind::Matrix:
    if (!v.is_array() || int(v.size()) < f.min_items)
      throw SceneError(file, ptr,
                       "must be an array of at least " + std::to_string(f.min_items) + " rows" +
                           got(v));
    for (size_t i = 0; i < v.size(); ++i) {
      if (!v[i].is_array())
        throw SceneError(file, ptr + "/" + std::to_string(i), "must be an array" + got(v[i]));
      for (size_t k = 0; k < v[i].size(); ++k)
        if (!v[i][k].is_number() || !std::isfinite(v[i][k].get<double>()))
          throw SceneError(file, ptr + "/" + std::to_string(i) + "/" + std::to_string(k),
                           "must be a finite number" + got(v[i][k]));
    }
    return;
  case Kind::Object:
    if (!v.is_object()) throw SceneError(file, ptr, "must be an object" + got(v));
    validate(v, *f.object, file, ptr, dim);
    return;
  case Kind::Objects:
    if (!v.is_array() || int(v.size()) < f.min_items)
      throw SceneError(file, ptr,
                       "must be an array of at least " + std::to_string(f.min_items) + " objects" +
                           got(v));
    for (size_t i = 0; i < v.size(); ++i) {
      const std::string p = ptr + "/" + std::to_string(i);
      if (!v[i].is_object()) throw SceneError(file, p, "must be an object" + got(v[i]));
      validate(v[i], *f.object, file, p, dim);
    }
    return;
  }
}

} // namespace

std::string allowed(const Field& f) {
  if (f.kind == Kind::Enum) {
    std::string s = "must be one of: ";
    for (size_t i = 0; i < f.choices.size(); ++i) s += (i ? ", " : "") + f.choices[i];
    return s;
  }
  const bool has_lo = !std::isinf(f.lo), has_hi = !std::isinf(f.hi);
  std::string s = "must be";
  if (has_lo) s += std::string(f.lo_open ? " > " : " >= ") + fmt(f.lo);
  if (has_lo && has_hi) s += " and";
  if (has_hi) s += std::string(f.hi_open ? " < " : " <= ") + fmt(f.hi);
  if (!has_lo && !has_hi) s += " finite";
  if (!f.unit.empty()) s += " " + f.unit;
  return s;
}

void validate(json& j, const Schema& schema, const std::string& file, const std::string& ptr,
              int dim) {
  if (!j.is_object()) throw SceneError(file, ptr, "must be an object" + got(j));
  std::vector<const Field*> fields;
  for (auto& f : schema.fields) fields.push_back(&f);
  if (!schema.discriminator.empty()) {
    const std::string dp = ptr + "/" + schema.discriminator;
    std::string choices;
    for (auto& [name, _] : schema.variants) choices += (choices.empty() ? "" : ", ") + name;
    if (!j.contains(schema.discriminator))
      throw SceneError(file, dp, "missing; must be one of: " + choices);
    const json& d = j[schema.discriminator];
    auto it = d.is_string() ? schema.variants.find(d.get<std::string>()) : schema.variants.end();
    if (it == schema.variants.end())
      throw SceneError(file, dp, "must be one of: " + choices + got(d));
    for (auto& f : it->second) fields.push_back(&f);
  }
  for (auto& [key, value] : j.items()) {
    if (!schema.discriminator.empty() && key == schema.discriminator) continue;
    bool known = false;
    for (auto* f : fields) known = known || f->key == key;
    if (!known) {
      std::string keys;
      for (auto* f : fields) keys += (keys.empty() ? "" : ", ") + f->key;
      // A misspelling (at most 2 edits, or a third of the key's length) gets the nearest key.
      std::string nearest;
      std::size_t best = std::max<std::size_t>(2, key.size() / 3) + 1;
      for (auto* f : fields)
        if (const std::size_t d = edit_distance(key, f->key); d < best && d < key.size())
          best = d, nearest = f->key;
      throw SceneError(file, ptr + "/" + pointer_token(key),
                       "unknown key;" + (nearest.empty() ? "" : " did you mean " + nearest + "?") +
                           " allowed here: " + keys);
    }
  }
  for (auto* f : fields) {
    const std::string p = ptr + "/" + f->key;
    if (!j.contains(f->key)) {
      if (f->required) throw SceneError(file, p, "missing (" + kind_name(*f) + " required)");
      if (f->def.is_null()) continue;
      j[f->key] = f->def;
    }
    check_field(*f, j[f->key], file, p, dim);
  }
}

namespace {
void document_rows(const Schema& s, const std::string& prefix, std::ostringstream& os) {
  auto row = [&](const Field& f, const std::string& where) {
    const std::string p = prefix + "/" + f.key;
    std::string def = f.def.is_null() ? (f.required ? "required" : "—") : f.def.dump();
    std::string range;
    if (f.kind == Kind::Enum || f.kind == Kind::Number || f.kind == Kind::Integer ||
        f.kind == Kind::Numbers)
      range = allowed(f).substr(std::string("must be").size());
    os << "| `" << p << "` " << where << "| " << kind_name(f) << " | " << def << " | " << f.unit
       << " | " << range << " | " << f.doc << " |\n";
    if (f.object) {
      const std::string sub = p + (f.kind == Kind::Objects ? "/N" : "");
      document_rows(*f.object, sub, os);
    }
  };
  if (!s.discriminator.empty()) {
    std::string choices;
    for (auto& [name, _] : s.variants) choices += (choices.empty() ? "" : ", ") + name;
    os << "| `" << prefix << "/" << s.discriminator
       << "` | string | required | | one of: " << choices
       << " | selects the variant; its fields are listed with (type = ...) |\n";
  }
  for (auto& f : s.fields) row(f, "");
  for (auto& [name, fields] : s.variants)
    for (auto& f : fields) row(f, "(" + s.discriminator + " = " + name + ") ");
}
} // namespace

std::string document(const Schema& schema) {
  std::ostringstream os;
  os << "| parameter | type | default | unit | allowed | meaning |\n|---|---|---|---|---|---|\n";
  document_rows(schema, "", os);
  return os.str();
}

} // namespace actspline::app
