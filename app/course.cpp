#include "app/course.hpp"

#include "app/html.hpp"
#include "app/outputs.hpp"
#include "app/run.hpp"
#include "app/scene_io.hpp"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <sys/wait.h>

namespace actspline::app {

namespace fs = std::filesystem;

namespace {

std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

/// Markdown's inline marks taken out (the index shows plain text): **, `, and [text](link).
std::string plain(std::string s) {
  s = std::regex_replace(s, std::regex(R"(\[([^\]]*)\]\([^)]*\))"), "$1");
  s = std::regex_replace(s, std::regex(R"(\*\*|`)"), "");
  return s;
}

/// A shell word for the command shown and run: quoted unless plainly safe.
std::string quoted(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

} // namespace

std::vector<LessonInfo> find_lessons(const std::string& lessons_dir) {
  std::vector<LessonInfo> out;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(lessons_dir, ec)) {
    const std::string name = e.path().filename().string();
    if (!e.is_directory() || name.empty() || !std::isdigit(static_cast<unsigned char>(name[0])))
      continue;
    if (!fs::exists(e.path() / "README.md") || !fs::exists(e.path() / "checks.json")) continue;
    LessonInfo L;
    L.dir = e.path().string(), L.name = name;
    std::istringstream in(slurp(e.path() / "README.md"));
    std::string line, idea;
    bool in_idea = false;
    while (std::getline(in, line)) {
      if (L.title.empty() && line.rfind("# ", 0) == 0) L.title = line.substr(2);
      if (line.rfind("**Idea.**", 0) == 0) in_idea = true;
      if (in_idea) {
        if (line.empty())
          in_idea = false;
        else
          idea += (idea.empty() ? "" : " ") + line;
      }
      if (line.rfind("Builds on:", 0) == 0) L.builds_on = plain(line);
    }
    L.idea = plain(idea);
    if (L.idea.rfind("Idea. ", 0) == 0) L.idea = L.idea.substr(6);
    out.push_back(L);
  }
  std::sort(out.begin(), out.end(),
            [](const LessonInfo& a, const LessonInfo& b) { return a.name < b.name; });
  return out;
}

std::string course_page(const std::vector<LessonInfo>& lessons, const json& runs,
                        const std::string& out_dir) {
  std::ostringstream o;
  o << "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n"
    << "<title>actspline: the course</title>\n<style>"
    << "body{font-family:DejaVu Sans,sans-serif;margin:1.5em auto;max-width:1300px;"
       "padding:0 1em;color:#222}"
    << "nav a{margin-right:1em}section{border-top:1px solid #ccc;margin-top:2em}"
    << ".ok{color:#05733b}.failed{color:#b00020}.warn{color:#8a5a00}"
    << "code{background:#f4f4f4;padding:.1em .3em;word-break:break-all}"
    << ".figs{display:flex;flex-wrap:wrap;gap:10px}.figs figure{margin:0;width:410px}"
    << ".figs img{width:100%;border:1px solid #ddd}figcaption{font-size:80%;color:#555}"
    << "pre{background:#f4f4f4;padding:.5em;white-space:pre-wrap;font-size:85%}</style>\n"
    << "</head><body>\n<h1>actspline: the course</h1>\n"
    << "<p>Each lesson's README teaches one idea of the method: the prediction to make first, "
       "the commands, the results and exercises. Below, per lesson, what its commands made "
       "when this page was built.</p>\n<nav>";
  for (const auto& L : lessons)
    o << "<a href=\"#" << html(L.name) << "\">" << html(L.name) << "</a>";
  o << "</nav>\n";
  int failed = 0;
  for (const auto& L : lessons) {
    const std::string readme = fs::relative(fs::path(L.dir) / "README.md", out_dir).string();
    o << "<section id=\"" << html(L.name) << "\">\n<h2>" << html(L.title) << "</h2>\n"
      << "<p>" << html(L.idea) << "</p>\n<p><a href=\"" << html(readme)
      << "\">the lesson (README.md)</a>";
    if (!L.builds_on.empty()) o << " · " << html(L.builds_on);
    o << "</p>\n";
    if (!runs.contains(L.name)) continue;
    for (const auto& r : runs[L.name]) {
      const bool ok = r["status"].get<std::string>().rfind("ok", 0) == 0;
      failed += ok ? 0 : 1;
      o << "<h3>" << html(r["run"].get<std::string>()) << ": <span class=\""
        << (ok ? "ok" : "failed") << "\">" << html(r["status"].get<std::string>()) << "</span>";
      if (r["warnings"].get<int>() > 0)
        o << " <span class=\"warn\">(" << r["warnings"].get<int>() << " warning(s))</span>";
      o << " <small>" << r["seconds"].get<double>() << " s</small></h3>\n<p><code>actspline "
        << html(r["args"].get<std::string>()) << "</code></p>\n";
      if (!r["summary"].get<std::string>().empty())
        o << "<details><summary>console</summary><pre>" << html(r["summary"].get<std::string>())
          << "</pre></details>\n";
      o << "<div class=\"figs\">\n";
      for (const auto& img : r["images"]) {
        const std::string src = img;
        o << "<figure><a href=\"" << html(src) << "\"><img src=\"" << html(src)
          << "\" loading=\"eager\" alt=\"" << html(src) << "\"></a><figcaption>"
          << html(fs::path(src).filename().string()) << "</figcaption></figure>\n";
      }
      o << "</div>\n";
      for (const auto& link : r["links"])
        o << "<p><a href=\"" << html(link.get<std::string>()) << "\">"
          << html(fs::path(link.get<std::string>()).filename().string()) << "</a></p>\n";
    }
    o << "</section>\n";
  }
  // For a browser (tests/test_course.cpp, headless Chromium): how many images loaded.
  o << "<p id=\"image-check\">images: not checked (no script)</p>\n"
    << "<script>\nwindow.addEventListener('load', function () {\n"
       "  var imgs = document.images, bad = [];\n"
       "  for (var i = 0; i < imgs.length; ++i)\n"
       "    if (!imgs[i].complete || imgs[i].naturalWidth === 0) bad.push(imgs[i].alt);\n"
       "  document.getElementById('image-check').textContent = 'images: ' + (imgs.length - "
       "bad.length) + ' of ' + imgs.length + ' loaded' + (bad.length ? '; broken: ' + "
       "bad.join(', ') : '');\n});\n</script>\n"
    << "<p style=\"color:#777\">" << lessons.size() << " lessons, " << failed
    << " failed command(s). Built by <code>actspline course</code>.</p>\n</body></html>\n";
  return o.str();
}

json build_course(const CourseOptions& opt) {
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  std::vector<LessonInfo> lessons = find_lessons(opt.lessons_dir);
  if (!opt.only.empty()) {
    std::vector<LessonInfo> kept;
    for (const auto& L : lessons)
      for (const auto& o : opt.only)
        if (L.name == o || L.name.rfind(o + "-", 0) == 0) kept.push_back(L);
    for (const auto& o : opt.only) {
      bool found = false;
      for (const auto& L : kept) found = found || L.name == o || L.name.rfind(o + "-", 0) == 0;
      if (!found) {
        std::string names;
        for (const auto& L : lessons) names += (names.empty() ? "" : ", ") + L.name;
        throw std::invalid_argument("--only " + o + ": no such lesson; there are " + names);
      }
    }
    lessons = kept;
  }
  if (lessons.empty())
    throw std::invalid_argument(opt.lessons_dir + ": no lessons (folders NN-name with a README.md "
                                                  "and a checks.json)");
  fs::create_directories(opt.out_dir);
  const fs::path out = fs::absolute(opt.out_dir);
  json runs = json::object();
  int commands = 0, failures = 0;
  for (const auto& L : lessons) {
    // In the README's order (json sorts its keys; ordered_json keeps them as written).
    const auto checks = nlohmann::ordered_json::parse(slurp(fs::path(L.dir) / "checks.json"));
    json list = json::array();
    for (const auto& [name, spec] : checks["runs"].items()) {
      const std::string args = spec["args"];
      // The README's command with its own --out replaced by the course's.
      const std::string own = std::regex_replace(args, std::regex(R"( --out \S+)"), "");
      const fs::path dir = out / L.name / name;
      fs::remove_all(dir);
      fs::create_directories(dir);
      const std::string log = (dir / "console.txt").string();
      const std::string cmd = "cd " + quoted(opt.repo_dir) + " && " + quoted(opt.binary) + " " +
                              own + " --out " + quoted(dir.string()) + " >" + quoted(log) + " 2>&1";
      const auto tr = Clock::now();
      const int raw = std::system(cmd.c_str());
      const int status = WIFEXITED(raw) ? WEXITSTATUS(raw) : 128 + WTERMSIG(raw);
      const int expected = spec.value("status", 0); // a lesson may show a failure on purpose
      const double seconds = std::chrono::duration<double>(Clock::now() - tr).count();
      ++commands;
      json r = {{"run", name},
                {"args", own},
                {"seconds", std::round(seconds * 100) / 100},
                {"status", status == expected
                               ? (expected == 0 ? std::string("ok")
                                                : "ok (exit status " + std::to_string(status) +
                                                      ", as the lesson expects)")
                               : "failed (exit status " + std::to_string(status) + ")"},
                {"images", json::array()},
                {"links", json::array()},
                {"warnings", 0},
                {"summary", ""}};
      if (status != expected) ++failures;
      const fs::path rel = fs::path(L.name) / name;
      auto add = [&](const std::string& file) {
        const std::string ext = fs::path(file).extension().string();
        if (file.rfind("frames/", 0) == 0 || file.rfind("vtk", 0) == 0) return;
        if (ext == ".png" || ext == ".svg")
          r["images"].push_back((rel / file).string());
        else if (ext == ".html" || ext == ".mp4" || ext == ".gif" || ext == ".csv")
          r["links"].push_back((rel / file).string());
      };
      if (fs::exists(dir / "report.json")) {
        const json rep = read_json((dir / "report.json").string());
        r["warnings"] = rep.value("warnings", json::array()).size();
        r["summary"] = summary(rep);
        if (rep.contains("rendering"))
          for (const auto& f : rep["rendering"].value("written", json::array())) add(f);
      } else if (fs::exists(dir / "sweep.json")) {
        const json sw = read_json((dir / "sweep.json").string());
        r["warnings"] = sw.value("warnings", json::array()).size();
        for (const auto& f : sw.value("written", json::array())) add(f);
        add("sweep.csv");
      } else { // `figure`: the images it wrote
        std::vector<std::string> files;
        for (const auto& e : fs::directory_iterator(dir))
          if (e.is_regular_file()) files.push_back(e.path().filename().string());
        std::sort(files.begin(), files.end());
        for (const auto& f : files) add(f);
      }
      if (status != expected) r["summary"] = slurp(log);
      r["links"].push_back((rel / "console.txt").string());
      if (opt.progress) {
        std::printf("course: %s %s: %s (%.1f s)\n", L.name.c_str(), name.c_str(),
                    r["status"].get<std::string>().c_str(), seconds);
        std::fflush(stdout);
      }
      list.push_back(r);
    }
    runs[L.name] = list;
  }
  write_atomically((out / "index.html").string(), course_page(lessons, runs, out.string()));
  const json summary_json = {
      {"lessons", lessons.size()},
      {"commands", commands},
      {"failures", failures},
      {"runs", runs},
      {"wall_time_s", std::chrono::duration<double>(Clock::now() - t0).count()}};
  write_atomically((out / "course.json").string(), summary_json.dump(2) + "\n");
  return summary_json;
}

} // namespace actspline::app
