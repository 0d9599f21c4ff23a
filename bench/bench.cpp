#include "bench/bench.hpp"

#include "app/run.hpp"
#include "app/scene_io.hpp"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <stdexcept>

namespace actspline::bench {

std::vector<Suite>& suites() {
  static std::vector<Suite> all;
  return all;
}

Register::Register(std::string name, std::string what, std::function<json(const Options&)> run) {
  auto& all = suites();
  all.push_back({std::move(name), std::move(what), std::move(run)});
  std::sort(all.begin(), all.end(), [](const Suite& a, const Suite& b) { return a.name < b.name; });
}

json run_suites(const Options& opt, const std::vector<std::string>& only) {
  for (const auto& name : only)
    if (std::none_of(suites().begin(), suites().end(),
                     [&](const Suite& s) { return s.name == name; })) {
      std::string known;
      for (const auto& s : suites()) known += (known.empty() ? "" : ", ") + s.name;
      throw std::runtime_error("bench: unknown suite '" + name + "' (suites: " + known + ")");
    }
  std::filesystem::create_directories(opt.out_dir);
  json summary = {{"quick", opt.quick}, {"suites", json::object()}};
  const Stopwatch total;
  for (const auto& s : suites()) {
    if (!only.empty() && std::find(only.begin(), only.end(), s.name) == only.end()) continue;
    progress(opt, "bench " + s.name + ": " + s.what);
    const Stopwatch sw;
    json r = s.run(opt);
    summary["suites"][s.name] = {{"what", s.what}, {"wall_time_s", sw.seconds()}, {"summary", r}};
    progress(opt, "bench " + s.name + ": done in " + std::to_string(sw.seconds()) + " s");
  }
  summary["wall_time_s"] = total.seconds();
  write_json(opt, "bench.json", summary);
  return summary;
}

Quartiles quartiles(std::vector<double> v) {
  if (v.empty()) return {};
  std::sort(v.begin(), v.end());
  auto at = [&](double q) {
    const double pos = q * double(v.size() - 1);
    const size_t i = size_t(pos);
    const double f = pos - double(i);
    return i + 1 < v.size() ? (1 - f) * v[i] + f * v[i + 1] : v[i];
  };
  return {at(0.25), at(0.5), at(0.75)};
}

json to_json(const Quartiles& q) {
  return {{"q1", q.q1}, {"median", q.median}, {"q3", q.q3}};
}

json lesson(const Options& opt, const std::string& relative) {
  return app::read_json(opt.source_dir + "/" + relative);
}

std::string write_json(const Options& opt, const std::string& name, const json& j) {
  const std::string path = opt.out_dir + "/" + name;
  std::filesystem::create_directories(std::filesystem::path(path).parent_path());
  app::write_atomically(path, j.dump(2) + "\n");
  return path;
}

void progress(const Options& opt, const std::string& line) {
  if (opt.progress) std::fprintf(stderr, "%s\n", line.c_str());
}

} // namespace actspline::bench
