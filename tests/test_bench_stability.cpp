// `actspline bench --quick --only stability`: the shape and invariants of DIR/stability.json
// (each row's verdict follows from its measurements, each map has one cell per (dt, stiffness)
// and agrees with its rows), never a timing.
#include <doctest/doctest.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <sys/wait.h>
#include <unistd.h>
#include <utility>

using json = nlohmann::json;

namespace {

json read(const std::string& path) {
  std::ifstream in(path);
  REQUIRE(in.good());
  std::stringstream ss;
  ss << in.rdbuf();
  return json::parse(ss.str());
}

} // namespace

TEST_CASE("bench stability --quick: rows carry verdicts consistent with their measurements") {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("actspline_bench_stability_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  const std::string cmd = std::string("'") + ACTSPLINE_BINARY +
                          "' bench --quick --only stability --source '" + ACTSPLINE_SOURCE_DIR +
                          "' --out '" + dir.string() + "' 2>/dev/null >/dev/null";
  const int status = std::system(cmd.c_str());
  REQUIRE(WIFEXITED(status));
  REQUIRE(WEXITSTATUS(status) == 0);

  const json bench = read((dir / "bench.json").string());
  REQUIRE(bench["suites"].contains("stability"));
  const json s = read((dir / "stability.json").string());
  CHECK(s["benchmark"] == "stability");
  CHECK(s["quick"] == true);
  const json& rows = s["rows"];
  REQUIRE(rows.is_array());
  REQUIRE(rows.size() > 4);
  CHECK(bench["suites"]["stability"]["summary"]["rows"] == rows.size());

  std::set<std::string> integrators, materials, scenarios;
  long stable = 0;
  for (const auto& r : rows) {
    CAPTURE(r.dump());
    for (const char* key : {"scenario",     "integrator",   "material",   "variant",      "dt",
                            "kappa_rel",    "alpha",        "steps",      "steps_run",    "error",
                            "finite",       "energy0",      "energy_max", "energy_bound", "bounded",
                            "inverted_end", "conservative", "stable",     "reasons",      "drift"})
      REQUIRE(r.contains(key));
    integrators.insert(r["integrator"]);
    materials.insert(r["material"]);
    scenarios.insert(r["scenario"]);
    // bounded <=> every sampled energy finite and <= the bound.
    const bool bounded = r["finite"].get<bool>() && r["energy_max"].is_number() &&
                         r["energy_max"].get<double>() <= r["energy_bound"].get<double>();
    CHECK(r["bounded"].get<bool>() == bounded);
    // stable <=> no guard error, bounded, nothing inverted at the end.
    const bool ok = r["error"].is_null() && bounded && r["inverted_end"].get<int>() == 0;
    CHECK(r["stable"].get<bool>() == ok);
    CHECK(r["reasons"].empty() == ok);
    stable += ok;
    // A run stops early only through a guard.
    if (r["error"].is_null())
      CHECK(r["steps_run"] == r["steps"]);
    else
      CHECK(r["steps_run"].get<long>() < r["steps"].get<long>());
    CHECK(r["energy_bound"].get<double>() > 0);
    // The drift is relative for conservative runs, max E / bound otherwise.
    const auto& d = r["drift"];
    CHECK(d["kind"] == (r["conservative"].get<bool>() ? "relative" : "max_over_bound"));
    if (!r["conservative"].get<bool>() && d["value"].is_number())
      CHECK(d["value"].get<double>() ==
            doctest::Approx(r["energy_max"].get<double>() / r["energy_bound"].get<double>()));
  }
  CHECK(bench["suites"]["stability"]["summary"]["stable"] == stable);
  CHECK(integrators.count("symplectic-euler") == 1);
  CHECK(integrators.count("implicit-euler") == 1);
  CHECK(materials == std::set<std::string>{"corotational", "linear", "neo-hookean"});
  for (const char* sc : {"map", "alpha", "poisson", "sliver", "inversion", "noisy", "long"})
    CHECK(scenarios.count(sc) == 1);

  // Maps: one cell per (dt, stiffness), each the verdict of its row; one PNG each.
  const json& maps = s["maps"];
  REQUIRE(maps.size() >= 4);
  for (const auto& m : maps) {
    CAPTURE(m["png"].get<std::string>());
    const size_t n = m["dt"].size() * m["kappa_rel"].size();
    REQUIRE(m["cells"].size() == n);
    std::set<std::pair<double, double>> seen;
    for (const auto& c : m["cells"]) {
      seen.insert({c["dt"].get<double>(), c["kappa_rel"].get<double>()});
      const json& r = rows.at(c["row"].get<size_t>());
      CHECK(r["scenario"] == "map");
      CHECK(r["integrator"] == m["integrator"]);
      CHECK(r["material"] == m["material"]);
      CHECK(r["variant"] == m["variant"]);
      CHECK(r["dt"] == c["dt"]);
      CHECK(r["kappa_rel"] == c["kappa_rel"]);
      CHECK(r["stable"] == c["stable"]);
    }
    CHECK(seen.size() == n);
    const std::string png = m["png"];
    CHECK(std::filesystem::exists(png));
    CHECK(std::filesystem::file_size(png) > 1000);
  }
  std::filesystem::remove_all(dir);
}
