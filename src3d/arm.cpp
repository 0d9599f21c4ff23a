#include "src3d/arm.hpp"

#include "core/gmsh.hpp"
#include "core/simplex.hpp"

#include <Eigen/Dense>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fcntl.h>
#include <filesystem>
#include <mutex>
#include <spawn.h>
#include <sstream>
#include <sys/wait.h>
#include <unistd.h>
#include <unordered_map>

extern char** environ;

namespace actspline::src3d {

namespace {

constexpr double kPi = 3.14159265358979323846;

std::string hex(unsigned long long v) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", v);
  return buf;
}

// FNV-1a over the shape's numbers and the generator's version: the cache key.
unsigned long long shape_hash(const ArmShape& s) {
  unsigned long long h = 1469598103934665603ULL;
  auto mix = [&](double v) {
    unsigned char b[sizeof v];
    std::memcpy(b, &v, sizeof v);
    for (unsigned char c : b) h = (h ^ c) * 1099511628211ULL;
  };
  mix(2.0); // generator version: bump when the body or the meshing options change
  mix(s.size), mix(s.torso_size), mix(s.bone_size), mix(s.optimize_threshold);
  return h;
}

void check_shape(const ArmShape& s) {
  auto bad = [](const char* what, const char* range, double got) {
    std::ostringstream os;
    os << "arm: " << what << " must be " << range << " (got " << got << ")";
    throw Error(os.str());
  };
  if (!(s.size >= 0.005 && s.size <= 0.1)) bad("size", "in [0.005, 0.1] m", s.size);
  if (!(s.torso_size >= s.size && s.torso_size <= 0.3))
    bad("torso_size", ">= size and <= 0.3 m", s.torso_size);
  if (!(s.bone_size > 0.2 && s.bone_size <= 1)) bad("bone_size", "in (0.2, 1]", s.bone_size);
  if (!(s.optimize_threshold >= 0 && s.optimize_threshold <= 0.9))
    bad("optimize_threshold", "in [0, 0.9]", s.optimize_threshold);
}

// The mesh as Gmsh wrote it: through the same reader whether it was just made or cached, so
// both give the same numbering.
bool read_arm(const std::string& path, ArmMesh& m) {
  const GmshMesh<3> g = read_gmsh<3>(path);
  m.mesh.X = g.X;
  m.mesh.T = g.T;
  m.region.resize(g.region.size());
  for (size_t e = 0; e < g.region.size(); ++e) m.region[e] = g.region[e] - 1;
  return std::all_of(m.region.begin(), m.region.end(), [](int r) { return r >= 0 && r < 4; });
}

// Runs actspline-arm-mesher (Gmsh) to write the mesh to `path`; its one-line error, if any,
// becomes ours.
void run_mesher(const ArmShape& shape, const std::string& path) {
  std::string exe;
  if (const char* e = std::getenv("ACTSPLINE_ARM_MESHER"); e && *e) exe = e;
  if (exe.empty()) {
    std::error_code ec;
    const auto self = std::filesystem::read_symlink("/proc/self/exe", ec);
    const auto beside = self.parent_path() / "actspline-arm-mesher";
    if (!ec && std::filesystem::exists(beside)) exe = beside.string();
  }
  if (exe.empty()) exe = ACTSPLINE_ARM_MESHER;
  if (!std::filesystem::exists(exe))
    throw Error("arm: the mesher " + exe +
                " does not exist (build actspline-arm-mesher, or set "
                "ACTSPLINE_ARM_MESHER)");
  auto num = [](double v) {
    char b[32];
    std::snprintf(b, sizeof b, "%.17g", v);
    return std::string(b);
  };
  std::vector<std::string> args = {exe,
                                   num(shape.size),
                                   num(shape.torso_size),
                                   num(shape.bone_size),
                                   num(shape.optimize_threshold),
                                   path};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  int err[2];
  // Close-on-exec: a mesher another thread starts meanwhile must not hold this pipe open.
  if (::pipe2(err, O_CLOEXEC) != 0) throw Error("arm: cannot start the mesher (pipe)");
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_adddup2(&fa, err[1], 2);
  posix_spawn_file_actions_addclose(&fa, err[0]);
  pid_t pid = 0;
  const int rc = posix_spawn(&pid, exe.c_str(), &fa, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  ::close(err[1]);
  std::string message;
  char buf[512];
  for (ssize_t n; (n = ::read(err[0], buf, sizeof buf)) > 0;) message.append(buf, size_t(n));
  ::close(err[0]);
  if (rc != 0) throw Error("arm: cannot start the mesher " + exe);
  int status = 0;
  ::waitpid(pid, &status, 0);
  while (!message.empty() && (message.back() == '\n' || message.back() == '\r')) message.pop_back();
  if (const auto nl = message.rfind('\n'); nl != std::string::npos)
    message = message.substr(nl + 1);
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0)
    throw Error(message.empty() ? "arm: the mesher failed (" + exe + ")" : message);
}

} // namespace

void check_quality(const TetQuality& q) {
  if (q.worst_radius_ratio < 0.01 || q.min_dihedral < 1.0) {
    std::ostringstream os;
    os << "arm: tet " << q.worst_tet << " is degenerate (radius ratio " << q.worst_radius_ratio
       << ", smallest dihedral angle " << q.min_dihedral
       << " deg; the limits are 0.01 and 1 deg): try another size";
    throw Error(os.str());
  }
}

TetQuality tet_quality(const TetMesh& mesh) {
  TetQuality q;
  std::vector<double> dihedral;
  dihedral.reserve(size_t(mesh.T.cols()) * 6);
  q.worst_radius_ratio = 2;
  static constexpr int kEdge[6][4] = {{0, 1, 2, 3}, {0, 2, 1, 3}, {0, 3, 1, 2},
                                      {1, 2, 0, 3}, {1, 3, 0, 2}, {2, 3, 0, 1}};
  for (Eigen::Index e = 0; e < mesh.T.cols(); ++e) {
    Eigen::Vector3d p[4];
    for (int k = 0; k < 4; ++k) p[k] = mesh.X.col(mesh.T(k, e));
    // The dihedral angle at edge (a, b) between the faces towards c and towards d.
    for (const auto& ed : kEdge) {
      const Eigen::Vector3d t = (p[ed[1]] - p[ed[0]]).normalized();
      Eigen::Vector3d u = p[ed[2]] - p[ed[0]], w = p[ed[3]] - p[ed[0]];
      u -= u.dot(t) * t, w -= w.dot(t) * t;
      const double c = std::clamp(u.normalized().dot(w.normalized()), -1.0, 1.0);
      dihedral.push_back(std::acos(c) * 180 / kPi);
    }
    const double V = std::abs((p[1] - p[0]).dot((p[2] - p[0]).cross(p[3] - p[0]))) / 6;
    double A = 0;
    static constexpr int kFace[4][3] = {{1, 2, 3}, {0, 2, 3}, {0, 1, 3}, {0, 1, 2}};
    for (const auto& f : kFace) A += 0.5 * (p[f[1]] - p[f[0]]).cross(p[f[2]] - p[f[0]]).norm();
    // Circumcentre c: 2 (p_k - p_0) . c' = |p_k - p_0|^2 with c' = c - p_0.
    Eigen::Matrix3d M;
    Eigen::Vector3d r;
    for (int k = 0; k < 3; ++k) {
      M.row(k) = (p[k + 1] - p[0]).transpose();
      r[k] = 0.5 * (p[k + 1] - p[0]).squaredNorm();
    }
    const double R = M.fullPivLu().solve(r).norm();
    const double rr = R > 0 && std::isfinite(R) ? 3 * (3 * V / A) / R : 0;
    if (rr < q.worst_radius_ratio) q.worst_radius_ratio = rr, q.worst_tet = int(e);
  }
  if (dihedral.empty()) return q;
  std::sort(dihedral.begin(), dihedral.end());
  q.min_dihedral = dihedral.front();
  q.max_dihedral = dihedral.back();
  q.p01_dihedral = dihedral[dihedral.size() / 100];
  return q;
}

std::string default_cache_dir() {
  if (const char* c = std::getenv("ACTSPLINE_CACHE"); c && *c) return c;
  if (const char* x = std::getenv("XDG_CACHE_HOME"); x && *x) return std::string(x) + "/actspline";
  if (const char* h = std::getenv("HOME"); h && *h) return std::string(h) + "/.cache/actspline";
  return "";
}

ArmMesh arm(const ArmShape& shape, const std::string& cache_dir, double cache_after_s) {
  namespace fs = std::filesystem;
  check_shape(shape);
  // Runs of a sweep build arms in parallel threads: one meshes a shape, the others then read
  // it from the cache instead of meshing it too.
  static std::mutex meshing;
  const std::lock_guard<std::mutex> lock(meshing);
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  const std::string cache =
      cache_dir.empty() ? "" : cache_dir + "/arm-" + hex(shape_hash(shape)) + ".msh";
  ArmMesh m;
  bool cached = false;
  if (!cache.empty() && fs::exists(cache)) {
    try {
      cached = read_arm(cache, m);
    } catch (const Error&) {
      cached = false; // an unreadable cache file is remade
    }
  }
  if (cached) {
    m.cache_file = cache;
    m.from_cache = true;
  } else {
    // The mesher writes the mesh (MSH 2.2 with physical tags) to a temporary name beside the
    // cache, or in the temporary directory; it is then read back, and renamed into the cache
    // when meshing took longer than cache_after_s.
    std::error_code ec;
    std::string dir = cache_dir.empty() ? fs::temp_directory_path(ec).string() : cache_dir;
    if (!cache_dir.empty()) fs::create_directories(cache_dir, ec);
    static std::atomic<long> serial{0}; // unique across processes and threads
    const std::string tmp = dir + "/.arm-" + hex(shape_hash(shape)) + ".tmp" +
                            std::to_string(::getpid()) + "-" + std::to_string(++serial) + ".msh";
    try {
      run_mesher(shape, tmp);
    } catch (...) {
      fs::remove(tmp, ec);
      throw;
    }
    const double seconds = std::chrono::duration<double>(Clock::now() - t0).count();
    bool ok = false;
    try {
      ok = read_arm(tmp, m);
    } catch (...) {
      fs::remove(tmp, ec);
      throw;
    }
    if (!ok) {
      fs::remove(tmp, ec);
      throw Error("arm: the mesh Gmsh wrote has tets outside the body's regions");
    }
    if (!cache.empty() && seconds > cache_after_s) {
      fs::rename(tmp, cache, ec);
      if (!ec) m.cache_file = cache;
    }
    fs::remove(tmp, ec);
  }
  m.mesh_seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  m.quality = tet_quality(m.mesh);
  check_quality(m.quality);
  return m;
}

} // namespace actspline::src3d
