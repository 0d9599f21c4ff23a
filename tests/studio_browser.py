#!/usr/bin/env python3
"""The studio in a real browser (issue 16): starts `actspline studio` on a free port and drives
headless Chromium (Debian's /usr/bin/chromium) over the DevTools protocol on a pipe
(--remote-debugging-pipe: JSON messages ended by NUL on file descriptors 3 and 4), with
python3's standard library only: nothing to download, so it runs offline and in CI as it is.

It loads the index, clicks lesson 01's scene, waits for the first run, drags the alpha slider
with the mouse, waits for the re-run, and checks that the figure changed, that the summary shows
the new strain (more contraction for a smaller alpha, near the 1D prediction) and that the
command line shows the --set line. Screenshots go to --out (index.png, scene-before.png,
scene-after.png). Exit status 0 passed, 1 failed, 77 skipped (no Chromium).

  --measure N [--scene KEY]: instead, drags the slider N times and prints the median time from
  the slider's release to the four redrawn figures (the page measures it: window.studio.timings).
"""
import argparse
import base64
import fcntl
import hashlib
import json
import os
import queue
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time

CHROMIUM = "/usr/bin/chromium"
ALPHA = "/splines/0/activation/keys/1/alpha"


class Failure(Exception):
    pass


class Browser:
    """Chromium with the DevTools protocol on a pipe, one page attached (flat sessions)."""

    def __init__(self, profile):
        to_child_r, self.to_child = os.pipe()
        self.from_child, from_child_w = os.pipe()
        # Out of the way of 3 and 4, where the child needs them.
        r = fcntl.fcntl(to_child_r, fcntl.F_DUPFD, 10)
        w = fcntl.fcntl(from_child_w, fcntl.F_DUPFD, 10)
        os.close(to_child_r)
        os.close(from_child_w)

        def child_fds():
            os.dup2(r, 3)
            os.dup2(w, 4)

        self.proc = subprocess.Popen(
            [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
             "--no-default-browser-check", "--disable-extensions", "--mute-audio",
             "--remote-debugging-pipe", "--user-data-dir=" + profile, "about:blank"],
            pass_fds=(3, 4), preexec_fn=child_fds, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL)
        os.close(r)
        os.close(w)
        self.next_id = 0
        self.replies = {}
        self.events = queue.Queue()
        self.cv = threading.Condition()
        threading.Thread(target=self._reader, daemon=True).start()
        target = self.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        self.session = self.call("Target.attachToTarget",
                                 {"targetId": target, "flatten": True})["sessionId"]
        self.page("Page.enable")
        self.page("Runtime.enable")
        self.page("Emulation.setDeviceMetricsOverride",
                  {"width": 1500, "height": 1150, "deviceScaleFactor": 1, "mobile": False})

    def _reader(self):
        buf = b""
        while True:
            chunk = os.read(self.from_child, 1 << 16)
            if not chunk:
                break
            buf += chunk
            while b"\0" in buf:
                msg, buf = buf.split(b"\0", 1)
                m = json.loads(msg)
                if "id" in m:
                    with self.cv:
                        self.replies[m["id"]] = m
                        self.cv.notify_all()
                else:
                    self.events.put(m)

    def call(self, method, params=None, session=None, timeout=60):
        self.next_id += 1
        i = self.next_id
        m = {"id": i, "method": method, "params": params or {}}
        if session:
            m["sessionId"] = session
        os.write(self.to_child, json.dumps(m).encode() + b"\0")
        deadline = time.time() + timeout
        with self.cv:
            while i not in self.replies:
                left = deadline - time.time()
                if left <= 0:
                    raise Failure("no answer to " + method)
                self.cv.wait(left)
            reply = self.replies.pop(i)
        if "error" in reply:
            raise Failure(method + ": " + json.dumps(reply["error"]))
        return reply.get("result", {})

    def page(self, method, params=None, timeout=60):
        return self.call(method, params, self.session, timeout)

    def eval(self, expression):
        r = self.page("Runtime.evaluate",
                      {"expression": expression, "awaitPromise": True, "returnByValue": True})
        if "exceptionDetails" in r:
            raise Failure("script error: " + json.dumps(r["exceptionDetails"])[:500])
        return r["result"].get("value")

    def wait_for(self, expression, what, timeout=90):
        deadline = time.time() + timeout
        while time.time() < deadline:
            if self.eval(expression):
                return
            time.sleep(0.05)
        raise Failure("timed out waiting for " + what)

    def load(self, url):
        while not self.events.empty():
            self.events.get()
        self.page("Page.navigate", {"url": url})
        self.wait_load()

    def wait_load(self, timeout=30):
        deadline = time.time() + timeout
        while time.time() < deadline:
            try:
                e = self.events.get(timeout=0.2)
            except queue.Empty:
                continue
            if e.get("method") == "Page.loadEventFired":
                return
        raise Failure("the page did not load")

    def mouse(self, kind, x, y):
        self.page("Input.dispatchMouseEvent", {"type": kind, "x": x, "y": y, "button": "left",
                                               "buttons": 1 if kind != "mouseReleased" else 0,
                                               "clickCount": 1})

    def click(self, x, y):
        self.mouse("mousePressed", x, y)
        self.mouse("mouseReleased", x, y)

    def screenshot(self, path):
        data = self.page("Page.captureScreenshot", {"format": "png"})["data"]
        with open(path, "wb") as f:
            f.write(base64.b64decode(data))
        return path

    def close(self):
        try:
            self.call("Browser.close", timeout=5)
        except Exception:
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()


def start_studio(binary, root):
    proc = subprocess.Popen([binary, "studio", "--port", "0", "--root", root],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    line = proc.stdout.readline()
    m = re.match(r"studio: (http://\S+)", line)
    if not m:
        proc.kill()
        raise Failure("actspline studio printed no URL: " + repr(line))
    threading.Thread(target=lambda: [None for _ in proc.stdout], daemon=True).start()
    return proc, m.group(1)


def shown_done(job_above=0):
    return ("window.studio && studio.state === 'done' && studio.shownJob > %d && "
            "studio.figuresJob === studio.shownJob && studio.currentJob === studio.shownJob"
            % job_above)


def page_state(b):
    return b.eval("""(async () => {
      const img = document.getElementById('fig-d');
      const svg = await (await fetch(img.src)).text();
      const row = document.querySelector('.ctl[data-pointer="%s"]');
      return {job: studio.shownJob, summary: document.getElementById('summary').textContent,
              command: document.getElementById('command').textContent, svg: svg,
              alpha: row.querySelector('input.value').value, timings: studio.timings};
    })()""" % ALPHA)


def strains(summary):
    m = re.search(r"strain (\S+) \(middle half (\S+)\), alpha mean (\S+)", summary)
    if not m:
        raise Failure("no strain in the summary: " + summary[:200])
    return float(m.group(1)), float(m.group(2)), float(m.group(3))


def drag_slider(b, pointer, fraction, selector=None):
    """Drags the slider of `pointer` (or the one `selector` names) with the mouse from its
    thumb to `fraction` of its track."""
    sel = selector or '.ctl[data-pointer="%s"] input.slider' % pointer
    r = b.eval("""(() => {
      const s = document.querySelector('%s');
      s.scrollIntoView({block: 'center'});
      const r = s.getBoundingClientRect();
      return {x: r.left, y: r.top + r.height / 2, w: r.width,
              p: (+s.value - +s.min) / (+s.max - +s.min)};
    })()""" % sel)
    inset = 8  # about half the thumb: the track's ends are inset by it
    track = r["w"] - 2 * inset
    x0, x1 = r["x"] + inset + r["p"] * track, r["x"] + inset + fraction * track
    b.mouse("mousePressed", x0, r["y"])
    for k in range(1, 6):
        b.mouse("mouseMoved", x0 + (x1 - x0) * k / 5, r["y"])
        time.sleep(0.03)
    b.mouse("mouseReleased", x1, r["y"])


def open_scene(b, url, key):
    b.load(url)
    href = "/scene?scene=" + key
    rect = b.eval("""(() => {
      const a = [...document.querySelectorAll('a.scene-link')].find(a => a.getAttribute('href') === '%s');
      if (!a) return null;
      a.scrollIntoView({block: 'center'});
      const r = a.getBoundingClientRect();
      return {x: r.left + r.width / 2, y: r.top + r.height / 2};
    })()""" % href)
    if not rect:
        raise Failure("the index has no link to " + href)
    b.click(rect["x"], rect["y"])
    b.wait_load()
    b.wait_for(shown_done(), "the scene's first run and its figures")


def test(b, url, out):
    b.load(url)
    index = b.eval("""({lessons: document.querySelectorAll('section.lesson').length,
                        links: document.querySelectorAll('a.scene-link').length})""")
    print("index: %d lessons, %d scene links" % (index["lessons"], index["links"]))
    if index["lessons"] < 10 or index["links"] < 10:
        raise Failure("the index lists too few lessons or scenes")
    shots = [b.screenshot(os.path.join(out, "index.png"))]

    open_scene(b, url, "01-contracting-bar/bar.json")
    before = page_state(b)
    s0 = strains(before["summary"])
    print("before: run %d, alpha %s, strain %g (middle half %g)"
          % (before["job"], before["alpha"], s0[0], s0[1]))
    shots.append(b.screenshot(os.path.join(out, "scene-before.png")))

    drag_slider(b, ALPHA, 0.06)  # the slider runs over alpha's range (0, 10]: to about 0.6
    b.wait_for(shown_done(before["job"]), "the re-run after the slider moved")
    after = page_state(b)
    s1 = strains(after["summary"])
    alpha = float(after["alpha"])
    print("after:  run %d, alpha %s, strain %g (middle half %g), alpha mean %g"
          % (after["job"], after["alpha"], s1[0], s1[1], s1[2]))
    b.eval("document.getElementById('timing').scrollIntoView({block: 'center'})")
    shots.append(b.screenshot(os.path.join(out, "scene-after.png")))

    checks = []

    def check(ok, what):
        checks.append((ok, what))
        print(("ok:   " if ok else "FAIL: ") + what)

    check(0.3 < alpha < 0.85, "the drag moved alpha from 0.9 to %g" % alpha)
    check(after["svg"] != before["svg"],
          "stage d's figure changed (sha1 %s -> %s)"
          % (hashlib.sha1(before["svg"].encode()).hexdigest()[:10],
             hashlib.sha1(after["svg"].encode()).hexdigest()[:10]))
    check(abs(s1[2] - alpha) < 0.006, "the summary's alpha mean %g is the slider's %g" % (s1[2], alpha))
    check(s1[0] < s0[0] and s1[1] < s0[1],
          "the strain fell with alpha: %g -> %g (middle half %g -> %g)" % (s0[0], s1[0], s0[1], s1[1]))
    predicted = -1000 * (1 - alpha) / (1e5 * 0.1 * 0.1 + 1000)
    check(abs(s1[1] - predicted) < 0.15 * abs(predicted),
          "the middle-half strain %g is within 15%% of the 1D prediction %g" % (s1[1], predicted))
    check(("--set " + ALPHA + "=" + after["alpha"]) in after["command"],
          "the command line shows --set %s=%s" % (ALPHA, after["alpha"]))
    if after["timings"]:
        print("slider release to redrawn figures: %.3f s" % (after["timings"][-1] / 1000))
    # The flipbook: Play steps through the run's kept moments (the server draws each).
    b.eval("document.getElementById('play').scrollIntoView({block: 'center'})")
    r = b.eval("(() => { const r = document.getElementById('play').getBoundingClientRect();"
               " return {x: r.left + r.width / 2, y: r.top + r.height / 2}; })()")
    b.click(r["x"], r["y"])
    b.wait_for("studio.frame >= 5 && (studio.figuresShown + '&').includes('&frame=' + studio.frame + '&')",
               "the flipbook's sixth moment")
    b.click(r["x"], r["y"])  # pause
    played = b.eval("({frame: studio.frame, time: document.getElementById('time').textContent,"
                    " src: document.getElementById('fig-d').getAttribute('src')})")
    check(played["frame"] >= 5 and ("&frame=%d&" % played["frame"]) in played["src"],
          "Play stepped the figures to moment %d (%s)" % (played["frame"], played["time"]))

    # A bad value typed into a field: the command line's message next to that field.
    kappa = "/splines/0/kappa"
    b.eval("""(() => { const i = document.querySelector('.ctl[data-pointer="%s"] input.value');
                         i.scrollIntoView({block: 'center'}); i.focus(); i.select(); })()""" % kappa)
    b.page("Input.insertText", {"text": "-1"})
    b.eval("document.activeElement.blur()")
    err_sel = "document.querySelector('.ctl[data-pointer=\"%s\"] .err').textContent" % kappa
    b.wait_for(err_sel + " !== ''", "the error next to " + kappa)
    message = b.eval(err_sel)
    shots.append(b.screenshot(os.path.join(out, "scene-error.png")))
    expected = "/splines/0/kappa: must be >= 0 N (got -1)"
    check(message.endswith("01-contracting-bar/bar.json: " + expected) and "\n" not in message,
          "typing -1 into %s shows, next to it: %s" % (kappa, message))
    check(b.eval("studio.shownJob") == after["job"], "... and the last good run stays shown")

    # A 3D scene: the azimuth slider turns the view; the server draws it again, without a run.
    open_scene(b, url, "08-cylinder/cylinder.json")
    shots.append(b.screenshot(os.path.join(out, "cylinder.png")))
    c0 = b.eval("({job: studio.shownJob, az: +document.getElementById('az').value})")
    c0["svg"] = b.eval("fetch(document.getElementById('fig-d').src).then(r => r.text())")
    drag_slider(b, None, 0.75, "#az")
    b.wait_for("!studio.figuresShown.includes('&az=%d&') && studio.figuresJob === %d"
               % (c0["az"], c0["job"]), "the turned 3D view")
    c1 = b.eval("({job: studio.shownJob, az: +document.getElementById('az').value})")
    c1["svg"] = b.eval("fetch(document.getElementById('fig-d').src).then(r => r.text())")
    shots.append(b.screenshot(os.path.join(out, "cylinder-turned.png")))
    check(c1["az"] != c0["az"] and c1["svg"] != c0["svg"] and c1["job"] == c0["job"],
          "3D: the azimuth %g -> %g deg redrew stage d (run %d, not run again)"
          % (c0["az"], c1["az"], c1["job"]))
    print("screenshots: " + ", ".join(shots))
    if not all(ok for ok, _ in checks):
        raise Failure("%d of %d checks failed" % (sum(not ok for ok, _ in checks), len(checks)))


def measure(b, url, key, n):
    open_scene(b, url, key)
    fractions = [0.06, 0.08, 0.07, 0.05]
    for i in range(n):
        job = b.eval("studio.shownJob")
        drag_slider(b, ALPHA, fractions[i % len(fractions)])
        b.wait_for(shown_done(job) + " && studio.timings.length > %d" % i, "re-run %d" % (i + 1))
    if os.environ.get("STUDIO_TRACE"):
        print(json.dumps(b.eval("""performance.getEntriesByType('resource')
          .filter(e => e.startTime > studio.lastRelease - 50)
          .map(e => [e.name.replace(/^.*\\/api\\//, '').slice(0, 40), Math.round(e.startTime - studio.lastRelease),
                     Math.round(e.responseEnd - studio.lastRelease)])"""), indent=0))
    t = b.eval("studio.timings")
    print("%s: %d slider releases to redrawn figures [s]: %s; median %.3f s"
          % (key, len(t), " ".join("%.3f" % (x / 1000) for x in t), statistics.median(t) / 1000))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--binary", required=True)
    ap.add_argument("--root", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--measure", type=int, default=0)
    ap.add_argument("--scene", default="01-contracting-bar/bar.json")
    a = ap.parse_args()
    if not os.path.exists(CHROMIUM):
        print("studio browser test skipped: %s is not installed (apt-get install chromium; "
              ".ci/setup installs it)" % CHROMIUM)
        return 77
    os.makedirs(a.out, exist_ok=True)
    server, url = start_studio(a.binary, a.root)
    print("studio: " + url)
    profile = tempfile.mkdtemp(prefix="actspline-chromium-")
    b = None
    try:
        b = Browser(profile)
        if a.measure:
            measure(b, url, a.scene, a.measure)
        else:
            test(b, url, a.out)
        print("studio browser test passed" if not a.measure else "done")
        return 0
    except Failure as e:
        print("studio browser test FAILED: %s" % e)
        if b:
            try:
                print("screenshot of the failure: " + b.screenshot(os.path.join(a.out, "failure.png")))
            except Exception:
                pass
        return 1
    finally:
        if b:
            b.close()
        server.terminate()
        try:
            server.wait(timeout=20)
        except subprocess.TimeoutExpired:
            server.kill()
        subprocess.run(["rm", "-rf", profile])


if __name__ == "__main__":
    sys.exit(main())
