#include "app/scene_io.hpp"
#include "app/strict_json.hpp"
#include "core/text.hpp"

#include "app/letters.hpp"
#include "app/resources.hpp"
#include "app/scene_schema.hpp"
#include "core/gmsh.hpp"
#include "src2d/generators.hpp"
#include "src2d/rigid_world.hpp"
#include "src3d/arm.hpp"
#include "src3d/arm_control.hpp"
#include "src3d/generators.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iomanip>
#include <sstream>

namespace actspline::app {

json read_json(const std::string& path) {
  std::error_code ec;
  const auto st = std::filesystem::status(path, ec);
  if (!ec && std::filesystem::is_directory(st)) {
    // A lesson's folder given for its scene: name the scenes in it.
    std::vector<std::string> scenes;
    for (const auto& entry : std::filesystem::directory_iterator(path, ec))
      if (entry.path().extension() == ".json") scenes.push_back(entry.path().string());
    std::sort(scenes.begin(), scenes.end());
    std::string hint = "give a scene file";
    for (size_t i = 0; i < scenes.size() && i < 3; ++i)
      hint += (i == 0 ? ", e.g. " : " or ") + scenes[i];
    throw SceneError(path, "", "is a directory, not a scene file; " + hint);
  }
  if (!ec && std::filesystem::exists(st) && !std::filesystem::is_regular_file(st))
    throw SceneError(path, "", "not a regular file (a FIFO or device); give a scene file");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw SceneError(path, "", "cannot open the file");
  std::stringstream ss;
  ss << in.rdbuf();
  return parse_json_strictly(ss.str(), path);
}

json load_scene(const std::string& file, const std::vector<std::string>& sets,
                std::uint64_t max_memory, int& dim) {
  json j = read_json(file);
  apply_overrides(j, sets, file);
  dim = resolve(j, file);
  check_resources(estimate_resources(j, dim, file),
                  max_memory > 0 ? max_memory : default_memory_limit(), file);
  return j;
}

void apply_overrides(json& scene, const std::vector<std::string>& sets, const std::string& file) {
  for (const auto& s : sets) {
    const auto eq = s.find('=');
    if (eq == std::string::npos || s.empty() || s[0] != '/')
      throw std::runtime_error("--set " + printable(s) + ": expected /json/pointer=value");
    const std::string ptr = s.substr(0, eq), text = s.substr(eq + 1);
    // The argument as a message shows it: quoted, escaped, invalid UTF-8 replaced.
    std::string shown = json(s).dump(-1, ' ', false, json::error_handler_t::replace);
    if (shown.size() > 60) shown = shown.substr(0, 57) + "...";
    try {
      (void)json(s).dump(); // throws on invalid UTF-8
    } catch (const json::type_error&) {
      throw std::runtime_error("--set " + shown + ": not valid UTF-8 text");
    }
    json value;
    try {
      value = parse_json_strictly(text, "--set " + shown, true);
    } catch (const JsonSyntaxError& e) {
      if (e.literal) throw; // NaN, Infinity
      value = text;         // a bare word is a string
    }
    // An array index past the end would make nlohmann fill the gap with nulls, and validation
    // would then blame an entry the user never named: say which index and how many there are.
    // Where the pointer leaves the scene, nlohmann creates what is missing, and a number makes
    // an array of that many entries (/a/44444444444 tried to allocate 330 GB: found by
    // tests/fuzz/fuzz_scene): an index must name an entry of an array that exists.
    const json* node = &scene;
    std::string at; // the pointer so far, escaped for messages (one line whatever the tokens)
    for (std::size_t pos = 1; pos <= ptr.size();) {
      const std::size_t next = std::min(ptr.find('/', pos), ptr.size());
      std::string token = ptr.substr(pos, next - pos); // RFC 6901: ~1 is '/', ~0 is '~'
      for (std::size_t t = token.find('~'); t != std::string::npos; t = token.find('~', t + 1))
        if (t + 1 < token.size() && (token[t + 1] == '0' || token[t + 1] == '1'))
          token.replace(t, 2, token[t + 1] == '1' ? "/" : "~");
      const std::string here = at + "/" + pointer_token(token);
      // An index: digits only; more than 15 of them is past the end of any array.
      const bool index =
          !token.empty() && token.find_first_not_of("0123456789") == std::string::npos;
      const bool missing = !node || node->is_null(); // nlohmann creates what is missing
      if (missing && index)
        throw SceneError(file, here,
                         "--set: " + (at.empty() ? std::string("/") : at) +
                             " does not exist, so index " + brief(json(token), 20) +
                             " names nothing; an index must name an entry of an existing array");
      if (!missing && !node->is_object() && !node->is_array())
        throw SceneError(file, here,
                         "--set: " + at + " is a " + node->type_name() +
                             ", not an object or array, so it has no " + brief(json(token), 20));
      if (!missing && node->is_array() && !index && token != "-")
        throw SceneError(file, here,
                         "--set: " + at + " is an array of " + std::to_string(node->size()) +
                             (node->size() == 1 ? " entry" : " entries") +
                             ": give an index, or - to append");
      const std::size_t k = index && token.size() <= 15 ? std::stoul(token) : SIZE_MAX;
      if (!missing && node->is_array() && index && k >= node->size())
        throw SceneError(file, here,
                         "--set: index " + token + " is past the end of " + at + " (it has " +
                             std::to_string(node->size()) +
                             (node->size() == 1 ? " entry)" : " entries)"));
      node = missing                                      ? nullptr
             : node->is_object() && node->contains(token) ? &(*node)[token]
             : node->is_array() && index                  ? &(*node)[k]
                                                          : nullptr;
      at = here;
      pos = next + 1;
    }
    try {
      scene[json::json_pointer(ptr)] = value;
    } catch (const json::exception&) {
      // Named by the escaped pointer (the raw one may hold control characters: a fuzz finding).
      throw SceneError(file, at,
                       "--set: not a JSON pointer this scene can take (RFC 6901: tokens separated "
                       "by '/', '~' only as ~0 or ~1)");
    }
  }
}

int resolve(json& scene, const std::string& file) {
  if (!scene.is_object()) throw SceneError(file, "", "a scene must be a JSON object");
  // The dimension sizes vectors everywhere else, so check it first.
  int dim = 2;
  if (scene.contains("dimension")) {
    const json& d = scene["dimension"];
    if (!d.is_number_integer() || (d.get<int>() != 2 && d.get<int>() != 3))
      throw SceneError(file, "/dimension", "must be 2 or 3 (got " + brief(d) + ")");
    dim = d.get<int>();
  }
  validate(scene, scene_schema(), file, "", dim);
  return dim;
}

namespace {

template <int D> using Vec = typename Simplex<D>::Vec;
template <int D> using Points = typename Simplex<D>::Points;

template <int D> Vec<D> vec(const json& j) {
  Vec<D> v;
  for (int d = 0; d < D; ++d) v[d] = j[d].get<double>();
  return v;
}

// The generated body's frame: (u along, w across) -> rest point; empty for inline/file meshes.
template <int D> struct Frame { std::function<Vec<D>(double, const Eigen::Vector2d&)> point; };

template <int D>
std::shared_ptr<const Mesh<D>> make_mesh(const json& m, const std::string& file, Frame<D>& frame,
                                         MeshInfo& info) {
  const std::string type = m["type"];
  info.generator = type;
  const auto t0 = std::chrono::steady_clock::now();
  Points<D> X;
  typename Simplex<D>::Elements T;
  const bool generated3 = type == "box" || type == "cylinder" || type == "arm";
  const bool generated2 = type == "rectangle" || type == "capsule" || type == "snake";
  if ((D == 2 && generated3) || (D == 3 && generated2))
    throw SceneError(file, "/mesh/type",
                     "'" + type + "' makes a " + (generated3 ? "3D" : "2D") +
                         " mesh, but the scene's dimension is " + std::to_string(D));
  try {
    if constexpr (D == 2) {
      src2d::TriMesh tm;
      src2d::BodyFrame2 bf;
      if (type == "rectangle") {
        tm = src2d::rectangle(m["length"], m["height"], m["nx"], m["ny"]);
        bf = src2d::rectangle_frame(m["length"], m["height"]);
      } else if (type == "capsule") {
        tm = src2d::capsule(m["length"], m["radius"], m["nx"], m["ny"]);
        bf = src2d::capsule_frame(m["length"], m["radius"]);
      } else if (type == "snake") {
        src2d::SnakeShape sh;
        sh.length = m["length"], sh.width = m["width"], sh.head_length = m["head_length"];
        sh.tail_length = m["tail_length"], sh.tip_width = m["tip_width"];
        tm = src2d::snake(sh, m["n_along"], m["n_across"]);
        bf = src2d::snake_frame(sh);
      }
      if (generated2) {
        X = tm.X, T = tm.T;
        frame.point = [bf](double u, const Eigen::Vector2d& w) { return bf.point(u, w[0]); };
      }
    } else {
      src3d::TetMesh tm;
      src3d::BodyFrame3 bf;
      if (type == "box") {
        tm = src3d::box(m["lx"], m["ly"], m["lz"], m["nx"], m["ny"], m["nz"]);
        bf = src3d::box_frame(m["lx"], m["ly"], m["lz"]);
      } else if (type == "cylinder") {
        tm = src3d::cylinder(m["length"], m["radius"], m["n_along"], m["n_radial"]);
        bf = src3d::cylinder_frame(m["length"], m["radius"]);
      } else if (type == "arm") {
        src3d::ArmShape shape;
        shape.size = m["size"], shape.torso_size = m["torso_size"];
        shape.bone_size = m["bone_size"], shape.optimize_threshold = m["optimize_threshold"];
        const src3d::ArmMesh am =
            src3d::arm(shape, m["cache"].get<bool>() ? src3d::default_cache_dir() : "");
        tm = am.mesh;
        info.region = am.region;
        info.from_cache = am.from_cache;
        info.cache_file = am.cache_file;
      }
      if (type == "arm") {
        X = tm.X, T = tm.T;
      } else if (generated3) {
        X = tm.X, T = tm.T;
        frame.point = [bf](double u, const Eigen::Vector2d& w) { return bf.point(u, w[0], w[1]); };
      }
    }
  } catch (const Error& e) {
    throw SceneError(file, "/mesh", e.what());
  }
  if (type == "inline") {
    const json &V = m["vertices"], &E = m["elements"];
    X.resize(D, V.size());
    for (size_t i = 0; i < V.size(); ++i) {
      if (int(V[i].size()) != D)
        throw SceneError(file, "/mesh/vertices/" + std::to_string(i),
                         "must have " + std::to_string(D) + " coordinates (got " + brief(V[i]) +
                             ")");
      X.col(i) = vec<D>(V[i]);
    }
    T.resize(D + 1, E.size());
    for (size_t e = 0; e < E.size(); ++e) {
      const std::string p = "/mesh/elements/" + std::to_string(e);
      if (int(E[e].size()) != D + 1)
        throw SceneError(file, p,
                         "must list " + std::to_string(D + 1) + " vertex indices (got " +
                             brief(E[e]) + ")");
      for (int k = 0; k <= D; ++k) {
        const json& v = E[e][k];
        if (!v.is_number_integer() || v.get<long>() < 0 || v.get<long>() >= long(V.size()))
          throw SceneError(file, p + "/" + std::to_string(k),
                           "must be a vertex index from 0 to " + std::to_string(V.size() - 1) +
                               " (got " + brief(v) + ")");
        T(k, e) = v.get<int>();
      }
    }
  } else if (type == "file") {
    namespace fs = std::filesystem;
    const fs::path p = fs::path(file).parent_path() / m["path"].get<std::string>();
    try {
      auto g = read_gmsh<D>(p.string());
      X = g.X, T = g.T;
      info.region = g.region;
      info.skipped = {g.skipped[0], g.skipped[1], g.skipped[2]};
    } catch (const Error& e) {
      throw SceneError(file, "/mesh/path", e.what());
    }
  }
  info.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (info.region.empty()) info.region.assign(size_t(T.cols()), 0);
  if constexpr (D == 3) {
    const src3d::TetQuality q = src3d::tet_quality(src3d::TetMesh{X, T});
    info.has_quality = true;
    info.min_dihedral = q.min_dihedral, info.p01_dihedral = q.p01_dihedral;
    info.max_dihedral = q.max_dihedral, info.worst_radius_ratio = q.worst_radius_ratio;
    info.worst_tet = q.worst_tet;
  }
  try {
    return std::make_shared<const Mesh<D>>(std::move(X), std::move(T));
  } catch (const ElementError& e) {
    throw SceneError(
        file, type == "inline" ? "/mesh/elements/" + std::to_string(e.element) : "/mesh", e.what());
  } catch (const Error& e) {
    throw SceneError(file, "/mesh", e.what());
  }
}

// Vertices chosen by a pin or load entry: exactly one of vertices, box, side.
template <int D>
std::vector<int> select(const json& s, const Mesh<D>& mesh, const std::string& file,
                        const std::string& ptr) {
  const int given = s.contains("vertices") + s.contains("box") + s.contains("side");
  if (given != 1)
    throw SceneError(
        file, ptr, "give exactly one of vertices, box or side (got " + std::to_string(given) + ")");
  std::vector<int> out;
  const auto& X = mesh.rest();
  if (s.contains("vertices")) {
    const json& v = s["vertices"];
    for (size_t i = 0; i < v.size(); ++i) {
      const long j = v[i].get<long>();
      if (j < 0 || j >= mesh.n_vertices())
        throw SceneError(file, ptr + "/vertices/" + std::to_string(i),
                         "must be a vertex index from 0 to " +
                             std::to_string(mesh.n_vertices() - 1) + " (got " + std::to_string(j) +
                             ")");
      out.push_back(int(j));
    }
  } else if (s.contains("box")) {
    const Vec<D> lo = vec<D>(s["box"]["min"]), hi = vec<D>(s["box"]["max"]);
    for (int j = 0; j < mesh.n_vertices(); ++j)
      if ((X.col(j).array() >= lo.array()).all() && (X.col(j).array() <= hi.array()).all())
        out.push_back(j);
  } else {
    const std::string side = s["side"];
    const int axis = (side == "left" || side == "right")   ? 0
                     : (side == "bottom" || side == "top") ? 1
                                                           : 2;
    if (axis >= D) throw SceneError(file, ptr + "/side", "'" + side + "' needs a 3D scene");
    const bool low = side == "left" || side == "bottom" || side == "back";
    const double target = low ? mesh.lower()[axis] : mesh.upper()[axis];
    const double tol = 1e-9 * (mesh.upper() - mesh.lower()).norm();
    for (int j = 0; j < mesh.n_vertices(); ++j)
      if (std::abs(X(axis, j) - target) <= tol) out.push_back(j);
  }
  if (out.empty()) throw SceneError(file, ptr, "selects no vertex");
  return out;
}

Eigen::VectorXd numbers(const json& j) {
  if (j.is_number()) return Eigen::VectorXd::Constant(1, j.get<double>());
  Eigen::VectorXd v(j.size());
  for (size_t i = 0; i < j.size(); ++i) v[i] = j[i].get<double>();
  return v;
}

Activation make_activation(const json& a, const std::string& file, const std::string& ptr) {
  Activation act;
  const std::string type = a["type"];
  if (type == "constant") {
    act.kind = Activation::Kind::Constant;
    act.alpha = numbers(a["alpha"]);
  } else if (type == "keyframes") {
    act.kind = Activation::Kind::Keyframes;
    double last = -1;
    for (size_t i = 0; i < a["keys"].size(); ++i) {
      const json& k = a["keys"][i];
      const double t = k["time"];
      if (!(t > last))
        throw SceneError(file, ptr + "/keys/" + std::to_string(i) + "/time",
                         "keys must be sorted by strictly increasing time (got " +
                             std::to_string(t) + " after " + std::to_string(last) + ")");
      last = t;
      act.keys.push_back({t, numbers(k["alpha"])});
    }
  } else {
    act.kind = Activation::Kind::Wave;
    act.amplitude = a["amplitude"], act.wavelength = a["wavelength"];
    act.frequency = a["frequency"], act.phase = a["phase"];
  }
  return act;
}

// The control points of spline entry `s`: given, or placed in the body frame of a generated mesh.
template <int D>
std::vector<Vec<D>> spline_controls(const json& s, const Frame<D>& frame, const std::string& file,
                                    const std::string& ptr) {
  std::vector<Vec<D>> cps;
  if (s.contains("control_points") == s.contains("body"))
    throw SceneError(file, ptr, "give exactly one of control_points or body");
  if (s.contains("control_points")) {
    for (size_t k = 0; k < s["control_points"].size(); ++k) {
      const json& c = s["control_points"][k];
      if (int(c.size()) != D)
        throw SceneError(file, ptr + "/control_points/" + std::to_string(k),
                         "must have " + std::to_string(D) + " coordinates (got " + brief(c) + ")");
      cps.push_back(vec<D>(c));
    }
  } else {
    if (!frame.point)
      throw SceneError(file, ptr + "/body",
                       "needs a generated mesh (rectangle, capsule, snake, box or cylinder); give "
                       "control_points for inline and file meshes");
    const json& b = s["body"];
    Eigen::Vector2d w = Eigen::Vector2d::Zero();
    const Eigen::VectorXd off = numbers(b["offset"]);
    if (off.size() != D - 1)
      throw SceneError(file, ptr + "/body/offset",
                       D == 2 ? "must be one number in [-1, 1] in 2D"
                              : "must be [w1, w2], two numbers in [-1, 1], in 3D");
    w.head(D - 1) = off;
    const double u0 = b["from"], u1 = b["to"];
    if (!(u1 > u0)) throw SceneError(file, ptr + "/body/to", "must be > from");
    const int K = b["count"];
    for (int k = 0; k < K; ++k) cps.push_back(frame.point(u0 + (u1 - u0) * k / (K - 1), w));
  }
  return cps;
}

std::string g(double v) {
  std::ostringstream os;
  os << v;
  return os.str();
}

// [width, height] of an output image: width 64..20000, height 0 (automatic, when allowed) or
// 64..20000.
void read_size(const json& o, const std::string& file, const std::string& ptr, bool auto_height,
               int& width, int& height) {
  const json& s = o["size"];
  if (s.size() != 2)
    throw SceneError(file, ptr + "/size",
                     "must be [width, height] (got " + std::to_string(s.size()) + " numbers)");
  const int w = s[0], h = s[1];
  if (w < 64)
    throw SceneError(file, ptr + "/size/0",
                     "width must be >= 64 and <= 20000 px (got " + std::to_string(w) + ")");
  if ((h != 0 || !auto_height) && h < 64)
    throw SceneError(file, ptr + "/size/1",
                     std::string("height must be ") + (auto_height ? "0 (automatic) or " : "") +
                         ">= 64 and <= 20000 px (got " + std::to_string(h) + ")");
  width = w, height = h;
}

// A camera object (resolved): every field present for the outputs' camera; a figure's own
// camera takes the missing ones from `base`.
CameraSpec read_camera(const json& c, const CameraSpec& base) {
  CameraSpec cam = base;
  if (c.contains("azimuth")) cam.azimuth = c["azimuth"];
  if (c.contains("elevation")) cam.elevation = c["elevation"];
  if (c.contains("distance")) cam.distance = c["distance"];
  if (c.contains("projection")) cam.projection = c["projection"];
  if (c.contains("up")) cam.up = c["up"];
  if (c.contains("fov")) cam.fov = c["fov"];
  return cam;
}

// Moments given as one time or a list, each <= the scene's duration.
std::vector<double> read_times(const json& f, const std::string& ptr, double duration, double dt,
                               const std::string& file) {
  std::vector<double> out;
  const Eigen::VectorXd t = numbers(f["times"]);
  for (Eigen::Index k = 0; k < t.size(); ++k) {
    if (t[k] > duration + 0.5 * dt)
      throw SceneError(
          file, ptr + "/times" + (f["times"].is_array() ? "/" + std::to_string(k) : ""),
          "must be <= the scene's duration " + g(duration) + " s (got " + g(t[k]) + ")");
    out.push_back(t[k]);
  }
  return out;
}

template <int D> void read_outputs(const json& o, LoadedScene<D>& sc, const std::string& file) {
  Outputs& out = sc.outputs;
  out.state = o["state"];
  out.series_every = o["series_every"];
  const std::string base = "/outputs";
  out.camera = read_camera(o["camera"], CameraSpec{});
  {
    const json& v = o["view"];
    ViewSpec& view = out.view;
    view.look = v["look"], view.opacity = v["opacity"], view.feature_angle = v["feature_angle"];
    if (v.contains("section")) {
      const std::string ptr = base + "/view/section";
      if constexpr (D != 3)
        throw SceneError(file, ptr, "a section view needs a 3D scene (this one is 2D)");
      const json& sec = v["section"];
      if (sec.contains("point")) {
        view.cut_point_set = true;
        for (int k = 0; k < 3; ++k) view.cut_point[k] = sec["point"][k];
      }
      if (sec.contains("normal")) {
        double n2 = 0;
        for (int k = 0; k < 3; ++k)
          view.cut_normal[k] = sec["normal"][k], n2 += std::pow(sec["normal"][k].get<double>(), 2);
        if (!(n2 > 0)) throw SceneError(file, ptr + "/normal", "must not be zero (any length > 0)");
      }
    }
    if constexpr (D != 3)
      if (view.look == "section")
        throw SceneError(file, base + "/view/look", "section needs a 3D scene (this one is 2D)");
  }
  for (size_t i = 0; i < o["figures"].size(); ++i) {
    const json& f = o["figures"][i];
    const std::string ptr = base + "/figures/" + std::to_string(i);
    FigureOutput fo;
    fo.stage = f["stage"], fo.format = f["format"];
    read_size(f, file, ptr, true, fo.width, fo.height);
    if (f.contains("window")) {
      if constexpr (D != 2)
        throw SceneError(file, ptr + "/window",
                         "a window is for 2D scenes; in 3D set the camera (distance zooms)");
      const Eigen::VectorXd w = numbers(f["window"]);
      if (w.size() != 4 || !(w[2] > w[0] && w[3] > w[1]))
        throw SceneError(file, ptr + "/window", "must be [x0, y0, x1, y1] with x1 > x0, y1 > y0");
      fo.window = {w[0], w[1], w[2], w[3]};
    }
    if (f.contains("view")) fo.look = f["view"];
    if constexpr (D != 3)
      if (fo.look == "section")
        throw SceneError(file, ptr + "/view", "section needs a 3D scene (this one is 2D)");
    if (f.contains("camera"))
      fo.own_camera = true, fo.camera = read_camera(f["camera"], out.camera);
    fo.times = read_times(f, ptr, sc.duration, sc.spec.dt, file);
    out.figures.push_back(std::move(fo));
  }
  if (o.contains("frames")) {
    const json& f = o["frames"];
    const std::string ptr = base + "/frames";
    FrameOutput& fr = out.frames;
    fr.every = f["every"], fr.stage = f["stage"], fr.format = f["format"], fr.fps = f["fps"];
    read_size(f, file, ptr, true, fr.width, fr.height);
    const bool png = fr.format == "png";
    fr.video = f.value("video", png ? "mp4" : "none");
    fr.flipbook = f.value("flipbook", png);
    if (f.contains("view")) fr.look = f["view"];
    if constexpr (D != 3)
      if (fr.look == "section")
        throw SceneError(file, ptr + "/view", "section needs a 3D scene (this one is 2D)");
    if (!png && fr.video != "none")
      throw SceneError(file, ptr + "/video",
                       "a video is made from PNG frames: set format to png, or video to none");
    if (!png && fr.flipbook)
      throw SceneError(file, ptr + "/flipbook",
                       "a flipbook embeds PNG frames: set format to png, or flipbook to false");
  }
  if (o.contains("timelapse")) {
    const json& f = o["timelapse"];
    TimelapseOutput& tl = out.timelapse;
    tl.every_s = f["every_s"], tl.format = f["format"];
    tl.stage = f["stage"] == "forces" || f["stage"] == "b" ? "forces" : "update";
    read_size(f, file, base + "/timelapse", true, tl.width, tl.height);
  }
  if (o.contains("charts")) {
    const json& f = o["charts"];
    ChartOutput& ch = out.charts;
    ch.every = f["every"], ch.format = f["format"];
    ch.lengths = f["lengths"], ch.energies = f["energies"], ch.momentum = f["momentum"];
    ch.joints = f["joints"], ch.alphas = f["alphas"];
    if (f.contains("strain_reference")) {
      const Eigen::VectorXd v = numbers(f["strain_reference"]);
      ch.strain_reference.assign(v.data(), v.data() + v.size());
    }
    read_size(f, file, base + "/charts", false, ch.width, ch.height);
  }
  if (o.contains("figure1")) {
    const json& f = o["figure1"];
    const std::string ptr = base + "/figure1";
    Figure1Output& f1 = out.figure1;
    f1.look = f["view"], f1.format = f["format"];
    read_size(f, file, ptr, true, f1.width, f1.height);
    f1.times = read_times(f, ptr, sc.duration, sc.spec.dt, file);
    if (f1.times.size() < 2)
      throw SceneError(file, ptr + "/times",
                       "must list two or more moments (got " + std::to_string(f1.times.size()) +
                           ")");
  }
  if (o.contains("vtk")) {
    const json& f = o["vtk"];
    out.vtk.every = f["every"], out.vtk.encoding = f["encoding"];
  }
}

} // namespace

namespace {

src2d::RigidWorldSpec rigid_spec(const json& r, const std::string& file) {
  src2d::RigidWorldSpec spec;
  constexpr double deg = 3.14159265358979323846 / 180;
  if (r.contains("arena") && !r["arena"].is_null()) {
    const json& a = r["arena"];
    spec.arena.enabled = true;
    spec.arena.lower = vec<2>(a["min"]), spec.arena.upper = vec<2>(a["max"]);
    spec.arena.thickness = a["thickness"];
    if (!(spec.arena.lower.array() < spec.arena.upper.array()).all())
      throw SceneError(file, "/rigid/arena/max", "must be above and right of min");
  }
  for (size_t i = 0; i < r["bodies"].size(); ++i) {
    const json& b = r["bodies"][i];
    src2d::RigidBodySpec rb;
    rb.name = b.contains("name") ? b["name"].get<std::string>() : "body " + std::to_string(i);
    const std::string shape = b["shape"];
    rb.shape = shape == "circle"    ? src2d::RigidBodySpec::Shape::Circle
               : shape == "polygon" ? src2d::RigidBodySpec::Shape::Polygon
               : shape == "edge"    ? src2d::RigidBodySpec::Shape::Edge
                                    : src2d::RigidBodySpec::Shape::Box;
    rb.dynamic = b["dynamic"];
    rb.position = vec<2>(b["position"]);
    rb.angle = b["angle"].get<double>() * deg;
    if (b.contains("size")) rb.size = vec<2>(b["size"]);
    if (b.contains("radius")) rb.radius = b["radius"];
    if (b.contains("vertices"))
      for (const auto& v : b["vertices"]) {
        if (v.size() != 2)
          throw SceneError(file, "/rigid/bodies/" + std::to_string(i) + "/vertices",
                           "each vertex is [x, y]");
        rb.vertices.emplace_back(v[0].get<double>(), v[1].get<double>());
      }
    rb.density = b["density"];
    if (b.contains("velocity")) rb.velocity = vec<2>(b["velocity"]);
    rb.ground_friction = b["ground_friction"];
    rb.linear_damping = b["linear_damping"], rb.angular_damping = b["angular_damping"];
    rb.friction = b["friction"], rb.restitution = b["restitution"];
    spec.bodies.push_back(std::move(rb));
  }
  const json& c = r["contact"];
  spec.contact.stiffness = c["stiffness"], spec.contact.damping = c["damping"];
  spec.contact.friction = c["friction"], spec.contact.regularize = c["regularize"];
  spec.contact.margin = c["margin"];
  spec.gravity = r["gravity"];
  return spec;
}

bool present(const json& j, const char* key) {
  return j.contains(key) && !j[key].is_null();
}

} // namespace

namespace {

// The bones of a scene: elements by region or by box, parents by name, angles in degrees.
// Joint-angle targets (src3d/arm_control.hpp). The poses are solved on the first step of a run
// (not when the scene is read: a figure or a validation does not pay for them); the muscles'
// alphas then follow keyframes through the solved poses, and the report lists each pose's
// result (a pose that did not converge is a warning).
void read_control(const json& c, Scene<3>& sc, const std::string& file) {
  struct State {
    std::vector<src3d::JointControl> joints;
    src3d::ArmControlOptions options;
    std::vector<double> times, ramps;
    std::vector<std::vector<double>> targets;
    bool solved = false;
    std::vector<src3d::ArmControlResult> results;
    std::vector<Activation> activation; // per spline; empty for the uncontrolled ones
    double seconds = 0;
    std::vector<std::string> names; // of the splines
  };
  auto st = std::make_shared<State>();
  for (const auto& sp : sc.spec.splines) st->names.push_back(sp.name);
  const auto& bones = sc.spec.bones;
  const auto& splines = sc.spec.splines;
  auto spline_index = [&](const std::string& name, const std::string& ptr) {
    for (size_t s = 0; s < splines.size(); ++s)
      if (splines[s].name == name) return int(s);
    throw SceneError(file, ptr, "no spline is named '" + name + "'");
  };
  for (size_t i = 0; i < c["joints"].size(); ++i) {
    const json& jc = c["joints"][i];
    const std::string ptr = "/control/joints/" + std::to_string(i);
    src3d::JointControl jt;
    const std::string bone = jc["bone"];
    for (size_t b = 0; b < bones.size(); ++b)
      if (bones[b].name == bone) jt.bone = int(b);
    if (jt.bone < 0) throw SceneError(file, ptr + "/bone", "no bone is named '" + bone + "'");
    jt.angle = jc["angle"] == "elevation" ? src3d::JointControl::Angle::Elevation
                                          : src3d::JointControl::Angle::Hinge;
    if (jt.angle == src3d::JointControl::Angle::Hinge &&
        bones[size_t(jt.bone)].joint.type != JointSpec<3>::Type::Hinge)
      throw SceneError(file, ptr + "/angle", "bone '" + bone + "' has no hinge (use elevation)");
    jt.agonist = spline_index(jc["agonist"], ptr + "/agonist");
    jt.antagonist = spline_index(jc["antagonist"], ptr + "/antagonist");
    for (const auto& o : st->joints)
      for (int s : {jt.agonist, jt.antagonist})
        if (s == o.agonist || s == o.antagonist || jt.agonist == jt.antagonist)
          throw SceneError(file, ptr, "a spline drives one joint, as agonist or antagonist");
    if (jt.agonist == jt.antagonist)
      throw SceneError(file, ptr, "the agonist and the antagonist must differ");
    st->joints.push_back(jt);
  }
  if (st->joints.empty()) throw SceneError(file, "/control/joints", "give at least one joint");
  double last = -1;
  for (size_t k = 0; k < c["poses"].size(); ++k) {
    const json& p = c["poses"][k];
    const std::string ptr = "/control/poses/" + std::to_string(k);
    std::vector<double> a;
    if (p["angles"].is_number())
      a.push_back(p["angles"]);
    else
      for (const auto& v : p["angles"]) a.push_back(v);
    if (a.size() != st->joints.size())
      throw SceneError(file, ptr + "/angles",
                       "give one angle per controlled joint (" + std::to_string(st->joints.size()) +
                           ")");
    const double t = p["time"];
    if (!(t > last)) throw SceneError(file, ptr + "/time", "poses must be in increasing time");
    last = t;
    st->times.push_back(t), st->ramps.push_back(p["ramp"]), st->targets.push_back(a);
  }
  if (st->times.empty()) throw SceneError(file, "/control/poses", "give at least one pose");
  st->options.tolerance = c["tolerance"];
  st->options.max_iterations = c["max_iterations"];
  st->options.alpha_min = c["alpha_min"];
  st->options.settle_speed = c["settle_speed"];
  st->options.max_settle_steps = c["max_settle_steps"];
  st->options.extra_damping = c["damping"];

  auto mesh = sc.mesh;
  const SimulationSpec<3> spec = sc.spec;
  auto solve = [st, mesh, spec, file] {
    if (st->solved) return;
    st->solved = true;
    const auto t0 = std::chrono::steady_clock::now();
    try {
      src3d::ArmController ctl(mesh, spec, st->joints, st->options);
      st->activation.assign(spec.splines.size(), Activation{});
      std::vector<Activation::Key> keys(spec.splines.size());
      std::vector<Eigen::VectorXd> prev(spec.splines.size(), Eigen::VectorXd::Ones(1));
      for (size_t k = 0; k < st->times.size(); ++k) {
        st->results.push_back(ctl.solve(st->targets[k]));
        const auto& r = st->results.back();
        for (const auto& jt : st->joints)
          for (int s : {jt.agonist, jt.antagonist}) {
            auto& a = st->activation[size_t(s)];
            a.kind = Activation::Kind::Keyframes;
            const double t0k = std::max(0.0, st->times[k] - st->ramps[k]);
            if (a.keys.empty() || t0k > a.keys.back().time)
              a.keys.push_back({t0k, prev[size_t(s)]});
            a.keys.push_back({st->times[k], r.alpha[size_t(s)]});
            prev[size_t(s)] = r.alpha[size_t(s)];
          }
      }
    } catch (const NumericalError& e) {
      // A relaxation that went numerically wrong fails the run (exit status 3), saying where.
      throw NumericalError(std::string("control (solving the poses): ") + e.what());
    } catch (const Error& e) {
      throw SceneError(file, "/control", e.what());
    }
    st->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  sc.control = [st, solve](Simulation<3>& sim) {
    solve();
    for (size_t s = 0; s < st->activation.size(); ++s) {
      const Activation& a = st->activation[s];
      if (a.kind != Activation::Kind::Keyframes) continue;
      Eigen::VectorXd alpha;
      a.evaluate(sim.time(), sim.splines()[s].s_mid, alpha);
      sim.set_alpha(int(s), alpha);
    }
  };
  sc.report = [st](const Simulation<3>&) {
    json poses = json::array(), warnings = json::array();
    for (size_t k = 0; k < st->results.size(); ++k) {
      const auto& r = st->results[k];
      json alpha = json::object();
      for (const auto& jt : st->joints)
        for (int s : {jt.agonist, jt.antagonist})
          alpha[st->names[size_t(s)]] = r.alpha[size_t(s)].mean();
      poses.push_back({{"time", st->times[k]},
                       {"alpha", alpha},
                       {"target_deg", r.target},
                       {"angle_deg", r.angle},
                       {"drive", r.drive},
                       {"converged", r.converged},
                       {"settled", r.settled},
                       {"equilibria", r.iterations},
                       {"relax_steps", r.steps},
                       {"max_error_deg", r.max_error}});
      if (!r.converged) {
        std::ostringstream w;
        w << "control: pose " << k << " (t = " << st->times[k] << " s) "
          << (r.settled ? "" : "did not settle and ") << "reached";
        for (size_t i = 0; i < r.angle.size(); ++i)
          w << (i ? "," : "") << " " << r.angle[i] << " deg for " << r.target[i];
        w << " after " << r.iterations << " equilibria";
        warnings.push_back(w.str());
      }
    }
    json out = {{"control", {{"poses", poses}, {"seconds", st->seconds}}}};
    if (!warnings.empty()) out["warnings"] = warnings;
    return out.dump();
  };
}

template <int D>
std::vector<BoneSpec<D>> read_bones(const json& bones, const Mesh<D>& mesh,
                                    const std::vector<int>& region, const std::string& file) {
  using Type = typename JointSpec<D>::Type;
  constexpr double deg = 3.14159265358979323846 / 180;
  std::vector<BoneSpec<D>> out;
  const auto& T = mesh.elements();
  for (size_t i = 0; i < bones.size(); ++i) {
    const json& b = bones[i];
    const std::string ptr = "/bones/" + std::to_string(i);
    BoneSpec<D> s;
    s.name = b["name"];
    for (const auto& o : out)
      if (o.name == s.name) throw SceneError(file, ptr + "/name", "'" + s.name + "' is used twice");
    if (b.contains("region") == b.contains("box"))
      throw SceneError(file, ptr, "give exactly one of region or box");
    if (b.contains("region")) {
      const int r = b["region"];
      for (int e = 0; e < mesh.n_elements(); ++e)
        if (region[size_t(e)] == r) s.elements.push_back(e);
      if (s.elements.empty())
        throw SceneError(file, ptr + "/region",
                         "no element of the mesh is in region " + std::to_string(r));
    } else {
      const Vec<D> lo = vec<D>(b["box"]["min"]), hi = vec<D>(b["box"]["max"]);
      for (int e = 0; e < mesh.n_elements(); ++e) {
        Vec<D> c = Vec<D>::Zero();
        for (int k = 0; k <= D; ++k) c += mesh.rest().col(T(k, e));
        c /= D + 1;
        if ((c.array() >= lo.array()).all() && (c.array() <= hi.array()).all())
          s.elements.push_back(e);
      }
      if (s.elements.empty())
        throw SceneError(file, ptr + "/box", "no element's centroid is inside the box");
    }
    s.density = b["density"];
    if (b.contains("parent")) {
      const std::string p = b["parent"];
      s.parent = -2;
      for (size_t k = 0; k < out.size(); ++k)
        if (out[k].name == p) s.parent = int(k);
      if (s.parent == -2)
        throw SceneError(file, ptr + "/parent",
                         "no bone named '" + p + "' before this one (list parents first)");
    }
    const json& jn = b["joint"];
    const std::string type = jn["type"];
    auto& J = s.joint;
    J.type = type == "hinge"  ? Type::Hinge
             : type == "ball" ? Type::Ball
             : type == "free" ? Type::Free
                              : Type::Fixed;
    if (jn.contains("pivot")) J.pivot = vec<D>(jn["pivot"]);
    if (jn.contains("min_angle")) J.min_angle = jn["min_angle"].get<double>() * deg;
    if (jn.contains("max_angle")) J.max_angle = jn["max_angle"].get<double>() * deg;
    if (J.min_angle > J.max_angle)
      throw SceneError(file, ptr + "/joint/max_angle", "must be >= min_angle");
    if constexpr (D == 3) {
      if (J.type == Type::Hinge) {
        if (!jn.contains("axis"))
          throw SceneError(file, ptr + "/joint/axis", "a 3D hinge needs its axis");
        J.axis = vec<D>(jn["axis"]);
      }
      if (jn.contains("bone_axis")) J.bone_axis = vec<D>(jn["bone_axis"]);
      if (jn.contains("cone_axis")) J.cone_axis = vec<D>(jn["cone_axis"]);
      if (J.type == Type::Ball && jn.contains("cone_angle") && jn["cone_angle"] < 180) {
        if (!jn.contains("cone_axis") || !jn.contains("bone_axis"))
          throw SceneError(file, ptr + "/joint",
                           "a cone limit needs cone_axis and bone_axis (rest directions)");
        J.cone_angle = jn["cone_angle"].get<double>() * deg;
      }
    }
    out.push_back(std::move(s));
  }
  return out;
}

} // namespace

BindOptions bind_options(const json& t) {
  BindOptions b;
  b.scheme = t["scheme"] == "average"      ? Transfer::Average
             : t["scheme"] == "consistent" ? Transfer::Consistent
                                           : Transfer::Barycentric;
  b.radius = t["radius"];
  b.radius_in_edges = t["radius_unit"] == "edges";
  b.snap_outside = t["snap"];
  return b;
}

namespace {

/// The integrator section of a resolved scene into spec (every field but the splines, loads and
/// bodies).
template <int D> void read_integrator(const json& in, SimulationSpec<D>& spec) {
  const std::string type = in["type"];
  spec.integrator = type == "symplectic-euler" ? Integrator::SymplecticEuler
                    : type == "static"         ? Integrator::Static
                    : type == "bdf2"           ? Integrator::BDF2
                                               : Integrator::ImplicitEuler;
  spec.dt = in["dt"];
  spec.newton_iterations = in["newton_iterations"];
  spec.newton_tolerance = in["newton_tolerance"];
  spec.static_iterations = in["static_iterations"];
  spec.load_steps = in["load_steps"];
  if (in.contains("tangent") && !in["tangent"].is_null())
    spec.tangent = in["tangent"] == "exact" ? Tangent::Exact : Tangent::Warped;
  spec.threads = in["threads"];
  spec.implicit_splines = in["implicit_splines"];
  spec.spline_jacobian = in["spline_jacobian"] == "local"
                             ? SimulationSpec<D>::SplineJacobian::Local
                             : SimulationSpec<D>::SplineJacobian::Exact;
  spec.energy_limit = in["energy_limit"];
  spec.guard_every = in["guard_every"];
  spec.solver =
      in["solver"] == "eigen-ldlt" ? LinearSolver::Kind::EigenLDLT : LinearSolver::Kind::Cholmod;
  spec.refactor = in["refactor"] == "always" ? SimulationSpec<D>::Refactor::Always
                                             : SimulationSpec<D>::Refactor::Adaptive;
  spec.cg_tolerance = in["cg_tolerance"];
  spec.cg_refactor = in["cg_refactor"];
  spec.cg_max_iterations = in["cg_max_iterations"];
}

/// The ground friction of a resolved "friction" section, its axis along /friction/axis for
/// n_vertices vertices.
template <int D>
typename GroundFriction<D>::Options friction_options(const json& f, int n_vertices,
                                                     const std::string& file) {
  typename GroundFriction<D>::Options fo;
  fo.mu_axial = f["mu_axial"], fo.mu_normal = f["mu_normal"];
  fo.regularize = f["regularize"], fo.gravity = f["gravity"];
  const std::string axis = f["axis"];
  const int a = axis == "x" ? 0 : axis == "y" ? 1 : 2;
  if (a >= D) throw SceneError(file, "/friction/axis", "axis z needs a 3D scene");
  fo.axis.setZero(D, n_vertices);
  fo.axis.row(a).setOnes();
  return fo;
}

} // namespace

template <int D> LoadedScene<D> build_scene(const json& j, const std::string& file) {
  LoadedScene<D> sc;
  sc.name = std::filesystem::path(file).stem().string();
  Frame<D> frame;
  auto& m = sc.spec.material;
  const json& mat = j["material"];
  m.youngs = mat["youngs"], m.poisson = mat["poisson"], m.density = mat["density"];
  m.model = mat["model"] == "linear"        ? ElasticModel::Linear
            : mat["model"] == "neo-hookean" ? ElasticModel::NeoHookean
                                            : ElasticModel::Corotational;
  m.plane = mat["plane"] == "strain" ? PlaneModel::Strain : PlaneModel::Stress;
  m.thickness = mat["thickness"];
  m.rayleigh_mass = mat["rayleigh_mass"], m.rayleigh_stiffness = mat["rayleigh_stiffness"];

  read_integrator(j["integrator"], sc.spec);
  sc.duration = j["duration"];
  sc.steps = step_count(sc.duration, sc.spec.dt, file, "/duration");

  // The body: a mesh, or the snakes of a letters scene (which also bring their splines).
  Eigen::Matrix<double, D, Eigen::Dynamic> body_axis;
  if (present(j, "letters")) {
    if constexpr (D == 2) {
      if (present(j, "mesh"))
        throw SceneError(file, "/mesh", "a letters scene generates its bodies; leave mesh out");
      if (!j["splines"].empty())
        throw SceneError(file, "/splines", "a letters scene generates its splines; leave them out");
      // The letters' controller runs each snake alone once or twice before the run (to find the
      // heading that brings its letter out upright): with the scene's integrator and friction.
      // Pins, loads, bones and gravity would not turn with a snake: the calibration refuses them.
      if (j["letters"]["calibrate"].get<bool>()) {
        const bool gravity = j.contains("gravity") && vec<D>(j["gravity"]).squaredNorm() > 0;
        for (const char* key : {"pins", "loads", "bones"})
          if (!j[key].empty())
            throw SceneError(file, std::string("/") + key,
                             "the letters' upright calibration (/letters/calibrate) runs each "
                             "snake alone and turned; give the scene no " +
                                 std::string(key) + ", or set /letters/calibrate to false");
        if (gravity)
          throw SceneError(file, "/gravity",
                           "the letters' upright calibration (/letters/calibrate) needs a ground "
                           "that is the same in every direction; leave gravity out (friction has "
                           "its own /friction/gravity), or set /letters/calibrate to false");
      }
      LettersSolo solo;
      solo.spec = sc.spec;
      solo.steps = sc.steps;
      if (j.contains("friction") && !j["friction"].is_null()) {
        solo.friction = friction_options<2>(j["friction"], 0, file); // axis: per snake
      }
      LettersSetup L = build_letters(j, file, m, solo);
      sc.mesh = L.mesh;
      sc.spec.splines = std::move(L.splines);
      body_axis = L.axis;
      sc.control = std::move(L.control);
      sc.report = std::move(L.report);
    } else {
      throw SceneError(file, "/letters", "letters scenes are 2D (dimension 2)");
    }
  } else if (!present(j, "mesh")) {
    throw SceneError(file, "/mesh", "required (a mesh, or letters that generate the bodies)");
  } else {
    sc.mesh = make_mesh<D>(j["mesh"], file, frame, sc.mesh_info);
  }
  const Mesh<D>& mesh = *sc.mesh;

  for (size_t i = 0; i < j["pins"].size(); ++i)
    for (int v : select<D>(j["pins"][i], mesh, file, "/pins/" + std::to_string(i)))
      sc.spec.pinned.push_back(v);
  if (!j["loads"].empty()) {
    sc.spec.loads.setZero(D, mesh.n_vertices());
    for (size_t i = 0; i < j["loads"].size(); ++i) {
      const Vec<D> f = vec<D>(j["loads"][i]["force"]);
      for (int v : select<D>(j["loads"][i], mesh, file, "/loads/" + std::to_string(i)))
        sc.spec.loads.col(v) += f;
    }
  }
  if (j.contains("gravity")) sc.spec.gravity = vec<D>(j["gravity"]);
  sc.spec.bones = read_bones<D>(j["bones"], mesh, sc.mesh_info.region, file);

  for (size_t i = 0; i < j["splines"].size(); ++i) {
    const json& s = j["splines"][i];
    const std::string ptr = "/splines/" + std::to_string(i);
    SplineSpec<D> ss;
    ss.name = s.contains("name") ? s["name"].get<std::string>() : "spline " + std::to_string(i);
    const std::vector<Vec<D>> cps = spline_controls<D>(s, frame, file, ptr);
    ss.control = cps;
    const std::string basis = s["basis"];
    try {
      const Spline<D> curve(cps, basis == "linear"    ? Basis::Linear
                                 : basis == "bspline" ? Basis::BSpline
                                                      : Basis::CatmullRom);
      const auto pts = curve.sample_arclength(s["segments"]);
      ss.points.resize(D, pts.size());
      for (size_t k = 0; k < pts.size(); ++k) ss.points.col(k) = pts[k];
    } catch (const Error& e) {
      throw SceneError(file, ptr, e.what());
    }
    const bool moduli = s.contains("kappa") || s.contains("eta");
    const bool raw = s.contains("k") || s.contains("c");
    if (moduli && raw)
      throw SceneError(file, ptr,
                       "give kappa/eta (resolution-independent) or k/c (per segment), not both");
    ss.raw = raw;
    ss.kappa = s.value("kappa", 1000.0), ss.eta = s.value("eta", 0.0);
    ss.k = s.value("k", 0.0), ss.c = s.value("c", 0.0);
    ss.bind = bind_options(s["transfer"]);
    ss.activation = make_activation(s["activation"], file, ptr + "/activation");
    ss.inactive =
        s["inactive"] == "off" ? SplineSpec<D>::Inactive::Off : SplineSpec<D>::Inactive::Spring;
    sc.spec.splines.push_back(std::move(ss));
  }

  if (j.contains("friction") && !j["friction"].is_null()) {
    typename GroundFriction<D>::Options fo =
        friction_options<D>(j["friction"], mesh.n_vertices(), file);
    if (body_axis.cols() == mesh.n_vertices())
      fo.axis = body_axis; // each snake along its own heading
    sc.fields.push_back([fo](const Simulation<D>& sim) -> std::shared_ptr<ForceField<D>> {
      return std::make_shared<GroundFriction<D>>(sim.mesh(), sim.elasticity().masses(), fo);
    });
  }
  if (present(j, "rigid")) {
    if constexpr (D == 2) {
      const src2d::RigidWorldSpec rs = rigid_spec(j["rigid"], file);
      sc.fields.push_back([rs, file](const Simulation<D>& sim) -> std::shared_ptr<ForceField<D>> {
        try {
          return std::make_shared<src2d::RigidWorld>(sim.mesh(), rs);
        } catch (const Error& e) {
          throw SceneError(file, "/rigid", e.what());
        }
      });
    } else {
      throw SceneError(file, "/rigid", "the Box2D rigid world is 2D (dimension 2)");
    }
  }
  if (present(j, "control")) {
    if constexpr (D == 3) {
      read_control(j["control"], sc, file);
    } else {
      throw SceneError(file, "/control", "joint-angle control is 3D (dimension 3)");
    }
  }
  read_outputs<D>(j["outputs"], sc, file);
  return sc;
}

template <int D> Simulation<D> make_simulation(const Scene<D>& scene, const std::string& file) {
  try {
    Simulation<D> sim(scene.mesh, scene.spec);
    for (const auto& make_field : scene.fields) sim.add_force_field(make_field(sim));
    return sim;
  } catch (const SplineError& e) {
    throw SceneError(file, "/splines/" + std::to_string(e.spline), e.what());
  } catch (const BoneError& e) {
    throw SceneError(file, "/bones/" + std::to_string(e.bone), e.what());
  } catch (const Error& e) {
    throw SceneError(file, "", e.what());
  }
}

template LoadedScene<2> build_scene<2>(const json&, const std::string&);
template LoadedScene<3> build_scene<3>(const json&, const std::string&);
template Simulation<2> make_simulation<2>(const Scene<2>&, const std::string&);
template Simulation<3> make_simulation<3>(const Scene<3>&, const std::string&);

long step_count(double time, double dt, const std::string& file, const std::string& pointer) {
  const double n = time / dt;
  if (!std::isfinite(n) || n > double(kMaxSteps)) {
    std::ostringstream os;
    os << (pointer == "--time" ? "time" : "duration") << " / dt = " << std::setprecision(3) << n
       << " steps; at most " << kMaxSteps << " are allowed (a larger dt or a shorter time)";
    throw SceneError(file, pointer, os.str());
  }
  return std::max(0L, std::lround(n));
}

} // namespace actspline::app
