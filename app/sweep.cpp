#include "app/sweep.hpp"

#include "app/output_dir.hpp"
#include "app/outputs.hpp"
#include "app/resources.hpp"
#include "app/run.hpp"
#include "app/scene_io.hpp"
#include "app/strict_json.hpp"
#include "core/text.hpp"
#include "render/charts.hpp"
#include "render/stages.hpp"
#include "render/stages3d.hpp"

#include <algorithm>
#include <atomic>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <thread>

namespace actspline::app {

namespace fs = std::filesystem;

Vary parse_vary(const std::string& arg) {
  const auto eq = arg.find('=');
  if (arg.empty() || arg[0] != '/' || eq == std::string::npos || eq + 1 >= arg.size())
    throw std::invalid_argument("--vary " +
                                json(arg).dump(-1, ' ', false, json::error_handler_t::replace) +
                                ": expected /json/pointer=v1,v2,...");
  Vary v;
  // "/a,/b=..." : several pointers, one value each run.
  const std::string pointers = arg.substr(0, eq);
  for (size_t start = 0;;) {
    const size_t comma = pointers.find(",/", start);
    const std::string p =
        pointers.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
    (v.pointer.empty() ? v.pointer : v.also.emplace_back()) = p;
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  // Split at the commas outside brackets, braces and strings.
  int depth = 0;
  bool quoted = false;
  std::string cur;
  const std::string list = arg.substr(eq + 1);
  for (size_t i = 0; i < list.size(); ++i) {
    const char c = list[i];
    if (quoted) {
      if (c == '\\' && i + 1 < list.size())
        cur += c, cur += list[++i];
      else {
        if (c == '"') quoted = false;
        cur += c;
      }
      continue;
    }
    if (c == '"') quoted = true;
    if (c == '[' || c == '{') ++depth;
    if (c == ']' || c == '}') --depth;
    if (c == ',' && depth == 0) {
      v.values.push_back(cur), cur.clear();
      continue;
    }
    cur += c;
  }
  v.values.push_back(cur);
  for (const auto& value : v.values)
    if (value.empty())
      throw std::invalid_argument("--vary " + v.pointer + ": an empty value in '" +
                                  printable(list) + "' (values are separated by single commas)");
  return v;
}

bool is_sweep_file(const json& j) {
  return j.is_object() && j.contains("vary");
}

SweepOptions read_sweep_file(const std::string& path) {
  const json j = read_json(path);
  auto fail = [&](const std::string& ptr, const std::string& what) {
    throw SceneError(path, ptr, what);
  };
  if (!j.is_object()) fail("", "a sweep file is an object with \"scene\" and \"vary\"");
  static const std::vector<std::string> keys = {"description", "scene", "vary", "set",
                                                "metric",      "steps", "jobs"};
  for (const auto& [k, v] : j.items())
    if (std::find(keys.begin(), keys.end(), k) == keys.end())
      fail("/" + k, "unknown key; allowed: description, scene, vary, set, metric, steps, jobs");
  SweepOptions o;
  if (!j.contains("scene") || !j["scene"].is_string())
    fail("/scene", "must be the scene file's path (a string, relative to this file)");
  o.scene_file = (fs::path(path).parent_path() / j["scene"].get<std::string>()).string();
  const json& vary = j["vary"];
  if (!vary.is_array() || vary.empty())
    fail("/vary", "must be a non-empty array of {\"pointer\": \"/...\", \"values\": [...]}");
  for (size_t i = 0; i < vary.size(); ++i) {
    const std::string at = "/vary/" + std::to_string(i);
    const json& e = vary[i];
    const bool many = e.is_object() && e.contains("pointers");
    const bool shape_ok = e.is_object() && e.size() == 2 && e.contains("values") &&
                          e["values"].is_array() && !e["values"].empty() &&
                          (many ? e["pointers"].is_array() && !e["pointers"].empty()
                                : e.contains("pointer") && e["pointer"].is_string());
    if (!shape_ok)
      fail(at, "must be {\"pointer\": \"/json/pointer\", \"values\": [v1, v2, ...]} or "
               "{\"pointers\": [\"/a\", \"/b\"], \"values\": [...]} (got " +
                   brief(e) + ")");
    Vary v;
    const json ptrs = many ? e["pointers"] : json::array({e["pointer"]});
    for (size_t k = 0; k < ptrs.size(); ++k) {
      const std::string where = many ? at + "/pointers/" + std::to_string(k) : at + "/pointer";
      if (!ptrs[k].is_string() || ptrs[k].get<std::string>().empty() ||
          ptrs[k].get<std::string>()[0] != '/')
        fail(where, "must be a JSON pointer starting with '/'");
      (k == 0 ? v.pointer : v.also.emplace_back()) = ptrs[k].get<std::string>();
    }
    for (const auto& value : e["values"]) v.values.push_back(value.dump());
    o.vary.push_back(v);
  }
  if (j.contains("set")) {
    if (!j["set"].is_array()) fail("/set", "must be an array of \"/pointer=value\" strings");
    for (size_t i = 0; i < j["set"].size(); ++i) {
      if (!j["set"][i].is_string())
        fail("/set/" + std::to_string(i), "must be a \"/pointer=value\" string");
      o.sets.push_back(j["set"][i]);
    }
  }
  if (j.contains("metric")) {
    if (!j["metric"].is_string()) fail("/metric", "must be a JSON pointer into report.json");
    o.metric = j["metric"];
  }
  if (j.contains("steps")) {
    if (!j["steps"].is_number_integer() || j["steps"].get<long>() < 0 ||
        j["steps"].get<long>() > kMaxSteps)
      fail("/steps", "must be a whole number from 0 to " + std::to_string(kMaxSteps) + " (got " +
                         brief(j["steps"]) + ")");
    o.steps = j["steps"];
  }
  if (j.contains("jobs")) {
    if (!j["jobs"].is_number_integer() || j["jobs"].get<int>() < 1 || j["jobs"].get<int>() > 256)
      fail("/jobs", "must be a whole number from 1 to 256 (got " + brief(j["jobs"]) + ")");
    o.jobs = j["jobs"];
  }
  return o;
}

namespace {

/// A --set text as the scene gets it: JSON, or a bare word as a string (apply_overrides).
json value_of(const std::string& text) {
  const json v = json::parse(text, nullptr, false);
  return v.is_discarded() ? json(text) : v;
}

/// A value for tables and captions: the --set text, strings without their quotes.
std::string shown(const std::string& text) {
  try {
    const json v = json::parse(text);
    if (v.is_string()) return v.get<std::string>();
  } catch (const json::exception&) {
  }
  return text;
}

bool is_index(const std::string& token) {
  return !token.empty() && std::all_of(token.begin(), token.end(), [](char c) {
    return std::isdigit(static_cast<unsigned char>(c));
  });
}

/// The pointer in a legend or caption: its last name ("alpha" for .../keys/1/alpha).
std::string pointer_name(const std::string& p) {
  size_t at = p.size();
  while (at > 0) {
    const size_t slash = p.rfind('/', at - 1);
    const std::string token = p.substr(slash + 1, at - slash - 1);
    if (!is_index(token)) return token;
    at = slash;
  }
  return p;
}

/// A shell word: quoted when it holds anything but safe characters.
std::string shell_word(const std::string& s) {
  const bool safe = !s.empty() && std::all_of(s.begin(), s.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || std::strchr("/._-=+,:@", c);
  });
  if (safe) return s;
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

std::string number_text(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.9g", v);
  return b;
}

/// The value at `ptr` in j as a number, if it is one.
std::optional<double> number_at(const json& j, const std::string& ptr) {
  try {
    const json::json_pointer p(ptr);
    if (j.contains(p) && j.at(p).is_number()) return j.at(p).get<double>();
  } catch (const json::exception&) {
  }
  return std::nullopt;
}

struct Run {
  std::vector<std::string> sets; ///< the fixed and the varied overrides
  std::vector<size_t> pick;      ///< per varied parameter, the index of its value
  json scene;                    ///< validated, defaults filled, outputs reduced
  int dim = 2;
  std::string name, dir;
  json report;
  std::string status = "not run", error;
  double seconds = 0;
  std::optional<Snapshot<2>> snap2;
  std::optional<Snapshot<3>> snap3;
};

} // namespace

json sweep(const SweepOptions& opt) {
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  const std::string& file = opt.scene_file;
  if (opt.vary.empty()) throw std::invalid_argument("sweep needs at least one --vary");
  if (!opt.metric.empty() && opt.metric[0] != '/')
    throw std::invalid_argument("--metric " + printable(opt.metric) +
                                ": must be a JSON pointer into report.json, e.g. "
                                "/metrics/splines/0/strain");
  long count = 1;
  for (const auto& v : opt.vary) {
    count *= long(v.values.size());
    if (count > kMaxSweepRuns)
      throw std::invalid_argument("the sweep has more than " + std::to_string(kMaxSweepRuns) +
                                  " runs; vary fewer values");
  }
  // Every combination, validated before anything runs.
  const json base = read_json(file);
  const std::uint64_t limit = opt.max_memory > 0 ? opt.max_memory : default_memory_limit();
  double peak = 0; // the largest run's estimated memory
  int threads = 1; // the most element-loop threads a run asks for
  std::vector<Run> runs(static_cast<size_t>(count));
  const int digits = count > 100 ? 3 : 2;
  for (long k = 0; k < count; ++k) {
    Run& r = runs[size_t(k)];
    long rest = k;
    r.pick.assign(opt.vary.size(), 0);
    for (size_t i = opt.vary.size(); i-- > 0;) {
      r.pick[i] = size_t(rest % long(opt.vary[i].values.size()));
      rest /= long(opt.vary[i].values.size());
    }
    r.sets = opt.sets;
    for (size_t i = 0; i < opt.vary.size(); ++i) {
      r.sets.push_back(opt.vary[i].pointer + "=" + opt.vary[i].values[r.pick[i]]);
      for (const auto& p : opt.vary[i].also)
        r.sets.push_back(p + "=" + opt.vary[i].values[r.pick[i]]);
    }
    char name[24];
    std::snprintf(name, sizeof name, "%0*ld", digits, k);
    r.name = name;
    r.dir = opt.out_dir + "/runs/" + r.name;
    std::string which;
    for (size_t i = 0; i < opt.vary.size(); ++i)
      which += (i ? ", " : "") + opt.vary[i].pointer + "=" + opt.vary[i].values[r.pick[i]];
    try {
      json j = base;
      apply_overrides(j, r.sets, file);
      // The runs write their report and state, not the scene's figures: the sweep draws its
      // own. The series stay (the metric over time).
      json outputs = json::object();
      if (j.contains("outputs") && j["outputs"].is_object() &&
          j["outputs"].contains("series_every"))
        outputs["series_every"] = j["outputs"]["series_every"];
      // (The camera and view draw nothing themselves: the 3D contact sheet uses them.)
      for (const char* key : {"state", "camera", "view"})
        if (j.contains("outputs") && j["outputs"].is_object() && j["outputs"].contains(key))
          outputs[key] = j["outputs"][key];
      j["outputs"] = outputs;
      r.dim = resolve(j, file);
      const auto estimate = estimate_resources(j, r.dim, file);
      check_resources(estimate, limit, file);
      peak = std::max(peak, estimate.bytes);
      threads = std::max(threads, j["integrator"]["threads"].get<int>());
      r.scene = std::move(j);
    } catch (const std::exception& e) {
      throw std::runtime_error("sweep run " + r.name + " (" + which + "): " + e.what());
    }
  }
  if (!opt.metric.empty()) {
    try {
      (void)json::json_pointer(opt.metric);
    } catch (const json::exception&) {
      throw std::invalid_argument("--metric " + printable(opt.metric) +
                                  ": not a JSON pointer (a '~' must be followed by 0 or 1)");
    }
  }
  const std::string metric = !opt.metric.empty()
                                 ? opt.metric
                                 : (runs[0].scene["splines"].empty() ? "/metrics/max_displacement"
                                                                     : "/metrics/splines/0/strain");

  auto command_of = [&](const Run& r) {
    std::string command = "actspline run " + shell_word(file);
    for (const auto& s : r.sets) command += " --set " + shell_word(s);
    if (opt.steps >= 0) command += " --steps " + std::to_string(opt.steps);
    return command + " --out " + shell_word(r.dir);
  };
  if (opt.dry_run) {
    json list = json::array();
    for (const auto& r : runs) list.push_back({{"run", r.name}, {"command", command_of(r)}});
    return {{"scene", file}, {"metric", metric}, {"runs", list}, {"dry_run", true}};
  }
  const OutputDir top(opt.out_dir, /*for_run=*/false); // locked: one sweep here at a time
  std::error_code ec;
  fs::remove_all(opt.out_dir + "/runs", ec); // an earlier sweep's runs would stand beside these
  const int hw = int(std::max(1u, std::thread::hardware_concurrency()));
  // Runs at once: as asked (default the hardware threads), but no more than the memory limit
  // holds of the largest run, nor than the cores hold of their element-loop threads.
  int jobs = std::clamp(opt.jobs > 0 ? opt.jobs : hw, 1, int(count));
  const int by_memory = peak > 0 ? std::max(1, int(double(limit) / peak)) : jobs;
  const int by_cores = std::max(1, hw / threads);
  const int asked = jobs;
  jobs = std::min({jobs, by_memory, opt.jobs > 0 ? jobs : by_cores});
  json notes = json::array();
  if (jobs < asked)
    notes.push_back("runs at once: " + std::to_string(jobs) + " instead of " +
                    std::to_string(asked) + " (" +
                    (jobs == by_memory ? "the memory limit holds " + std::to_string(by_memory) +
                                             " runs of " + format_bytes(peak)
                                       : std::to_string(threads) + " element-loop threads a run") +
                    ")");
  std::atomic<long> next{0};
  std::mutex print;
  std::optional<render::FigureOptions> view3; // the first 3D run's camera and look
  std::string missing_metric;                 // a finished run whose report lacks the metric
  long finished = 0;
  auto work = [&] {
    for (long k; (k = next++) < count;) {
      Run& r = runs[size_t(k)];
      const auto tr = Clock::now();
      try {
        const OutputDir out(r.dir);
        RunOptions ro;
        ro.out_dir = r.dir;
        ro.steps = opt.steps;
        ro.run_id = out.run_id();
        ro.removed_temporaries = out.removed();
        ro.console_name = file + " [sweep run " + r.name + "]";
        ro.final_snapshot2 = [&r](const Snapshot<2>& s) { r.snap2 = s; };
        ro.final_snapshot3 = [&r](const Snapshot<3>& s) { r.snap3 = s; };
        if (r.dim == 2) {
          r.report = run<2>(build_scene<2>(r.scene, file), file, ro);
        } else {
          const auto scene = build_scene<3>(r.scene, file);
          {
            const std::lock_guard<std::mutex> lock(print);
            if (!view3) view3 = view_options(scene.outputs, "", scene.outputs.camera);
          }
          r.report = run<3>(scene, file, ro);
        }
        r.status = "ok";
      } catch (const NumericalError& e) {
        r.status = "failed", r.error = e.what();
        try { // run() wrote the failed run's report
          r.report = read_json(r.dir + "/report.json");
        } catch (const std::exception&) {
        }
      } catch (const std::exception& e) {
        r.status = "error", r.error = e.what();
      }
      r.seconds = std::chrono::duration<double>(Clock::now() - tr).count();
      if (r.status == "ok" && !number_at(r.report, metric)) {
        // A metric the report does not have: stop here rather than after every run.
        const std::lock_guard<std::mutex> lock(print);
        if (missing_metric.empty()) missing_metric = r.name;
        next = count;
      }
      if (opt.progress) {
        const std::lock_guard<std::mutex> lock(print);
        ++finished;
        std::string values;
        for (size_t i = 0; i < opt.vary.size(); ++i)
          values += (i ? " " : "") + opt.vary[i].pointer + "=" + opt.vary[i].values[r.pick[i]];
        const auto m = number_at(r.report, metric);
        std::printf("sweep: run %s (%ld/%ld) %s: %s, %s = %s, %.2f s\n", r.name.c_str(), finished,
                    count, values.c_str(), r.status.c_str(), metric.c_str(),
                    m ? number_text(*m).c_str() : "-", r.seconds);
        std::fflush(stdout);
      }
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < jobs; ++t) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
  if (!missing_metric.empty())
    throw std::invalid_argument("--metric " + metric + ": run " + missing_metric +
                                "'s report.json has no number there (see " + opt.out_dir +
                                "/runs/" + missing_metric + "/report.json for what exists)");

  // The table.
  std::vector<std::string> spline_names;
  for (const auto& r : runs)
    if (r.report.contains("metrics")) {
      for (const auto& s : r.report["metrics"]["splines"]) spline_names.push_back(s["name"]);
      break;
    }
  json table = json::array(), warnings = json::array();
  std::ostringstream csv;
  auto cell = [](const std::string& s) {
    if (s.find_first_of(",\"\n") == std::string::npos) return s;
    std::string q = "\"";
    for (char c : s) q += c == '"' ? std::string("\"\"") : c == '\n' ? " " : std::string(1, c);
    return q + "\"";
  };
  csv << "run";
  for (const auto& v : opt.vary) csv << "," << cell(v.pointer);
  csv << ",status,warnings," << cell(metric)
      << ",kinetic_energy,max_displacement,inverted_elements,wall_time_s";
  for (const auto& n : spline_names) csv << "," << cell("strain:" + n);
  csv << ",command,error\n";
  long failed = 0, with_warnings = 0, with_metric = 0;
  for (const auto& r : runs) {
    json values = json::object();
    for (size_t i = 0; i < opt.vary.size(); ++i)
      values[opt.vary[i].pointer] = value_of(opt.vary[i].values[r.pick[i]]);
    const std::string command = command_of(r);
    const json w = r.report.contains("warnings") ? r.report["warnings"] : json::array();
    const auto m = number_at(r.report, metric);
    json row = {{"run", r.name},           {"dir", "runs/" + r.name}, {"values", values},
                {"status", r.status},      {"warnings", w},           {"command", command},
                {"wall_time_s", r.seconds}};
    if (m) row["metric"] = *m, ++with_metric;
    if (!r.error.empty()) row["error"] = r.error;
    if (r.report.contains("metrics")) row["metrics"] = r.report["metrics"];
    table.push_back(row);
    if (r.status != "ok") ++failed;
    if (!w.empty()) ++with_warnings;
    csv << r.name;
    for (size_t i = 0; i < opt.vary.size(); ++i)
      csv << "," << cell(shown(opt.vary[i].values[r.pick[i]]));
    csv << "," << r.status << "," << w.size() << "," << (m ? number_text(*m) : "");
    for (const char* key :
         {"/metrics/kinetic_energy", "/metrics/max_displacement", "/metrics/inverted_elements"}) {
      const auto v = number_at(r.report, key);
      csv << "," << (v ? number_text(*v) : "");
    }
    csv << "," << number_text(r.seconds);
    for (size_t s = 0; s < spline_names.size(); ++s) {
      const auto v = number_at(r.report, "/metrics/splines/" + std::to_string(s) + "/strain");
      csv << "," << (v ? number_text(*v) : "");
    }
    csv << "," << cell(command) << "," << cell(r.error) << "\n";
  }
  if (failed > 0)
    warnings.push_back(std::to_string(failed) + " of " + std::to_string(count) +
                       " run(s) did not finish (status and error in sweep.csv and sweep.json)");
  if (with_warnings > 0)
    warnings.push_back(std::to_string(with_warnings) + " of " + std::to_string(count) +
                       " run(s) had warnings (each run's in sweep.json)");
  if (with_metric == 0)
    warnings.push_back("the metric " + metric +
                       " is a number in no run's report.json (see a report for what exists)");
  std::vector<std::string> written;
  write_atomically(opt.out_dir + "/sweep.csv", csv.str());
  written.push_back("sweep.csv");
  json vary = json::array();
  for (const auto& v : opt.vary) {
    json values = json::array();
    for (const auto& t : v.values) values.push_back(value_of(t));
    json entry = {{"pointer", v.pointer}, {"values", values}};
    if (!v.also.empty()) entry["also"] = v.also;
    vary.push_back(entry);
  }
  // The table first (the figures may fail; the numbers must not be lost), again at the end.
  auto write_json = [&] {
    const json out = {{"scene", file},
                      {"vary", vary},
                      {"set", opt.sets},
                      {"metric", metric},
                      {"jobs", jobs},
                      {"notes", notes},
                      {"runs", table},
                      {"warnings", warnings},
                      {"written", written},
                      {"wall_time_s", std::chrono::duration<double>(Clock::now() - t0).count()}};
    write_atomically(opt.out_dir + "/sweep.json", out.dump(2) + "\n");
    return out;
  };
  write_json();
  // Each figure on its own: one that cannot be drawn is a warning, not a lost sweep.
  auto draw = [&](const std::string& name, const std::function<void(const std::string&)>& f) {
    try {
      write_file_atomically(opt.out_dir + "/" + name, f);
      written.push_back(name);
    } catch (const std::exception& e) {
      warnings.push_back(name + " not drawn: " + e.what());
    }
  };

  // The metric against the first varied parameter, one line per combination of the others.
  const Vary& first = opt.vary.front();
  bool numeric = true;
  std::vector<double> xs;
  for (const auto& text : first.values) {
    const json v = value_of(text);
    numeric = numeric && v.is_number();
    xs.push_back(v.is_number() ? v.get<double>() : 0.0);
  }
  if (!numeric)
    for (size_t i = 0; i < xs.size(); ++i) xs[i] = double(i);
  std::map<std::vector<size_t>, render::Line> by_rest;
  for (const auto& r : runs) {
    std::vector<size_t> rest(r.pick.begin() + 1, r.pick.end());
    render::Line& line = by_rest[rest];
    if (line.x.empty()) {
      line.markers = true;
      for (size_t i = 1; i < opt.vary.size(); ++i)
        line.label += (i > 1 ? ", " : "") + pointer_name(opt.vary[i].pointer) + " = " +
                      shown(opt.vary[i].values[r.pick[i]]);
    }
    const auto m = r.status == "ok" ? number_at(r.report, metric) : std::nullopt;
    line.x.push_back(xs[r.pick[0]]);
    line.y.push_back(m ? *m : std::nan("")); // a failed run is a gap, not a point
  }
  std::vector<render::Line> lines;
  for (auto& [rest, line] : by_rest) lines.push_back(line);
  const bool positive =
      numeric && std::all_of(xs.begin(), xs.end(), [](double x) { return x > 0; });
  const double span =
      positive ? *std::max_element(xs.begin(), xs.end()) / *std::min_element(xs.begin(), xs.end())
               : 1.0;
  render::ChartOptions co;
  co.title =
      "sweep of " + fs::path(file).stem().string() + ": " + metric + " against " + first.pointer;
  co.x_label = numeric ? first.pointer : first.pointer + " (run order: see sweep.csv)";
  co.y_label = pointer_name(metric); // (the title has it whole: a long label overruns the axis)
  co.log_x = span >= 10;             // (values a decade or more apart: doubling steps, stiffnesses)
  if (with_metric > 0)
    draw("metric.png", [&](const std::string& tmp) { render::render_chart(lines, co, tmp); });
  // ... and over time, where the runs recorded series.
  if (metric.rfind("/metrics/", 0) == 0) {
    const std::string sub = metric.substr(8);
    std::vector<render::Line> over;
    for (const auto& r : runs) {
      if (!r.report.contains("series") || r.status != "ok") continue;
      render::Line line;
      for (size_t i = 0; i < opt.vary.size(); ++i)
        line.label += (i ? ", " : "") + pointer_name(opt.vary[i].pointer) + " = " +
                      shown(opt.vary[i].values[r.pick[i]]);
      for (const auto& e : r.report["series"]) {
        const auto t = number_at(e, "/time");
        const auto v = number_at(e, sub);
        if (t && v) line.x.push_back(*t), line.y.push_back(*v);
      }
      if (line.x.size() > 1) over.push_back(line);
    }
    if (!over.empty()) {
      render::ChartOptions ct = co;
      ct.title = "sweep of " + fs::path(file).stem().string() + ": " + metric + " over time";
      ct.x_label = "time [s]";
      ct.log_x = false;
      draw("metric_over_time.png",
           [&](const std::string& tmp) { render::render_chart(over, ct, tmp); });
    }
  }
  // The contact sheet: each finished run's final state, one box and one energy scale.
  render::SheetText text;
  std::optional<double> end_time;
  bool same_end = true;
  for (const auto& r : runs)
    if (const auto t = number_at(r.report, "/metrics/time")) {
      if (end_time && std::abs(*end_time - *t) > 1e-9) same_end = false;
      end_time = t;
    }
  text.title = "sweep of " + fs::path(file).stem().string() + ": " + std::to_string(count) +
               " runs, final states" +
               (end_time && same_end ? " at t = " + number_text(*end_time) + " s" : "") +
               (runs[0].dim == 2 ? " (one box, one energy scale)" : " (one camera, one box)");
  std::vector<Snapshot<2>> sheet2;
  std::vector<Snapshot<3>> sheet3;
  // At most kSheetPanels panels: a taller image than Cairo's 32767 px cannot be written.
  constexpr int kSheetPanels = 36;
  int shown_runs = 0, with_state = 0;
  for (const auto& r : runs) with_state += (r.snap2 || r.snap3) ? 1 : 0;
  if (with_state > kSheetPanels)
    warnings.push_back("contact_sheet.png shows the first " + std::to_string(kSheetPanels) +
                       " of " + std::to_string(with_state) + " runs");
  for (const auto& r : runs) {
    if (!r.snap2 && !r.snap3) continue;
    if (++shown_runs > kSheetPanels) break;
    std::string caption = r.name + ":";
    for (size_t i = 0; i < opt.vary.size(); ++i)
      caption += (i ? ", " : " ") + pointer_name(opt.vary[i].pointer) + " = " +
                 shown(opt.vary[i].values[r.pick[i]]);
    if (r.status != "ok") caption += " (" + r.status + ")";
    text.captions.push_back(caption);
    if (r.snap2) sheet2.push_back(*r.snap2);
    if (r.snap3) sheet3.push_back(*r.snap3);
  }
  const int n = int(sheet2.size() + sheet3.size());
  if (n > 0) {
    render::FigureOptions fo = sheet3.empty() ? render::FigureOptions{} : *view3;
    fo.width = 420 * std::min(n, 4);
    draw("contact_sheet.png", [&](const std::string& tmp) {
      if (!sheet2.empty())
        render::render_moments(sheet2, fo, tmp, text);
      else
        render::render_moments(sheet3, fo, tmp, text);
    });
  }

  const json out = write_json();
  for (const auto& n : notes)
    std::fprintf(stderr, "actspline: sweep: %s\n", n.get<std::string>().c_str());
  for (const auto& w : warnings)
    std::fprintf(stderr, "actspline: warning: %s: sweep: %s\n", file.c_str(),
                 w.get<std::string>().c_str());
  return out;
}

} // namespace actspline::app
