// Strict JSON (issue 13, items 1a and 5): nesting bounded before anything prints a value, keys
// given once, numbers within a double, NaN and Infinity named, every message one line with the
// place, and values in messages cut short.
#include "app/scene_io.hpp"
#include "app/strict_json.hpp"
#include "core/gmsh.hpp"

#include <doctest/doctest.h>

#include <filesystem>
#include <string>

#include <sys/stat.h>
#include <unistd.h>

using namespace actspline::app;

namespace {

std::string error_of(const std::string& text, const std::string& where = "s.json") {
  try {
    parse_json_strictly(text, where);
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

std::string set_error(const std::string& arg) {
  json j = json::parse(R"({"mesh": {"nx": 4}, "name": "a"})");
  try {
    apply_overrides(j, {arg}, "s.json");
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

std::string nested(int depth) {
  return std::string(size_t(depth), '[') + std::string(size_t(depth), ']');
}

} // namespace

TEST_CASE("nesting is bounded at 256 levels, with the place of the first level too deep") {
  CHECK(error_of(nested(256)) == "");
  CHECK(error_of(nested(257)) ==
        "s.json:1:257: arrays and objects nested more than 256 levels deep");
  // The fuzzer's reproducer: 55,000 levels (the error message used to print the value: SIGSEGV).
  CHECK(error_of("{\"mesh\":\n " + nested(55000) + "}") ==
        "s.json:2:257: arrays and objects nested more than 256 levels deep");
  // Brackets inside strings are text.
  CHECK(error_of("[\"" + std::string(300, '[') + "\"]") == "");
  // Through --set: the same limit, the argument shown cut short.
  const std::string e = set_error("/mesh/nx=" + nested(55000));
  CAPTURE(e);
  CHECK(e.find(": column 257: arrays and objects nested more than 256 levels deep") !=
        std::string::npos);
  CHECK(e.size() < 200);
}

TEST_CASE("a key given twice is an error naming both places") {
  const std::string text = "{\n  \"mesh\": {\"nx\": 0,\n           \"nx\": 4}\n}";
  CHECK(error_of(text) ==
        "s.json:3:12: duplicate key \"nx\" in /mesh (first at 2:12); give each key once");
  CHECK(error_of(R"({"a": 1, "a": 1})") ==
        "s.json:1:10: duplicate key \"a\" in the top-level object (first at 1:2); give each key "
        "once");
  // Keys compare decoded: "n\u0078" is "nx".
  CHECK(error_of(R"({"nx": 1, "n\u0078": 2})").find("duplicate key \"nx\"") != std::string::npos);
  // The same key in different objects is fine.
  CHECK(error_of(R"({"a": {"x": 1}, "b": {"x": 1}, "c": [{"x": 1}, {"x": 2}]})") == "");
}

TEST_CASE("numbers outside a double, NaN and Infinity are named with their place") {
  CHECK(error_of(R"({"mesh": {"nx": 1e400}})") ==
        "s.json:1:17: /mesh/nx: the number 1e400 is outside the range of a double (magnitude at "
        "most 1.8e308)");
  CHECK(error_of("[1, -2e999]") ==
        "s.json:1:5: /1: the number -2e999 is outside the range of a double (magnitude at most "
        "1.8e308)");
  // The fuzz target's finding: a control character inside the number's text is quoted escaped.
  CHECK(error_of("[0.01e308796{\b]") ==
        "s.json:1:2: /0: the number 0.01e308796{\\x08 is outside the range of a double "
        "(magnitude at most 1.8e308)");
  CHECK(error_of(R"({"a": NaN})")
            .rfind("s.json:1:7: malformed JSON: JSON has no NaN or Infinity: give a finite number",
                   0) == 0);
  CHECK(error_of(R"({"a": -Infinity})").find("JSON has no NaN or Infinity") != std::string::npos);
  // Through --set: not taken for a string.
  CHECK(set_error("/mesh/nx=NaN") == "--set \"/mesh/nx=NaN\": column 1: malformed JSON: JSON has "
                                     "no NaN or Infinity: give a finite number");
  // Other words still are strings.
  CHECK(set_error("/name=linear") == "");
}

TEST_CASE("invalid UTF-8 is named with the file or the --set argument") {
  const std::string m = error_of("{\"a\": \"\xff\"}");
  CAPTURE(m);
  CHECK(m.rfind("s.json:1:8: malformed JSON: ", 0) == 0);
  CHECK(set_error("/name=\xff") == "--set \"/name=\xef\xbf\xbd\": not valid UTF-8 text");
}

TEST_CASE("values in messages are cut to about 60 characters without printing the rest") {
  json big = json::array();
  for (int i = 0; i < 100000; ++i) big.push_back(i);
  const std::string b = brief(big);
  CHECK(b.size() == 60);
  CHECK(b.substr(0, 7) == "[0,1,2,");
  CHECK(b.substr(57) == "...");
  CHECK(brief(json::parse(R"({"a": [1, 2]})")) == R"({"a":[1,2]})");
  CHECK(got(json("x")) == " (got \"x\")");
  // A long string of 2-byte characters (é): the cut never splits one, so the message stays
  // valid UTF-8; and only the string's start is printed.
  std::string accents;
  for (int i = 0; i < 100000; ++i) accents += "\xc3\xa9";
  for (std::size_t max : {20, 21, 60, 61}) {
    const std::string a = brief(json(accents), max);
    CAPTURE(max);
    CHECK(a.size() <= max);
    CHECK(a.substr(a.size() - 3) == "...");
    CHECK_NOTHROW((void)json(a).dump()); // throws on invalid UTF-8
  }
}

TEST_CASE("keys in pointers are escaped: a message stays one line") {
  CHECK(pointer_token("a/b~c") == "a~1b~0c");
  CHECK(pointer_token("a\nb") == "a\\nb");
  CHECK(pointer_token(std::string("\x01", 1)) == "\\u0001");
  CHECK(pointer_token("") == "");
}

TEST_CASE("an empty key or one with a newline is an unknown key, printed on one line") {
  json j = json::parse(R"({"dimension": 2, "material": {"youngs": 1e5, "": 1}})");
  std::string e;
  try {
    resolve(j, "s.json");
  } catch (const std::exception& x) {
    e = x.what();
  }
  CHECK(e.rfind("s.json: /material/: unknown key; allowed here: ", 0) == 0);
  json k = json::parse(R"({"dimension": 2, "material": {"you\nngs": 1e5}})");
  e.clear();
  try {
    resolve(k, "s.json");
  } catch (const std::exception& x) {
    e = x.what();
  }
  CHECK(e.rfind("s.json: /material/you\\nngs: unknown key; did you mean youngs? allowed here: ",
                0) == 0);
  CHECK(e.find('\n') == std::string::npos);
}

TEST_CASE("a FIFO, device or directory given as a scene or mesh is refused at once") {
  // Opening a FIFO for reading would block until a writer came (issue 13, item 6).
  const std::string dir =
      std::filesystem::temp_directory_path() / ("actspline_fifo_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const std::string fifo = dir + "/scene.json";
  REQUIRE(::mkfifo(fifo.c_str(), 0600) == 0);
  std::string e;
  try {
    read_json(fifo);
  } catch (const std::exception& x) {
    e = x.what();
  }
  CHECK(e == fifo + ": not a regular file (a FIFO or device); give a scene file");
  try {
    actspline::read_gmsh<2>(fifo);
  } catch (const std::exception& x) {
    e = x.what();
  }
  CHECK(e == "mesh file '" + fifo +
                 "' is not a regular file (a directory, FIFO or device); give a .msh file");
  try {
    read_json("/dev/zero");
  } catch (const std::exception& x) {
    e = x.what();
  }
  CHECK(e == "/dev/zero: not a regular file (a FIFO or device); give a scene file");
  std::filesystem::remove_all(dir);
}

TEST_CASE("a byte-order mark does not hide a duplicate key or an overflow, parse messages keep "
          "their description") {
  CHECK(error_of("\xEF\xBB\xBF{\"a\": 1, \"a\": 2}").find("duplicate key \"a\"") !=
        std::string::npos);
  CHECK(error_of("\xEF\xBB\xBF[1e999]").find("the number 1e999 is outside the range") !=
        std::string::npos);
  const std::string m = error_of("[tru]");
  CAPTURE(m);
  CHECK(m.rfind("s.json:1:5: malformed JSON: syntax error while parsing value - invalid literal; "
                "last read: '[tru]'",
                0) == 0);
}

TEST_CASE("a --set index too long for a number is past the end, not a crash") {
  json j = json::parse(R"({"splines": [1, 2]})");
  std::string e;
  try {
    apply_overrides(j, {"/splines/99999999999999999999=1"}, "s.json");
  } catch (const std::exception& x) {
    e = x.what();
  }
  CHECK(e == "s.json: /splines/99999999999999999999: --set: index 99999999999999999999 is past "
             "the end of /splines (it has 2 entries)");
}

TEST_CASE("a comment in a scene gets a message that JSON has none, at its line and column") {
  const std::string expected = ": malformed JSON: JSON has no comments (// or /* */): remove it, "
                               "or say it in the scene's \"description\" string";
  CHECK(error_of("{\n  // the bar\n  \"dimension\": 2\n}") == "s.json:2:3" + expected);
  CHECK(error_of("{\"dimension\": 2, /* 2D */ \"duration\": 1}") == "s.json:1:18" + expected);
  // A division is no comment: nlohmann's own message.
  CHECK(error_of("{\"a\": 1/2}").find("comments") == std::string::npos);
}
