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
  v.pointer = arg.substr(0, eq);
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
    if (!e.is_object() || !e.contains("pointer") || !e["pointer"].is_string() ||
        !e.contains("values") || !e["values"].is_array() || e["values"].empty() || e.size() != 2)
      fail(at, "must be {\"pointer\": \"/json/pointer\", \"values\": [v1, v2, ...]} (got " +
                   brief(e) + ")");
    Vary v;
    v.pointer = e["pointer"];
    if (v.pointer.empty() || v.pointer[0] != '/') fail(at + "/pointer", "must start with '/'");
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
    for (size_t i = 0; i < opt.vary.size(); ++i)
      r.sets.push_back(opt.vary[i].pointer + "=" + opt.vary[i].values[r.pick[i]]);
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
      if (j.contains("outputs") && j["outputs"].is_object() && j["outputs"].contains("state"))
        outputs["state"] = j["outputs"]["state"];
      j["outputs"] = outputs;
      r.dim = resolve(j, file);
      const std::uint64_t limit = opt.max_memory > 0 ? opt.max_memory : default_memory_limit();
      check_resources(estimate_resources(j, r.dim, file), limit, file);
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
  const int hw = int(std::max(1u, std::thread::hardware_concurrency()));
  const int jobs = std::clamp(opt.jobs > 0 ? opt.jobs : hw, 1, int(count));
  std::atomic<long> next{0};
  std::mutex print;
  std::optional<render::FigureOptions> view3; // the first 3D run's camera and look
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

  // The table.
  std::vector<std::string> spline_names;
  for (const auto& r : runs)
    if (r.report.contains("metrics")) {
      for (const auto& s : r.report["metrics"]["splines"]) spline_names.push_back(s["name"]);
      break;
    }
  json table = json::array(), warnings = json::array();
  std::ostringstream csv;
  csv << "run";
  for (const auto& v : opt.vary) csv << "," << v.pointer;
  csv << ",status,warnings," << metric
      << ",kinetic_energy,max_displacement,inverted_elements,wall_time_s";
  for (const auto& n : spline_names) csv << ",strain:" << n;
  csv << "\n";
  auto cell = [](const std::string& s) {
    if (s.find_first_of(",\"\n") == std::string::npos) return s;
    std::string q = "\"";
    for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
    return q + "\"";
  };
  long failed = 0, with_warnings = 0, with_metric = 0;
  for (const auto& r : runs) {
    json values = json::object();
    for (size_t i = 0; i < opt.vary.size(); ++i)
      values[opt.vary[i].pointer] = json::parse(opt.vary[i].values[r.pick[i]], nullptr, false);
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
    csv << "\n";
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

  // The metric against the first varied parameter, one line per combination of the others.
  const Vary& first = opt.vary.front();
  bool numeric = true;
  std::vector<double> xs;
  for (const auto& text : first.values) {
    const json v = json::parse(text, nullptr, false);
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
    const auto m = number_at(r.report, metric);
    line.x.push_back(xs[r.pick[0]]);
    line.y.push_back(m ? *m : std::nan(""));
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
  co.log_x = span >= 100;
  if (with_metric > 0) {
    write_file_atomically(opt.out_dir + "/metric.png",
                          [&](const std::string& tmp) { render::render_chart(lines, co, tmp); });
    written.push_back("metric.png");
  }
  // ... and over time, where the runs recorded series.
  if (metric.rfind("/metrics/", 0) == 0) {
    const std::string sub = metric.substr(8);
    std::vector<render::Line> over;
    for (const auto& r : runs) {
      if (!r.report.contains("series")) continue;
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
      write_file_atomically(opt.out_dir + "/metric_over_time.png",
                            [&](const std::string& tmp) { render::render_chart(over, ct, tmp); });
      written.push_back("metric_over_time.png");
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
  for (const auto& r : runs) {
    if (!r.snap2 && !r.snap3) continue;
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
    write_file_atomically(opt.out_dir + "/contact_sheet.png", [&](const std::string& tmp) {
      if (!sheet2.empty())
        render::render_moments(sheet2, fo, tmp, text);
      else
        render::render_moments(sheet3, fo, tmp, text);
    });
    written.push_back("contact_sheet.png");
  }

  json vary = json::array();
  for (const auto& v : opt.vary) {
    json values = json::array();
    for (const auto& t : v.values) values.push_back(json::parse(t, nullptr, false));
    vary.push_back({{"pointer", v.pointer}, {"values", values}});
  }
  const json out = {{"scene", file},
                    {"vary", vary},
                    {"set", opt.sets},
                    {"metric", metric},
                    {"jobs", jobs},
                    {"runs", table},
                    {"warnings", warnings},
                    {"written", written},
                    {"wall_time_s", std::chrono::duration<double>(Clock::now() - t0).count()}};
  write_atomically(opt.out_dir + "/sweep.json", out.dump(2) + "\n");
  for (const auto& w : warnings)
    std::fprintf(stderr, "actspline: warning: %s: sweep: %s\n", file.c_str(),
                 w.get<std::string>().c_str());
  return out;
}

} // namespace actspline::app
