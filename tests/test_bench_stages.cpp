// The `stages` and `skips` benchmark suites: `actspline bench --quick` writes JSON of the
// documented shape whose invariants hold (quartiles ordered, share = spline / step, results
// identical where a skip must not change physics) — never a timing. And the two skips as
// physics: factor reuse of a linear material changes nothing, an inactive spline that is `off`
// exerts no force while a `spring` one does.
#include <doctest/doctest.h>

#include "app/schema.hpp"
#include "core/simulation.hpp"
#include "tests/bench_quick.hpp"
#include "tests/support.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <set>
#include <string>

using namespace actspline;
using json = app::json;
namespace fs = std::filesystem;

namespace {

// The output of `actspline bench --quick --only stages,skips`, run once for every test case.
const fs::path& out_dir() {
  return test::bench_quick_dir("stages,skips");
}

json read(const std::string& name) {
  std::ifstream in(out_dir() / name);
  REQUIRE(in.good());
  return json::parse(in);
}

void check_quartiles(const json& q, const std::string& what) {
  INFO(what);
  REQUIRE(q.is_object());
  const double q1 = q.at("q1"), m = q.at("median"), q3 = q.at("q3");
  CHECK(std::isfinite(q1));
  CHECK(q1 >= 0);
  CHECK(q1 <= m);
  CHECK(m <= q3);
}

} // namespace

TEST_CASE("bench --quick stages: Figure 4 shape, ordered quartiles, share = spline / step") {
  const json j = read("stages.json");
  CHECK(j.at("benchmark") == "stages");
  CHECK(j.at("quick") == true);
  CHECK(j.at("spline_points") == 100);
  const double max_share = j.at("targets").at("max_spline_share"),
               max_ms = j.at("targets").at("max_spline_ms");
  REQUIRE(j.at("configurations").size() >= 2);
  bool all_met = true;
  std::set<int> dimensions;
  for (const json& c : j.at("configurations")) {
    INFO(c.at("name").get<std::string>());
    dimensions.insert(c.at("dimension").get<int>());
    const long steps = c.at("steps");
    CHECK(steps > 0);
    const json& rs = c.at("results");
    REQUIRE(rs.size() >= 5);
    double share_max = 0, spline_max = 0;
    int prev_vertices = 0;
    for (const json& r : rs) {
      CHECK(int(r.at("vertices")) > prev_vertices); // resolutions in increasing order
      prev_vertices = r.at("vertices");
      CHECK(r.at("steps") == steps);
      CHECK(r.at("spline_points") == 100);
      CHECK(int(r.at("neighbourhood").at("min")) <= double(r.at("neighbourhood").at("mean")));
      CHECK(double(r.at("neighbourhood").at("mean")) <= int(r.at("neighbourhood").at("max")));
      check_quartiles(r.at("step_ms"), "step_ms");
      check_quartiles(r.at("spline_ms"), "spline_ms");
      for (auto& [stage, q] : r.at("stage_ms").items()) check_quartiles(q, stage);
      const double step = r.at("step_ms").at("median"), spline = r.at("spline_ms").at("median");
      const double share = r.at("spline_share");
      CHECK(step > 0);
      CHECK(share == doctest::Approx(spline / step).epsilon(1e-12));
      CHECK(share < 1); // the spline stage is part of the step
      CHECK(r.at("meets_share_target") == (share <= max_share));
      CHECK(r.at("meets_time_target") == (spline <= max_ms));
      share_max = std::max(share_max, share), spline_max = std::max(spline_max, spline);
    }
    CHECK(double(c.at("max_spline_share")) == doctest::Approx(share_max));
    CHECK(double(c.at("max_spline_ms")) == doctest::Approx(spline_max));
    all_met = all_met && c.at("meets_share_target") && c.at("meets_time_target");
  }
  CHECK(dimensions == std::set<int>{2, 3}); // the strip, and the paper's tet cylinder
  // The lesson configuration's matrix changes every step: each step's solve either factorises
  // or runs CG preconditioned by an earlier factor, and the first one factorises. The linear
  // one factorises once and reuses it.
  const json& lesson = j.at("configurations")[0].at("results")[0];
  const json& linear = j.at("configurations")[1].at("results")[0];
  const long steps = j.at("configurations")[0].at("steps");
  CHECK(long(lesson.at("solves")) == steps);
  CHECK(long(lesson.at("factorizations")) >= 1);
  CHECK(long(lesson.at("factorizations")) + long(lesson.at("cg_solves")) >= steps);
  CHECK(linear.at("factorizations") == 1);
  CHECK(j.at("meets_targets") == all_met);
  for (const std::string f : {"stages/figure4.png", "stages/spline_share.png"}) {
    INFO(f);
    CHECK(fs::file_size(out_dir() / f) > 1000);
  }
  const json b = read("bench.json");
  CHECK(b.at("suites").contains("stages"));
  CHECK(b.at("suites").contains("skips"));
}

TEST_CASE("bench --quick skips: every skip measured, identical results where required") {
  const json j = read("skips.json");
  CHECK(j.at("benchmark") == "skips");
  std::map<std::string, json> by_name;
  for (const json& s : j.at("skips")) by_name[s.at("name")] = s;
  for (const char* name : {"factor_reuse", "inactive_spline", "no_rigid_world", "no_outputs"}) {
    INFO(name);
    REQUIRE(by_name.count(name) == 1);
    const json& s = by_name[name];
    check_quartiles(s.at("with_skip").at("step_ms"), "with");
    check_quartiles(s.at("without_skip").at("step_ms"), "without");
    const double a = s.at("with_skip").at("step_ms").at("median"),
                 b = s.at("without_skip").at("step_ms").at("median");
    CHECK(double(s.at("ratio")) == doctest::Approx(b / a).epsilon(1e-12));
    CHECK(double(s.at("saving_ms_per_step")) == doctest::Approx(b - a));
    const json& p = s.at("physics");
    if (p.at("must_match")) {
      CHECK(p.at("identical") == true);
      CHECK(double(p.at("max_abs_diff_x")) <= 1e-12);
    }
  }
  // Skips that only leave out work that cannot change a number: bitwise identical.
  CHECK(by_name["factor_reuse"].at("physics").at("bitwise_identical") == true);
  CHECK(by_name["no_rigid_world"].at("physics").at("bitwise_identical") == true);
  CHECK(by_name["no_outputs"].at("physics").at("bitwise_identical") == true);
  CHECK(by_name["factor_reuse"].at("with_skip").at("factorizations") == 1);
  CHECK(by_name["factor_reuse"].at("without_skip").at("factorizations") ==
        by_name["factor_reuse"].at("without_skip").at("steps"));
  // Inactive Off changes eq. 4 physics by design: no force while inactive, and a measurable
  // difference to Spring.
  const json& ip = by_name["inactive_spline"].at("physics");
  CHECK(ip.at("must_match") == false);
  CHECK(double(ip.at("max_spline_force_inactive").at("off")) == 0.0);
  CHECK(double(ip.at("max_spline_force_inactive").at("spring")) > 0.0);
  CHECK(double(ip.at("max_abs_diff_x")) > 0.0);
}

namespace {

// Reports all-zero Jacobian blocks: forces re-assembly and re-factorisation every step.
struct ZeroJacobianField : ForceField<2> {
  const char* name() const override { return "zero"; }
  void add_forces(const Points&, const Points&, Points&) const override {}
  bool add_vertex_jacobians(const Points&, const Points&, std::vector<Mat>&,
                            std::vector<Mat>&) const override {
    return true;
  }
};

SimulationSpec<2> bar_spec(ElasticModel model, bool implicit_splines) {
  SimulationSpec<2> spec;
  spec.material.model = model;
  spec.material.rayleigh_stiffness = 0.01;
  spec.integrator = Integrator::ImplicitEuler;
  spec.implicit_splines = implicit_splines;
  spec.dt = 1e-4;
  SplineSpec<2> s;
  s.name = "centre";
  s.points = test::segment_points<2>(test::Vec<2>(0, 0), test::Vec<2>(1, 0), 30);
  s.bind.scheme = Transfer::Consistent;
  s.bind.radius = 0.1;
  s.bind.radius_in_edges = false;
  s.kappa = 1000;
  s.activation.alpha = Eigen::VectorXd::Constant(1, 0.9);
  spec.splines.push_back(s);
  return spec;
}

} // namespace

TEST_CASE("factor reuse of a linear material equals re-factorising every step") {
  const auto mesh = test::bar<2>(1, 0.1, 0.1, 30, 3);
  const auto spec = bar_spec(ElasticModel::Linear, false);
  auto always = spec;
  always.refactor = SimulationSpec<2>::Refactor::Always;
  Simulation<2> reuse(mesh, spec), refactor(mesh, always);
  refactor.add_force_field(std::make_shared<ZeroJacobianField>());
  const int steps = 50;
  for (int i = 0; i < steps; ++i) reuse.step(), refactor.step();
  CHECK(reuse.timing().factorizations == 1);
  CHECK(refactor.timing().factorizations == steps);
  CHECK(reuse.max_displacement() > 1e-6); // it moved
  CHECK((reuse.x() - refactor.x()).cwiseAbs().maxCoeff() <= 1e-12);
  CHECK((reuse.v() - refactor.v()).cwiseAbs().maxCoeff() <= 1e-12);
  bool listed = false;
  for (const auto& [what, why] : reuse.skipped()) listed = listed || what == "refactorisation";
  CHECK(listed);
}

TEST_CASE("an inactive spline that is off exerts no force, a spring one resists stretching") {
  const auto mesh = test::bar<2>(1, 0.1, 0.1, 30, 3);
  for (bool implicit : {false, true}) {
    INFO("implicit splines: " << implicit);
    auto spec = bar_spec(ElasticModel::Corotational, implicit);
    spec.splines[0].activation.alpha = Eigen::VectorXd::Constant(1, 1.0);
    auto off_spec = spec;
    off_spec.splines[0].inactive = SplineSpec<2>::Inactive::Off;
    Simulation<2> spring(mesh, spec), off(mesh, off_spec);
    // Stretch the bar by 1% along x: a spring at alpha = 1 pulls it back, an off spline does not.
    test::Points<2> x = mesh->rest();
    x.row(0) *= 1.01;
    const test::Points<2> v = test::Points<2>::Zero(2, x.cols());
    spring.set_state(x, v), off.set_state(x, v);
    spring.step(), off.step();
    CHECK(off.splines()[0].active == false);
    CHECK(off.splines()[0].f.cwiseAbs().maxCoeff() == 0.0);
    CHECK(off.activation_forces().cwiseAbs().maxCoeff() == 0.0);
    CHECK(off.splines()[0].inactive_steps == 1);
    CHECK(spring.splines()[0].active == true);
    const test::Points<2> F = spring.activation_forces();
    CHECK(F.cwiseAbs().maxCoeff() > 1.0);
    // The spring contracts the stretched spline: force on the right end points to -x, and the
    // total stays zero (rows of W sum to 1, sum_i f_i = 0).
    CHECK(spring.splines()[0].f(0, spring.splines()[0].f.cols() - 1) < 0);
    CHECK(F.rowwise().sum().norm() <= 1e-9 * F.cwiseAbs().maxCoeff());
    // ... and the two runs differ by design.
    CHECK((spring.x() - off.x()).cwiseAbs().maxCoeff() > 0);
    bool listed = false;
    for (const auto& [what, why] : off.skipped()) listed = listed || what == "inactive_spline";
    CHECK(listed);
  }
}
