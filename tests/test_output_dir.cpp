// The --out directory (issue 13, items 3 and 4): failures to write exit 1 naming --out or the
// file, a second run into a directory being written is refused, a killed run's temporaries are
// removed by the next, and report.json never stands beside another run's state.json.
#include "app/output_dir.hpp"

#include <doctest/doctest.h>
#include <nlohmann/json.hpp>

#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>

#include <sys/wait.h>
#include <unistd.h>

using namespace actspline::app;
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

fs::path fresh(const std::string& name) {
  const fs::path d =
      fs::temp_directory_path() / ("actspline_outdir_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  return d;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

const std::string kBar = std::string(ACTSPLINE_SOURCE_DIR) + "/lessons/01-contracting-bar/bar.json";

/// `actspline run` with output into `out`; returns the exit status, stderr in `err`.
int run_cli(const fs::path& out, const std::string& extra, std::string& err) {
  const fs::path e = fs::temp_directory_path() /
                     ("actspline_outdir_stderr_" + std::to_string(::getpid()) + ".txt");
  const std::string cmd = std::string("'") + ACTSPLINE_BINARY + "' run '" + kBar + "' --out '" +
                          out.string() + "' " + extra + " > /dev/null 2> '" + e.string() + "'";
  const int status = std::system(cmd.c_str());
  err = slurp(e);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

} // namespace

TEST_CASE("temporary names are those write_file_atomically makes") {
  CHECK(is_temporary_name(".report.actspline-tmp1234.json"));
  CHECK(is_temporary_name(".bar-a-t0.100s.actspline-tmp99.png"));
  CHECK(is_temporary_name(".flipbook.actspline-tmp7.html"));
  CHECK(is_temporary_name(".report.actspline-tmp1234-17.json")); // pid-serial (threads)
  CHECK_FALSE(is_temporary_name("report.json"));
  CHECK_FALSE(is_temporary_name(".report.json"));
  CHECK_FALSE(is_temporary_name(".notes.tmp1"));                 // a user's file
  CHECK_FALSE(is_temporary_name("report.actspline-tmp12.json")); // not hidden
  CHECK_FALSE(is_temporary_name(".actspline.lock"));
}

TEST_CASE("an output directory is locked, cleared of temporaries and of the last report") {
  const fs::path d = fresh("lock");
  fs::create_directories(d / "figures");
  for (const fs::path& p :
       {d / ".report.actspline-tmp99.json", d / "figures" / ".a.actspline-tmp5.png", d / "keep.txt",
        d / ".notes.tmp1", d / "report.json", d / "state.json"})
    std::ofstream(p) << "x";
  std::string id;
  {
    const OutputDir out(d.string());
    CHECK(out.removed().size() == 2);
    CHECK_FALSE(fs::exists(d / ".report.actspline-tmp99.json"));
    CHECK_FALSE(fs::exists(d / "figures" / ".a.actspline-tmp5.png"));
    CHECK(fs::exists(d / "keep.txt"));
    CHECK(fs::exists(d / ".notes.tmp1"));
    CHECK_FALSE(fs::exists(d / "report.json")); // the commit record goes first
    CHECK(fs::exists(d / "state.json"));        // (without its report it is no result)
    id = out.run_id();
    CHECK(!id.empty());
    // A second run into it while the first holds it.
    try {
      const OutputDir second(d.string());
      FAIL("no error");
    } catch (const OutputError& e) {
      CHECK(std::string(e.what()) == "--out " + d.string() + ": another actspline run (pid " +
                                         std::to_string(::getpid()) +
                                         ") is writing into it; wait for it to finish or "
                                         "choose another --out");
    }
  }
  const OutputDir again(d.string()); // released with the first
  CHECK(again.run_id() != id);
}

TEST_CASE("the lock file is not followed through a symbolic link") {
  const fs::path d = fresh("symlink");
  fs::create_directories(d);
  const fs::path victim = d.string() + ".victim";
  std::ofstream(victim) << "keep me";
  fs::create_symlink(victim, d / ".actspline.lock");
  CHECK_THROWS_AS(OutputDir(d.string()), OutputError);
  CHECK(slurp(victim) == "keep me");
}

TEST_CASE("an --out that cannot be created is an error naming --out") {
  try {
    const OutputDir out("/proc/actspline-no-such-dir");
    FAIL("no error");
  } catch (const OutputError& e) {
    CHECK(std::string(e.what()) ==
          "--out /proc/actspline-no-such-dir: cannot create the directory (No such file or "
          "directory)");
  }
}

TEST_CASE("actspline run: a file that cannot be written exits 1 naming it, one line") {
  const fs::path d = fresh("cannot");
  fs::create_directories(d / "report.json" / "x"); // a directory where the report goes
  std::string err;
  CHECK(run_cli(d, "", err) == 1);
  CAPTURE(err);
  CHECK(err.rfind("actspline: " + (d / "report.json").string() +
                      ": cannot write the file (Is a directory); ",
                  0) == 0);
  CHECK(err.find(" file(s) written before it, the last ") != std::string::npos);
  CHECK(err.find("actspline:", 1) == std::string::npos); // one line (a sanitizer may add its own)
  CHECK(run_cli("/proc/actspline-no-such-dir", "", err) == 1);
  CHECK(err.rfind("actspline: --out /proc/actspline-no-such-dir: cannot create the directory "
                  "(No such file or directory); nothing was written\n",
                  0) == 0);
}

TEST_CASE("actspline run: report and state carry one run id, no state is left from another run") {
  const fs::path d = fresh("pair");
  std::string err;
  REQUIRE(run_cli(d, "--steps 20 --set /outputs='{\"state\":true}'", err) == 0);
  const json r1 = json::parse(slurp(d / "report.json")), s1 = json::parse(slurp(d / "state.json"));
  CHECK(r1.at("run_id") == s1.at("run_id"));
  REQUIRE(run_cli(d, "--steps 20 --set /outputs='{\"state\":true}'", err) == 0);
  const json r2 = json::parse(slurp(d / "report.json")), s2 = json::parse(slurp(d / "state.json"));
  CHECK(r2.at("run_id") == s2.at("run_id"));
  CHECK(r2.at("run_id") != r1.at("run_id"));
  // A run that writes no state removes the last one.
  REQUIRE(run_cli(d, "--steps 20 --set /outputs='{\"state\":false}'", err) == 0);
  CHECK_FALSE(fs::exists(d / "state.json"));
  CHECK(fs::exists(d / "report.json"));
}

TEST_CASE("actspline run: killed at random moments, a report never stands beside another run's "
          "state, and the next run removes the temporaries") {
  const fs::path d = fresh("kill");
  std::string err;
  REQUIRE(run_cli(d, "--set /outputs/state=true", err) == 0);
  int mixed = 0, with_report = 0, kills = 12;
  for (int k = 0; k < kills; ++k) {
    const pid_t pid = ::fork();
    REQUIRE(pid >= 0);
    if (pid == 0) {
      const std::string out = d.string();
      ::execl(ACTSPLINE_BINARY, ACTSPLINE_BINARY, "run", kBar.c_str(), "--out", out.c_str(),
              "--set", "/outputs/state=true", static_cast<char*>(nullptr));
      ::_exit(127);
    }
    // Kill during the run, its figures or its final writes (the lesson takes 0.5-1 s here).
    std::this_thread::sleep_for(std::chrono::milliseconds(30 + 70 * k));
    ::kill(pid, SIGKILL);
    int status = 0;
    ::waitpid(pid, &status, 0);
    if (fs::exists(d / "report.json")) {
      ++with_report;
      const json r = json::parse(slurp(d / "report.json"));
      if (!fs::exists(d / "state.json") ||
          json::parse(slurp(d / "state.json")).at("run_id") != r.at("run_id"))
        ++mixed;
    }
  }
  MESSAGE(kills, " kills: ", with_report, " left a report, ", mixed, " a mixed pair");
  CHECK(mixed == 0);
  // The next run removes whatever temporaries the kills left, and completes.
  REQUIRE(run_cli(d, "--set /outputs/state=true --steps 100", err) == 0);
  for (const auto& e : fs::recursive_directory_iterator(d))
    CHECK_FALSE(is_temporary_name(e.path().filename().string()));
}
