// The quick bench suites, run once for all the test cases that read their output.
//
// Under ctest a fixture runs `actspline bench --quick --only <suites>` once before the test
// cases that need it (tests/CMakeLists.txt) and passes its directory in
// ACTSPLINE_BENCH_QUICK_DIR; a test binary started by hand runs the suites itself, once, into a
// temporary directory. Either way every test case reads the same fresh output.
#pragma once

#include <doctest/doctest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <sys/wait.h>
#include <unistd.h>

namespace actspline::test {

/// The directory holding the output of `bench --quick --only <suites>`; fails the test case
/// with the bench's log if the run failed.
inline const std::filesystem::path& bench_quick_dir(const std::string& suites) {
  namespace fs = std::filesystem;
  static const std::string first = suites; // one suite list per test binary: the cache is one
  REQUIRE_MESSAGE(suites == first, "bench_quick_dir: asked for " << suites << " after " << first);
  static const fs::path dir = [&] {
    if (const char* given = std::getenv("ACTSPLINE_BENCH_QUICK_DIR")) return fs::path(given);
    const fs::path d =
        fs::temp_directory_path() / ("actspline_bench_quick_" + std::to_string(::getpid()));
    fs::remove_all(d);
    const std::string log = d.string() + ".log";
    const std::string cmd = std::string("'") + ACTSPLINE_BINARY + "' bench --quick --only " +
                            suites + " --source '" + ACTSPLINE_SOURCE_DIR + "' --out '" +
                            d.string() + "' >'" + log + "' 2>&1";
    const int st = std::system(cmd.c_str());
    if (!WIFEXITED(st) || WEXITSTATUS(st) != 0) {
      std::ifstream in(log);
      const std::string text((std::istreambuf_iterator<char>(in)), {});
      FAIL("actspline bench --quick --only " << suites << " failed (" << st << "): " << text);
    }
    return d;
  }();
  // The fixture's run: its bench.json exists only if it finished, and it must be the output of
  // this build's binary (not left over from an earlier build, e.g. under ctest -FS).
  REQUIRE_MESSAGE(fs::exists(dir / "bench.json"),
                  "no bench output in " << dir.string() << " (did the ctest fixture fail?)");
  REQUIRE_MESSAGE(fs::last_write_time(dir / "bench.json") >=
                      fs::last_write_time(fs::path(ACTSPLINE_BINARY)),
                  dir.string() << "/bench.json is older than " << ACTSPLINE_BINARY
                               << ": rerun the fixture (ctest -R bench_quick)");
  return dir;
}

} // namespace actspline::test
