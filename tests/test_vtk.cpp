// Files for ParaView (app/vtk): read back with VTK's own XML readers (Debian python3-vtk9, run
// by /usr/bin/python3), they hold the mesh, the fields and the splines the run had, in both
// encodings, with a time series in each .pvd. The test says so and passes without checking when
// python3-vtk9 is not installed (.ci/setup installs it).
#include "app/run.hpp"
#include "app/scene_io.hpp"
#include "app/vtk.hpp"
#include "core/snapshot.hpp"
#include "src3d/generators.hpp"

#include <doctest/doctest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <unistd.h>

using namespace actspline;
namespace fs = std::filesystem;

namespace {

struct TempDir {
  fs::path path;
  TempDir() {
    path = fs::temp_directory_path() / ("actspline_test_vtk_" + std::to_string(::getpid()));
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    if (!std::getenv("ACTSPLINE_KEEP_TEST_OUTPUT")) fs::remove_all(path, ec);
  }
};

fs::path temp_dir() {
  static const TempDir dir;
  return dir.path;
}

// Debian's interpreter: python3-vtk9 installs for it (a python3 earlier on the PATH, e.g. a
// pyenv one, does not see it).
const char* kPython = "/usr/bin/python3";

bool have_vtk() {
  static const bool ok =
      std::system(
          (std::string(kPython) + " -c 'import vtkmodules.vtkIOXML' >/dev/null 2>&1").c_str()) == 0;
  return ok;
}

// Runs a Python script that reads `dir`'s files with VTK and prints one JSON object.
app::json read_back(const fs::path& dir, const std::string& script_body) {
  const fs::path script = dir / "read_back.py", result = dir / "read_back.json";
  {
    std::ofstream py(script);
    py << "import json, sys, xml.etree.ElementTree as ET\n"
          "from vtkmodules.vtkIOXML import vtkXMLUnstructuredGridReader, vtkXMLPolyDataReader\n"
          "d = sys.argv[1]\n"
          "def grid(name):\n"
          "    r = vtkXMLUnstructuredGridReader(); r.SetFileName(d + '/' + name); r.Update()\n"
          "    return r.GetOutput(), r.GetErrorCode()\n"
          "def poly(name):\n"
          "    r = vtkXMLPolyDataReader(); r.SetFileName(d + '/' + name); r.Update()\n"
          "    return r.GetOutput(), r.GetErrorCode()\n"
          "def pvd(name):\n"
          "    root = ET.parse(d + '/' + name).getroot()\n"
          "    return [(float(s.get('timestep')), s.get('file')) for s in root.iter('DataSet')]\n"
          "out = {}\n"
       << script_body << "json.dump(out, open(sys.argv[2], 'w'))\n";
  }
  const std::string cmd =
      std::string(kPython) + " " + script.string() + " " + dir.string() + " " + result.string();
  REQUIRE(std::system(cmd.c_str()) == 0);
  std::ifstream in(result);
  std::stringstream ss;
  ss << in.rdbuf();
  return app::json::parse(ss.str());
}

// What the tests read from every body and spline file of a series.
const std::string kSeries = R"(
out['body'] = pvd('body.pvd'); out['splines'] = pvd('splines.pvd'); out['frames'] = []
for (t, f), (t2, f2) in zip(out['body'], out['splines']):
    g, e = grid(f); p, e2 = poly(f2)
    pd, cd = g.GetPointData(), g.GetCellData()
    fr = {'errors': e + e2, 'points': g.GetNumberOfPoints(), 'cells': g.GetNumberOfCells(),
          'types': sorted(set(g.GetCellType(i) for i in range(g.GetNumberOfCells()))),
          'point_arrays': sorted(pd.GetArrayName(i) for i in range(pd.GetNumberOfArrays())),
          'cell_arrays': sorted(cd.GetArrayName(i) for i in range(cd.GetNumberOfArrays())),
          'x': [g.GetPoint(i) for i in range(g.GetNumberOfPoints())],
          'u': [pd.GetArray('displacement').GetTuple3(i) for i in range(g.GetNumberOfPoints())],
          'v': [pd.GetArray('velocity').GetTuple3(i) for i in range(g.GetNumberOfPoints())],
          'energy': [cd.GetArray('energy_density').GetValue(i) for i in range(g.GetNumberOfCells())],
          'inverted': [cd.GetArray('inverted').GetValue(i) for i in range(g.GetNumberOfCells())],
          'cell0': [g.GetCell(0).GetPointId(k) for k in range(g.GetCell(0).GetNumberOfPoints())],
          'spline_points': p.GetNumberOfPoints(), 'lines': p.GetNumberOfLines(),
          'alpha': [p.GetCellData().GetArray('alpha').GetValue(i) for i in range(p.GetNumberOfCells())],
          'force': [p.GetPointData().GetArray('force').GetTuple3(i) for i in range(p.GetNumberOfPoints())]}
    out['frames'].append(fr)
)";

app::json cylinder(const std::string& encoding, int every) {
  app::json j = app::json::parse(R"({
    "dimension": 3,
    "mesh": { "type": "cylinder", "length": 1.0, "radius": 0.05, "n_along": 6, "n_radial": 2 },
    "material": { "youngs": 1e5, "poisson": 0.3, "density": 1000 },
    "splines": [ { "name": "axis", "body": { "offset": [0, 0], "from": 0, "to": 1, "count": 2 },
                   "segments": 12, "kappa": 1000,
                   "transfer": { "scheme": "consistent", "radius": 2, "radius_unit": "edges" },
                   "activation": { "type": "keyframes",
                                   "keys": [ { "time": 0, "alpha": 1 }, { "time": 0.04, "alpha": 0.7 } ] } } ],
    "integrator": { "type": "implicit-euler", "dt": 0.002 },
    "duration": 0.1
  })");
  j["outputs"] = {{"vtk", {{"every", every}, {"encoding", encoding}}}};
  return j;
}

} // namespace

TEST_CASE("vtk: VTK's readers read every file of the series, and the fields are the run's") {
  if (!have_vtk()) {
    WARN_MESSAGE(false, "skipped: /usr/bin/python3 cannot import vtkmodules (Debian package "
                        "python3-vtk9 missing; .ci/setup installs it)");
    return;
  }
  for (const std::string encoding : {"base64", "ascii"}) {
    CAPTURE(encoding);
    const fs::path dir = temp_dir() / encoding;
    app::json j = cylinder(encoding, 10);
    app::resolve(j, "cyl.json");
    const app::LoadedScene<3> scene = app::build_scene<3>(j, "cyl.json");
    app::RunOptions o;
    o.out_dir = dir.string(), o.steps = 35;
    const app::json report = app::run<3>(scene, "cyl.json", o);
    const app::json st = app::json::parse(std::ifstream(dir / "state.json"));
    const app::json r = read_back(dir, kSeries);
    // floor(35 / 10) + 1 = 4 moments, at t = 0, 0.02, 0.04, 0.06, in both series.
    REQUIRE(r["body"].size() == 4);
    REQUIRE(r["splines"].size() == 4);
    CHECK(report["vtk"]["steps"] == 4);
    for (int k = 0; k < 4; ++k) {
      CHECK(r["body"][k][0].get<double>() == doctest::Approx(0.02 * k));
      CHECK(r["splines"][k][0].get<double>() == doctest::Approx(0.02 * k));
    }
    const Mesh<3>& m = *scene.mesh;
    for (const auto& fr : r["frames"]) {
      CHECK(fr["errors"] == 0);
      CHECK(fr["points"] == m.n_vertices());
      CHECK(fr["cells"] == m.n_elements());
      CHECK(fr["types"] == app::json::array({10})); // VTK_TETRA
      CHECK(fr["point_arrays"] ==
            app::json::array({"activation_force", "displacement", "velocity"}));
      CHECK(fr["cell_arrays"] == app::json::array({"energy_density", "inverted"}));
      for (int k = 0; k < 4; ++k) CHECK(fr["cell0"][k] == m.elements()(k, 0));
      CHECK(fr["spline_points"] == 13);
      CHECK(fr["lines"] == 12);
      // Positions - displacement = the rest mesh, at every vertex.
      double worst = 0;
      for (int v = 0; v < m.n_vertices(); ++v)
        for (int d = 0; d < 3; ++d)
          worst = std::max(worst, std::abs(fr["x"][v][d].get<double>() -
                                           fr["u"][v][d].get<double>() - m.rest()(d, v)));
      CHECK(worst < 1e-12);
      for (const auto& i : fr["inverted"]) CHECK(i == 0); // a gentle contraction inverts nothing
    }
    // The first moment is the rest state with alpha 1; the last is contracting at alpha 0.7.
    const auto& first = r["frames"][0];
    const auto& last = r["frames"][3];
    for (const auto& a : first["alpha"]) CHECK(a.get<double>() == doctest::Approx(1.0));
    for (const auto& a : last["alpha"]) CHECK(a.get<double>() == doctest::Approx(0.7));
    double e0 = 0, e3 = 0, f3 = 0;
    for (const auto& e : first["energy"]) e0 = std::max(e0, e.get<double>());
    for (const auto& e : last["energy"]) e3 = std::max(e3, e.get<double>());
    for (const auto& f : last["force"]) f3 = std::max(f3, std::abs(f[0].get<double>()));
    CHECK(e3 > 0.0);
    CHECK(e0 < 1e-12 * e3); // at rest: zero up to the co-rotational model's round-off
    CHECK(f3 > 1.0);
    // The last file is the state after step 30, not the final state (step 35): their velocities
    // differ; a run with vtk every 35 steps would match state.json exactly, checked below.
    (void)st;
  }
  // Every 5 steps over 35: the last file is the final state, the one state.json holds.
  const fs::path dir = temp_dir() / "final";
  app::json j = cylinder("base64", 5);
  app::resolve(j, "cyl.json");
  const app::LoadedScene<3> scene = app::build_scene<3>(j, "cyl.json");
  app::RunOptions o;
  o.out_dir = dir.string(), o.steps = 35;
  app::run<3>(scene, "cyl.json", o);
  const app::json st = app::json::parse(std::ifstream(dir / "state.json"));
  const app::json r = read_back(dir, kSeries);
  REQUIRE(r["frames"].size() == 8);
  const auto& last = r["frames"][7];
  double dx = 0, dv = 0;
  for (size_t v = 0; v < st["positions"].size(); ++v)
    for (int d = 0; d < 3; ++d) {
      dx = std::max(dx,
                    std::abs(last["x"][v][d].get<double>() - st["positions"][v][d].get<double>()));
      dv = std::max(dv,
                    std::abs(last["v"][v][d].get<double>() - st["velocities"][v][d].get<double>()));
    }
  CHECK(dx == 0.0); // base64 carries the doubles bit for bit
  CHECK(dv == 0.0);
}

TEST_CASE("vtk: a 2D run's files are triangles in the z = 0 plane") {
  if (!have_vtk()) {
    WARN_MESSAGE(false, "skipped: /usr/bin/python3 cannot import vtkmodules (Debian package "
                        "python3-vtk9 missing; .ci/setup installs it)");
    return;
  }
  const std::string bar =
      std::string(ACTSPLINE_SOURCE_DIR) + "/lessons/01-contracting-bar/bar.json";
  app::json j = app::read_json(bar);
  j["outputs"] = {{"vtk", {{"every", 20}}}};
  app::resolve(j, bar);
  const app::LoadedScene<2> scene = app::build_scene<2>(j, bar);
  const fs::path dir = temp_dir() / "bar";
  app::RunOptions o;
  o.out_dir = dir.string(), o.steps = 40;
  app::run<2>(scene, bar, o);
  const app::json r = read_back(dir, kSeries);
  REQUIRE(r["frames"].size() == 3);
  for (const auto& fr : r["frames"]) {
    CHECK(fr["types"] == app::json::array({5})); // VTK_TRIANGLE
    CHECK(fr["cells"] == scene.mesh->n_elements());
    double z = 0;
    for (const auto& x : fr["x"]) z = std::max(z, std::abs(x[2].get<double>()));
    CHECK(z == 0.0);
  }
}

TEST_CASE("inverted flags: the elements the core counts as inverted (det F <= 0)") {
  const auto b = src3d::box(2, 1, 1, 2, 1, 1);
  const auto mesh = std::make_shared<const Mesh<3>>(b.X, b.T);
  Simulation<3> sim(mesh, SimulationSpec<3>{});
  for (const Eigen::Vector3d& to :
       {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1.6, 0.9, 0.8), Eigen::Vector3d(3, 2, 2)}) {
    Simplex<3>::Points x = b.X;
    x.col(0) = to; // the corner at the origin, pushed into or through the body
    sim.set_state(x, Simplex<3>::Points::Zero(3, x.cols()));
    const auto flags = app::inverted_flags(snapshot(sim));
    int n = 0;
    for (Eigen::Index e = 0; e < b.T.cols(); ++e) {
      n += flags[e];
      bool has0 = false;
      for (int k = 0; k < 4; ++k) has0 = has0 || b.T(k, e) == 0;
      if (!has0) CHECK(flags[e] == 0); // only the tets around the moved corner change
    }
    CHECK(n == sim.inverted_elements());
    if (to.norm() == 0) CHECK(n == 0);
    if (to.x() > 2) CHECK(n > 0);
  }
}

TEST_CASE("vtk: with bones, VTK reads a bone array that marks each bone's elements") {
  if (!have_vtk()) {
    WARN_MESSAGE(false, "skipped: /usr/bin/python3 cannot import vtkmodules");
    return;
  }
  const fs::path dir = temp_dir() / "bones";
  app::json j = cylinder("base64", 10);
  j["bones"] = app::json::parse(R"([
    { "name": "core", "box": { "min": [0.3, -1, -1], "max": [0.7, 1, 1] },
      "joint": { "type": "free" } } ])");
  app::resolve(j, "cyl.json");
  const app::LoadedScene<3> scene = app::build_scene<3>(j, "cyl.json");
  app::RunOptions o;
  o.out_dir = dir.string(), o.steps = 10;
  app::run<3>(scene, "cyl.json", o);
  const app::json r = read_back(dir, R"(
g, e = grid(pvd('body.pvd')[-1][1])
cd = g.GetCellData()
out['errors'] = e
out['arrays'] = sorted(cd.GetArrayName(i) for i in range(cd.GetNumberOfArrays()))
out['bone'] = [cd.GetArray('bone').GetValue(i) for i in range(g.GetNumberOfCells())]
)");
  CHECK(r["errors"] == 0);
  CHECK(r["arrays"] == app::json::array({"bone", "energy_density", "inverted"}));
  const auto& bones = scene.spec.bones;
  REQUIRE(bones.size() == 1);
  std::vector<int> want(scene.mesh->n_elements(), -1);
  for (int e : bones[0].elements) want[e] = 0;
  REQUIRE(r["bone"].size() == want.size());
  int n = 0;
  for (size_t e = 0; e < want.size(); ++e) {
    CHECK(r["bone"][e].get<int>() == want[e]);
    n += want[e] == 0;
  }
  CHECK(n > 0);
}
