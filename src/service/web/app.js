// sphonic's web page: submit a scene, watch the runs, follow one run live.
// It uses only API v1 (api/openapi.yaml), the calls any other client makes.
"use strict";

const $ = (id) => document.getElementById(id);
const TOKEN_KEY = "sphonic.token";
// How long the run page's download and Foxglove links live.
const LINK_SECONDS = 12 * 3600;
const FINAL = new Set(["succeeded", "failed", "diverged", "cancelled", "interrupted"]);
const COLOURS = ["#1f6feb", "#d9480f", "#2b8a3e", "#862e9c", "#e67700", "#0b7285", "#c2255c", "#5c940d"];
// Samples the chart keeps per probe; longer runs are streamed decimated (`every`).
const CHART_SAMPLES = 40000;

const app = {
  token: sessionStorage.getItem(TOKEN_KEY) || "",
  scenes: null,
  // What the current view started (timers, a socket); stopped when the view changes.
  cleanup: [],
};

// ---------- API ----------

class Problem extends Error {
  constructor(status, body) {
    super(`${status} ${body.title || ""}: ${body.detail || ""}`);
    this.status = status;
    this.body = body;
  }
}

async function api(path, { method = "GET", body, type, raw = false } = {}) {
  const headers = {};
  if (app.token) headers.Authorization = `Bearer ${app.token}`;
  if (type) headers["Content-Type"] = type;
  let r;
  try {
    r = await fetch(path, { method, headers, body });
  } catch (e) {
    throw new Problem(0, { title: "Server unreachable", detail: `${e.message}; is sphonic serve running?` });
  }
  const ctype = r.headers.get("content-type") || "";
  if (!r.ok) {
    const problem = ctype.includes("json")
      ? await r.json()
      : { title: r.statusText, detail: await r.text() };
    if (r.status === 401) showLogin(app.token ? "The server refused this token." : "");
    throw new Problem(r.status, problem);
  }
  if (raw) return r;
  return ctype.includes("json") ? r.json() : r.text();
}

function sceneType(text) {
  return text.trimStart().startsWith("{") ? "application/json" : "application/toml";
}

// ---------- small helpers ----------

function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "class") e.className = v;
    else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else if (v !== undefined && v !== null && v !== false) e.setAttribute(k, v);
  }
  for (const c of children) if (c !== null && c !== undefined) e.append(c);
  return e;
}

function seconds(s) {
  if (s === null || s === undefined || !isFinite(s)) return "–";
  if (s >= 3600) return `${(s / 3600).toFixed(2)} h`;
  if (s >= 60) return `${(s / 60).toFixed(1)} min`;
  if (s >= 1) return `${s.toFixed(1)} s`;
  return `${(s * 1000).toFixed(1)} ms`;
}

function num(x, digits = 4) {
  if (x === null || x === undefined) return "–";
  if (typeof x !== "number") return String(x);
  if (x === 0) return "0";
  const a = Math.abs(x);
  return a >= 1e-3 && a < 1e5 ? String(+x.toPrecision(digits)) : x.toExponential(digits - 1);
}

function bytes(n) {
  const units = ["B", "KiB", "MiB", "GiB", "TiB"];
  let i = 0;
  while (n >= 1024 && i < units.length - 1) { n /= 1024; i++; }
  return `${n.toFixed(i ? 1 : 0)} ${units[i]}`;
}

function when(iso) {
  if (!iso) return "–";
  const d = new Date(iso);
  return isNaN(d) ? iso : d.toLocaleString();
}

function base64url(text) {
  const b = new TextEncoder().encode(text);
  let s = "";
  for (const c of b) s += String.fromCharCode(c);
  return btoa(s).replace(/\+/g, "-").replace(/\//g, "_").replace(/=+$/, "");
}

function stateBadge(state) {
  return el("span", { class: `state ${state}` }, state);
}

function showError(container, e) {
  container.replaceChildren(el("p", { class: "error" }, e instanceof Problem
    ? `${e.body.title || "Error"}: ${e.body.detail || ""}` : String(e)));
}

// ---------- login ----------

function showLogin(message) {
  $("login").hidden = false;
  $("login-error").textContent = message || "";
  for (const s of document.querySelectorAll("main > section[id^=view-]")) s.hidden = true;
}

$("login-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  app.token = $("token").value.trim();
  try {
    await api("/v1/runs?limit=1");
    sessionStorage.setItem(TOKEN_KEY, app.token);
    $("login").hidden = true;
    $("token").value = "";
    route();
  } catch (e) {
    $("login-error").textContent = e instanceof Problem && e.status === 401
      ? "The server refused this token." : e.message;
  }
});

$("logout").addEventListener("click", () => {
  sessionStorage.removeItem(TOKEN_KEY);
  app.token = "";
  location.hash = "#/";
  location.reload();
});

// ---------- routing ----------

function route() {
  for (const stop of app.cleanup.splice(0)) stop();
  $("logout").hidden = !app.token;
  const hash = location.hash.replace(/^#/, "") || "/";
  const run = hash.match(/^\/runs\/([0-9a-f-]+)$/i);
  const view = run ? "run" : hash.startsWith("/runs") ? "runs" : "submit";
  if (!$("login").hidden) return;
  for (const s of document.querySelectorAll("main > section[id^=view-]")) s.hidden = s.id !== `view-${view}`;
  for (const a of document.querySelectorAll("nav a[data-nav]")) {
    a.classList.toggle("active", a.dataset.nav === view || (view === "run" && a.dataset.nav === "runs"));
  }
  if (view === "submit") showSubmit();
  else if (view === "runs") showRuns();
  else showRun(run[1]);
}

window.addEventListener("hashchange", route);

function every(ms, f) {
  let stopped = false;
  let timer = null;
  const tick = async () => {
    if (stopped) return;
    try { await f(); } catch (e) { console.warn(e); }
    if (!stopped) timer = setTimeout(tick, ms);
  };
  tick();
  app.cleanup.push(() => { stopped = true; clearTimeout(timer); });
}

// ---------- submit ----------

function gutter() {
  const text = $("scene-text").value;
  const n = text.split("\n").length;
  const bad = new Set((app.badLines || []));
  const g = $("gutter");
  g.replaceChildren(...Array.from({ length: n }, (_, i) =>
    el("span", { class: bad.has(i + 1) ? "bad" : "" }, `${i + 1}\n`)));
  g.scrollTop = $("scene-text").scrollTop;
}

$("scene-text").addEventListener("input", () => { app.badLines = []; gutter(); });
$("scene-text").addEventListener("scroll", () => { $("gutter").scrollTop = $("scene-text").scrollTop; });

// The line of a field path (`probes[1].at`, `sph.spacing`) in a TOML scene: each key's
// path is worked out from the table headers above it; the longest match wins.
function lineOf(text, path, message) {
  const m = /line (\d+)/.exec(message || "");
  if (m) return +m[1];
  if (!path) return null;
  const lines = text.split("\n");
  const counts = {};
  let table = "";
  const paths = [];
  lines.forEach((line, i) => {
    const s = line.trim();
    let h;
    if ((h = /^\[\[\s*([^\]]+?)\s*\]\]/.exec(s))) {
      counts[h[1]] = (counts[h[1]] ?? -1) + 1;
      table = `${h[1]}[${counts[h[1]]}]`;
      paths.push([table, i + 1]);
    } else if ((h = /^\[\s*([^\]]+?)\s*\]/.exec(s))) {
      table = h[1];
      paths.push([table, i + 1]);
    } else if ((h = /^("?)([A-Za-z0-9_-]+)\1\s*=/.exec(s))) {
      paths.push([table ? `${table}.${h[2]}` : h[2], i + 1]);
    }
  });
  let best = null;
  let bestLen = 0;
  for (const [p, line] of paths) {
    if ((path === p || path.startsWith(`${p}.`) || path.startsWith(`${p}[`)) && p.length > bestLen) {
      best = line;
      bestLen = p.length;
    }
  }
  if (best === null && sceneType(text) === "application/json") {
    const key = path.split(".").pop().replace(/\[\d+\]$/, "");
    const i = lines.findIndex((l) => l.includes(`"${key}"`));
    if (i >= 0) best = i + 1;
  }
  return best;
}

function goToLine(line) {
  const ta = $("scene-text");
  const lines = ta.value.split("\n");
  const start = lines.slice(0, line - 1).reduce((a, l) => a + l.length + 1, 0);
  ta.focus();
  ta.setSelectionRange(start, start + (lines[line - 1] || "").length);
  ta.scrollTop = Math.max(0, (line - 5) * 18);
}

function fieldList(cls, errors, text) {
  app.badLines = app.badLines || [];
  return el("ul", { class: cls }, ...errors.map((e) => {
    const line = lineOf(text, e.path, e.message);
    if (line) app.badLines.push(line);
    const where = `${e.path || "(scene)"}${line ? ` (line ${line})` : ""}`;
    return el("li", {},
      line ? el("a", { href: "#", onclick: (ev) => { ev.preventDefault(); goToLine(line); } }, where) : el("code", {}, where),
      `: ${e.message}`);
  }));
}

function estimateList(est) {
  const rows = [
    ["method", `${est.method} (${est.dims}-D)`],
    [est.element_name, est.elements.toLocaleString()],
    ["steps", `${est.steps.toLocaleString()} of ${num(est.dt)} s`],
    ["run time", `about ${seconds(est.seconds)}`],
    ["memory", bytes(est.memory_bytes)],
    ["probe samples", est.probe_samples.toLocaleString()],
    ["file", `about ${bytes(est.file_bytes)}`],
  ];
  return el("dl", { class: "estimate" }, ...rows.flatMap(([k, v]) => [el("dt", {}, k), el("dd", {}, v)]));
}

async function check() {
  const text = $("scene-text").value;
  const out = $("check-result");
  app.badLines = [];
  if (!text.trim()) {
    out.replaceChildren(el("p", { class: "error" }, "The scene is empty: pick a bundled scene, open a file or paste one."));
    return null;
  }
  try {
    const r = await api(`/v1/scenes/check?backend=${encodeURIComponent($("backend").value)}`,
      { method: "POST", body: text, type: sceneType(text) });
    const parts = [el("h2", {}, r.runnable ? `Valid: ${r.name}` : `Valid, but too large for this server: ${r.name}`),
      el("p", { class: "muted" }, `backend ${r.backend}`), estimateList(r.estimate)];
    if (r.warnings.length) parts.push(el("h2", {}, "Warnings"), el("ul", { class: "warnings" }, ...r.warnings.map((w) => el("li", {}, w))));
    if (r.limit_errors.length) parts.push(el("h2", {}, "Over this server's limits"), fieldList("errors", r.limit_errors, text));
    out.replaceChildren(...parts);
    gutter();
    return r;
  } catch (e) {
    if (e instanceof Problem && e.body.errors && e.body.errors.length) {
      out.replaceChildren(el("h2", { class: "error" }, e.body.title), fieldList("errors", e.body.errors, text));
      gutter();
    } else {
      showError(out, e);
    }
    return null;
  }
}

async function submit() {
  const button = $("submit");
  button.disabled = true;
  $("submit-state").textContent = "checking…";
  try {
    const r = await check();
    if (!r || !r.runnable) { $("submit-state").textContent = "not submitted"; return; }
    $("submit-state").textContent = "submitting…";
    const text = $("scene-text").value;
    const run = await api(`/v1/runs?backend=${encodeURIComponent($("backend").value)}`,
      { method: "POST", body: text, type: sceneType(text) });
    $("submit-state").textContent = "";
    location.hash = `#/runs/${run.id}`;
  } catch (e) {
    $("submit-state").textContent = "";
    if (e instanceof Problem && e.body.errors) $("check-result").replaceChildren(el("h2", { class: "error" }, e.body.title), fieldList("errors", e.body.errors, $("scene-text").value));
    else showError($("check-result"), e);
  } finally {
    button.disabled = false;
  }
}

$("check").addEventListener("click", check);
$("submit").addEventListener("click", submit);

$("scene-pick").addEventListener("change", () => {
  const s = (app.scenes || []).find((x) => x.name === $("scene-pick").value);
  $("scene-description").textContent = s ? `${s.method}, ${s.dims}-D: ${s.description}` : "";
  if (s) { $("scene-text").value = s.source; app.badLines = []; gutter(); $("check-result").replaceChildren(); }
});

$("scene-file").addEventListener("change", async () => {
  const f = $("scene-file").files[0];
  if (!f) return;
  $("scene-text").value = await f.text();
  $("scene-pick").value = "";
  $("scene-description").textContent = `${f.name}, ${bytes(f.size)}`;
  app.badLines = [];
  gutter();
  $("check-result").replaceChildren();
});

async function showSubmit() {
  if (!app.scenes) {
    try {
      app.scenes = (await api("/v1/scenes")).scenes;
      const pick = $("scene-pick");
      for (const s of app.scenes) pick.append(el("option", { value: s.name }, `${s.name} (${s.method}, ${s.dims}-D)`));
      const wanted = new URLSearchParams(location.search).get("scene");
      if (wanted && app.scenes.some((s) => s.name === wanted)) {
        pick.value = wanted;
        pick.dispatchEvent(new Event("change"));
      }
    } catch (e) {
      showError($("check-result"), e);
    }
  }
  gutter();
}

// ---------- runs ----------

// How far a run got, 0..1 (a run that succeeded without a progress record: all the way).
function fraction(run) {
  return run.progress ? run.progress.fraction : run.state === "succeeded" ? 1 : 0;
}

// Asks the server to cancel a run; `button` stays disabled once pressed.
async function cancelRun(run, button) {
  button.disabled = true;
  try { await api(run.links.cancel, { method: "POST" }); } catch (e) { alert(e.message); }
}

function progressCell(run) {
  const f = fraction(run);
  const bar = el("div", { class: "progress", title: `${(100 * f).toFixed(0)} %` }, el("div"));
  bar.firstChild.style.width = `${(100 * f).toFixed(1)}%`;
  return bar;
}

function runRow(run) {
  const cancel = run.links.cancel
    ? el("button", { onclick: (ev) => cancelRun(run, ev.target) }, "Cancel")
    : null;
  const attempt = [`${run.attempt}/${run.max_attempts}`];
  if (run.links.retry) attempt.push(" → ", el("a", { href: `#/runs/${run.links.retry.split("/").pop()}` }, "retry"));
  if (run.links.retry_of) attempt.push(" (", el("a", { href: `#/runs/${run.links.retry_of.split("/").pop()}` }, "retry of"), ")");
  const state = [stateBadge(run.state)];
  if (run.state === "queued" && run.queue_position !== null) state.push(el("span", { class: "muted" }, ` #${run.queue_position}`));
  if (run.cancel_requested && !FINAL.has(run.state)) state.push(el("span", { class: "muted" }, " cancelling"));
  return el("tr", { "data-id": run.id },
    el("td", {}, el("a", { href: `#/runs/${run.id}` }, run.scene)),
    el("td", {}, run.method),
    el("td", {}, run.backend_used || run.backend),
    el("td", {}, ...state),
    el("td", {}, progressCell(run)),
    el("td", {}, run.state === "running" && run.progress ? seconds(run.progress.eta) : "–"),
    el("td", {}, when(run.created_at)),
    el("td", {}, ...attempt),
    el("td", {}, cancel));
}

function showRuns() {
  let extra = [];
  let cursor = null;
  const query = () => {
    const q = new URLSearchParams({ limit: "50" });
    for (const [k, id] of [["state", "filter-state"], ["method", "filter-method"], ["scene", "filter-scene"]]) {
      if ($(id).value.trim()) q.set(k, $(id).value.trim());
    }
    return q;
  };
  const refresh = async () => {
    const page = await api(`/v1/runs?${query()}`);
    if (cursor === null) cursor = page.next_cursor;
    const rows = page.runs.concat(extra.filter((r) => !page.runs.some((p) => p.id === r.id)));
    $("runs").tBodies[0].replaceChildren(...rows.map(runRow));
    $("runs-empty").hidden = rows.length > 0;
    $("runs-more").hidden = !cursor;
    const h = await api("/healthz");
    $("queue").textContent = `queued: ${h.queue_depth.gpu} GPU, ${h.queue_depth.cpu} CPU · workers: ${h.workers.gpu} GPU, ${h.workers.cpu} CPU`;
  };
  const reset = () => { extra = []; cursor = null; refresh().catch(console.warn); };
  for (const id of ["filter-state", "filter-method"]) $(id).onchange = reset;
  $("filter-scene").oninput = reset;
  $("runs-more").onclick = async () => {
    const q = query();
    q.set("cursor", cursor);
    const page = await api(`/v1/runs?${q}`);
    extra = extra.concat(page.runs);
    cursor = page.next_cursor;
    refresh();
  };
  every(1000, refresh);
}

// ---------- one run ----------

// The probes' series as streamed: {name: {t: [], p: []}}.
function newSeries(names) {
  const s = {};
  names.forEach((n) => { s[n] = { t: [], p: [] }; });
  return s;
}

function niceTicks(lo, hi, n) {
  if (!(hi > lo)) { hi = lo + 1; }
  const step0 = (hi - lo) / n;
  const mag = 10 ** Math.floor(Math.log10(step0));
  const step = [1, 2, 5, 10].map((k) => k * mag).find((s) => s >= step0);
  const ticks = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) ticks.push(+v.toPrecision(12));
  return ticks;
}

// In-place radix-2 FFT of (re, im).
function fft(re, im) {
  const n = re.length;
  for (let i = 1, j = 0; i < n; i++) {
    let bit = n >> 1;
    for (; j & bit; bit >>= 1) j ^= bit;
    j ^= bit;
    if (i < j) { [re[i], re[j]] = [re[j], re[i]]; [im[i], im[j]] = [im[j], im[i]]; }
  }
  for (let len = 2; len <= n; len <<= 1) {
    const a = -2 * Math.PI / len;
    for (let i = 0; i < n; i += len) {
      for (let k = 0; k < len / 2; k++) {
        const wr = Math.cos(a * k), wi = Math.sin(a * k);
        const xr = re[i + k + len / 2] * wr - im[i + k + len / 2] * wi;
        const xi = re[i + k + len / 2] * wi + im[i + k + len / 2] * wr;
        re[i + k + len / 2] = re[i + k] - xr; im[i + k + len / 2] = im[i + k] - xi;
        re[i + k] += xr; im[i + k] += xi;
      }
    }
  }
}

// Sound pressure level spectrum (dB re 20 µPa, Hann window) of the last 2^k samples.
function spectrum(s) {
  let n = 1;
  while (n * 2 <= Math.min(s.p.length, 16384)) n *= 2;
  if (n < 16) return null;
  const off = s.p.length - n;
  const dt = (s.t[s.t.length - 1] - s.t[off]) / (n - 1);
  const re = new Float64Array(n), im = new Float64Array(n);
  for (let i = 0; i < n; i++) re[i] = s.p[off + i] * (0.5 - 0.5 * Math.cos(2 * Math.PI * i / (n - 1)));
  fft(re, im);
  const f = [], db = [];
  for (let k = 1; k <= n / 2; k++) {
    // Amplitude of a sine, corrected for the window's coherent gain (0.5), as rms.
    const amp = 2 * Math.hypot(re[k], im[k]) / (n * 0.5) / Math.SQRT2;
    f.push(k / (n * dt));
    db.push(20 * Math.log10(Math.max(amp, 1e-12) / 20e-6));
  }
  return { t: f, p: db };
}

// `every` > 1: the stream is decimated without a low-pass filter, so the spectrum above the
// decimated Nyquist frequency folds back; the caption says so.
function drawChart(canvas, series, mode, every = 1) {
  const dpr = window.devicePixelRatio || 1;
  const w = canvas.clientWidth || 900, h = Math.round(w * 0.4);
  if (canvas.width !== Math.round(w * dpr)) { canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr); }
  const g = canvas.getContext("2d");
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.clearRect(0, 0, w, h);
  const names = Object.keys(series);
  const data = names.map((n) => (mode === "spectrum" ? spectrum(series[n]) : series[n])).map((d) => d && d.t.length ? d : null);
  let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
  for (const d of data) {
    if (!d) continue;
    x0 = Math.min(x0, d.t[0]); x1 = Math.max(x1, d.t[d.t.length - 1]);
    for (const v of d.p) { if (v < y0) y0 = v; if (v > y1) y1 = v; }
  }
  const left = 72, right = 12, top = 10, bottom = 34;
  g.font = "11px system-ui, sans-serif";
  g.fillStyle = "#687385";
  if (!isFinite(x0)) { g.fillText(mode === "spectrum" ? "waiting for 16 samples…" : "waiting for samples…", left, top + 20); return; }
  const nyquist = x1;
  if (mode === "spectrum") {
    // 80 dB under the peak, and the band up to where any probe last reaches it.
    y0 = Math.max(y0, y1 - 80);
    let reach = x0;
    for (const d of data) if (d) d.p.forEach((v, i) => { if (v >= y0 && d.t[i] > reach) reach = d.t[i]; });
    x1 = Math.min(x1, Math.max(reach * 1.25, x0 + (x1 - x0) / 50));
  }
  if (y1 === y0) { y0 -= 1; y1 += 1; }
  const pad = (y1 - y0) * 0.05; y0 -= pad; y1 += pad;
  if (x1 === x0) x1 = x0 + 1e-9;
  // Time in s, ms or µs, whichever gives plain tick labels.
  const [unit, scale] = mode === "spectrum" ? (x1 >= 1e4 ? ["kHz", 1e-3] : ["Hz", 1])
    : x1 >= 1 ? ["s", 1] : x1 >= 1e-3 ? ["ms", 1e3] : ["µs", 1e6];
  const X = (x) => left + (x - x0) / (x1 - x0) * (w - left - right);
  const Y = (y) => top + (1 - (y - y0) / (y1 - y0)) * (h - top - bottom);
  g.strokeStyle = "#e4e8ee"; g.lineWidth = 1;
  g.textAlign = "right"; g.textBaseline = "middle";
  for (const v of niceTicks(y0, y1, 6)) { g.beginPath(); g.moveTo(left, Y(v)); g.lineTo(w - right, Y(v)); g.stroke(); g.fillText(num(v, 3), left - 6, Y(v)); }
  g.textAlign = "center"; g.textBaseline = "top";
  for (const u of niceTicks(x0 * scale, x1 * scale, 8)) {
    const x = X(u / scale);
    g.beginPath(); g.moveTo(x, top); g.lineTo(x, h - bottom); g.stroke();
    g.textAlign = x > w - right - 20 ? "right" : "center";
    g.fillText(num(u, 4), x, h - bottom + 4);
  }
  g.textAlign = "center";
  g.fillText(mode === "spectrum" ? `frequency, ${unit}` : `time, ${unit}`, (left + w - right) / 2, h - 14);
  if (mode === "spectrum" && every > 1) {
    g.textAlign = "right";
    g.fillText(`every ${every}th frame streamed: content above ${num(nyquist, 3)} Hz folds back (download for the full spectrum)`, w - right, top + 4);
  }
  g.save(); g.translate(12, (top + h - bottom) / 2); g.rotate(-Math.PI / 2);
  g.fillText(mode === "spectrum" ? "level, dB re 20 µPa" : "pressure p − p0, Pa", 0, 0); g.restore();
  g.save();
  g.beginPath(); g.rect(left, top, w - left - right, h - top - bottom); g.clip();
  data.forEach((d, k) => {
    if (!d) return;
    g.strokeStyle = COLOURS[k % COLOURS.length]; g.lineWidth = 1.2;
    g.beginPath();
    // One min–max pair per pixel column: every peak drawn, at most 2 points per pixel.
    let col = null, lo = 0, hi = 0, first = true;
    const flush = () => {
      if (col === null) return;
      if (first) { g.moveTo(col, Y(lo)); first = false; } else g.lineTo(col, Y(lo));
      g.lineTo(col, Y(hi));
    };
    for (let i = 0; i < d.t.length; i++) {
      const c = Math.round(X(d.t[i]));
      const v = d.p[i];
      if (c !== col) { flush(); col = c; lo = hi = v; } else { if (v < lo) lo = v; if (v > hi) hi = v; }
    }
    flush();
    g.stroke();
  });
  g.restore();
}

function showRun(id) {
  const view = {
    id, run: null, series: null, names: [], every: 1, received: 0, lastSeq: -1, socket: null,
    dirty: false, ended: false, lagged: 0, retries: 0,
  };
  $("run-scene").textContent = "";
  $("run-state").replaceChildren();
  $("run-failure").hidden = true;
  $("legend").replaceChildren();
  $("diagnostics").replaceChildren();
  $("run-wavs").replaceChildren();
  for (const b of ["run-cancel", "run-download", "run-foxglove", "run-retry"]) $(b).hidden = true;
  $("stream-state").textContent = "";
  $("stream-state").dataset.samples = "0";
  delete $("stream-state").dataset.ended;
  let stopped = false;
  let frame = null;
  const mode = () => document.querySelector("input[name=plot]:checked").value;
  const redraw = () => {
    if (frame === null) frame = requestAnimationFrame(() => { frame = null; if (view.series) drawChart($("chart"), view.series, mode(), view.every); });
  };
  for (const r of document.querySelectorAll("input[name=plot]")) r.onchange = redraw;
  window.addEventListener("resize", redraw);
  app.cleanup.push(() => {
    stopped = true;
    window.removeEventListener("resize", redraw);
    if (view.socket) view.socket.close(1000, "page left");
  });

  const streamState = () => {
    const s = $("stream-state");
    s.dataset.samples = String(view.received);
    const parts = [`${view.received.toLocaleString()} frames${view.every > 1 ? ` (every ${view.every}th)` : ""}`];
    if (view.lagged) parts.push(`${view.lagged.toLocaleString()} skipped while behind`);
    if (view.ended) { parts.push("stream ended"); s.dataset.ended = "1"; } else if (view.socket) parts.push("live");
    s.textContent = parts.join(" · ");
  };

  const connect = () => {
    if (stopped || view.ended) return;
    const q = new URLSearchParams({ every: String(view.every) });
    if (view.lastSeq >= 0) q.set("from_seq", String(view.lastSeq + 1));
    const url = `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/v1/runs/${id}/probes?${q}`;
    const protocols = ["sphonic"];
    if (app.token) protocols.push(`bearer.${base64url(app.token)}`);
    const ws = new WebSocket(url, protocols);
    view.socket = ws;
    ws.onmessage = (ev) => {
      const m = JSON.parse(ev.data);
      if (m.type === "start") {
        if (!view.series) {
          view.names = m.probes;
          view.series = newSeries(m.probes);
          $("legend").replaceChildren(...m.probes.map((n) => el("span", {}, el("i"), n)));
          for (const [k, n] of m.probes.entries()) $("legend").children[k].firstChild.style.background = COLOURS[k % COLOURS.length];
        }
      } else if (m.type === "sample") {
        if (m.seq <= view.lastSeq) return;
        view.lastSeq = m.seq;
        view.received++;
        for (const n of view.names) {
          const p = m.probes[n];
          if (!p) continue;
          const s = view.series[n];
          s.t.push(m.t ?? p.t);
          s.p.push(p.pressure);
        }
        view.dirty = true;
      } else if (m.type === "lagged") {
        view.lagged += m.skipped;
        view.lastSeq = m.seq - 1;
      } else if (m.type === "status") {
        view.ended = true;
        update(m.run);
      }
    };
    ws.onopen = () => { view.retries = 0; streamState(); };
    ws.onclose = (ev) => {
      view.socket = null;
      streamState();
      if (stopped || view.ended || ev.code === 1000) return;
      // Dropped (or the server restarting, 1001): resume after the last frame received.
      view.retries++;
      setTimeout(connect, Math.min(10000, 500 * 2 ** Math.min(view.retries, 5)));
    };
  };

  const tick = () => {
    if (stopped) return;
    if (view.dirty) { view.dirty = false; streamState(); redraw(); }
    setTimeout(tick, 200);
  };
  tick();

  const update = (run) => {
    view.run = run;
    $("run-scene").textContent = run.scene;
    $("run-state").replaceChildren(stateBadge(run.state));
    $("run-id").textContent = `run ${run.id}${run.attempt > 1 ? `, attempt ${run.attempt} of ${run.max_attempts}` : ""}`;
    $("run-backend").textContent = run.backend_used
      ? `${run.backend_used}${run.adapter ? ` on ${run.adapter}` : ""}` : `${run.backend} (not started)`;
    const f = fraction(run);
    $("run-bar").style.width = `${(100 * f).toFixed(1)}%`;
    $("run-cancel").hidden = !run.links.cancel;
    $("run-cancel").onclick = () => cancelRun(run, $("run-cancel"));
    const retry = run.links.retry || run.links.retry_of;
    $("run-retry").hidden = !retry;
    if (retry) {
      $("run-retry").textContent = run.links.retry ? "retried as a new run →" : "← the run this retries";
      $("run-retry").href = `#/runs/${retry.split("/").pop()}`;
    }
    if (run.error || run.divergence) {
      const lines = [];
      if (run.error) lines.push(run.error);
      if (run.divergence) {
        for (const [k, v] of Object.entries(run.divergence)) {
          lines.push(`${k}: ${typeof v === "object" ? JSON.stringify(v) : num(v, 6)}`);
        }
      }
      $("run-failure").textContent = lines.join("\n");
      $("run-failure").hidden = false;
    }
    if (run.links.result) downloads(run);
    diagnostics(run);
  };

  const diagnostics = (run) => {
    const rows = [];
    const p = run.progress;
    if (p) {
      rows.push(["simulated", `${num(p.sim_time)} of ${num(p.duration)} s`], ["steps", p.steps.toLocaleString()],
        ["steps/s", num(p.steps_per_second, 3)], ["wall time", seconds(p.elapsed)]);
      if (!FINAL.has(run.state)) rows.push(["ETA", seconds(p.eta)]);
    } else if (run.state === "queued") {
      rows.push(["queue position", run.queue_position === null ? "–" : String(run.queue_position)],
        ["estimate", seconds(run.estimate && run.estimate.seconds)]);
    }
    const d = run.diagnostics;
    if (d && !FINAL.has(run.state)) {
      rows.push(["max |p′|", `${num(d.max_abs_pressure)} Pa`], ["kinetic energy", `${num(d.kinetic_energy)} J`],
        ["stored energy", `${num(d.stored_energy)} J`], ["energy drift", num(d.energy_drift, 3)]);
    }
    const s = run.summary;
    if (s) {
      rows.push(["outcome", s.outcome && s.outcome.state ? s.outcome.state : JSON.stringify(s.outcome)],
        ["probe frames", s.probe_samples.toLocaleString()]);
      if (!p) rows.push(["wall time", seconds(s.wall_seconds)]);
      const h = s.health || {};
      for (const [k, v] of Object.entries(h)) if (typeof v === "number") rows.push([k.replace(/_/g, " "), num(v)]);
      for (const [k, v] of h.figures || []) rows.push([String(k).replace(/_/g, " "), num(v)]);
    }
    $("diagnostics").replaceChildren(...rows.flatMap(([k, v]) => [el("dt", {}, k), el("dd", {}, v)]));
  };

  const downloads = async (run) => {
    const a = $("run-download");
    if (view.linked) return;
    view.linked = true;
    // Signed links (POST /v1/runs/{id}/links) read the run without the token, so plain
    // links work with one too: the browser downloads, Foxglove fetches by URL. Without a
    // token they are the plain paths.
    let links = { result: run.links.result, wav: {} };
    try {
      links = (await api(`/v1/runs/${run.id}/links?expires_in=${LINK_SECONDS}`, { method: "POST" })).links;
    } catch (e) {
      a.title = `no download link: ${e.message}`;
    }
    const name = `${run.scene}-${run.id.slice(0, 8)}.mcap`;
    a.href = links.result;
    a.setAttribute("download", name);
    a.hidden = false;
    const fox = $("run-foxglove");
    fox.hidden = false;
    const absolute = new URL(links.result, location.href).href;
    fox.href = `https://app.foxglove.dev/?ds=remote-file&ds.url=${encodeURIComponent(absolute)}`;
    if (app.token) fox.title = `a signed link, valid for ${LINK_SECONDS / 3600} h`;
    const wavs = $("run-wavs");
    wavs.replaceChildren(...view.names.map((n) => {
      const href = links.wav[n] || `/v1/runs/${run.id}/wav/${encodeURIComponent(n)}`;
      return el("a", { class: "button", href, download: `${n}-${run.id.slice(0, 8)}.wav` }, `WAV ${n}`);
    }));
  };

  const poll = async () => {
    const run = await api(`/v1/runs/${id}`);
    if (!view.run) {
      const samples = run.estimate && run.estimate.probe_samples ? run.estimate.probe_samples : 0;
      view.every = Math.max(1, Math.ceil(samples / CHART_SAMPLES));
      update(run);
      connect();
    } else {
      update(run);
    }
    if (FINAL.has(run.state) && (view.ended || !view.socket)) {
      // Final: no more polling; the stream (if any) delivers the rest.
      throw new StopPolling();
    }
  };

  class StopPolling extends Error {}
  let timer = null;
  const loop = async () => {
    if (stopped) return;
    try { await poll(); } catch (e) {
      if (e instanceof StopPolling) return;
      if (e instanceof Problem && e.status === 404) { $("run-scene").textContent = "No such run"; $("run-failure").textContent = e.body.detail; $("run-failure").hidden = false; return; }
      console.warn(e);
    }
    timer = setTimeout(loop, 1000);
  };
  loop();
  app.cleanup.push(() => clearTimeout(timer));
}

// ---------- start ----------

$("server").textContent = location.host;
gutter();
route();
