#include "app/watch.hpp"

#include "app/html.hpp"
#include "app/output_dir.hpp"
#include "app/run.hpp"
#include "app/scene_io.hpp"
#include "app/strict_json.hpp"

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <sstream>
#include <sys/stat.h>
#include <thread>

namespace actspline::app {

namespace fs = std::filesystem;

namespace {

volatile std::sig_atomic_t g_stop = 0;
extern "C" void on_signal(int) {
  g_stop = 1;
}

/// The file's modification time (ns) and size; {-1, -1} when it cannot be read.
std::pair<long long, long long> stamp(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return {-1, -1};
  return {static_cast<long long>(st.st_mtim.tv_sec) * 1000000000LL + st.st_mtim.tv_nsec,
          static_cast<long long>(st.st_size)};
}

std::string clock_time() {
  const std::time_t t = std::time(nullptr);
  char b[16];
  std::strftime(b, sizeof b, "%H:%M:%S", std::localtime(&t));
  return b;
}

} // namespace

std::string watch_page(const std::string& scene, const std::string& status,
                       const std::string& message, const std::string& summary,
                       const std::vector<std::string>& images, const std::string& dir,
                       bool flipbook, long run, long good_run) {
  std::ostringstream o;
  o << "<!doctype html>\n<html><head><meta charset=\"utf-8\">\n"
    << "<meta http-equiv=\"refresh\" content=\"1\">\n"
    << "<title>actspline watch: " << html(scene) << "</title>\n"
    << "<style>body{font-family:DejaVu Sans,sans-serif;margin:1.5em;max-width:1400px}"
       ".ok{color:#05733b}.error,.failed{color:#b00020}.running{color:#555}"
       "pre{background:#f4f4f4;padding:.6em;white-space:pre-wrap}"
       "img{max-width:100%;border:1px solid #ddd}figure{margin:1em 0}"
       "figcaption{font-size:90%;color:#444}</style></head><body>\n"
    << "<h1>" << html(scene) << "</h1>\n"
    << "<p class=\"" << html(status) << "\" id=\"status\">run " << run << ": " << html(status)
    << (message.empty() ? "" : ": ") << html(message) << "</p>\n";
  if (good_run > 0 && good_run != run)
    o << "<p id=\"kept\">Showing run " << good_run
      << ", the last good one: fix the scene and save it again.</p>\n";
  if (good_run > 0) {
    o << "<pre id=\"summary\">" << html(summary) << "</pre>\n";
    for (const auto& img : images)
      o << "<figure><img src=\"" << html(img) << "?v=" << good_run << "\" alt=\"" << html(img)
        << "\"><figcaption>" << html(img) << "</figcaption></figure>\n";
    o << "<p><a href=\"" << html(dir) << "/report.json\">report.json</a>";
    if (flipbook) o << " · <a href=\"" << html(dir) << "/flipbook.html\">flipbook</a>";
    o << "</p>\n";
  }
  o << "<p style=\"color:#777\">The page reloads every second. actspline watch re-runs the "
       "scene whenever its file is saved.</p>\n</body></html>\n";
  return o.str();
}

void watch(const WatchOptions& opt) {
  g_stop = 0;
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  const auto poll = std::chrono::duration<double>(opt.poll_s);
  fs::create_directories(opt.out_dir);
  long runs = 0, good = 0;
  std::string summary_text, name = fs::path(opt.scene_file).filename().string();
  std::vector<std::string> images;
  bool flipbook = false;
  std::string good_slot; // where the last good run's files are
  auto publish = [&](const std::string& status, const std::string& message) {
    write_atomically(
        opt.out_dir + "/watch.html",
        watch_page(name, status, message, summary_text, images, good_slot, flipbook, runs, good));
    json st = {{"scene", opt.scene_file}, {"runs", runs},     {"status", status},
               {"error", message},        {"good_run", good}, {"good_dir", good_slot},
               {"images", images}};
    write_atomically(opt.out_dir + "/watch.json", st.dump(2) + "\n");
  };
  std::pair<long long, long long> seen{-2, -2};
  while (!g_stop && (opt.max_runs <= 0 || runs < opt.max_runs)) {
    auto now = stamp(opt.scene_file);
    if (now == seen) {
      std::this_thread::sleep_for(poll);
      continue;
    }
    // An editor may still be writing: wait until the stamp holds for one poll.
    for (;;) {
      std::this_thread::sleep_for(poll);
      const auto again = stamp(opt.scene_file);
      if (again == now || g_stop) break;
      now = again;
    }
    seen = now;
    ++runs;
    publish("running", "");
    std::string status = "ok", message;
    const auto t0 = std::chrono::steady_clock::now();
    try {
      int dim = 2;
      json j = load_scene(opt.scene_file, opt.sets, opt.max_memory, dim);
      // Something to look at: the four panels at the end when the scene draws no figures.
      if (j["outputs"]["figures"].empty()) {
        double end = j["duration"].get<double>();
        if (opt.steps >= 0)
          end = std::min(end, double(opt.steps) * j["integrator"]["dt"].get<double>());
        j["outputs"]["figures"] = json::array({{{"stage", "all"}, {"times", {end}}}});
        resolve(j, opt.scene_file);
      }
      // Two slots, DIR/run-a and DIR/run-b: a run never writes over the last good result,
      // which the page keeps showing when this one fails.
      const std::string slot = good_slot == "run-a" ? "run-b" : "run-a";
      RunOptions ro;
      ro.out_dir = opt.out_dir + "/" + slot;
      ro.steps = opt.steps;
      const OutputDir out(ro.out_dir);
      ro.run_id = out.run_id();
      ro.removed_temporaries = out.removed();
      const json report = dim == 2 ? run<2>(build_scene<2>(j, opt.scene_file), opt.scene_file, ro)
                                   : run<3>(build_scene<3>(j, opt.scene_file), opt.scene_file, ro);
      good = runs, good_slot = slot;
      summary_text = summary(report);
      images.clear();
      flipbook = false;
      for (const auto& f : report["rendering"].value("written", json::array())) {
        const std::string file = f;
        flipbook = flipbook || file == "flipbook.html";
        const std::string ext = fs::path(file).extension().string();
        if ((ext == ".png" || ext == ".svg") && file.rfind("frames/", 0) != 0)
          images.push_back(slot + "/" + file);
      }
      if (!report["warnings"].empty())
        message = std::to_string(report["warnings"].size()) +
                  " warning(s): " + report["warnings"][0].get<std::string>() +
                  (report["warnings"].size() > 1 ? " ..." : "");
    } catch (const NumericalError& e) {
      status = "failed", message = e.what();
    } catch (const std::exception& e) {
      status = "error", message = e.what();
    }
    publish(status, message);
    if (!opt.quiet) {
      const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      std::printf("watch: %s run %ld: %s%s%s (%.2f s); %s/watch.html\n", clock_time().c_str(), runs,
                  status.c_str(), message.empty() ? "" : ": ", message.c_str(), s,
                  opt.out_dir.c_str());
      std::fflush(stdout);
    }
  }
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
}

} // namespace actspline::app
