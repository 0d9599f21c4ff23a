#include "app/studio.hpp"

#include "app/course.hpp"
#include "app/html.hpp"
#include "app/output_dir.hpp"
#include "app/outputs.hpp"
#include "app/resources.hpp"
#include "app/run.hpp"
#include "app/scene_io.hpp"
#include "app/scene_schema.hpp"
#include "app/strict_json.hpp"
#include "render/stages3d.hpp"
#include "render/style.hpp"

#include <httplib.h>
#include <zip.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <charconv>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <list>
#include <map>
#include <mutex>
#include <optional>
#include <sstream>
#include <thread>
#include <unistd.h>

namespace actspline::app {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

// ---------------------------------------------------------------------------------------------
// Controls from the parameter table

namespace {

void add_number(const Field& f, const json& v, const std::string& p, json& out) {
  json c = {{"pointer", p},
            {"kind", f.kind == Kind::Integer ? "integer" : "number"},
            {"value", v},
            {"default", f.def.is_number() ? f.def : json()},
            {"unit", f.unit},
            {"lo", std::isinf(f.lo) ? json() : json(f.lo)},
            {"hi", std::isinf(f.hi) ? json() : json(f.hi)},
            {"lo_open", f.lo_open},
            {"hi_open", f.hi_open},
            {"allowed", allowed(f)},
            {"doc", f.doc}};
  out.push_back(std::move(c));
}

void walk(const Schema& s, const json& j, const std::string& ptr, json& out) {
  if (!j.is_object()) return;
  std::vector<const Field*> fields;
  for (const auto& f : s.fields) fields.push_back(&f);
  if (!s.discriminator.empty() && j.contains(s.discriminator) && j[s.discriminator].is_string())
    if (auto it = s.variants.find(j[s.discriminator].get<std::string>()); it != s.variants.end())
      for (const auto& f : it->second) fields.push_back(&f);
  for (const Field* f : fields) {
    if (!j.contains(f->key)) continue;
    if (ptr.empty() && (f->key == "outputs" || f->key == "dimension")) continue;
    const std::string p = ptr + "/" + pointer_token(f->key);
    const json& v = j[f->key];
    switch (f->kind) {
    case Kind::Number:
    case Kind::Integer:
      if (v.is_number()) add_number(*f, v, p, out);
      break;
    case Kind::Numbers:
    case Kind::Vector:
      if (v.is_number())
        add_number(*f, v, p, out);
      else if (v.is_array() && v.size() <= 16)
        for (size_t i = 0; i < v.size(); ++i)
          if (v[i].is_number()) add_number(*f, v[i], p + "/" + std::to_string(i), out);
      break;
    case Kind::Bool:
      out.push_back({{"pointer", p},
                     {"kind", "bool"},
                     {"value", v},
                     {"default", f->def},
                     {"unit", ""},
                     {"allowed", "must be true or false"},
                     {"doc", f->doc}});
      break;
    case Kind::Enum:
      out.push_back({{"pointer", p},
                     {"kind", "enum"},
                     {"value", v},
                     {"default", f->def},
                     {"unit", ""},
                     {"choices", f->choices},
                     {"allowed", allowed(*f)},
                     {"doc", f->doc}});
      break;
    case Kind::Object:
      if (f->object) walk(*f->object, v, p, out);
      break;
    case Kind::Objects:
      if (f->object && v.is_array())
        for (size_t i = 0; i < v.size(); ++i)
          walk(*f->object, v[i], p + "/" + std::to_string(i), out);
      break;
    default: // strings (names, paths), inline vertices and index lists: no control
      break;
    }
  }
}

} // namespace

json scene_controls(const json& resolved) {
  json out = json::array();
  walk(scene_schema(), resolved, "", out);
  return out;
}

json error_json(const std::exception& e) {
  std::string msg = e.what();
  for (char& c : msg)
    if (c == '\n' || c == '\r') c = ' ';
  std::string pointer;
  if (const auto* se = dynamic_cast<const SceneError*>(&e)) pointer = se->pointer;
  return {{"error", msg}, {"pointer", pointer}};
}

// ---------------------------------------------------------------------------------------------
// Jobs

namespace {

/// A request's own fault (a missing parameter, an unknown scene): 400 or 404 with a message.
struct RequestError : std::runtime_error {
  RequestError(int status, const std::string& what) : std::runtime_error(what), status(status) {}
  int status;
};

struct Job {
  long id = 0;
  std::string key, file; ///< the scene's key (path under the root) and its file
  std::vector<std::string> sets;
  json scene; ///< resolved, with the studio's outputs
  int dim = 2;
  long total_steps = 0;
  double scene_elements = 0; ///< the resource estimate's
  std::string dir;           ///< the run's output folder
  std::atomic<bool> cancel{false};
  std::atomic<long> step{0};
  std::thread thread;
  std::shared_ptr<Job> previous; ///< joined before this one starts (one job per scene)
  std::weak_ptr<Job> self;
  Clock::time_point created = Clock::now();

  std::mutex m;                 // guards everything below
  std::string state = "queued"; ///< queued, running, done, failed, cancelled, stopped, error
  std::string error, pointer, stop_reason;
  json report;
  json replaced;      ///< the job this one replaced: its id, how it ended and at which step
  double seconds = 0; ///< from the request to the end of the run
  Outputs outputs;
  std::vector<Snapshot<2>> frames2;
  std::vector<Snapshot<3>> frames3;
  std::vector<std::string> charts; ///< file names under dir/charts/
  // What every figure of this job shares (one box, one energy scale), set when it is done.
  render::FigureOptions shared2, shared3;
  std::map<std::string, double> band;       ///< 2D: legend band per stage
  std::map<std::string, std::string> cache; ///< rendered SVGs by request
  std::list<std::string> cache_order;
  std::size_t cached = 0; ///< bytes in the cache
  long rendered = 0;

  ~Job() { // (its thread was joined: by the job that replaced it, or at shutdown)
    std::error_code ec;
    if (!dir.empty()) fs::remove_all(dir, ec);
  }

  bool finished() const {
    return state == "done" || state == "failed" || state == "cancelled" || state == "stopped" ||
           state == "error";
  }
};

json job_json(Job& j) {
  std::lock_guard<std::mutex> lock(j.m);
  json o = {
      {"id", j.id},     {"state", j.state},  {"step", j.step.load()}, {"steps", j.total_steps},
      {"sets", j.sets}, {"dimension", j.dim}};
  if (!j.error.empty()) o["error"] = j.error, o["pointer"] = j.pointer;
  if (j.finished()) o["seconds"] = j.seconds;
  if (!j.replaced.is_null()) o["replaced"] = j.replaced;
  if (j.state == "done") {
    o["summary"] = summary(j.report);
    o["wall_time_s"] = j.report.value("wall_time_s", 0.0);
    json strains = json::array();
    for (const auto& s : j.report["metrics"]["splines"])
      strains.push_back({{"name", s["name"]},
                         {"strain", s["strain"]},
                         {"middle_half_strain", s["middle_half_strain"]}});
    o["splines"] = strains;
    o["warnings"] = j.report.value("warnings", json::array());
    json times = json::array();
    if (j.dim == 2)
      for (const auto& f : j.frames2) times.push_back(f.time);
    else
      for (const auto& f : j.frames3) times.push_back(f.time);
    o["times"] = times;
    o["charts"] = j.charts;
  }
  return o;
}

struct Slot {
  std::shared_ptr<Job> current; ///< the newest job
  std::shared_ptr<Job> shown;   ///< the newest job that finished well (its figures are shown)
};

/// A number from a query parameter, strictly: all of the text, finite.
bool parse_double(const std::string& s, double& v) {
  if (s.empty() || s.size() > 64) return false;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  return r.ec == std::errc() && r.ptr == s.data() + s.size() && std::isfinite(v);
}

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string url_encode(const std::string& s) {
  std::string o;
  char b[4];
  for (unsigned char c : s) {
    if (std::isalnum(c) || c == '-' || c == '_' || c == '.' || c == '/' || c == '~')
      o += char(c);
    else
      std::snprintf(b, sizeof b, "%%%02X", c), o += b;
  }
  return o;
}

// With a charset, cpp-httplib leaves these uncompressed: it compresses "image/svg+xml" and
// "application/json" with Brotli at its slowest quality when the browser accepts it, which
// took 0.5-1.5 s per figure here (a local server gains nothing from it).
constexpr const char* kSvg = "image/svg+xml; charset=utf-8";
constexpr const char* kJson = "application/json; charset=utf-8";

volatile std::sig_atomic_t g_stop = 0;
extern "C" void on_studio_signal(int) {
  g_stop = 1;
}

} // namespace

struct Studio::Impl {
  StudioOptions opt;
  httplib::Server server;
  int port = -1;
  std::string work;
  bool own_work = false;

  std::mutex m; // guards slots, scenes, next_id
  std::map<std::string, Slot> slots;
  long next_id = 1;

  std::mutex run_m; // the count of running jobs
  std::condition_variable run_cv;
  int running = 0;
  std::atomic<long> render_serial{0};
  std::mutex done_m; // with done_cv: a job finished (status requests that wait)
  std::condition_variable done_cv;

  struct SceneEntry {
    std::string key, file, lesson, title, description;
    int dim = 2;
  };
  struct LessonEntry {
    LessonInfo info;
    std::vector<SceneEntry> scenes;
  };

  // ---- the lessons and their scenes ----

  std::vector<LessonEntry> lessons() const {
    std::vector<LessonEntry> out;
    for (const auto& L : find_lessons(opt.root)) {
      LessonEntry e{L, {}};
      std::vector<fs::path> files;
      for (const auto& f : fs::directory_iterator(L.dir))
        if (f.path().extension() == ".json") files.push_back(f.path());
      std::sort(files.begin(), files.end());
      for (const auto& f : files) {
        const std::string name = f.filename().string();
        if (name == "checks.json" || name.ends_with(".sweep.json")) continue;
        try {
          const json j = read_json(f.string());
          if (!j.is_object() || !(j.contains("mesh") || j.contains("letters"))) continue;
          SceneEntry s;
          s.key = L.name + "/" + name;
          s.file = (fs::path(opt.root) / s.key).string();
          s.lesson = L.name;
          s.title = f.stem().string();
          s.description = j.value("description", "");
          s.dim = j.value("dimension", 2);
          e.scenes.push_back(std::move(s));
        } catch (const std::exception&) { // not a scene (glyphs, ...): not listed
        }
      }
      out.push_back(std::move(e));
    }
    return out;
  }

  // The lessons as last read: the index page reads them again, and so does a request for a
  // scene not among them (at most once a second).
  mutable std::mutex lessons_m;
  mutable std::vector<LessonEntry> lessons_seen;
  mutable Clock::time_point lessons_read{};

  std::vector<LessonEntry> known_lessons(bool fresh) const {
    std::lock_guard<std::mutex> lock(lessons_m);
    if (fresh && Clock::now() - lessons_read > std::chrono::seconds(1)) {
      lessons_seen = lessons();
      lessons_read = Clock::now();
    }
    return lessons_seen;
  }

  SceneEntry scene_entry(const httplib::Request& req) const {
    if (!req.has_param("scene"))
      throw RequestError(400, "scene: missing (e.g. ?scene=01-contracting-bar/bar.json)");
    const std::string key = req.get_param_value("scene");
    for (bool fresh : {false, true})
      for (auto& L : known_lessons(fresh))
        for (auto& s : L.scenes)
          if (s.key == key) return s;
    throw RequestError(404, "scene: no scene " +
                                json(key).dump(-1, ' ', false, json::error_handler_t::replace) +
                                " under " + opt.root + " (the index lists them)");
  }

  // ---- jobs ----

  /// Validates a run request as `actspline run FILE --set ...` would, within the studio's
  /// limits, and starts it (cancelling the scene's running job). Throws SceneError.
  std::shared_ptr<Job> start(const SceneEntry& s, const std::vector<std::string>& sets) {
    int dim = 2;
    json j = load_scene(s.file, sets, 0, dim);
    // The studio's limits read like a scene's errors: file: /pointer: what, and the option.
    const long steps = step_count(j["duration"].get<double>(), j["integrator"]["dt"].get<double>(),
                                  s.file, "/duration");
    if (steps > opt.max_steps)
      throw SceneError(s.file, "/duration",
                       "the studio runs at most " + std::to_string(opt.max_steps) +
                           " steps (duration / dt = " + std::to_string(steps) +
                           "; actspline studio --max-steps)");
    const ResourceEstimate est = estimate_resources(j, dim, s.file);
    if (est.elements > double(opt.max_elements))
      throw SceneError(s.file, est.pointer,
                       "the studio runs at most " + std::to_string(opt.max_elements) +
                           " elements (this mesh: " + render::fmt("%.0f", est.elements) + "; " +
                           est.advice + ", or actspline studio --max-elements)");
    const int cores = std::max(1, int(std::thread::hardware_concurrency()));
    if (j["integrator"]["threads"].get<int>() > cores)
      throw SceneError(s.file, "/integrator/threads",
                       "the studio runs at most " + std::to_string(cores) +
                           " thread(s), this machine's (got " +
                           std::to_string(j["integrator"]["threads"].get<int>()) + ")");
    // The studio draws its figures from snapshots and its charts as SVG: the scene's own
    // figure outputs are left out.
    json& o = j["outputs"];
    o["state"] = false;
    o["figures"] = json::array();
    for (const char* k : {"frames", "timelapse", "figure1", "vtk"}) o.erase(k);
    if (!o.contains("charts") || o["charts"].is_null()) o["charts"] = json::object();
    if (o["charts"].value("every", 0) <= 0) o["charts"]["every"] = std::max<long>(1, steps / 200);
    o["charts"]["format"] = "svg";
    resolve(j, s.file);

    auto job = std::make_shared<Job>();
    job->key = s.key, job->file = s.file, job->sets = sets, job->scene = std::move(j);
    job->dim = dim, job->total_steps = steps, job->scene_elements = est.elements;
    std::lock_guard<std::mutex> lock(m);
    job->id = next_id++;
    job->dir = work + "/job-" + std::to_string(job->id);
    Slot& slot = slots[s.key];
    if (slot.current) {
      slot.current->cancel = true;
      std::lock_guard<std::mutex> jl(slot.current->m);
      if (slot.current->stop_reason.empty())
        slot.current->stop_reason = "cancelled by run " + std::to_string(job->id);
    }
    job->previous = slot.current;
    job->self = job;
    slot.current = job;
    run_cv.notify_all();
    job->thread = std::thread([this, p = job.get()] { execute(*p); });
    return job;
  }

  /// A job's thread: its turn (one job per scene, at most max_jobs), the run, its results.
  void execute(Job& job) {
    Outcome o;
    if (take_turn(job)) {
      o = simulate(job);
      {
        std::lock_guard<std::mutex> lock(run_m);
        --running;
      }
      run_cv.notify_all();
    } else {
      std::lock_guard<std::mutex> jl(job.m);
      o.state = "cancelled", o.error = job.stop_reason;
    }
    publish(job, std::move(o));
  }

  /// How a job's run ended, and what it leaves.
  struct Outcome {
    std::string state = "done", error, pointer;
    json report;
    Outputs outputs;
    std::vector<Snapshot<2>> frames2;
    std::vector<Snapshot<3>> frames3;
  };

  /// Waits until the job the scene's newer one replaced has ended (recording how), then for one
  /// of the max_jobs places. False when the job was cancelled meanwhile.
  bool take_turn(Job& job) {
    if (job.previous) {
      Job& p = *job.previous;
      if (p.thread.joinable()) p.thread.join();
      json replaced;
      {
        std::lock_guard<std::mutex> pl(p.m);
        replaced = {
            {"id", p.id}, {"state", p.state}, {"step", p.step.load()}, {"steps", p.total_steps}};
      }
      std::lock_guard<std::mutex> jl(job.m);
      job.replaced = replaced;
      job.previous.reset();
    }
    std::unique_lock<std::mutex> lock(run_m);
    while (running >= opt.max_jobs && !job.cancel)
      run_cv.wait_for(lock, std::chrono::milliseconds(50));
    if (job.cancel) return false;
    ++running;
    std::lock_guard<std::mutex> jl(job.m);
    job.state = "running";
    return true;
  }

  /// Runs the job's scene as `actspline run` would, keeping evenly spaced snapshots and
  /// stopping at the wall-time limit (through the cancel flag the step loop reads).
  Outcome simulate(Job& job) {
    const auto deadline = Clock::now() + std::chrono::duration<double>(opt.max_wall_s);
    // The kept moments: opt.frames, fewer for large meshes (at most 2e6 elements in all).
    const double elements = std::max(1.0, job.scene_elements);
    const int frames = std::clamp(int(2e6 / elements), 2, std::max(2, opt.frames));
    const long every = std::max<long>(1, job.total_steps / frames);
    Outcome o;
    auto keep = [&](long step, long steps) {
      job.step = step;
      if (Clock::now() > deadline && !job.cancel) {
        std::lock_guard<std::mutex> jl(job.m);
        job.stop_reason = "stopped at the studio's wall-time limit of " +
                          render::fmt("%g", opt.max_wall_s) + " s (actspline studio --max-wall)";
        job.cancel = true;
      }
      return step % every == 0 || step == steps;
    };
    try {
      const OutputDir out(job.dir);
      RunOptions ro;
      ro.out_dir = job.dir;
      ro.run_id = out.run_id();
      ro.console_name = job.file + " (studio run " + std::to_string(job.id) + ")";
      ro.cancel = &job.cancel;
      ro.observe2 = [&](const Simulation<2>& sim, long step, long steps) {
        if (keep(step, steps)) o.frames2.push_back(snapshot(sim, job.key));
      };
      ro.observe3 = [&](const Simulation<3>& sim, long step, long steps) {
        if (keep(step, steps)) o.frames3.push_back(snapshot(sim, job.key));
      };
      if (job.dim == 2) {
        const auto scene = build_scene<2>(job.scene, job.file);
        o.outputs = scene.outputs;
        o.report = run<2>(scene, job.file, ro);
      } else {
        const auto scene = build_scene<3>(job.scene, job.file);
        o.outputs = scene.outputs;
        o.report = run<3>(scene, job.file, ro);
      }
    } catch (const Cancelled& e) {
      std::lock_guard<std::mutex> jl(job.m);
      o.state = job.stop_reason.rfind("stopped", 0) == 0 ? "stopped" : "cancelled";
      o.error = (job.stop_reason.empty() ? std::string("cancelled") : job.stop_reason) + " (" +
                e.what() + ")";
    } catch (const NumericalError& e) {
      o.state = "failed", o.error = job.file + ": numerical failure: " + e.what();
    } catch (const std::exception& e) {
      const json ej = error_json(e);
      o.state = "error", o.error = ej["error"], o.pointer = ej["pointer"];
    }
    return o;
  }

  /// Hands the outcome to the job (and a good one to its scene's page), and wakes the status
  /// requests that wait.
  void publish(Job& job, Outcome o) {
    const bool done = o.state == "done";
    std::vector<std::string> charts;
    if (done)
      for (const auto& f : o.report["rendering"].value("written", json::array()))
        if (const std::string name = f; name.rfind("charts/", 0) == 0)
          charts.push_back(name.substr(7));
    render::FigureOptions s2, s3;
    if (done) share(o.outputs, o.frames2, o.frames3, s2, s3);
    {
      std::lock_guard<std::mutex> jl(job.m);
      job.state = o.state, job.error = o.error, job.pointer = o.pointer;
      job.report = std::move(o.report);
      job.outputs = o.outputs;
      job.frames2 = std::move(o.frames2), job.frames3 = std::move(o.frames3);
      job.charts = charts;
      job.shared2 = s2, job.shared3 = s3;
      job.seconds = std::chrono::duration<double>(Clock::now() - job.created).count();
      if (opt.log)
        std::printf("studio: run %ld of %s: %s%s%s (%.2f s)\n", job.id, job.key.c_str(),
                    job.state.c_str(), job.error.empty() ? "" : ": ", job.error.c_str(),
                    job.seconds),
            std::fflush(stdout);
    }
    // (Locks in the order m, then a job's m, as start() does.) The slot or the job that
    // replaced this one holds it while this thread runs, so `self` is alive.
    if (done) {
      std::lock_guard<std::mutex> lock(m);
      Slot& slot = slots[job.key];
      if (!slot.shown || slot.shown->id < job.id) slot.shown = job.self.lock();
    }
    { std::lock_guard<std::mutex> lock(done_m); }
    done_cv.notify_all();
  }

  /// One box and one energy scale for every figure of a job (as a run's frames share them).
  static void share(const Outputs& o, const std::vector<Snapshot<2>>& f2,
                    const std::vector<Snapshot<3>>& f3, render::FigureOptions& s2,
                    render::FigureOptions& s3) {
    s2 = render::FigureOptions{};
    if (!f2.empty()) {
      std::array<double, 4> box = render::world_bounds(f2.front());
      for (const auto& f : f2) {
        const auto b = render::world_bounds(f);
        box = {std::min(box[0], b[0]), std::min(box[1], b[1]), std::max(box[2], b[2]),
               std::max(box[3], b[3])};
        if (f.energy_density.size() > 0)
          s2.energy_max = std::max(s2.energy_max, f.energy_density.maxCoeff());
      }
      s2.world = box;
    }
    s3 = view_options(o, "", o.camera);
    if (!f3.empty()) {
      Eigen::Index n = 0;
      for (const auto& f : f3) n += f.energy_density.size();
      Eigen::VectorXd all(n);
      n = 0;
      for (const auto& f : f3) {
        s3.world3.add(render::world_fit(f, f3.front().boundary));
        all.segment(n, f.energy_density.size()) = f.energy_density, n += f.energy_density.size();
      }
      s3.energy_max = render::energy_top(all);
    }
  }

  std::shared_ptr<Job> find(const std::string& key, long id) { // (m held)
    auto it = slots.find(key);
    if (it == slots.end()) return nullptr;
    if (it->second.current && it->second.current->id == id) return it->second.current;
    if (it->second.shown && it->second.shown->id == id) return it->second.shown;
    return nullptr;
  }

  /// The finished job a figure, chart or export request names (?scene=...&job=N).
  std::shared_ptr<Job> done_job(const httplib::Request& req) {
    const SceneEntry s = scene_entry(req);
    double id = 0;
    if (!req.has_param("job") || !parse_double(req.get_param_value("job"), id) || id < 1 ||
        id != std::floor(id))
      throw RequestError(400, "job: must be a run's number (from /api/status)");
    std::shared_ptr<Job> job;
    {
      std::lock_guard<std::mutex> lock(m);
      job = find(s.key, long(id));
    }
    if (!job)
      throw RequestError(404, "job: run " + render::fmt("%.0f", id) + " of " + s.key +
                                  " is not kept (the studio keeps a scene's newest run and the "
                                  "newest that finished)");
    std::lock_guard<std::mutex> jl(job->m);
    if (job->state != "done")
      throw RequestError(409, "job: run " + std::to_string(job->id) + " is " + job->state +
                                  ": it has no figures");
    return job;
  }

  struct FigureQuery {
    render::Stage stage = render::Stage::Update;
    std::string stage_name = "d";
    long frame = -1; ///< -1: the last
    double azimuth = NAN, elevation = NAN;
    int width = 0;
  };

  static FigureQuery figure_query(const httplib::Request& req) {
    FigureQuery q;
    if (req.has_param("stage")) {
      q.stage_name = req.get_param_value("stage");
      try {
        q.stage = render::parse_stage(q.stage_name);
      } catch (const std::exception&) {
        throw RequestError(400, "stage: must be one of: a, b, c, d, all");
      }
    }
    double v = 0;
    if (req.has_param("frame")) {
      if (!parse_double(req.get_param_value("frame"), v) || v < 0 || v != std::floor(v) || v > 1e6)
        throw RequestError(400, "frame: must be a whole number >= 0 (an index into times)");
      q.frame = long(v);
    }
    if (req.has_param("az")) {
      if (!parse_double(req.get_param_value("az"), v) || v < -360 || v > 360)
        throw RequestError(400, "az: must be >= -360 and <= 360 deg");
      q.azimuth = v;
    }
    if (req.has_param("el")) {
      if (!parse_double(req.get_param_value("el"), v) || v < -90 || v > 90)
        throw RequestError(400, "el: must be >= -90 and <= 90 deg");
      q.elevation = v;
    }
    if (req.has_param("width")) {
      if (!parse_double(req.get_param_value("width"), v) || v < 200 || v > 3000 ||
          v != std::floor(v))
        throw RequestError(400, "width: must be a whole number >= 200 and <= 3000 px");
      q.width = int(v);
    }
    return q;
  }

  /// The SVG of one stage (or all four) of a finished job at one of its frames.
  std::string figure_svg(Job& job, const FigureQuery& q) {
    // A finished job's frames and shared options never change: the lock guards the cache and
    // the legend bands, and figures render in parallel outside it.
    long n = 0, i = 0;
    std::string key;
    std::optional<double> band;
    {
      std::lock_guard<std::mutex> jl(job.m);
      n = long(job.dim == 2 ? job.frames2.size() : job.frames3.size());
      if (n == 0) throw RequestError(409, "job: run " + std::to_string(job.id) + " kept no frames");
      if (q.frame >= n)
        throw RequestError(400, "frame: must be < " + std::to_string(n) + " (the run's frames)");
      i = q.frame < 0 ? n - 1 : q.frame;
      key = q.stage_name + "/" + std::to_string(i) + "/" + render::fmt("%g", q.azimuth) + "/" +
            render::fmt("%g", q.elevation) + "/" + std::to_string(q.width);
      if (auto it = job.cache.find(key); it != job.cache.end()) return it->second;
      if (auto it = job.band.find(q.stage_name); it != job.band.end()) band = it->second;
    }
    const std::string tmp = job.dir + "/figure-" + std::to_string(++render_serial) + ".svg";
    const int width = q.width > 0 ? q.width : q.stage == render::Stage::All ? 1100 : 560;
    if (job.dim == 2) {
      render::FigureOptions o = job.shared2;
      o.format = render::Format::Svg, o.width = width, o.height = 0;
      if (!band) { // one legend band for every frame: the plot stays put as the time changes
        band = 0.0;
        for (const auto& f : job.frames2)
          band = std::max(*band, render::legend_band(f, q.stage, o));
        std::lock_guard<std::mutex> jl(job.m);
        job.band[q.stage_name] = *band;
      }
      o.min_band = *band;
      o.height = render::figure_size(job.frames2.front(), q.stage, o).second;
      render::render_figure(job.frames2[i], q.stage, o, tmp);
    } else {
      CameraSpec cam = job.outputs.camera;
      if (!std::isnan(q.azimuth)) cam.azimuth = q.azimuth;
      if (!std::isnan(q.elevation)) cam.elevation = q.elevation;
      render::FigureOptions o = view_options(job.outputs, "", cam);
      o.world3 = job.shared3.world3, o.energy_max = job.shared3.energy_max;
      o.format = render::Format::Svg, o.width = width, o.height = 0;
      o.height = render::figure_size(job.frames3.front(), q.stage, o).second;
      render::render_figure(job.frames3[i], q.stage, o, tmp);
    }
    std::string svg = slurp(tmp);
    std::error_code ec;
    fs::remove(tmp, ec);
    std::lock_guard<std::mutex> jl(job.m);
    if (job.cache.emplace(key, svg).second)
      job.cache_order.push_back(key), job.cached += svg.size();
    // At most 64 MiB of figures a job (a 3D Figure 2 is about 3 MB), the oldest dropped first.
    while (job.cached > (64u << 20) && job.cache_order.size() > 1) {
      job.cached -= job.cache[job.cache_order.front()].size();
      job.cache.erase(job.cache_order.front()), job.cache_order.pop_front();
    }
    return svg;
  }

  /// A zip of a job's figures at one frame (four stages and Figure 2), its charts, its report,
  /// summary and the modified scene.
  std::string figures_zip(Job& job, const FigureQuery& q0) {
    std::vector<std::pair<std::string, std::string>> files;
    for (const char* st : {"a", "b", "c", "d", "all"}) {
      FigureQuery q = q0;
      q.stage = render::parse_stage(st), q.stage_name = st;
      files.emplace_back(std::string(st == std::string("all") ? "fig2" : st) + ".svg",
                         figure_svg(job, q));
    }
    {
      std::lock_guard<std::mutex> jl(job.m);
      for (const auto& c : job.charts)
        files.emplace_back("charts/" + c, slurp(job.dir + "/charts/" + c));
      files.emplace_back("report.json", job.report.dump(2) + "\n");
      files.emplace_back("summary.txt", summary(job.report));
    }
    files.emplace_back(fs::path(job.file).stem().string() + ".json", modified_scene(job));
    const std::string path = job.dir + "/figures-" + std::to_string(++render_serial) + ".zip";
    int err = 0;
    zip_t* z = zip_open(path.c_str(), ZIP_CREATE | ZIP_TRUNCATE, &err);
    if (!z)
      throw std::runtime_error("cannot create the zip file (libzip error " + std::to_string(err) +
                               ")");
    for (const auto& [name, data] : files) {
      zip_source_t* src = zip_source_buffer(z, data.data(), data.size(), 0);
      if (!src || zip_file_add(z, name.c_str(), src, ZIP_FL_ENC_UTF_8 | ZIP_FL_OVERWRITE) < 0) {
        if (src) zip_source_free(src);
        zip_discard(z);
        throw std::runtime_error("cannot add " + name + " to the zip file");
      }
    }
    if (zip_close(z) != 0) {
      const std::string what = zip_strerror(z);
      zip_discard(z);
      throw std::runtime_error("cannot write the zip file: " + what);
    }
    std::string bytes = slurp(path);
    std::error_code ec;
    fs::remove(path, ec);
    return bytes;
  }

  /// The scene file with the job's --set overrides applied (not resolved: what a student edits).
  static std::string modified_scene(const Job& job) {
    json j = read_json(job.file);
    apply_overrides(j, job.sets, job.file);
    return j.dump(2) + "\n";
  }

  // ---- pages ----

  std::string index_page() const {
    std::ostringstream o;
    o << "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n"
      << "<title>actspline studio</title>\n<link rel=\"stylesheet\" href=\"/studio.css\">\n"
      << "</head><body>\n<h1>actspline studio</h1>\n"
      << "<p class=\"lead\">Pick a scene: its page has a control for every parameter; a change "
         "runs it again on this machine and redraws the figures.</p>\n";
    for (const auto& L : known_lessons(true)) {
      o << "<section class=\"lesson\" id=\"lesson-" << html(L.info.name.substr(0, 2)) << "\">\n"
        << "<h2>" << html(L.info.title) << "</h2>\n<p>" << html(L.info.idea) << "</p>\n<ul>\n";
      for (const auto& s : L.scenes)
        o << "<li><a class=\"scene-link\" href=\"/scene?scene=" << url_encode(s.key) << "\">"
          << html(s.key) << "</a> <span class=\"dim\">(" << s.dim << "D)</span> "
          << html(s.description.substr(0, 200)) << (s.description.size() > 200 ? "..." : "")
          << "</li>\n";
      if (L.scenes.empty()) o << "<li class=\"dim\">no scene file of its own (sweeps only)</li>\n";
      o << "</ul>\n</section>\n";
    }
    o << "</body></html>\n";
    return o.str();
  }

  // ---- the server ----

  void json_reply(httplib::Response& res, const json& j, int status = 200) {
    res.status = status;
    res.set_header("Cache-Control", "no-store");
    res.set_content(j.dump(-1, ' ', false, json::error_handler_t::replace), kJson);
  }

  /// Runs a handler; every exception becomes a JSON error reply (the server never falls over).
  using Endpoint = void (Impl::*)(const httplib::Request&, httplib::Response&);
  httplib::Server::Handler guarded(Endpoint f) {
    return [this, f](const httplib::Request& req, httplib::Response& res) {
      try {
        (this->*f)(req, res);
      } catch (const RequestError& e) {
        json_reply(res, {{"error", e.what()}, {"pointer", ""}}, e.status);
      } catch (const SceneError& e) {
        json_reply(res, error_json(e), 400);
      } catch (const std::exception& e) {
        json_reply(res, error_json(e), 400);
      } catch (...) {
        json_reply(res, {{"error", "internal error"}, {"pointer", ""}}, 500);
      }
    };
  }

  // ---- the endpoints ----

  /// GET /: the lessons, their ideas and links to their scenes.
  void page_index(const httplib::Request&, httplib::Response& res) {
    res.set_content(index_page(), "text/html; charset=utf-8");
  }

  /// GET /scene?scene=K: the scene page (its script builds the controls from /api/scene).
  void page_scene(const httplib::Request& req, httplib::Response& res) {
    const SceneEntry s = scene_entry(req);
    std::string page = kStudioScenePage;
    const std::string mark = "{{SCENE}}";
    for (auto p = page.find(mark); p != std::string::npos; p = page.find(mark))
      page.replace(p, mark.size(), html(s.key));
    res.set_content(page, "text/html; charset=utf-8");
  }

  /// GET /api/lessons: the lessons and their scenes.
  void api_lessons(const httplib::Request&, httplib::Response& res) {
    json out = json::array();
    for (const auto& L : known_lessons(true)) {
      json scenes = json::array();
      for (const auto& s : L.scenes)
        scenes.push_back({{"scene", s.key}, {"file", s.file}, {"dimension", s.dim}});
      out.push_back({{"lesson", L.info.name}, {"title", L.info.title}, {"scenes", scenes}});
    }
    json_reply(res, out);
  }

  /// GET /api/scene?scene=K: the controls, duration, dt, the studio's limits, a 3D camera.
  void api_scene(const httplib::Request& req, httplib::Response& res) {
    const SceneEntry s = scene_entry(req);
    int dim = 2;
    const json j = load_scene(s.file, {}, 0, dim);
    json out = {{"scene", s.key},
                {"file", s.file},
                {"name", fs::path(s.file).stem().string()},
                {"description", s.description},
                {"dimension", dim},
                {"duration", j["duration"]},
                {"dt", j["integrator"]["dt"]},
                {"controls", scene_controls(j)},
                {"limits",
                 {{"max_steps", opt.max_steps},
                  {"max_elements", opt.max_elements},
                  {"max_wall_s", opt.max_wall_s}}}};
    if (dim == 3)
      out["camera"] = {{"azimuth", j["outputs"]["camera"]["azimuth"]},
                       {"elevation", j["outputs"]["camera"]["elevation"]}};
    json_reply(res, out);
  }

  /// POST /api/run {"scene": K, "set": ["/pointer=value", ...]}: {"job": N}, or 400 with the
  /// command line's message and its pointer.
  void api_run(const httplib::Request& req, httplib::Response& res) {
    const json body = parse_json_strictly(req.body, "request body", true);
    if (!body.is_object() || !body.contains("scene") || !body["scene"].is_string())
      throw RequestError(400, "request body: must be {\"scene\": \"NN-lesson/file.json\", "
                              "\"set\": [\"/json/pointer=value\", ...]}");
    std::vector<std::string> sets;
    if (body.contains("set")) {
      if (!body["set"].is_array() || body["set"].size() > 500)
        throw RequestError(400, "request body: /set: must be an array of at most 500 "
                                "\"/json/pointer=value\" strings");
      for (const auto& s : body["set"]) {
        if (!s.is_string())
          throw RequestError(400, "request body: /set: must be an array of "
                                  "\"/json/pointer=value\" strings" +
                                      got(s));
        sets.push_back(s.get<std::string>());
      }
    }
    httplib::Request lookup;
    lookup.params.emplace("scene", body["scene"].get<std::string>());
    const auto job = start(scene_entry(lookup), sets);
    json_reply(res, {{"job", job->id}});
  }

  /// POST /api/stop {"scene": K}: stops the scene's running job (in its step loop).
  void api_stop(const httplib::Request& req, httplib::Response& res) {
    const json body = parse_json_strictly(req.body, "request body", true);
    if (!body.is_object() || !body.contains("scene") || !body["scene"].is_string())
      throw RequestError(400, "request body: must be {\"scene\": \"NN-lesson/file.json\"}");
    httplib::Request lookup;
    lookup.params.emplace("scene", body["scene"].get<std::string>());
    const SceneEntry s = scene_entry(lookup);
    std::shared_ptr<Job> job;
    {
      std::lock_guard<std::mutex> lock(m);
      job = slots[s.key].current;
    }
    bool stopped = false;
    if (job) {
      std::lock_guard<std::mutex> jl(job->m);
      if (!job->finished()) {
        if (job->stop_reason.empty()) job->stop_reason = "stopped by the Stop button";
        job->cancel = true, stopped = true;
      }
    }
    run_cv.notify_all();
    json_reply(res, {{"stopped", stopped}, {"job", job ? job->id : 0}});
  }

  /// GET /api/status?scene=K[&wait=MS]: the newest job and the newest that finished well.
  void api_status(const httplib::Request& req, httplib::Response& res) {
    const SceneEntry s = scene_entry(req);
    std::shared_ptr<Job> current, shown;
    auto look = [&] {
      std::lock_guard<std::mutex> lock(m);
      auto it = slots.find(s.key);
      if (it != slots.end()) current = it->second.current, shown = it->second.shown;
    };
    look();
    // ?wait=MS (at most 1000): answers when the newest job finishes, or after MS, so
    // that a page learns of the end at once and sees the progress in between.
    double wait_ms = 0;
    if (req.has_param("wait") &&
        (!parse_double(req.get_param_value("wait"), wait_ms) || wait_ms < 0 || wait_ms > 1000))
      throw RequestError(400, "wait: must be >= 0 and <= 1000 ms");
    if (current && wait_ms > 0) {
      std::unique_lock<std::mutex> lock(done_m);
      done_cv.wait_for(lock, std::chrono::duration<double, std::milli>(wait_ms), [&] {
        std::lock_guard<std::mutex> jl(current->m);
        return current->finished();
      });
      lock.unlock();
      look();
    }
    json out = {{"scene", s.key}, {"current", nullptr}, {"shown", nullptr}};
    if (current) out["current"] = job_json(*current);
    if (shown) out["shown"] = job_json(*shown);
    json_reply(res, out);
  }

  /// GET /api/figure?scene=K&job=N&stage=a|b|c|d|all[&frame=I&az=&el=&width=]: an SVG.
  void api_figure(const httplib::Request& req, httplib::Response& res) {
    const FigureQuery q = figure_query(req);
    const auto job = done_job(req);
    res.set_header("Cache-Control", "max-age=3600");
    res.set_content(figure_svg(*job, q), kSvg);
  }

  /// GET /api/chart?scene=K&job=N&name=F: one of the run's charts (SVG).
  void api_chart(const httplib::Request& req, httplib::Response& res) {
    const auto job = done_job(req);
    const std::string name = req.has_param("name") ? req.get_param_value("name") : "";
    std::string path;
    {
      std::lock_guard<std::mutex> jl(job->m);
      for (const auto& c : job->charts)
        if (c == name) path = job->dir + "/charts/" + c;
      if (path.empty()) {
        std::string names;
        for (const auto& c : job->charts) names += (names.empty() ? "" : ", ") + c;
        throw RequestError(404, "name: must be one of the run's charts: " + names);
      }
    }
    res.set_header("Cache-Control", "max-age=3600");
    res.set_content(slurp(path), kSvg);
  }

  /// GET /api/export/scene?scene=K&job=N: the scene file with the run's overrides.
  void api_export_scene(const httplib::Request& req, httplib::Response& res) {
    const auto job = done_job(req);
    res.set_header("Content-Disposition",
                   "attachment; filename=\"" + fs::path(job->file).stem().string() + ".json\"");
    res.set_content(modified_scene(*job), kJson);
  }

  /// GET /api/export/figures.zip?scene=K&job=N[&frame=I&az=&el=]: figures, charts, report.
  void api_export_zip(const httplib::Request& req, httplib::Response& res) {
    const FigureQuery q = figure_query(req);
    const auto job = done_job(req);
    res.set_header("Content-Disposition", "attachment; filename=\"" +
                                              fs::path(job->file).stem().string() +
                                              "-figures.zip\"");
    res.set_content(figures_zip(*job, q), "application/zip");
  }

  void routes() {
    // A browser keeps several connections open (keep-alive), each holding a worker while it
    // waits: cpp-httplib's default of 8 workers made figure requests queue behind idle
    // connections for a second or more.
    server.new_task_queue = [] { return new httplib::ThreadPool(64); };
    server.set_keep_alive_timeout(2);
    // cpp-httplib's default sets SO_REUSEPORT, with which a second studio on the same port
    // binds too and the kernel shares the connections between the two: SO_REUSEADDR only
    // (a restart need not wait for TIME_WAIT), so that a port in use is an error.
    server.set_socket_options([](socket_t sock) {
      int yes = 1;
      ::setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
    });
    server.set_payload_max_length(1 << 20);
    server.set_read_timeout(5, 0);
    server.set_write_timeout(5, 0);
    server.set_keep_alive_max_count(100);
    server.set_exception_handler(
        [](const httplib::Request&, httplib::Response& res, std::exception_ptr) {
          res.status = 500;
          res.set_content("{\"error\":\"internal error\",\"pointer\":\"\"}", kJson);
        });
    server.Get("/", guarded(&Impl::page_index));
    server.Get("/scene", guarded(&Impl::page_scene));
    server.Get("/studio.js", [](const httplib::Request&, httplib::Response& res) {
      res.set_content(kStudioScript, "text/javascript; charset=utf-8");
    });
    server.Get("/studio.css", [](const httplib::Request&, httplib::Response& res) {
      res.set_content(kStudioStyle, "text/css; charset=utf-8");
    });
    server.Get("/api/lessons", guarded(&Impl::api_lessons));
    server.Get("/api/scene", guarded(&Impl::api_scene));
    server.Post("/api/run", guarded(&Impl::api_run));
    server.Post("/api/stop", guarded(&Impl::api_stop));
    server.Get("/api/status", guarded(&Impl::api_status));
    server.Get("/api/figure", guarded(&Impl::api_figure));
    server.Get("/api/chart", guarded(&Impl::api_chart));
    server.Get("/api/export/scene", guarded(&Impl::api_export_scene));
    server.Get("/api/export/figures.zip", guarded(&Impl::api_export_zip));
  }

  void shutdown() {
    server.stop();
    // Each scene's newest job joins the one it replaced before it starts, so joining the
    // newest ones joins them all.
    std::vector<std::shared_ptr<Job>> jobs;
    {
      std::lock_guard<std::mutex> lock(m);
      for (auto& [k, s] : slots)
        if (s.current) jobs.push_back(s.current);
    }
    for (auto& j : jobs) j->cancel = true;
    run_cv.notify_all();
    for (auto& j : jobs)
      if (j->thread.joinable()) j->thread.join();
  }
};

Studio::Studio(StudioOptions opt) : impl_(std::make_unique<Impl>()) {
  impl_->opt = std::move(opt);
  if (impl_->opt.max_jobs < 1) impl_->opt.max_jobs = 1;
  if (impl_->opt.work_dir.empty()) {
    impl_->work = (fs::temp_directory_path() /
                   ("actspline-studio-" + std::to_string(::getpid()) + "-" +
                    std::to_string(reinterpret_cast<std::uintptr_t>(impl_.get()) % 100000)))
                      .string();
    impl_->own_work = true;
  } else {
    impl_->work = impl_->opt.work_dir;
  }
  fs::create_directories(impl_->work);
  if (find_lessons(impl_->opt.root).empty())
    throw std::runtime_error("--root " + impl_->opt.root +
                             ": no lessons there (folders NN-name/ with README.md and "
                             "checks.json)");
  impl_->known_lessons(true);
  impl_->routes();
}

Studio::~Studio() {
  impl_->shutdown();
  if (impl_->own_work) {
    std::error_code ec;
    fs::remove_all(impl_->work, ec);
  }
}

int Studio::bind() {
  const auto& o = impl_->opt;
  if (o.port == 0)
    impl_->port = impl_->server.bind_to_any_port(o.host);
  else
    impl_->port = impl_->server.bind_to_port(o.host, o.port) ? o.port : -1;
  if (impl_->port <= 0)
    throw std::runtime_error("--host " + o.host + " --port " + std::to_string(o.port) +
                             ": cannot listen there (in use, or not an address of this "
                             "machine; --port 0 takes a free one)");
  return impl_->port;
}

void Studio::serve() {
  impl_->server.listen_after_bind();
}

void Studio::stop() {
  impl_->server.stop();
}

int Studio::port() const {
  return impl_->port;
}

std::string Studio::url() const {
  const std::string& h = impl_->opt.host;
  return "http://" + (h.find(':') != std::string::npos ? "[" + h + "]" : h) + ":" +
         std::to_string(impl_->port) + "/";
}

void studio(const StudioOptions& opt) {
  Studio s(opt);
  s.bind();
  std::printf("studio: %s (lessons from %s; Ctrl-C stops)\n", s.url().c_str(), opt.root.c_str());
  std::fflush(stdout);
  g_stop = 0;
  std::signal(SIGINT, on_studio_signal);
  std::signal(SIGTERM, on_studio_signal);
  std::thread watcher([&] {
    while (!g_stop) std::this_thread::sleep_for(std::chrono::milliseconds(100));
    s.stop();
  });
  s.serve();
  g_stop = 1;
  watcher.join();
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
}

} // namespace actspline::app
