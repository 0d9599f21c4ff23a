// The studio (app/studio.hpp, `actspline studio`): controls from the parameter table, runs with
// the command line's messages and the studio's limits, cancellation that stops the step loop,
// figures, exports, and a server that answers well-formed HTTP to every malformed request and
// keeps answering afterwards. Each test starts the server in-process on a free port.
#include "app/scene_io.hpp"
#include "app/studio.hpp"
#include "tests/shell.hpp"

#include <doctest/doctest.h>
#include <httplib.h>

#include <arpa/inet.h>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <netinet/in.h>
#include <random>
#include <sstream>
#include <string>
#include <sys/socket.h>
#include <thread>
#include <unistd.h>

namespace fs = std::filesystem;
using namespace actspline::app;

namespace {

const std::string kBar = "01-contracting-bar/bar.json";
const std::string kRoot = ACTSPLINE_SOURCE_DIR "/lessons/";
const std::string kBarFile = kRoot + kBar;

struct Server {
  std::unique_ptr<Studio> studio;
  std::thread thread;
  int port = 0;
  explicit Server(StudioOptions o = {}) {
    o.root = kRoot, o.port = 0;
    studio = std::make_unique<Studio>(o);
    port = studio->bind();
    thread = std::thread([this] { studio->serve(); });
  }
  ~Server() {
    studio->stop();
    thread.join();
    studio.reset();
  }
  httplib::Client client() const {
    httplib::Client c("127.0.0.1", port);
    c.set_read_timeout(60, 0);
    c.set_connection_timeout(5, 0);
    return c;
  }
};

json post_run(httplib::Client& c, const std::string& scene, const std::vector<std::string>& sets,
              int& status) {
  const json body = {{"scene", scene}, {"set", sets}};
  auto r = c.Post("/api/run", body.dump(), "application/json");
  REQUIRE(r);
  status = r->status;
  return json::parse(r->body);
}

/// Polls /api/status until run `id` of the scene has finished; returns its status.
json wait_for(httplib::Client& c, const std::string& scene, long id) {
  for (int i = 0; i < 6000; ++i) { // a safety net, not a timing: 6000 x 20 ms
    auto r = c.Get(("/api/status?scene=" + scene).c_str());
    REQUIRE(r);
    const json st = json::parse(r->body);
    if (st["current"].is_object() && st["current"]["id"] == id) {
      const std::string s = st["current"]["state"];
      if (s != "queued" && s != "running") return st["current"];
    } else if (st["current"].is_object() && st["current"]["id"].get<long>() > id) {
      return st["shown"].is_object() && st["shown"]["id"] == id ? st["shown"] : json();
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  FAIL("run " << id << " did not finish");
  return {};
}

double strain(const json& job) {
  return job["splines"][0]["strain"].get<double>();
}

} // namespace

TEST_CASE("studio: the controls come from the parameter table, with the scene's values") {
  int dim = 0;
  const json j = load_scene(kBarFile, {}, 0, dim);
  const json controls = scene_controls(j);
  auto find = [&](const std::string& p) {
    for (const auto& c : controls)
      if (c["pointer"] == p) return c;
    return json();
  };
  const json alpha = find("/splines/0/activation/keys/1/alpha");
  REQUIRE(alpha.is_object());
  CHECK(alpha["kind"] == "number");
  CHECK(alpha["value"] == 0.9);
  CHECK(alpha["lo"] == 0.0);
  CHECK(alpha["lo_open"] == true);
  CHECK(alpha["hi"] == 10.0);
  CHECK(alpha["allowed"] == "must be > 0 and <= 10");
  const json youngs = find("/material/youngs");
  CHECK(youngs["unit"] == "Pa");
  CHECK(youngs["hi"].is_null()); // unbounded above
  CHECK(youngs["default"] == 1e5);
  const json model = find("/material/model");
  CHECK(model["kind"] == "enum");
  CHECK(model["value"] == "corotational");
  CHECK(model["choices"].size() == 3);
  const json nx = find("/mesh/nx");
  CHECK(nx["kind"] == "integer");
  CHECK(nx["value"] == 40);
  CHECK(find("/splines/0/transfer/snap")["kind"] == "bool");
  CHECK(find("/duration")["value"] == 2.0);
  for (const auto& c : controls) {
    const std::string p = c["pointer"];
    CHECK_MESSAGE(p.rfind("/outputs", 0) != 0, p);
    CHECK(p != "/dimension");
  }
}

TEST_CASE("studio: bad input gets the command line's one-line message and its pointer") {
  Server s;
  auto c = s.client();
  int status = 0;
  const json e = post_run(c, kBar, {"/splines/0/kappa=-1"}, status);
  CHECK(status == 400);
  CHECK(e["pointer"] == "/splines/0/kappa");
  // The same words as `actspline run FILE --set ...` prints after "actspline: ".
  const fs::path out = fs::temp_directory_path() / ("studio_cli_" + std::to_string(::getpid()));
  const std::string cli =
      test::output_of(std::string(ACTSPLINE_BINARY) + " run " + kBarFile +
                      " --set /splines/0/kappa=-1 --out " + out.string() + " 2>&1");
  CHECK(cli == "actspline: " + e["error"].get<std::string>() + "\n");
  CHECK(e["error"] == kBarFile + ": /splines/0/kappa: must be >= 0 N (got -1)");
  fs::remove_all(out);
  // A bare word where a number belongs, an unknown key, a bad pointer.
  CHECK(post_run(c, kBar, {"/material/youngs=soft"}, status)["error"] ==
        kBarFile + ": /material/youngs: must be a number > 0 Pa (got \"soft\")");
  CHECK(status == 400);
  const json u = post_run(c, kBar, {"/material/yongs=1"}, status);
  CHECK(u["pointer"] == "/material/yongs");
  CHECK(u["error"].get<std::string>().find("did you mean youngs?") != std::string::npos);
  CHECK(post_run(c, kBar, {"material=1"}, status)["error"] ==
        "--set material=1: expected /json/pointer=value");
  CHECK(post_run(c, "../etc/passwd", {}, status)["error"].get<std::string>().rfind(
            "scene: no scene \"../etc/passwd\" under ", 0) == 0);
  CHECK(status == 404);
}

TEST_CASE("studio: the limits refuse a run before it starts, naming the field") {
  StudioOptions o;
  o.max_steps = 5000, o.max_elements = 1000;
  Server s(o);
  auto c = s.client();
  int status = 0;
  const json steps = post_run(c, kBar, {"/duration=10"}, status);
  CHECK(status == 400);
  CHECK(steps["pointer"] == "/duration");
  CHECK(steps["error"] == kBarFile +
                              ": /duration: the studio runs at most 5000 steps (duration / dt = "
                              "10000; actspline studio --max-steps)");
  const json mesh = post_run(c, kBar, {"/mesh/nx=400"}, status);
  CHECK(status == 400);
  CHECK(mesh["pointer"] == "/mesh");
  const int cores = std::max(1, int(std::thread::hardware_concurrency()));
  const json threads =
      post_run(c, kBar, {"/integrator/threads=" + std::to_string(cores + 1)}, status);
  CHECK(status == 400);
  CHECK(threads["error"] == kBarFile + ": /integrator/threads: the studio runs at most " +
                                std::to_string(cores) + " thread(s), this machine's (got " +
                                std::to_string(cores + 1) + ")");
  CHECK(mesh["error"].get<std::string>().find(
            "the studio runs at most 1000 elements (this mesh: 3200; ") != std::string::npos);
}

TEST_CASE("studio: a smaller alpha contracts the bar more, and the figures, charts and exports") {
  Server s;
  auto c = s.client();
  int status = 0;
  const long a = post_run(c, kBar, {}, status)["job"];
  REQUIRE(status == 200);
  const json ja = wait_for(c, kBar, a);
  REQUIRE(ja["state"] == "done");
  const long b = post_run(c, kBar, {"/splines/0/activation/keys/1/alpha=0.8"}, status)["job"];
  const json jb = wait_for(c, kBar, b);
  REQUIRE(jb["state"] == "done");
  CAPTURE(strain(ja));
  CAPTURE(strain(jb));
  // -kappa (1 - alpha) / (E A + kappa): -0.05 at alpha 0.9, -0.1 at 0.8 (the whole spline is a
  // little more, its ends pulled by point loads).
  CHECK(strain(ja) < -0.04);
  CHECK(strain(jb) < 1.8 * strain(ja));
  CHECK(jb["summary"].get<std::string>().find("alpha mean 0.8") != std::string::npos);
  CHECK(jb["sets"] == json::array({"/splines/0/activation/keys/1/alpha=0.8"}));
  const auto times = jb["times"];
  REQUIRE(times.size() >= 40);
  CHECK(times.back() == doctest::Approx(2.0));

  const std::string q = "/api/figure?scene=" + kBar + "&job=" + std::to_string(b);
  std::string last;
  for (const char* st : {"a", "b", "c", "d", "all"}) {
    auto r = c.Get((q + "&stage=" + st + "&frame=3").c_str());
    REQUIRE(r);
    CHECK(r->status == 200);
    CHECK(r->get_header_value("Content-Type") == "image/svg+xml; charset=utf-8");
    CHECK(r->body.find("<svg") != std::string::npos);
    CHECK(r->body != last);
    last = r->body;
  }
  // Another time, another figure; the same request, the same figure.
  auto d3 = c.Get((q + "&stage=d&frame=3").c_str()), d9 = c.Get((q + "&stage=d&frame=9").c_str());
  CHECK(d3->body != d9->body);
  CHECK(c.Get((q + "&stage=d&frame=3").c_str())->body == d3->body);
  auto bad = c.Get((q + "&stage=d&frame=" + std::to_string(times.size())).c_str());
  CHECK(bad->status == 400);
  CHECK(json::parse(bad->body)["error"] ==
        "frame: must be < " + std::to_string(times.size()) + " (the run's frames)");
  CHECK(c.Get((q + "&stage=e").c_str())->status == 400);
  auto gone = c.Get(("/api/figure?scene=" + kBar + "&job=999&stage=d").c_str());
  CHECK(gone->status == 404);

  REQUIRE(!jb["charts"].empty());
  auto chart = c.Get(("/api/chart?scene=" + kBar + "&job=" + std::to_string(b) +
                      "&name=" + jb["charts"][0].get<std::string>())
                         .c_str());
  CHECK(chart->status == 200);
  CHECK(chart->body.find("<svg") != std::string::npos);
  CHECK(c.Get(("/api/chart?scene=" + kBar + "&job=" + std::to_string(b) + "&name=../report.json")
                  .c_str())
            ->status == 404);

  // The modified scene: the file with the override, nothing else changed.
  auto sc = c.Get(("/api/export/scene?scene=" + kBar + "&job=" + std::to_string(b)).c_str());
  REQUIRE(sc->status == 200);
  json want = read_json(kBarFile);
  want["splines"][0]["activation"]["keys"][1]["alpha"] = 0.8;
  CHECK(json::parse(sc->body) == want);
  auto zip = c.Get(("/api/export/figures.zip?scene=" + kBar + "&job=" + std::to_string(b)).c_str());
  REQUIRE(zip->status == 200);
  CHECK(zip->body.rfind("PK\x03\x04", 0) == 0);
  for (const std::string name : {"a.svg", "b.svg", "c.svg", "d.svg", "fig2.svg", "report.json",
                                 "summary.txt", "bar.json", "charts/lengths.svg"})
    CHECK_MESSAGE(zip->body.find(name) != std::string::npos, name);
}

TEST_CASE("studio: a newer run cancels the running one in its step loop, and Stop stops it") {
  Server s;
  auto c = s.client();
  int status = 0;
  // 50000 steps: far more than the time it takes the next request to arrive.
  const long a = post_run(c, kBar, {"/duration=50", "/mesh/nx=80"}, status)["job"];
  REQUIRE(status == 200);
  const long b = post_run(c, kBar, {"/splines/0/kappa=2000"}, status)["job"];
  CHECK(b == a + 1);
  const json jb = wait_for(c, kBar, b);
  CHECK(jb["state"] == "done");
  // The first one ended in its step loop before the second started.
  CHECK(jb["replaced"]["id"] == a);
  CHECK(jb["replaced"]["state"] == "cancelled");
  CHECK(jb["replaced"]["step"].get<long>() < jb["replaced"]["steps"].get<long>());
  CHECK(jb["replaced"]["steps"] == 50000);
  // The first one is no longer kept: it never finished (the studio keeps the newest and the
  // newest that finished well).
  auto st = c.Get(("/api/status?scene=" + kBar).c_str());
  CHECK(json::parse(st->body)["shown"]["id"] == b);

  const long d = post_run(c, kBar, {"/duration=50", "/mesh/nx=80"}, status)["job"];
  // Wait until it runs (a safety net), then press Stop.
  for (int i = 0; i < 2000; ++i) {
    const json cur = json::parse(c.Get(("/api/status?scene=" + kBar).c_str())->body)["current"];
    if (cur["state"] == "running" && cur["step"].get<long>() > 0) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  auto stop = c.Post("/api/stop", json({{"scene", kBar}}).dump(), "application/json");
  REQUIRE(stop);
  CHECK(json::parse(stop->body)["stopped"] == true);
  const json jd = wait_for(c, kBar, d);
  CHECK(jd["state"] == "stopped");
  CHECK(jd["step"].get<long>() < jd["steps"].get<long>());
  CHECK(jd["error"].get<std::string>().rfind("stopped by the Stop button (cancelled at step ", 0) ==
        0);
}

TEST_CASE("studio: the wall-time limit stops a run in its step loop") {
  StudioOptions o;
  o.max_wall_s = 0.2;
  Server s(o);
  auto c = s.client();
  int status = 0;
  const long a = post_run(c, kBar, {"/duration=50", "/mesh/nx=80"}, status)["job"];
  const json ja = wait_for(c, kBar, a);
  CHECK(ja["state"] == "stopped");
  CHECK(ja["step"].get<long>() < ja["steps"].get<long>());
  CHECK(ja["error"].get<std::string>().rfind(
            "stopped at the studio's wall-time limit of 0.2 s (actspline studio --max-wall)", 0) ==
        0);
}

TEST_CASE("studio: pages: the index lists every lesson's scenes, a scene page names its scene") {
  Server s;
  auto c = s.client();
  auto index = c.Get("/");
  REQUIRE(index);
  CHECK(index->status == 200);
  CHECK(index->body.find("href=\"/scene?scene=01-contracting-bar/bar.json\"") != std::string::npos);
  CHECK(index->body.find("href=\"/scene?scene=08-cylinder/cylinder.json\"") != std::string::npos);
  CHECK(index->body.find("checks.json") == std::string::npos);
  auto page = c.Get(("/scene?scene=" + kBar).c_str());
  CHECK(page->status == 200);
  CHECK(page->body.find("data-scene=\"" + kBar + "\"") != std::string::npos);
  CHECK(c.Get("/scene?scene=nothing.json")->status == 404);
  auto info = c.Get(("/api/scene?scene=" + kBar).c_str());
  const json ij = json::parse(info->body);
  CHECK(ij["dimension"] == 2);
  CHECK(ij["controls"].size() > 30);
  auto cyl = json::parse(c.Get("/api/scene?scene=08-cylinder/cylinder.json")->body);
  CHECK(cyl["dimension"] == 3);
  CHECK(cyl["camera"]["azimuth"].is_number());
}

TEST_CASE("studio: request fuzzing: every request gets a well-formed answer, the server lives") {
  Server s;
  std::mt19937 rng(20261224);
  auto pick = [&](const std::vector<std::string>& v) { return v[rng() % v.size()]; };
  auto junk = [&](size_t n) {
    std::string t;
    for (size_t i = 0; i < n; ++i) t += char(rng() % 256);
    return t;
  };
  const std::vector<std::string> paths = {"/",
                                          "/scene",
                                          "/api/lessons",
                                          "/api/scene",
                                          "/api/run",
                                          "/api/stop",
                                          "/api/status",
                                          "/api/figure",
                                          "/api/chart",
                                          "/api/export/scene",
                                          "/api/export/figures.zip",
                                          "/studio.js",
                                          "/nothing",
                                          "/api/",
                                          "/..%2f..%2fetc/passwd",
                                          "//api//run"};
  const std::vector<std::string> keys = {"scene", "job",   "stage", "frame", "az",
                                         "el",    "width", "name",  "x"};
  const std::vector<std::string> values = {
      kBar,  "08-cylinder/cylinder.json", "1", "0",   "-1",   "1e308", "nan", "inf", "a",
      "all", "999999999999999999999",     "",  "%00", "../x", "0x10",  "3.5", "d",   "e"};
  const std::vector<std::string> bodies = {
      "",
      "{",
      "null",
      "[]",
      "{\"scene\": 1}",
      "{\"scene\": \"" + kBar + "\", \"set\": 5}",
      "{\"scene\": \"" + kBar + "\", \"set\": [1, 2]}",
      "{\"scene\": \"" + kBar + "\", \"set\": [\"/mesh/nx=1e9\"]}",
      "{\"scene\": \"" + kBar + "\", \"set\": [\"/a/99999999999=1\"]}",
      "{\"scene\": \"" + kBar + "\", \"set\": [\"/integrator/dt=NaN\"]}",
      "{\"scene\": \"" + kBar + "\", \"set\": [\"/splines/0/segments=0\"]}",
      "{\"scene\": \"" + kBar + "\", \"set\": [\"/duration=0\"]}",
      std::string(300, '[') + std::string(300, ']'),
      "{\"scene\": \"" + kBar + "\", \"scene\": \"x\"}"};
  long answered = 0, ok = 0, client_errors = 0, server_errors = 0, json_errors = 0;
  const int n = 3000;
  for (int i = 0; i < n; ++i) {
    auto c = s.client();
    std::string path = pick(paths);
    httplib::Params params;
    for (int k = int(rng() % 5); k > 0; --k)
      params.emplace(pick(keys), rng() % 4 == 0 ? junk(rng() % 20) : pick(values));
    if (!params.empty() && rng() % 2) path = httplib::append_query_params(path, params);
    if (rng() % 10 == 0) path += junk(rng() % 10); // raw bytes in the target (encoded by httplib)
    std::string body = rng() % 3 == 0 ? junk(rng() % 200) : pick(bodies);
    const int method = int(rng() % 5);
    auto send = [&]() -> httplib::Result {
      switch (method) {
      case 0:
      case 1:
        return c.Get(path.c_str());
      case 2:
      case 3:
        return c.Post(path.c_str(), body, rng() % 2 ? "application/json" : "text/plain");
      default:
        return rng() % 2 ? c.Put(path.c_str(), body, "application/json") : c.Delete(path.c_str());
      }
    };
    const httplib::Result r = send();
    CAPTURE(path);
    REQUIRE_MESSAGE(r, "no answer: " << httplib::to_string(r.error()));
    ++answered;
    CHECK(r->status >= 200);
    CHECK(r->status <= 599);
    if (r->status < 300)
      ++ok;
    else if (r->status < 500)
      ++client_errors;
    else
      ++server_errors;
    // Every error of the API is one line of JSON with an error and a pointer.
    if (r->status >= 400 &&
        r->get_header_value("Content-Type") == "application/json; charset=utf-8") {
      const json e = json::parse(r->body, nullptr, false);
      CHECK(e.is_object());
      if (e.is_object()) {
        CHECK(e["error"].is_string());
        CHECK(e["error"].get<std::string>().find('\n') == std::string::npos);
        ++json_errors;
      }
    }
  }
  // Raw bytes that are not HTTP at all, then the half-closed socket: a 400 or a closed
  // connection, never a crash.
  long raw = 0, raw_http = 0, raw_closed = 0, raw_reset = 0;
  const std::vector<std::string> lines = {
      "GET / HTTP/1.1\r\n", "POST /api/run HTTP/1.1\r\n", "GARBAGE\r\n",
      "GET /" + std::string(9000, 'a') + " HTTP/1.1\r\n", "GET / HTTP/9.9\r\nHost: x\r\n\r\n"};
  for (int i = 0; i < 300; ++i) {
    const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
    REQUIRE(fd >= 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(uint16_t(s.port));
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    REQUIRE(::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0);
    std::string msg = pick(lines);
    if (i % 2) msg += "Content-Length: " + pick({"5", "-1", "99999999999999999999", "x"}) + "\r\n";
    msg += junk(rng() % 300);
    if (i % 3 == 0) msg += "\r\n\r\n";
    (void)!::write(fd, msg.data(), msg.size());
    ::shutdown(fd, SHUT_WR);
    std::string reply;
    char buf[4096];
    ssize_t k = 0;
    while ((k = ::read(fd, buf, sizeof buf)) > 0) reply.append(buf, size_t(k));
    const bool reset = k < 0; // the server closed with our bytes unread: TCP reset
    ::close(fd);
    ++raw;
    raw_reset += reset ? 1 : 0;
    if (reply.empty()) {
      ++raw_closed;
      continue;
    }
    ++raw_http;
    CAPTURE(reply.substr(0, 40));
    CHECK(reply.rfind("HTTP/1.1 ", 0) == 0);
    CHECK(reply.size() >= 12);
    if (reply.size() >= 12) {
      const int code = std::atoi(reply.substr(9, 3).c_str());
      CHECK(code >= 200);
      CHECK(code <= 599);
    }
  }
  MESSAGE("request fuzz: " << answered << " of " << n << " answered (" << ok << " 2xx, "
                           << client_errors << " 4xx, " << server_errors << " 5xx; " << json_errors
                           << " JSON errors); raw: " << raw << " sent, " << raw_http
                           << " HTTP answers, " << raw_closed << " closed without one ("
                           << raw_reset << " by a reset)");
  CHECK(answered == n);
  CHECK(server_errors == 0);
  // ... and afterwards it still answers, and still runs a scene.
  auto c = s.client();
  auto index = c.Get("/");
  REQUIRE(index);
  CHECK(index->status == 200);
  int status = 0;
  const long id = post_run(c, kBar, {"/duration=0.1"}, status)["job"];
  REQUIRE(status == 200);
  CHECK(wait_for(c, kBar, id)["state"] == "done");
}

TEST_CASE("studio: --jobs 1: a second scene's run waits while the first one runs") {
  StudioOptions o;
  o.max_jobs = 1;
  Server s(o);
  auto c = s.client();
  const std::string spring = "05-one-spring/spring.json";
  int status = 0;
  const long a = post_run(c, kBar, {"/duration=50", "/mesh/nx=80"}, status)["job"];
  for (int i = 0; i < 2000; ++i) { // a safety net: until it runs
    const json cur = json::parse(c.Get(("/api/status?scene=" + kBar).c_str())->body)["current"];
    if (cur["state"] == "running") break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  const long b = post_run(c, spring, {}, status)["job"];
  REQUIRE(status == 200);
  // 50000 steps take seconds: the spring's run is still waiting for the one slot.
  const json waiting = json::parse(c.Get(("/api/status?scene=" + spring).c_str())->body)["current"];
  CHECK(waiting["id"] == b);
  CHECK(waiting["state"] == "queued");
  c.Post("/api/stop", json({{"scene", kBar}}).dump(), "application/json");
  CHECK(wait_for(c, kBar, a)["state"] == "stopped");
  CHECK(wait_for(c, spring, b)["state"] == "done");
}

TEST_CASE("studio: a port in use is an error, not a second server on it") {
  Server s;
  StudioOptions o;
  o.root = kRoot, o.port = s.port;
  Studio second(o);
  CHECK_THROWS_WITH(second.bind(), ("--host 127.0.0.1 --port " + std::to_string(s.port) +
                                    ": cannot listen there (in use, or not an address of this "
                                    "machine; --port 0 takes a free one)")
                                       .c_str());
}
