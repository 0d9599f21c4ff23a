// The studio's page, script and style sheet (app/studio.hpp), compiled into the binary: the
// server needs no install step or path to find them, a test starts it in-process, and the page
// can never be older or newer than the API it calls.
#include "app/studio.hpp"

namespace actspline::app {

const char* const kStudioScenePage = R"studio(<!doctype html>
<html lang="en"><head><meta charset="utf-8">
<title>actspline studio: {{SCENE}}</title>
<link rel="stylesheet" href="/studio.css">
</head>
<body data-scene="{{SCENE}}">
<header><a href="/" id="back">&larr; lessons</a> <h1 id="title">{{SCENE}}</h1></header>
<p id="description" class="lead"></p>
<div id="layout">
<aside id="pane">
  <div id="buttons">
    <button id="run" type="button">Run</button>
    <button id="stop" type="button">Stop</button>
    <label title="re-run whenever a control changes"><input type="checkbox" id="live" checked> live</label>
  </div>
  <progress id="progress" max="1" value="0"></progress>
  <div id="status">loading ...</div>
  <div id="general-error" class="err"></div>
  <h3>Command line</h3>
  <pre id="command"></pre>
  <div id="controls"></div>
</aside>
<main>
  <div id="timebar">
    <label>time <input type="range" id="frame" min="0" max="0" value="0"></label>
    <span id="time">&ndash;</span>
    <button id="play" type="button">Play</button>
  </div>
  <div id="view3d" hidden>
    <label>azimuth <input type="range" id="az" min="-180" max="180" step="1"></label>
    <span id="az-value"></span> deg
    <label>elevation <input type="range" id="el" min="-90" max="90" step="1"></label>
    <span id="el-value"></span> deg
  </div>
  <div id="figures">
    <figure><img id="fig-a" alt="stage a"></figure>
    <figure><img id="fig-b" alt="stage b"></figure>
    <figure><img id="fig-c" alt="stage c"></figure>
    <figure><img id="fig-d" alt="stage d"></figure>
  </div>
  <p id="timing"></p>
  <h3>Console summary</h3>
  <pre id="summary"></pre>
  <ul id="warnings"></ul>
  <p id="exports">Download: <a id="export-scene" href="#">the scene (JSON)</a> &middot;
    <a id="export-zip" href="#">the figures and charts (zip)</a></p>
  <h3>Charts</h3>
  <div id="charts"></div>
</main>
</div>
<script src="/studio.js"></script>
</body></html>
)studio";

const char* const kStudioScript = R"studio('use strict';
// The studio's scene page: controls from the parameter table (/api/scene), runs on the server
// (/api/run, /api/status), figures rendered there (/api/figure). window.studio is the page's
// state, for people and for the browser test.
const S = window.studio = {
  scene: document.body.dataset.scene, info: null, controls: [], overrides: {},
  currentJob: 0, shownJob: 0, state: 'idle', times: [], frame: -1, figuresJob: 0,
  timings: [], release: null, releaseJob: Infinity, request: 0, timer: null, poller: null, player: null,
};
const $ = (id) => document.getElementById(id);
const enc = encodeURIComponent;
const STAGES = ['a', 'b', 'c', 'd'];

function text(v) { return typeof v === 'string' ? v : JSON.stringify(v); }
function shellWord(t) { return /^[A-Za-z0-9._+\-\/=:,]+$/.test(t) ? t : "'" + t.replace(/'/g, "'\\''") + "'"; }
function sig(v) { return Number.isFinite(v) ? +v.toPrecision(4) : v; }

// How a slider's 0..1000 positions map to values: linear over a finite range, logarithmic a
// decade either side of the scene's value where the range is open or wide.
function sliderMap(c) {
  if (c.kind !== 'number' && c.kind !== 'integer') return null;
  const v = c.value, lo = c.lo, hi = c.hi;
  let a, b, log = false;
  if (v > 0 && (lo === null || lo >= 0) && (hi === null || hi / v > 50)) {
    a = Math.max(lo === null ? 0 : lo, v / 10); b = v * 10; log = true;
    if (hi !== null) b = Math.min(b, hi);
    if (!(a > 0)) a = v / 10;
  } else if (lo !== null && hi !== null) {
    a = lo; b = hi;
  } else if (v !== 0) {
    a = v - 2 * Math.abs(v); b = v + 2 * Math.abs(v);
    if (lo !== null) a = Math.max(a, lo);
    if (hi !== null) b = Math.min(b, hi);
  } else return null;
  if (!(b > a)) return null;
  const first = (c.lo_open && a === lo) ? 1 : 0, last = (c.hi_open && b === hi) ? 999 : 1000;
  const toValue = (p) => {
    p = Math.min(last, Math.max(first, p)) / 1000;
    let x = log ? a * Math.pow(b / a, p) : a + (b - a) * p;
    return c.kind === 'integer' ? Math.round(x) : sig(x);
  };
  const toPos = (x) => {
    if (!Number.isFinite(x)) return 0;
    const p = log ? (x > 0 ? Math.log(x / a) / Math.log(b / a) : 0) : (x - a) / (b - a);
    return Math.round(1000 * Math.min(1, Math.max(0, p)));
  };
  return { toValue, toPos, log, a, b };
}

function group(pointer) {
  const t = pointer.split('/').slice(1);
  if (t.length === 1) return 'scene';
  if (t.length > 2 && /^\d+$/.test(t[1])) return '/' + t[0] + '/' + t[1];
  return '/' + t[0];
}

function buildControls() {
  const box = $('controls');
  box.textContent = '';
  const groups = {};
  for (const c of S.controls) {
    const g = group(c.pointer);
    if (!groups[g]) {
      const d = document.createElement('details');
      d.className = 'group';
      d.open = /^(scene|\/mesh|\/material|\/splines\/\d|\/integrator|\/letters)/.test(g);
      const s = document.createElement('summary');
      s.textContent = g;
      d.appendChild(s);
      box.appendChild(d);
      groups[g] = d;
    }
    groups[g].appendChild(controlRow(c));
  }
}

function controlRow(c) {
  const row = document.createElement('div');
  row.className = 'ctl';
  row.dataset.pointer = c.pointer;
  const label = document.createElement('label');
  label.className = 'name';
  label.textContent = c.pointer;
  label.title = c.doc || '';
  row.appendChild(label);
  const line = document.createElement('div');
  line.className = 'line';
  row.appendChild(line);
  let input, slider = null;
  if (c.kind === 'bool') {
    input = document.createElement('input');
    input.type = 'checkbox';
    input.checked = c.value === true;
    input.addEventListener('change', () => { changed(c, input.checked ? 'true' : 'false'); runSoon(0, true); });
  } else if (c.kind === 'enum') {
    input = document.createElement('select');
    for (const ch of c.choices) {
      const o = document.createElement('option');
      o.value = o.textContent = ch;
      input.appendChild(o);
    }
    input.value = c.value;
    input.addEventListener('change', () => { changed(c, input.value); runSoon(0, true); });
  } else {
    const map = sliderMap(c);
    if (map) {
      slider = document.createElement('input');
      slider.type = 'range';
      slider.min = 0; slider.max = 1000; slider.step = 1;
      slider.value = map.toPos(c.value);
      slider.className = 'slider';
      slider.title = (map.log ? 'logarithmic, ' : '') + sig(map.a) + ' to ' + sig(map.b);
      line.appendChild(slider);
    }
    input = document.createElement('input');
    input.type = 'text';
    input.inputMode = 'decimal';
    input.className = 'number';
    input.value = text(c.value);
    input.size = 9;
    if (slider) {
      slider.addEventListener('input', () => {
        input.value = text(map.toValue(+slider.value));
        changed(c, input.value);
        runSoon(300, false);
      });
      slider.addEventListener('change', () => {
        input.value = text(map.toValue(+slider.value));
        changed(c, input.value);
        runSoon(0, true);
      });
    }
    input.addEventListener('change', () => {
      if (slider && Number.isFinite(+input.value)) slider.value = map.toPos(+input.value);
      changed(c, input.value.trim());
      runSoon(0, true);
    });
  }
  input.classList.add('value');
  line.appendChild(input);
  const unit = document.createElement('span');
  unit.className = 'unit';
  unit.textContent = c.unit || '';
  line.appendChild(unit);
  const info = document.createElement('div');
  info.className = 'info';
  info.textContent = c.allowed + (c.default !== null && c.default !== undefined ? '; default ' + text(c.default) : '') +
    '; scene ' + text(c.value);
  row.appendChild(info);
  const err = document.createElement('div');
  err.className = 'err';
  row.appendChild(err);
  c.row = row; c.input = input; c.slider = slider;
  return row;
}

function changed(c, t) {
  if (t === text(c.value)) delete S.overrides[c.pointer];
  else S.overrides[c.pointer] = t;
  c.row.classList.toggle('overridden', c.pointer in S.overrides);
  showCommand();
}

function sets() {
  const out = [];
  for (const c of S.controls)
    if (c.pointer in S.overrides) out.push(c.pointer + '=' + S.overrides[c.pointer]);
  return out;
}

function showCommand() {
  const lines = ['actspline run ' + S.info.file];
  for (const s of sets()) lines.push('  --set ' + shellWord(s));
  $('command').textContent = lines.join(' \\\n');
}

function runSoon(ms, release) {
  if (release) S.release = performance.now(), S.releaseJob = Infinity;
  if (!$('live').checked) return;
  clearTimeout(S.timer);
  S.timer = setTimeout(run, ms);
}

function clearErrors() {
  for (const c of S.controls) { c.row.classList.remove('bad'); c.row.querySelector('.err').textContent = ''; }
  $('general-error').textContent = '';
}

function showError(msg, pointer) {
  clearErrors();
  let best = null;
  if (pointer)
    for (const c of S.controls)
      if (c.pointer === pointer || c.pointer.startsWith(pointer + '/') || pointer.startsWith(c.pointer + '/'))
        if (!best || c.pointer === pointer) best = c;
  if (best) {
    best.row.classList.add('bad');
    best.row.querySelector('.err').textContent = msg;
    best.row.closest('details').open = true;
  } else $('general-error').textContent = msg;
}

async function run() {
  clearTimeout(S.timer);
  const request = ++S.request;
  setStatus('starting ...');
  let r, j;
  try {
    r = await fetch('/api/run', {
      method: 'POST', headers: { 'Content-Type': 'application/json' },
      body: JSON.stringify({ scene: S.scene, set: sets() }),
    });
    j = await r.json();
  } catch (e) { setStatus('the studio does not answer: ' + e); return; }
  if (request !== S.request) return; // a newer request went out meanwhile
  if (!r.ok) {
    S.state = 'error';
    showError(j.error, j.pointer);
    setStatus('not run: ' + j.error, 'error');
    return;
  }
  clearErrors();
  S.currentJob = j.job;
  if (S.release !== null && S.releaseJob === Infinity) S.releaseJob = j.job;
  S.state = 'running';
  poll();
}

function setStatus(t, cls) {
  const s = $('status');
  s.textContent = t;
  s.className = cls || '';
}

function poll() {
  if (S.poller) return;
  const tick = async () => {
    let st;
    try { st = await (await fetch('/api/status?wait=150&scene=' + enc(S.scene))).json(); } catch (e) { S.poller = setTimeout(tick, 500); return; }
    const cur = st.current;
    if (!cur) { S.poller = null; return; }
    $('progress').value = cur.steps > 0 ? cur.step / cur.steps : 0;
    if (cur.id === S.currentJob || S.currentJob === 0) {
      S.state = cur.state;
      if (cur.state === 'queued' || cur.state === 'running') {
        setStatus('run ' + cur.id + ': ' + cur.state + ', step ' + cur.step + ' of ' + cur.steps, 'running');
      } else if (cur.state === 'done') {
        setStatus('run ' + cur.id + ': done in ' + cur.seconds.toFixed(2) + ' s (' + cur.steps + ' steps)', 'ok');
      } else {
        setStatus('run ' + cur.id + ': ' + cur.state + (cur.error ? ': ' + cur.error : ''), 'error');
        if (cur.state === 'error' || cur.state === 'failed') showError(cur.error, cur.pointer);
      }
    }
    if (st.shown && st.shown.id !== S.shownJob) show(st.shown);
    const busy = cur.state === 'queued' || cur.state === 'running' || cur.id < S.currentJob;
    S.poller = busy ? setTimeout(tick, 0) : null; // (the server waits up to 150 ms)
  };
  S.poller = setTimeout(tick, 30);
}

function show(job) {
  const keep = S.frame >= 0 && S.frame < S.times.length - 1 && job.times.length === S.times.length;
  S.shownJob = job.id;
  S.times = job.times;
  S.job = job;
  const f = $('frame');
  f.max = Math.max(0, job.times.length - 1);
  if (!keep) S.frame = job.times.length - 1;
  f.value = S.frame;
  $('summary').textContent = job.summary;
  const w = $('warnings');
  w.textContent = '';
  for (const t of job.warnings) { const li = document.createElement('li'); li.textContent = t; w.appendChild(li); }
  const ch = $('charts');
  ch.textContent = '';
  for (const name of job.charts) {
    const img = document.createElement('img');
    img.src = '/api/chart?scene=' + enc(S.scene) + '&job=' + job.id + '&name=' + enc(name);
    img.alt = name; img.className = 'chart';
    ch.appendChild(img);
  }
  document.body.dataset.shownJob = job.id;
  updateFigures();
}

function figureQuery(job, frame) {
  let s = 'scene=' + enc(S.scene) + '&job=' + job + '&frame=' + frame;
  if (S.info.dimension === 3) s += '&az=' + $('az').value + '&el=' + $('el').value;
  return s;
}

function updateFigures() {
  if (!S.shownJob) return;
  const job = S.shownJob, frame = S.frame, qs = figureQuery(job, frame);
  $('time').textContent = 't = ' + (S.times[frame] !== undefined ? S.times[frame].toFixed(3) : '?') + ' s';
  let left = STAGES.length;
  const release = S.release;
  for (const st of STAGES) {
    const img = $('fig-' + st);
    img.onload = img.onerror = () => {
      if (--left > 0 || job !== S.shownJob) return;
      S.figuresJob = job;
      S.figuresShown = qs;
      document.body.dataset.figuresJob = job;
      if (release !== null && S.release === release && job >= S.releaseJob) {
        const ms = performance.now() - release;
        S.timings.push(ms);
        S.lastRelease = release;
        S.release = null;
        $('timing').textContent = 'slider release to redrawn figures: ' + (ms / 1000).toFixed(2) + ' s';
      }
    };
    img.src = '/api/figure?' + qs + '&stage=' + st;
  }
  $('export-scene').href = '/api/export/scene?scene=' + enc(S.scene) + '&job=' + job;
  $('export-zip').href = '/api/export/figures.zip?' + qs;
}

function preload(frame) {
  for (const st of STAGES) new Image().src = '/api/figure?' + figureQuery(S.shownJob, frame) + '&stage=' + st;
}

async function init() {
  let r;
  try { r = await fetch('/api/scene?scene=' + enc(S.scene)); } catch (e) { setStatus('the studio does not answer'); return; }
  const info = await r.json();
  if (!r.ok) { setStatus(info.error, 'error'); return; }
  S.info = info;
  S.controls = info.controls;
  $('description').textContent = info.description;
  buildControls();
  showCommand();
  if (info.dimension === 3) {
    $('view3d').hidden = false;
    $('az').value = info.camera.azimuth; $('el').value = info.camera.elevation;
    const view = () => {
      $('az-value').textContent = $('az').value; $('el-value').textContent = $('el').value;
      clearTimeout(S.viewTimer); S.viewTimer = setTimeout(updateFigures, 120);
    };
    $('az').addEventListener('input', view); $('el').addEventListener('input', view);
    $('az-value').textContent = $('az').value; $('el-value').textContent = $('el').value;
  }
  $('run').addEventListener('click', () => { S.release = performance.now(); S.releaseJob = Infinity; run(); });
  $('stop').addEventListener('click', async () => {
    clearTimeout(S.timer);
    await fetch('/api/stop', { method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify({ scene: S.scene }) });
    poll();
  });
  $('frame').addEventListener('input', () => { S.frame = +$('frame').value; updateFigures(); });
  $('play').addEventListener('click', () => {
    if (S.player) { clearInterval(S.player); S.player = null; $('play').textContent = 'Play'; return; }
    $('play').textContent = 'Pause';
    if (S.frame >= S.times.length - 1) S.frame = -1;
    S.player = setInterval(() => {
      if (S.frame >= S.times.length - 1) { clearInterval(S.player); S.player = null; $('play').textContent = 'Play'; return; }
      S.frame++; $('frame').value = S.frame; updateFigures();
      if (S.frame + 1 < S.times.length) preload(S.frame + 1);
    }, 150);
  });
  // A run of this scene from before (another tab) is shown; otherwise the scene runs as it is.
  const st = await (await fetch('/api/status?scene=' + enc(S.scene))).json();
  if (st.shown && st.current && st.current.id === st.shown.id) { S.currentJob = st.shown.id; S.state = 'done'; show(st.shown); setStatus('run ' + st.shown.id + ': done', 'ok'); }
  else run();
}

init();
)studio";

const char* const kStudioStyle =
    R"studio(body{font-family:"DejaVu Sans",sans-serif;margin:0 1.2em 2em;color:#222}
header{display:flex;align-items:baseline;gap:1em}h1{font-size:1.4em;margin:.6em 0 .2em}
.lead{color:#444;max-width:70em}.dim{color:#777}
.lesson{border-top:1px solid #ddd;margin-top:1em}.lesson h2{font-size:1.15em}
#layout{display:flex;gap:1.2em;align-items:flex-start}
#pane{flex:0 0 27em;height:calc(100vh - 1em);position:sticky;top:.5em;display:flex;flex-direction:column}
#pane>*{flex:0 0 auto}#pane>#controls{flex:1 1 auto;overflow-y:auto;min-height:8em}#command{max-height:9em;overflow-y:auto}
main{flex:1 1 auto;min-width:0}
#buttons{display:flex;gap:.5em;align-items:center;margin:.3em 0}
button{font:inherit;padding:.2em 1em}
progress{width:100%;height:.8em}
#status{font-size:90%;margin:.2em 0 .5em;min-height:1.2em}#status.ok{color:#05733b}
#status.error,.err{color:#b00020}#status.running{color:#555}
pre{background:#f4f4f4;padding:.5em;white-space:pre-wrap;font-size:85%;margin:.3em 0}
details.group{border:1px solid #e2e2e2;border-radius:4px;margin:.35em 0;padding:.2em .5em}
details.group summary{font-weight:bold;cursor:pointer}
.ctl{margin:.35em 0 .5em}.ctl .name{font-family:monospace;font-size:85%}
.ctl .line{display:flex;align-items:center;gap:.4em}.ctl .slider{flex:1 1 auto;min-width:6em}
.ctl .number{width:6.5em;font:inherit;font-size:90%}.ctl .unit{font-size:85%;color:#555;min-width:2.5em}
.ctl .info{font-size:75%;color:#666}.ctl .err{font-size:85%}
.ctl.overridden .name{color:#0b5cad;font-weight:bold}.ctl.bad .value{outline:2px solid #b00020}
#figures{display:grid;grid-template-columns:1fr 1fr;gap:.6em}
figure{margin:0}figure img{width:100%;border:1px solid #ddd;background:#fff}
figcaption{font-size:85%;color:#444}
#timebar,#view3d{display:flex;gap:.6em;align-items:center;margin:.4em 0}#view3d[hidden]{display:none}#timebar input,#view3d input{width:16em}
img.chart{max-width:48%;border:1px solid #ddd;margin:.2em}
#timing{font-size:85%;color:#555}
)studio";

} // namespace actspline::app
