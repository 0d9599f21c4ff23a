// The course (app/course.hpp, `actspline course`): every lesson found with its title and idea,
// each of its README's commands run, and an index page whose every image loads in a real
// browser (headless Chromium, where it is installed: .ci/setup installs it).
#include "app/course.hpp"
#include "app/scene_io.hpp"
#include "tests/shell.hpp"

#include <doctest/doctest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <unistd.h>

namespace fs = std::filesystem;
using namespace actspline::app;

namespace {

std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

} // namespace

TEST_CASE("the course finds every lesson with its title, idea and what it builds on") {
  const auto lessons = find_lessons(ACTSPLINE_SOURCE_DIR "/lessons");
  REQUIRE(lessons.size() >= 4);
  for (size_t i = 0; i < lessons.size(); ++i) {
    const auto& L = lessons[i];
    CAPTURE(L.name);
    CHECK(L.title.rfind("Lesson " + L.name.substr(0, 2) + " ", 0) == 0);
    CHECK(L.idea.size() > 80);
    CHECK(L.idea.find("**") == std::string::npos); // Markdown marks taken out
    CHECK(L.builds_on.rfind("Builds on:", 0) == 0);
    if (i > 0) CHECK(lessons[i - 1].name < L.name);
  }
}

TEST_CASE("actspline course: the README's commands run, and the index links what they made") {
  const fs::path out =
      fs::temp_directory_path() / ("actspline_course_" + std::to_string(::getpid()));
  fs::remove_all(out);
  const std::string cmd = std::string(ACTSPLINE_BINARY) + " course --only 01 --out " +
                          out.string() + " >" + (out.string() + ".log") + " 2>&1";
  REQUIRE_MESSAGE(std::system(cmd.c_str()) == 0, slurp(out.string() + ".log"));
  const json course = read_json((out / "course.json").string());
  const json checks = read_json(ACTSPLINE_SOURCE_DIR "/lessons/01-contracting-bar/checks.json");
  CHECK(course["lessons"] == 1);
  CHECK(course["commands"] == checks["runs"].size());
  CHECK(course["failures"] == 0);
  // Every image the page shows exists (relative to the page), and each command's figures are
  // there: the bar's four-panel figures and charts, the sweep's chart and contact sheet.
  const std::string page = slurp(out / "index.html");
  const std::regex img(R"re(<img src="([^"]+)")re");
  int images = 0;
  for (auto it = std::sregex_iterator(page.begin(), page.end(), img); it != std::sregex_iterator();
       ++it, ++images)
    CHECK(fs::exists(out / (*it)[1].str()));
  CHECK(images >= 20);
  CHECK(page.find("01-contracting-bar/kappa/contact_sheet.png") != std::string::npos);
  CHECK(page.find("01-contracting-bar/bar/charts/lengths.png") != std::string::npos);
  CHECK(page.find("<h2>Lesson 01 ") != std::string::npos);
  // ... and in a browser every one of them loads.
  const char* chromium = "/usr/bin/chromium";
  if (!fs::exists(chromium)) {
    MESSAGE("headless Chromium check skipped: /usr/bin/chromium is not installed "
            "(apt-get install chromium; .ci/setup installs it)");
    return;
  }
  const std::string dom = test::output_of(std::string(chromium) +
                                          " --headless --no-sandbox --disable-gpu "
                                          "--virtual-time-budget=10000 --dump-dom file://" +
                                          (out / "index.html").string() + " 2>/dev/null");
  CHECK(dom.find("id=\"image-check\">images: " + std::to_string(images) + " of " +
                 std::to_string(images) + " loaded<") != std::string::npos);
  fs::remove_all(out);
}
