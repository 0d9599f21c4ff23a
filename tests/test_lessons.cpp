// Lessons that cannot drift (issue 14): every lesson folder has a checks.json that lists the
// commands its README gives and, per number the README states from them, where the tool writes
// it (a JSON pointer into the run's report.json, state.json or sweep.json). Each case here runs
// those commands as a student would (the real binary, the README's arguments, only --out
// changed) and checks that
//   - the README still gives each command and states each number verbatim, once (or a
//     "context" around it, such as its table row up to it, once);
//   - each number is the tool's value rounded to the digits the README writes (|value - stated|
//     <= half a unit of its last digit; "tolerance" overrides), or, for "below", that the value
//     (an array: its norm) is at most that bound (round-off quantities written as "~2e-13").
// A change to the core that moves a result fails here instead of leaving a stale lesson.
#include "app/scene_io.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <sstream>
#include <string>
#include <sys/wait.h>
#include <unistd.h>

namespace fs = std::filesystem;
using actspline::app::json;

namespace {

const fs::path kLessons = fs::path(ACTSPLINE_SOURCE_DIR) / "lessons";

std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

/// The README as one line per paragraph of commands: "\" continuations joined, blanks
/// collapsed, so that a command written over several lines is found whole.
std::string normalised(std::string text) {
  text = std::regex_replace(text, std::regex(R"(\\\n\s*)"), " ");
  return std::regex_replace(text, std::regex(R"([ \t]+)"), " ");
}

/// A number as a README writes it: a Unicode minus, a leading "~", an exponent.
double parse_stated(std::string s, double& half_unit) {
  const std::string minus = "\xE2\x88\x92"; // U+2212
  if (s.rfind("~", 0) == 0) s = s.substr(1);
  if (s.rfind(minus, 0) == 0) s.replace(0, minus.size(), "-");
  const auto e = s.find_first_of("eE");
  const std::string mantissa = s.substr(0, e);
  const auto dot = mantissa.find('.');
  const int decimals = dot == std::string::npos ? 0 : int(mantissa.size() - dot - 1);
  const int exponent = e == std::string::npos ? 0 : std::stoi(s.substr(e + 1));
  half_unit = 0.5 * std::pow(10.0, exponent - decimals);
  size_t used = 0;
  const double v = std::stod(s, &used);
  REQUIRE_MESSAGE(used == s.size(), "not a number: " << s);
  return v;
}

int occurrences(const std::string& text, const std::string& what) {
  int n = 0;
  for (auto at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

double magnitude(const json& v) {
  if (!v.is_array()) return std::abs(v.get<double>());
  double s = 0;
  for (const auto& x : v) s += x.get<double>() * x.get<double>();
  return std::sqrt(s);
}

void check_lesson(const std::string& name) {
  const fs::path dir = kLessons / name;
  const json checks = actspline::app::read_json((dir / "checks.json").string());
  const std::string readme = normalised(slurp(dir / "README.md"));
  const fs::path out =
      fs::temp_directory_path() / ("actspline_lesson_" + std::to_string(::getpid())) / name;
  fs::remove_all(out);
  fs::create_directories(out);
  // The commands, as the README gives them.
  std::map<std::string, fs::path> dirs;
  for (const auto& [run, spec] : checks["runs"].items()) {
    const std::string args = spec["args"];
    CAPTURE(args);
    // (A variant the README describes in words, "the same with basis X", says so.)
    if (spec.value("readme_command", true))
      CHECK_MESSAGE(readme.find("build/actspline " + args) != std::string::npos,
                    "the README no longer gives this command");
    const fs::path o = out / run;
    const std::string own = std::regex_replace(args, std::regex(R"( --out \S+)"), "");
    const std::string cmd = std::string(ACTSPLINE_BINARY) + " " + own + " --out " + o.string() +
                            " >" + (out / (run + ".log")).string() + " 2>&1";
    const int status = std::system(("cd " ACTSPLINE_SOURCE_DIR " && " + cmd).c_str());
    // A command may be meant to fail (a sweep whose runs diverge exits 3): its checks.json
    // says which status it expects.
    const int expected = spec.value("status", 0);
    REQUIRE_MESSAGE(WIFEXITED(status), slurp(out / (run + ".log")));
    REQUIRE_MESSAGE(WEXITSTATUS(status) == expected, slurp(out / (run + ".log")));
    dirs[run] = o;
  }
  int checked = 0;
  for (const auto& c : checks["checks"]) {
    const std::string stated = c["readme"], file = c.value("file", "report.json");
    const std::string pointer = c["pointer"];
    CAPTURE(stated);
    CAPTURE(pointer);
    CAPTURE(file);
    // Where the README states it: the number alone when it occurs once, else a "context" (the
    // text around it, e.g. its table row up to it) that occurs once and holds it.
    const std::string where = c.value("context", stated);
    CAPTURE(where);
    CHECK_MESSAGE(where.find(stated) != std::string::npos, "the context does not hold the number");
    CHECK_MESSAGE(occurrences(readme, where) == 1,
                  "the README states it "
                      << occurrences(readme, where)
                      << " times (1 expected: give a context that occurs once)");
    const json data = actspline::app::read_json((dirs.at(c["run"]) / file).string());
    const json::json_pointer p(pointer);
    REQUIRE_MESSAGE(data.contains(p), "the tool writes no value there");
    const json& value = data.at(p);
    if (value.is_string() && c.contains("pattern")) {
      // A message whose numbers a run cannot reproduce to the digit (a diverging run amplifies
      // round-off): its form, as a regular expression over the whole message.
      CHECK(
          std::regex_match(value.get<std::string>(), std::regex(c["pattern"].get<std::string>())));
    } else if (value.is_string()) { // a word the README writes as the tool does ("ok", "failed")
      CHECK(value.get<std::string>() == stated);
    } else if (c.contains("below")) {
      CHECK(magnitude(value) <= c["below"].get<double>());
    } else {
      double half = 0;
      const double want = parse_stated(stated, half);
      const double tol = c.value("tolerance", half * (1 + 1e-9));
      CHECK_MESSAGE(std::abs(value.get<double>() - want) <= tol,
                    "the tool computes " << value.get<double>());
    }
    ++checked;
  }
  CHECK(checked >= 5);
}

} // namespace

TEST_CASE("every lesson has a checks.json naming the numbers of its README") {
  int lessons = 0;
  for (const auto& e : fs::directory_iterator(kLessons))
    if (e.is_directory() &&
        std::isdigit(static_cast<unsigned char>(e.path().filename().string()[0]))) {
      CAPTURE(e.path().string());
      CHECK(fs::exists(e.path() / "checks.json"));
      ++lessons;
    }
  CHECK(lessons >= 4);
}

TEST_CASE("the stated-number rule: rounding to the written digits") {
  double h = 0;
  CHECK(parse_stated("\xE2\x88\x92"
                     "0.050006",
                     h) == doctest::Approx(-0.050006));
  CHECK(h == doctest::Approx(5e-7));
  CHECK(parse_stated("2.1e-11", h) == doctest::Approx(2.1e-11));
  CHECK(h == doctest::Approx(5e-13));
  CHECK(parse_stated("~2e-13", h) == doctest::Approx(2e-13));
  CHECK(parse_stated("427", h) == 427);
  CHECK(h == 0.5);
}

TEST_CASE("lesson 01's README numbers are what the tool computes") {
  check_lesson("01-contracting-bar");
}

TEST_CASE("lesson 05's README numbers are what the tool computes") {
  check_lesson("05-one-spring");
}

TEST_CASE("lesson 06's README numbers are what the tool computes") {
  check_lesson("06-transfer");
}

TEST_CASE("lesson 07's README numbers are what the tool computes") {
  check_lesson("07-explicit-implicit");
}

TEST_CASE("lesson 09's README numbers are what the tool computes") {
  check_lesson("09-bases");
}

TEST_CASE("lesson 10's README numbers are what the tool computes") {
  check_lesson("10-crawl");
}

TEST_CASE("lesson 11's README numbers are what the tool computes") {
  check_lesson("11-cost-accuracy");
}

TEST_CASE("lesson 02's README numbers are what the tool computes") {
  check_lesson("02-bending-snake");
}

// The heavy lessons (the SCA snakes' 3000 steps, the arm's 390 steps of 7,051 tets, the finer
// cylinder's 15,360 tets: 4-20 s each in Release) take many minutes under AddressSanitizer: the
// Release suite checks them, the ASan build leaves these cases out.
#if !defined(__SANITIZE_ADDRESS__)
TEST_CASE("lesson 03's README numbers are what the tool computes") {
  check_lesson("03-sca-snakes");
}

TEST_CASE("lesson 04's README numbers are what the tool computes") {
  check_lesson("04-arm");
}

TEST_CASE("lesson 08's README numbers are what the tool computes") {
  check_lesson("08-cylinder");
}
#endif
