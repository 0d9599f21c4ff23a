// The `accuracy` bench suite in quick mode: the shape of DIR/accuracy.json and the invariants
// that can fail (finite positive times and errors, a front that is the non-dominated set, orders
// that follow from the rows they name, charts that exist). Never a timing.
#include <doctest/doctest.h>

#include "tests/bench_quick.hpp"

#include <nlohmann/json.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <string>
#include <vector>

using json = nlohmann::json;
namespace fs = std::filesystem;

namespace {

// The output of `actspline bench --quick --only accuracy`, run once for every test case.
const json& quick_output(fs::path* dir_out = nullptr) {
  static const fs::path dir = actspline::test::bench_quick_dir("accuracy");
  static const json out = [] {
    std::ifstream in(dir / "accuracy.json");
    REQUIRE(in.good());
    return json::parse(in);
  }();
  if (dir_out) *dir_out = dir;
  return out;
}

bool finite_positive(const json& v) {
  return v.is_number() && std::isfinite(v.get<double>()) && v.get<double>() > 0;
}

std::map<int, const json*> rows_by_id(const json& out) {
  std::map<int, const json*> m;
  for (const auto& r : out["rows"]) m[r["id"].get<int>()] = &r;
  return m;
}

} // namespace

TEST_CASE("accuracy quick: every row has its settings, a finite positive time and error") {
  const json& out = quick_output();
  CHECK(out["benchmark"] == "accuracy");
  CHECK(out["quick"] == true);
  REQUIRE(out["matched_times"].size() >= 1);
  REQUIRE(out["rows"].is_array());
  REQUIRE(out["rows"].size() >= 4);
  std::set<int> ids;
  for (const auto& r : out["rows"]) {
    INFO(r["label"].get<std::string>());
    CHECK(ids.insert(r["id"].get<int>()).second); // unique ids
    for (const char* k : {"mesh", "integrator", "dt", "newton_iterations", "newton_tolerance",
                          "model", "implicit_splines", "transfer", "radius", "radius_unit"})
      CHECK(r["settings"].contains(k));
    CHECK(finite_positive(r["time_per_simulated_second"]));
    CHECK(finite_positive(r["error"]));
    CHECK(finite_positive(r["final_error"]));
    CHECK(r["displacement_error"]["at"].size() == out["matched_times"].size());
    CHECK(r["length_error"]["at"].size() == out["matched_times"].size());
    for (const auto& e : r["length_error"]["at"]) CHECK((e.is_number() && e.get<double>() >= 0));
    CHECK(r["vertices"].get<int>() > 0);
  }
}

TEST_CASE("accuracy quick: each scene has a lesson default row and a valid reference") {
  const json& out = quick_output();
  REQUIRE(out["scenes"].size() == 2);
  const auto byid = rows_by_id(out);
  for (const auto& s : out["scenes"]) {
    INFO(s["name"].get<std::string>());
    const json& d = s["default"];
    REQUIRE(d.is_object());
    REQUIRE(byid.count(d["id"].get<int>()) == 1);
    const json& row = *byid.at(d["id"].get<int>());
    CHECK(row["is_default"] == true);
    CHECK(row["scene"] == s["name"]);
    // The lesson's own settings, as its scene file gives them.
    std::ifstream lesson(fs::path(ACTSPLINE_SOURCE_DIR) / s["scene"].get<std::string>());
    REQUIRE(lesson.good());
    const json scene = json::parse(lesson);
    CHECK(row["settings"]["integrator"] == scene["integrator"]["type"]);
    CHECK(row["settings"]["dt"].get<double>() == scene["integrator"]["dt"].get<double>());
    CHECK(finite_positive(s["reference"]["time_per_simulated_second"]));
    CHECK(s["reference"]["vertices"].get<int>() >= row["vertices"].get<int>());
  }
  // The bar's fine reference approaches the analytic middle-half strain of lesson 01.
  const json& bar = out["scenes"][0];
  REQUIRE(bar["name"] == "bar");
  CHECK(bar["reference"]["analytic_middle_half_strain"].get<double>() == doctest::Approx(-0.05));
  CHECK(bar["reference"]["middle_half_strain"].back().get<double>() < 0);
}

TEST_CASE("accuracy quick: the front is the non-dominated set of its scene's rows") {
  const json& out = quick_output();
  const auto byid = rows_by_id(out);
  for (const auto& s : out["scenes"]) {
    INFO(s["name"].get<std::string>());
    for (const auto& [front_key, flag, err] :
         {std::tuple{"front", "on_front", "error"},
          std::tuple{"final_front", "on_final_front", "final_error"}}) {
      INFO(front_key);
      // The rows the front is over: the scene's rows that carry the flag.
      std::vector<const json*> members;
      for (const auto& r : out["rows"])
        if (r["scene"] == s["name"] && r[flag].is_boolean()) members.push_back(&r);
      REQUIRE(!members.empty());
      std::set<int> front;
      double last_t = -1;
      for (const auto& id : s[front_key]) {
        REQUIRE(byid.count(id.get<int>()) == 1);
        const json& r = *byid.at(id.get<int>());
        CHECK(r[flag] == true);
        const double t = r["time_per_simulated_second"];
        CHECK(t >= last_t); // sorted by time
        last_t = t;
        front.insert(id.get<int>());
      }
      REQUIRE(!front.empty());
      auto dominates = [&](const json& a, const json& b) {
        const double ta = a["time_per_simulated_second"], tb = b["time_per_simulated_second"];
        const double ea = a[err], eb = b[err];
        return ta <= tb && ea <= eb && (ta < tb || ea < eb);
      };
      for (const json* r : members) {
        const bool on = front.count((*r)["id"].get<int>()) == 1;
        CHECK((*r)[flag] == on);
        bool dominated = false, by_front = false;
        for (const json* q : members)
          if (q != r && dominates(*q, *r)) {
            dominated = true;
            by_front = by_front || front.count((*q)["id"].get<int>()) == 1;
          }
        if (on)
          CHECK_MESSAGE(!dominated, (*r)["label"].get<std::string>());
        else
          CHECK_MESSAGE(by_front, (*r)["label"].get<std::string>());
      }
    }
  }
}

TEST_CASE("accuracy quick: convergence orders follow from the rows they name") {
  const json& out = quick_output();
  const auto byid = rows_by_id(out);
  int checked = 0;
  for (const auto& s : out["scenes"])
    for (const auto& c : s["convergence"]) {
      INFO(s["name"].get<std::string>() << ": " << c["name"].get<std::string>());
      const json::json_pointer value(c["value"].get<std::string>()),
          error(c["error"].get<std::string>());
      std::vector<double> v, e;
      for (const auto& id : c["rows"]) {
        REQUIRE(byid.count(id.get<int>()) == 1);
        const json& r = *byid.at(id.get<int>());
        CHECK(r["scene"] == s["name"]);
        REQUIRE(finite_positive(r[value]));
        REQUIRE(finite_positive(r[error]));
        v.push_back(r[value]);
        e.push_back(r[error]);
      }
      REQUIRE(v.size() >= 2);
      REQUIRE(c["values"].size() == v.size());
      for (size_t i = 0; i < v.size(); ++i) {
        CHECK(c["values"][i].get<double>() == doctest::Approx(v[i]));
        CHECK(c["errors"][i].get<double>() == doctest::Approx(e[i]));
        if (i > 0) CHECK(v[i] < v[i - 1]); // successive refinements
      }
      REQUIRE(c["successive_orders"].size() == v.size() - 1);
      for (size_t i = 0; i + 1 < v.size(); ++i)
        CHECK(c["successive_orders"][i].get<double>() ==
              doctest::Approx(std::log(e[i] / e[i + 1]) / std::log(v[i] / v[i + 1])));
      double mx = 0, my = 0;
      for (size_t i = 0; i < v.size(); ++i) mx += std::log(v[i]), my += std::log(e[i]);
      mx /= double(v.size()), my /= double(v.size());
      double sxy = 0, sxx = 0;
      for (size_t i = 0; i < v.size(); ++i)
        sxy += (std::log(v[i]) - mx) * (std::log(e[i]) - my),
            sxx += (std::log(v[i]) - mx) * (std::log(v[i]) - mx);
      CHECK(c["fitted_order"].get<double>() == doctest::Approx(sxy / sxx));
      ++checked;
    }
  CHECK(checked >= 2); // quick mode still fits an order in dt and one in h
}

TEST_CASE("accuracy quick: the charts exist as PNG files") {
  fs::path dir;
  const json& out = quick_output(&dir);
  REQUIRE(out["charts"].size() >= 2);
  for (const auto& c : out["charts"]) {
    const fs::path p = c.get<std::string>();
    INFO(p.string());
    REQUIRE(fs::exists(p));
    std::ifstream in(p, std::ios::binary);
    char sig[8] = {};
    in.read(sig, 8);
    CHECK(std::string(sig + 1, 3) == "PNG");
  }
  CHECK(fs::exists(dir / "accuracy" / "bar_error_vs_time.png"));
  CHECK(fs::exists(dir / "accuracy" / "snake_error_vs_time.png"));
  CHECK(fs::exists(dir / "bench.json"));
}
