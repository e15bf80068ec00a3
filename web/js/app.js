// app.js owns the wiring: controls ⇄ REST, stream → charts/arm/metrics/loop health, URL-hash experiments; all state is local to this module.

import {
  api, connect, mergeLimits, paperValue, request, MSG, EVENT, DEFAULT_GAINS, DEFAULT_CONFIG,
} from "./protocol.js";
import { StripChart, XYChart, fmt } from "./chart.js";
import { ArmView } from "./arm.js";

const $ = (id) => document.getElementById(id);
const clone = (o) => JSON.parse(JSON.stringify(o));
const round = (v) => (typeof v === "number" && Number.isFinite(v) ? Number(v.toPrecision(10)) : v);

const SEND_INTERVAL_MS = 50;   // ~20 Hz while dragging
const STABILITY_LIMIT_KBD = 115; // spec §10, sampled-loop limit with the nominal plant [1/s]
const CIRCLE = { cx: 0.30, cy: 0.0, r: 0.2 };

const state = {
  limits: mergeLimits(null),
  gains: clone(DEFAULT_GAINS),
  config: clone(DEFAULT_CONFIG),
  connected: false,
  paused: false,
  motion: null,         // last started trajectory
  motionRunning: false,
  motionStartT: null,   // sim time of motion_start [s] (event `t`, metrics/hello `motion_start_t`)
  motionDuration: null, // motion_start `duration` [s] (includes a circle's transfer cubic)
  fault: null,
  expectedSeq: null,
  missed: 0,
  lastT: -Infinity,
  sigma: NaN,
  clippedSeen: 0,
  samplesSeen: 0,
  metrics: null,
  gotHello: false,
  held: null,     // {cols, from, n}: samples of a new run waiting for the event that explains it
  frozen: false,  // charts keep the diverged run after a fault, until a reset
  hashApplied: false,
  gainsVer: 0,   // bumped on every gains update, so a slow GET can't overwrite a newer value
  configVer: 0,
};

// ---------------------------------------------------------------- charts + arm
const charts = {
  base: new StripChart($("chart-base"), {
    yLabel: "y_b [mm]", unit: "mm", window: 20, minSpan: 0.5,
    bandLabel: (half) => `±5 % of live peak (±${fmt(half, 2)} mm)`,
    series: [
      { name: "y_b live", key: "y_b", scale: 1000, color: "#1d4e89", width: 2 },
      { name: "y_b baseline (twin, damping off)", key: "y_b_twin", scale: 1000, color: "#8d99a6", width: 1.5 },
    ],
  }),
  joints: new StripChart($("chart-joints"), {
    yLabel: "angle [rad]", unit: "rad", window: 20, minSpan: 0.05,
    series: [
      { name: "q1", key: "q1", color: "#1d4e89", width: 1.8 },
      { name: "q1_d", key: "q1_d", color: "#6aa5e0", dash: [5, 3] },
      { name: "q2", key: "q2", color: "#c2410c", width: 1.8 },
      { name: "q2_d", key: "q2_d", color: "#f59e6b", dash: [5, 3] },
    ],
  }),
  torque: new StripChart($("chart-torque"), {
    yLabel: "torque [N m]", unit: "N m", window: 20, minSpan: 0.02,
    series: [
      { name: "tau1", key: "tau1", color: "#1d4e89", width: 1.5 },
      { name: "tau2", key: "tau2", color: "#c2410c", width: 1.5 },
    ],
  }),
  tip: new XYChart($("chart-tip"), {
    xKey: "tip_x", yKey: "tip_y", xLabel: "tip_x [m]", yLabel: "tip_y [m]", unit: "m",
    series: [
      { name: "tip (world)", color: "#c2410c", width: 1.5 },
      { name: "ideal path", color: "#52606d", dash: [6, 4], width: 1.2 },
    ],
  }),
};
const chartList = Object.values(charts);
const arm = new ArmView($("arm-canvas"));

const circleRef = new Float64Array(2 * 129);
for (let i = 0; i <= 128; i++) {
  const a = (2 * Math.PI * i) / 128;
  circleRef[2 * i] = CIRCLE.cx + CIRCLE.r * Math.cos(a);
  circleRef[2 * i + 1] = CIRCLE.cy + CIRCLE.r * Math.sin(a);
}
const cubicRef = arm.cubicPath;

function setPath(motion) {
  arm.setPath(motion);
  if (motion === "circle") { charts.tip.series[1].name = "ideal circle R 0.2 m"; charts.tip.setReference(circleRef); }
  else if (motion === "cubic") { charts.tip.series[1].name = "desired path (FK of q_d)"; charts.tip.setReference(cubicRef); }
  else charts.tip.setReference(null);
}

const markers = [];
const markerPool = [
  { t: NaN, label: "motion start", color: "#52606d" },
  { t: NaN, label: "", color: "#1d4e89" },
  { t: NaN, label: "", color: "#6b7785" },
];

function clearViews() {
  for (const c of chartList) c.clear();
  arm.clear();
  state.clippedSeen = 0; state.samplesSeen = 0;
}

// ---------------------------------------------------------------- gain controls
const GAIN_CTRLS = [
  { id: "kp1", field: "kp", j: 0 }, { id: "kp2", field: "kp", j: 1 },
  { id: "kd1", field: "kd", j: 0 }, { id: "kd2", field: "kd", j: 1 },
  { id: "kbd", field: "kbd", j: null },
].map((c) => ({
  ...c, num: $(c.id), slider: $(`${c.id}-slider`), err: $(`${c.id}-error`), server: $(`${c.id}-server`),
  dragging: false, dirty: false, invalid: false, lastServer: undefined,
}));

const gainOf = (g, c) => (c.j === null ? g[c.field] : g[c.field][c.j]);

function showError(el, input, text) {
  if (text) { el.textContent = text; el.hidden = false; } else { el.textContent = ""; el.hidden = true; }
  if (input) {
    if (text) input.setAttribute("aria-invalid", "true"); else input.removeAttribute("aria-invalid");
  }
}

function niceStep(span) { return Math.pow(10, Math.floor(Math.log10(span / 1000))); }

function setupGainRanges() {
  for (const c of GAIN_CTRLS) {
    const lim = state.limits.gains[c.field];
    const step = lim.step || niceStep(lim.max - lim.min);
    for (const el of [c.slider, c.num]) { el.min = lim.min; el.max = lim.max; }
    c.slider.step = step;
    const wrap = c.slider.parentElement.querySelector(".marks");
    wrap.textContent = "";
    const span = lim.max - lim.min;
    const addMark = (v, text, cls) => {
      if (typeof v !== "number" || v < lim.min || v > lim.max) return;
      const m = document.createElement("span");
      const pct = ((v - lim.min) / span) * 100;
      m.className = `mark ${cls}${pct > 75 ? " mark-end" : " mark-start"}`;
      m.style.left = `${pct}%`;
      m.textContent = text;
      wrap.appendChild(m);
    };
    const paper = c.field === "kbd" ? state.limits.paper.kbd_paper_literal : paperValue(lim, c.j ?? 0);
    const unit = lim.unit || "";
    c.slider.title = `${lim.min}…${lim.max} ${unit}${typeof paper === "number" ? `, paper ${paper}` : ""}`;
    if (c.field === "kbd") {
      // limits.gains.kbd.paper is the default (≈ the paper's 40 % result); the paper's own 300 comes from the paper block
      const def = typeof lim.paper === "number" ? lim.paper : DEFAULT_GAINS.kbd;
      const literal = state.limits.paper.kbd_paper_literal;
      const stab = stabilityLimit();
      const zone = document.createElement("span");
      zone.className = "unstable-zone";
      zone.style.left = `${((stab - lim.min) / span) * 100}%`;
      zone.style.right = "0";
      zone.textContent = `unstable ≳ ${stab}`;
      wrap.appendChild(zone);
      addMark(def, `default ${def}`, "mark-default");
      addMark(stab, "", "mark-limit");
      if (typeof literal === "number" && literal !== def) addMark(literal, `paper ${literal}`, "mark-paper");
    } else if (paper !== null) {
      addMark(paper, `paper ${paper}`, "mark-paper");
    }
    // native ticks too (datalist)
    let dl = document.getElementById(`${c.id}-ticks`);
    if (!dl) { dl = document.createElement("datalist"); dl.id = `${c.id}-ticks`; document.body.appendChild(dl); }
    dl.textContent = "";
    if (typeof paper === "number") { const o = document.createElement("option"); o.value = paper; o.label = "paper"; dl.appendChild(o); }
    c.slider.setAttribute("list", dl.id);
  }
}

function stabilityLimit() {
  const v = state.limits.paper.kbd_stability_limit_approx;
  return typeof v === "number" ? v : STABILITY_LIMIT_KBD;
}

function setupRunRanges() {
  const imp = state.limits.impulse_ns, st = state.limits.step_ticks;
  const k = $("kick-impulse"), n = $("step-ticks");
  k.min = imp.min; k.max = imp.max; k.step = imp.step || 0.01;
  n.min = st.min; n.max = st.max; n.step = st.step || 1;
}

function applyGains(g) {
  for (const c of GAIN_CTRLS) {
    const v = round(gainOf(g, c));
    c.server.textContent = `${fmt(v, 6)} ${state.limits.gains[c.field].unit || ""}`;
    const keepInvalid = c.invalid && v === c.lastServer;
    const typing = c.dirty && document.activeElement === c.num;
    c.lastServer = v;
    if (c.dragging || typing || keepInvalid) continue;
    c.num.value = String(v);
    c.slider.value = String(v);
    if (c.invalid) { c.invalid = false; showError(c.err, c.num, ""); }
  }
  const d = $("damping");
  if (!dampingPending) d.checked = !!g.damping;
  document.querySelector('.gain[data-gain="kbd"]').classList.toggle("ignored", !g.damping);
  $("kbd-ignored").hidden = !!g.damping;
  updateWarnings();
}

// throttled PATCH /api/gains: one request in flight, trailing send, pending fields merged
let pending = null;
const pendingCtrls = new Set();
let inflight = false, lastSend = 0, sendTimer = 0, dampingPending = false;

function queueGain(c, value) {
  pending = pending || {};
  if (c.j === null) pending[c.field] = value;
  else {
    const arr = pending[c.field] || state.gains[c.field].slice();
    arr[c.j] = value;
    pending[c.field] = arr;
  }
  pendingCtrls.add(c);
  scheduleFlush();
}

function scheduleFlush() {
  if (inflight || sendTimer || !pending) return;
  const wait = Math.max(0, lastSend + SEND_INTERVAL_MS - performance.now());
  sendTimer = setTimeout(flushGains, wait);
}

async function flushGains() {
  sendTimer = 0;
  if (inflight || !pending) return;
  const body = pending, ctrls = [...pendingCtrls];
  pending = null; pendingCtrls.clear();
  inflight = true; lastSend = performance.now();
  const hadDamping = "damping" in body;
  const r = await api.patchGains(body);
  inflight = false;
  if (hadDamping) dampingPending = false;
  if (r.ok && r.data) {
    for (const c of ctrls) { c.invalid = false; showError(c.err, c.num, ""); }
    if (hadDamping) showError($("damping-error"), null, "");
    state.gains = r.data; state.gainsVer++;
    applyGains(state.gains);
    onAccepted();
  } else {
    const field = r.field ? String(r.field).replace(/\[.*$/, "") : null;
    let shown = false;
    const reject = (c) => {
      c.invalid = true; showError(c.err, c.num, r.error);
      // the number field keeps the rejected text to fix; the slider goes back to what the server runs
      if (!c.dragging && c.lastServer !== undefined) c.slider.value = String(c.lastServer);
    };
    for (const c of ctrls) {
      if (field && field !== c.field && field !== c.id) continue;
      reject(c); shown = true;
    }
    if (!shown && ctrls.length) { for (const c of ctrls) reject(c); }
    if (hadDamping) { showError($("damping-error"), null, r.error); $("damping").checked = !!state.gains.damping; }
  }
  scheduleFlush();
}

function commitNumber(c) {
  if (!c.dirty) return;
  c.dirty = false;
  const raw = c.num.value.trim();
  const v = Number(raw);
  if (raw === "" || !Number.isFinite(v)) {
    c.invalid = true; showError(c.err, c.num, "enter a number"); return;
  }
  c.slider.value = String(v); // the slider snaps visually; the typed value is what goes
  queueGain(c, v);
}

for (const c of GAIN_CTRLS) {
  c.slider.addEventListener("pointerdown", () => { c.dragging = true; });
  c.slider.addEventListener("input", () => {
    c.num.value = c.slider.value; c.dirty = false;
    queueGain(c, Number(c.slider.value));
  });
  const endDrag = () => {
    if (!c.dragging) return;
    c.dragging = false;
    queueGain(c, Number(c.slider.value)); // the final value always goes
  };
  c.slider.addEventListener("change", endDrag);
  c.slider.addEventListener("pointerup", endDrag);
  c.slider.addEventListener("pointercancel", endDrag);
  c.num.addEventListener("input", () => { c.dirty = true; });
  c.num.addEventListener("change", () => commitNumber(c));
  c.num.addEventListener("blur", () => commitNumber(c));
  c.num.addEventListener("keydown", (e) => {
    if (e.key === "Enter") { c.dirty = true; commitNumber(c); }
    else if (e.key === "Escape") {
      c.dirty = false; c.invalid = false; showError(c.err, c.num, "");
      if (c.lastServer !== undefined) { c.num.value = String(c.lastServer); c.slider.value = String(c.lastServer); }
    }
  });
}

$("damping").addEventListener("change", (e) => {
  pending = pending || {};
  pending.damping = e.target.checked;
  dampingPending = true;
  scheduleFlush();
});

// ---------------------------------------------------------------- config controls
const CFG_CTRLS = [
  { key: "tde", kind: "select" }, { key: "damping_sign", kind: "select" }, { key: "h12_arg", kind: "select" },
  { key: "filter_hz", kind: "number" }, { key: "filter_order", kind: "int" },
  { key: "mhat", j: 0, id: "cfg-mhat1", kind: "number" }, { key: "mhat", j: 1, id: "cfg-mhat2", kind: "number" },
  { key: "quantize", kind: "check" }, { key: "torque_limit", kind: "nullable" },
  { key: "base_stiffness", kind: "number" }, { key: "base_mass", kind: "number" },
  { key: "base_damping", kind: "number" }, { key: "friction_scale", kind: "number" },
].map((c) => {
  const id = c.id || `cfg-${c.key}`;
  return { j: null, ...c, id, el: $(id), err: $(`${id}-error`), invalid: false, dirty: false, lastServer: undefined };
});

function setupConfigRanges() {
  for (const c of CFG_CTRLS) {
    const lim = state.limits.config[c.key];
    if (!lim || c.kind === "select" || c.kind === "check") continue;
    c.el.min = lim.min; c.el.max = lim.max;
    const paper = paperValue(lim, c.j ?? 0);
    c.el.title = `${lim.min}…${lim.max} ${lim.unit || ""}${paper !== null ? ` (paper/default ${paper})` : ""}`;
  }
}

function cfgValue(cfg, c) { return c.j === null ? cfg[c.key] : (cfg[c.key] || [])[c.j]; }

function applyConfig(cfg) {
  for (const c of CFG_CTRLS) {
    const v = cfgValue(cfg, c);
    const keepInvalid = c.invalid && v === c.lastServer;
    c.lastServer = v;
    if (keepInvalid || (c.dirty && document.activeElement === c.el)) continue;
    if (c.invalid) { c.invalid = false; showError(c.err, c.el, ""); }
    if (c.kind === "check") c.el.checked = !!v;
    else if (c.kind === "nullable") c.el.value = v === null || v === undefined ? "" : String(round(v));
    else if (v !== undefined) c.el.value = String(round(v));
  }
  updateWarnings();
}

let noticeTimer = 0;
function showResetNotice() {
  const n = $("cfg-notice");
  n.hidden = false;
  clearTimeout(noticeTimer);
  noticeTimer = setTimeout(() => { n.hidden = true; }, 8000);
}

async function sendConfig(c) {
  c.dirty = false;
  let v;
  if (c.kind === "check") v = c.el.checked;
  else if (c.kind === "select") v = c.el.value;
  else {
    const raw = c.el.value.trim();
    if (c.kind === "nullable" && raw === "") v = null;
    else {
      v = Number(raw);
      if (raw === "" || !Number.isFinite(v)) { c.invalid = true; showError(c.err, c.el, "enter a number"); return; }
    }
  }
  const body = {};
  if (c.j === null) body[c.key] = v;
  else { const arr = (state.config[c.key] || [0, 0]).slice(); arr[c.j] = v; body[c.key] = arr; }
  const r = await api.patchConfig(body);
  if (r.ok && r.data) {
    c.invalid = false; showError(c.err, c.el, "");
    state.config = r.data.config || state.config; state.configVer++;
    applyConfig(state.config);
    if (r.data.reset) showResetNotice();
    onAccepted();
  } else {
    if (c.kind === "check" || c.kind === "select") {
      // a select/checkbox can't hold a rejected value: show the server's value again, keep the message
      applyConfig(state.config);
      showError(c.err, c.el, r.error);
    } else { c.invalid = true; showError(c.err, c.el, r.error); }
  }
}

for (const c of CFG_CTRLS) {
  if (c.kind === "select" || c.kind === "check") c.el.addEventListener("change", () => sendConfig(c));
  else {
    c.el.addEventListener("input", () => { c.dirty = true; });
    c.el.addEventListener("change", () => { if (c.dirty) sendConfig(c); });
    c.el.addEventListener("keydown", (e) => { if (e.key === "Enter") sendConfig(c); });
  }
}

// ---------------------------------------------------------------- run buttons
const runError = $("run-error");
async function act(promise) {
  const r = await promise;
  showError(runError, null, r.ok ? "" : r.error);
  return r;
}

$("btn-cubic").addEventListener("click", async () => {
  const r = await act(api.motion("cubic"));
  if (r.ok) { state.motion = "cubic"; setPath("cubic"); updateStatus(); }
});
$("btn-circle").addEventListener("click", async () => {
  const r = await act(api.motion("circle"));
  if (r.ok) { state.motion = "circle"; setPath("circle"); updateStatus(); }
});
const doReset = async () => { await act(api.reset()); };
$("btn-reset").addEventListener("click", doReset);
$("fault-reset").addEventListener("click", doReset);
$("btn-pause").addEventListener("click", async () => {
  const r = await act(state.paused ? api.resume() : api.pause());
  if (r.ok && r.data && typeof r.data.paused === "boolean") { state.paused = r.data.paused; updateButtons(); }
});
$("btn-step").addEventListener("click", () => act(api.step(Math.round(Number($("step-ticks").value) || 1))));
$("btn-kick").addEventListener("click", () => act(api.kick(Number($("kick-impulse").value) || 0)));

$("exaggeration").addEventListener("input", (e) => {
  const x = Number(e.target.value);
  $("exaggeration-out").textContent = `×${x}`;
  arm.setExaggeration(x);
});

function updateButtons() {
  const on = state.connected, f = !!state.fault;
  $("btn-cubic").disabled = !on || f;
  $("btn-circle").disabled = !on || f;
  $("btn-reset").disabled = !on;
  const p = $("btn-pause");
  p.disabled = !on || f;
  p.textContent = state.paused ? "Resume" : "Pause";
  p.setAttribute("aria-pressed", String(state.paused));
  $("btn-step").disabled = !on || f || !state.paused;
  $("step-ticks").disabled = !on || f || !state.paused;
  $("btn-kick").disabled = !on || f;
  for (const c of GAIN_CTRLS) { c.num.disabled = !on; c.slider.disabled = !on; }
  $("damping").disabled = !on;
  for (const c of CFG_CTRLS) c.el.disabled = !on;
  updateStatus();
}

function updateStatus() {
  const parts = [];
  parts.push(state.motion ? `motion: ${state.motion}${state.motionRunning ? " (moving)" : ""}` : "no motion yet");
  if (state.motionStartT !== null) parts.push(`started at t = ${state.motionStartT.toFixed(2)} s`);
  if (state.paused) parts.push("paused");
  $("run-status").textContent = parts.join(" · ");
}

// ---------------------------------------------------------------- fault
function setFault(f) {
  state.fault = f || null;
  const b = $("fault-banner");
  if (state.fault) {
    const f = state.fault;
    const t = Number.isFinite(f.t) ? f.t.toFixed(3) : "?";
    const into = Number.isFinite(f.t) && state.motionStartT !== null && f.t >= state.motionStartT
      ? ` (${(f.t - state.motionStartT).toFixed(3)} s into the ${state.motion || "motion"})` : "";
    const cfg = f.config || {}, g = f.gains || {};
    const culprits = [];
    if (cfg.tde === "raw") culprits.push("tde = raw");
    if (cfg.damping_sign === "paper") culprits.push("damping_sign = paper");
    if (g.damping && ok(g.kbd) && g.kbd > stabilityLimit()) culprits.push(`Kbd = ${g.kbd} 1/s > ≈${stabilityLimit()}`);
    showFaultMetrics();
    $("fault-text").textContent = `Run diverged at t = ${t} s${into}: ${f.reason || "unknown reason"}`
      + `${culprits.length ? ` [${culprits.join(", ")}]` : ""}. The plant was put back to rest and the charts keep the diverged run; Reset to run again.`;
    b.hidden = false;
  } else b.hidden = true;
  updateButtons();
}

// ---------------------------------------------------------------- metrics
const rows = {};
for (const tr of document.querySelectorAll("#metrics tbody tr")) rows[tr.dataset.metric] = tr.children;

const mm = (v) => (typeof v === "number" ? v * 1000 : null);
const ok = (v) => typeof v === "number" && Number.isFinite(v);
function pct(twin, live, higherBetter) {
  if (!ok(twin) || !ok(live) || twin === 0) return null;
  return higherBetter ? (100 * (live - twin)) / twin : (100 * (twin - live)) / twin;
}

function setRow(key, live, twin, imp, digits = 3) {
  const cells = rows[key];
  cells[1].textContent = ok(live) ? fmt(live, digits) : "—";
  cells[2].textContent = ok(twin) ? fmt(twin, digits) : "—";
  const c = cells[3];
  c.className = "";
  if (ok(imp)) {
    c.textContent = `${imp >= 0 ? "+" : "−"}${Math.abs(imp).toFixed(1)} %`;
    c.className = imp > 0.5 ? "good" : imp < -0.5 ? "bad" : "";
  } else c.textContent = "—";
}

/**
 * The server's settling time is "so far": while a run goes on it is the time the base last
 * entered the ±5 % band, and null whenever the base is outside it, so it flickers on every
 * zero crossing of a ringing base. A run counts as settled here once it has stayed inside the
 * band for one full damped period (at least SETTLE_HOLD_MIN_S) after the motion ended.
 */
const SETTLE_HOLD_MIN_S = 2.0;
function settled(r, m) {
  const ts = r.settling_time_s;
  if (r.status === "settled") return ok(ts);
  if (r.status !== "running" || !ok(ts) || !ok(m.t_motion_s)) return false;
  if (ok(state.motionDuration) && m.t_motion_s < state.motionDuration) return false;
  const period = ok(r.base_damped_freq_rad_s) && r.base_damped_freq_rad_s > 0 ? (2 * Math.PI) / r.base_damped_freq_rad_s : 0;
  return m.t_motion_s - ts >= Math.max(SETTLE_HOLD_MIN_S, period);
}

function settleCell(r, isSettled) {
  if (isSettled) return fmt(r.settling_time_s, 3);
  if (r.status === "diverged") return "diverged";
  return ok(r.settling_time_s) ? `in band since ${fmt(r.settling_time_s, 3)}…` : "ringing";
}

function renderMetrics(m) {
  const live = m.live || {}, twin = m.twin || {}, imp = m.improvement_pct || {};
  // After a fault the server restarts an empty run at rest: keep the diverged run on screen.
  if (state.fault && live.status !== "diverged") { showFaultMetrics(); return; }
  // before any motion (and after a reset) the server reports an empty "running" run
  if (!m.motion) { clearMetrics(); return; }
  state.metrics = m;
  if (ok(m.motion_start_t)) state.motionStartT = m.motion_start_t;
  const status = live.status || "—";
  const liveOk = settled(live, m), twinOk = settled(twin, m);
  const word = (r, isOk) => (r.status === "running" ? (isOk ? "settled" : "ringing") : r.status || "—");
  const badge = $("metrics-status");
  const since = ok(m.t_motion_s) ? ` · ${m.t_motion_s.toFixed(1)} s since start` : "";
  badge.textContent = `${m.motion}: live ${word(live, liveOk)} · baseline ${word(twin, twinOk)}${since}`;
  badge.className = `badge badge-${status === "diverged" ? "diverged" : liveOk ? "settled" : "running"}`;

  const st = liveOk && twinOk ? (ok(imp.settling_time) ? imp.settling_time : pct(twin.settling_time_s, live.settling_time_s, false)) : null;
  setRow("settling", null, null, st);
  const sc = rows.settling;
  sc[1].textContent = settleCell(live, liveOk); sc[2].textContent = settleCell(twin, twinOk);
  sc[1].classList.toggle("pending", !liveOk); sc[2].classList.toggle("pending", !twinOk);
  setRow("peak", mm(live.peak_base_excursion_m), mm(twin.peak_base_excursion_m),
    ok(imp.peak) ? imp.peak : pct(twin.peak_base_excursion_m, live.peak_base_excursion_m, false));
  setRow("rms", mm(live.rms_base_after_motion_m), mm(twin.rms_base_after_motion_m),
    ok(imp.rms_base) ? imp.rms_base : pct(twin.rms_base_after_motion_m, live.rms_base_after_motion_m, false));
  setRow("freq", live.base_damped_freq_rad_s, twin.base_damped_freq_rad_s, null);
  setRow("zeta", live.base_zeta_logdec, twin.base_zeta_logdec, pct(twin.base_zeta_logdec, live.base_zeta_logdec, true));
  setRow("tipdev", mm(live.max_tip_dev_from_circle_m), mm(twin.max_tip_dev_from_circle_m),
    pct(twin.max_tip_dev_from_circle_m, live.max_tip_dev_from_circle_m, false));

  const h = $("headline");
  const tm = ok(m.t_motion_s) ? m.t_motion_s : null;
  if (status === "diverged") {
    h.textContent = `Live run diverged${ok(live.diverged_at_s) ? ` ${fmt(live.diverged_at_s, 3)} s after the start` : ""} — no settling`;
    h.className = "headline bad";
  } else if (ok(st)) {
    h.textContent = `${Math.abs(st).toFixed(0)} % ${st >= 0 ? "faster" : "slower"} settling than baseline`
      + ` (${fmt(live.settling_time_s, 3)} s vs ${fmt(twin.settling_time_s, 3)} s)`;
    h.className = `headline ${st >= 0 ? "good" : "bad"}`;
  } else if (liveOk && !twinOk && tm !== null) {
    // the baseline needs at least until now (if it is in the band, since then): a lower bound
    const twinAtLeast = ok(twin.settling_time_s) ? twin.settling_time_s : tm;
    const lb = twinAtLeast > 0 ? (100 * (twinAtLeast - live.settling_time_s)) / twinAtLeast : null;
    h.textContent = `Settled in ${fmt(live.settling_time_s, 3)} s — baseline still ringing`
      + (ok(lb) && lb > 0 ? ` (≥ ${lb.toFixed(0)} % faster so far)` : "");
    h.className = "headline good";
  } else if (twinOk && !liveOk) {
    h.textContent = `Baseline settled in ${fmt(twin.settling_time_s, 3)} s — live still ringing`;
    h.className = "headline bad";
  } else {
    h.textContent = "Running — waiting for both runs to settle inside ±5 % of their peak…";
    h.className = "headline neutral";
  }

  // band + settling markers on the base chart (settling times are relative to the motion start)
  charts.base.setBand(ok(live.band_m) && live.band_m > 0 ? live.band_m * 1000 : null);
  let t0 = state.motionStartT;
  if (t0 === null && tm !== null && Number.isFinite(state.lastT)) t0 = state.lastT - tm;
  markers.length = 0;
  if (t0 !== null) {
    markerPool[0].t = t0; markers.push(markerPool[0]);
    if (liveOk) {
      markerPool[1].t = t0 + live.settling_time_s; markerPool[1].label = `live settled +${fmt(live.settling_time_s, 3)} s`;
      markers.push(markerPool[1]);
    }
    if (twinOk) {
      markerPool[2].t = t0 + twin.settling_time_s; markerPool[2].label = `baseline settled +${fmt(twin.settling_time_s, 3)} s`;
      markers.push(markerPool[2]);
    }
  }
  charts.base.setMarkers(markers);
  updateWarnings();
}

function showFaultMetrics() {
  const f = state.fault;
  const into = f && Number.isFinite(f.t) && state.motionStartT !== null && f.t >= state.motionStartT
    ? ` ${(f.t - state.motionStartT).toFixed(3)} s into the ${state.motion || "motion"}` : "";
  const h = $("headline");
  h.textContent = `Live run diverged${into} — no settling${f && f.reason ? ` (${f.reason})` : ""}`;
  h.className = "headline bad";
  const badge = $("metrics-status");
  badge.textContent = `${state.motion ? state.motion + ": " : ""}live diverged · Reset to run again`;
  badge.className = "badge badge-diverged";
}

function clearMetrics() {
  state.metrics = null;
  for (const key of Object.keys(rows)) setRow(key, null, null, null);
  rows.settling[1].classList.remove("pending"); rows.settling[2].classList.remove("pending");
  const badge = $("metrics-status");
  badge.textContent = "no run yet"; badge.className = "badge";
  const h = $("headline");
  h.textContent = "Start a run to compare against the damping-off baseline."; h.className = "headline neutral";
  markers.length = 0; charts.base.setMarkers(markers); charts.base.setBand(null);
  updateWarnings();
}

let lastWarnings = "";
function updateWarnings() {
  const w = [];
  if (ok(state.sigma) && state.sigma < 0.1) w.push(`near dynamic singularity (σ(H12)=${state.sigma.toFixed(3)} 1/(kg m))`);
  const m = state.metrics;
  let clip = m && m.live && ok(m.live.clipped_fraction) ? m.live.clipped_fraction : null;
  if (clip === null && state.clippedSeen > 0 && state.samplesSeen > 0) clip = state.clippedSeen / state.samplesSeen;
  if (clip !== null && clip > 0) w.push(`torque limit clipping ${(clip * 100).toFixed(1)} % of samples`);
  const g = state.gains, cfg = state.config;
  const stab = stabilityLimit();
  if (g.damping && g.kbd > stab && cfg.damping_sign !== "paper") w.push(`Kbd = ${g.kbd} 1/s is past the stability limit ≈ ${stab}: expect a growing oscillation`);
  if (cfg.tde === "raw") w.push("tde = raw (paper literal) is active: expect divergence within ~1 s");
  if (cfg.damping_sign === "paper" && g.damping) w.push("damping_sign = paper is active: active damping removes damping here (unstable past Kbd ≈ 68)");
  if (!g.damping) w.push("active damping is off: the live run equals the baseline, Kbd is ignored");
  const key = w.join("\n");
  if (key === lastWarnings) return;
  lastWarnings = key;
  const ul = $("warnings");
  ul.textContent = "";
  for (const text of w) { const li = document.createElement("li"); li.textContent = text; ul.appendChild(li); }
}

// ---------------------------------------------------------------- loop health
function renderLoop(l) {
  $("lh-rate").textContent = ok(l.rate_hz) ? l.rate_hz.toFixed(1) : "—";
  $("lh-simtime").textContent = ok(l.sim_time_s) ? l.sim_time_s.toFixed(1) : "—";
  const j = l.jitter_us || {};
  $("lh-jitter").textContent = `${ok(j.p99) ? j.p99.toFixed(1) : "—"} / ${ok(j.max) ? j.max.toFixed(0) : "—"}`;
  $("lh-overruns").textContent = ok(l.overruns) ? String(l.overruns) : "—";
  $("lh-dropped").textContent = ok(l.dropped) ? String(l.dropped) : "—";
}

function renderMissed() { $("lh-missed").textContent = String(state.missed); }

// ---------------------------------------------------------------- stream
function appendRange(cols, i0, i1) {
  if (i1 <= i0) return;
  // after a fault the charts keep the diverged run until a reset; the arm keeps showing the plant
  if (!state.frozen) for (const c of chartList) c.appendFrame(cols, i0, i1);
  arm.appendFrame(cols, i0, i1);
}

/**
 * Sim time going back means a new run: a reset, a config change that resets, or a fault (the
 * server puts the plant back to rest and restarts t). The event that says which arrives right
 * after the samples frame, so the samples from the jump on are held until the next message.
 */
function resolveHeld(cause) {
  const h = state.held;
  state.held = null;
  // a new run while a fault is latched is the plant put back to rest: stay frozen
  if (cause === "fault" || (cause === "new run" && state.fault)) { state.frozen = true; if (h) arm.clear(); }
  else { state.frozen = false; clearViews(); }
  if (h) appendRange(h.cols, h.from, h.n);
}

function handleSamples(msg) {
  const cols = msg.cols || {};
  const t = cols.t;
  if (!t) return;
  const n = Math.min(typeof msg.n === "number" ? msg.n : t.length, t.length);
  if (n <= 0) return;
  const seq0 = msg.seq0;
  let miss = 0, i0 = 0;
  if (typeof seq0 === "number" && state.expectedSeq !== null) {
    // samples the backfill already drew are skipped; a gap after what was drawn is missed
    if (seq0 < state.expectedSeq) i0 = state.expectedSeq - seq0;
    else miss = seq0 - state.expectedSeq;
    if (i0 >= n) return;
  } else if (typeof msg.missed === "number" && msg.missed > 0) miss = msg.missed;
  if (typeof seq0 === "number") state.expectedSeq = seq0 + n;
  if (miss) { state.missed += miss; renderMissed(); }

  // sim time goes back on a new run: hold the new run's samples until we know why (resolveHeld)
  if (state.held) resolveHeld("new run");
  let jump = -1;
  for (let i = i0; i < n; i++) {
    if (jump < 0 && t[i] < state.lastT - 1e-9) jump = i;
    state.lastT = t[i];
  }
  if (jump < 0) appendRange(cols, i0, n);
  else { appendRange(cols, i0, jump); state.held = { cols, from: jump, n }; }
  if (cols.sigma_h12) state.sigma = cols.sigma_h12[n - 1];
  if (cols.clipped) { for (let i = i0; i < n; i++) if (cols.clipped[i]) state.clippedSeen++; }
  state.samplesSeen += n - i0;
  if (!sigmaTimer) sigmaTimer = setTimeout(() => { sigmaTimer = 0; updateWarnings(); }, 250);
}

/**
 * Backfill: after every hello the last BACKFILL_S of samples come from GET /api/history so a tab
 * opened (or reconnected) mid-run starts with full charts. While that request is in flight the
 * stream's samples and events are queued (in order, so the new-run logic still sees each event
 * right after its samples) and replayed after it; live samples the backfill already holds are
 * skipped by seq (handleSamples), so nothing is drawn twice and nothing counts as missed.
 */
const BACKFILL_S = 20;          // = the strip charts' window
const BACKFILL_TIMEOUT_MS = 5000;
const backfill = { gen: 0, active: false, queue: [] };

async function startBackfill() {
  const gen = ++backfill.gen;
  backfill.active = true;
  backfill.queue = [];
  const r = await Promise.race([
    api.historyJson(BACKFILL_S),
    new Promise((res) => setTimeout(() => res(null), BACKFILL_TIMEOUT_MS)),
  ]);
  if (gen !== backfill.gen) return; // a newer hello (reconnect) took over
  backfill.active = false;
  const queued = backfill.queue;
  backfill.queue = [];
  const d = r && r.ok ? r.data : null;
  if (d && d.cols && Array.isArray(d.cols.t) && typeof d.seq0 === "number" && d.n > 0) {
    try { applyBackfill(d); } catch (e) { console.warn("backfill failed", e); }
  }
  for (const m of queued) onMessage(m);
}

function applyBackfill(d) {
  const cols = d.cols, t = cols.t;
  const n = Math.min(d.n, t.length);
  if (n <= 0) return;
  // t goes back at every new run (reset, resetting config change, fault restart): draw the last run
  let prev = 0, from = 0;
  for (let i = 1; i < n; i++) if (t[i] < t[i - 1] - 1e-9) { prev = from; from = i; }
  state.held = null;
  const strips = [charts.base, charts.joints, charts.torque];
  if (state.fault && state.frozen) {
    // reconnected while the fault is still latched: the charts keep the diverged run
    arm.clear(); arm.appendFrame(cols, from, n);
  } else if (state.fault && from > 0) {
    // the run before the restart at rest is the one that diverged: show it frozen, like a live tab
    clearViews();
    for (const c of strips) c.appendFrame(cols, prev, from);
    charts.tip.appendFrame(cols, prev, from);
    arm.appendFrame(cols, from, n);
    state.frozen = true;
  } else {
    state.frozen = false;
    clearViews();
    for (const c of strips) c.appendFrame(cols, from, n);
    // the tip chart starts at the motion start (a live tab clears it on motion_start)
    let tipFrom = from;
    if (state.motionStartT !== null) while (tipFrom < n && t[tipFrom] < state.motionStartT - 1e-9) tipFrom++;
    charts.tip.appendFrame(cols, tipFrom, n);
    arm.appendFrame(cols, from, n);
    inferMotionEnd(cols, from, n);
  }
  state.lastT = t[n - 1];
  state.expectedSeq = d.seq0 + n;
  if (cols.sigma_h12) state.sigma = cols.sigma_h12[n - 1];
  if (cols.clipped) { for (let i = from; i < n; i++) if (cols.clipped[i]) state.clippedSeen++; }
  state.samplesSeen += n - from;
  updateWarnings();
  updateStatus();
}

/** A joiner misses motion_start and its `duration`: read whether the motion still moves off q_d. */
function inferMotionEnd(cols, from, n) {
  const t0 = state.motionStartT;
  if (t0 === null || state.motionDuration !== null || !cols.q1_d || !cols.q2_d) return;
  const t = cols.t, a = cols.q1_d, b = cols.q2_d;
  let last = -1; // last sample where q_d changed
  for (let i = n - 1; i > from; i--) {
    if (a[i] !== a[i - 1] || b[i] !== b[i - 1]) { last = i; break; }
  }
  if (last < 0 || t[last] < t0) return;
  if (t[n - 1] - t[last] > 0.1) { state.motionDuration = t[last] - t0; state.motionRunning = false; }
  else state.motionRunning = true;
}
let sigmaTimer = 0;

function handleEvent(ev) {
  switch (ev.kind) {
    case EVENT.GAINS:
      if (ev.gains) { state.gains = ev.gains; state.gainsVer++; applyGains(ev.gains); onAccepted(); }
      break;
    case EVENT.CONFIG:
      if (ev.config) { state.config = ev.config; state.configVer++; applyConfig(ev.config); onAccepted(); }
      if (ev.reset) { showResetNotice(); resolveHeld("reset"); }
      break;
    case EVENT.MOTION_START:
      state.motion = ev.motion || state.motion; state.motionRunning = true;
      state.motionStartT = ok(ev.t) ? ev.t : null;
      state.motionDuration = ok(ev.duration) ? ev.duration : null;
      charts.tip.clear();
      setPath(state.motion);
      break;
    case EVENT.MOTION_END:
      state.motionRunning = false;
      // a tab that joined mid-motion never saw motion_start's duration
      if (state.motionDuration === null && state.motionStartT !== null && ok(ev.t)) state.motionDuration = ev.t - state.motionStartT;
      break;
    case EVENT.RESET:
      resolveHeld("reset");
      state.motionRunning = false; state.motionStartT = null; state.motionDuration = null;
      clearMetrics();
      setFault(null);
      break;
    case EVENT.PAUSED: state.paused = true; break;
    case EVENT.RESUMED: state.paused = false; break;
    case EVENT.KICK:
      $("run-status").textContent = `kick ${fmt(ev.impulse_ns, 3)} N s at t = ${ok(ev.t) ? ev.t.toFixed(2) : "?"} s`;
      return;
    case EVENT.FAULT:
      resolveHeld("fault");
      state.motionRunning = false;
      setFault(ev.fault || { t: ev.t, reason: "fault" });
      break;
    default: return;
  }
  updateButtons();
}

function handleHello(h) {
  if (h.limits) { state.limits = mergeLimits(h.limits); setupGainRanges(); setupConfigRanges(); setupRunRanges(); }
  if (h.gains) { state.gains = h.gains; state.gainsVer++; applyGains(h.gains); }
  if (h.config) { state.config = h.config; state.configVer++; applyConfig(h.config); }
  state.paused = !!h.paused;
  // hello describes the run as it is now (a reconnect may have missed a reset or a new motion)
  const startT = ok(h.motion_start_t) ? h.motion_start_t : null;
  if ((h.motion || null) !== state.motion || startT !== state.motionStartT) { state.motionDuration = null; state.motionRunning = false; }
  state.motion = h.motion || null; setPath(state.motion);
  state.motionStartT = startT;
  state.expectedSeq = null;
  setRerun(h.rerun_url);
  setFault(h.fault);
  startBackfill();
  if (!state.gotHello) { state.gotHello = true; applyHashOnce(); }
  else onAccepted();
}

function onMessage(msg) {
  if (backfill.active && (msg.type === MSG.SAMPLES || msg.type === MSG.EVENT)) { backfill.queue.push(msg); return; }
  switch (msg.type) {
    case MSG.HELLO: handleHello(msg); break;
    case MSG.SAMPLES: handleSamples(msg); break;
    case MSG.EVENT: handleEvent(msg); break;
    case MSG.METRICS: renderMetrics(msg); break;
    case MSG.LOOP: renderLoop(msg); break;
    default: break;
  }
}

function setRerun(url) {
  const a = $("rerun-link");
  if (typeof url === "string" && url) { a.href = url; a.hidden = false; } else a.hidden = true;
}

async function refetchAll() {
  const gv = state.gainsVer, cv = state.configVer;
  const [lim, g, cfg, rr, st] = await Promise.all([api.limits(), api.gains(), api.config(), api.rerun(), request("GET", "/api/state")]);
  if (lim.ok && lim.data) { state.limits = mergeLimits(lim.data); setupGainRanges(); setupConfigRanges(); setupRunRanges(); }
  // hello or an event may have brought something newer while these were in flight
  if (g.ok && g.data && state.gainsVer === gv) { state.gains = g.data; state.gainsVer++; applyGains(g.data); }
  if (cfg.ok && cfg.data && state.configVer === cv) { state.config = cfg.data; state.configVer++; applyConfig(cfg.data); }
  if (rr.ok && rr.data && rr.data.viewer_url) setRerun(rr.data.viewer_url);
  if (st.ok && st.data && st.data.fault) setFault(st.data.fault);
}

function onConnState(s, delay) {
  state.connected = s === "connected";
  const pill = $("conn-pill");
  const text = s === "connected" ? "connected" : s === "connecting" ? "connecting…"
    : `reconnecting…${delay ? ` (in ${(delay / 1000).toFixed(1)} s)` : ""}`;
  pill.textContent = text;
  pill.className = `pill pill-${s}`;
  $("loop-health").classList.toggle("stale", !state.connected);
  $("lh-conn").textContent = s === "connected" ? "connected" : s === "connecting" ? "connecting…" : "reconnecting…";
  if (state.connected) refetchAll();
  updateButtons();
}

// ---------------------------------------------------------------- URL hash experiments
const CFG_NUM_KEYS = ["filter_hz", "filter_order", "base_stiffness", "base_mass", "base_damping", "friction_scale"];
const CFG_ENUM_KEYS = ["tde", "damping_sign", "h12_arg"];

function parseHash() {
  const h = location.hash.replace(/^#/, "");
  if (!h) return null;
  const p = new URLSearchParams(h);
  const gains = {}, config = {};
  const pair = (s) => { const a = s.split(",").map(Number); return a.length === 2 && a.every(Number.isFinite) ? a : null; };
  const num = (s) => { const v = Number(s); return s !== "" && Number.isFinite(v) ? v : null; };
  if (p.has("kp") && pair(p.get("kp"))) gains.kp = pair(p.get("kp"));
  if (p.has("kd") && pair(p.get("kd"))) gains.kd = pair(p.get("kd"));
  if (p.has("kbd") && num(p.get("kbd")) !== null) gains.kbd = num(p.get("kbd"));
  if (p.has("damping")) gains.damping = p.get("damping") === "1" || p.get("damping") === "true";
  for (const k of CFG_ENUM_KEYS) if (p.has(k)) config[k] = p.get(k);
  for (const k of CFG_NUM_KEYS) if (p.has(k) && num(p.get(k)) !== null) config[k] = num(p.get(k));
  if (p.has("mhat") && pair(p.get("mhat"))) config.mhat = pair(p.get("mhat"));
  if (p.has("quantize")) config.quantize = p.get("quantize") === "1" || p.get("quantize") === "true";
  if (p.has("torque_limit")) { const v = p.get("torque_limit"); config.torque_limit = v === "off" || v === "" ? null : num(v); }
  const any = Object.keys(gains).length + Object.keys(config).length;
  return any ? { gains, config } : null;
}

function buildHash() {
  const g = state.gains, c = state.config;
  const parts = [`kp=${g.kp.map(round).join(",")}`, `kd=${g.kd.map(round).join(",")}`, `kbd=${round(g.kbd)}`, `damping=${g.damping ? 1 : 0}`];
  for (const k of CFG_ENUM_KEYS) if (c[k] !== undefined && c[k] !== DEFAULT_CONFIG[k]) parts.push(`${k}=${encodeURIComponent(c[k])}`);
  for (const k of CFG_NUM_KEYS) if (ok(c[k]) && c[k] !== DEFAULT_CONFIG[k]) parts.push(`${k}=${round(c[k])}`);
  if (Array.isArray(c.mhat) && (c.mhat[0] !== DEFAULT_CONFIG.mhat[0] || c.mhat[1] !== DEFAULT_CONFIG.mhat[1])) parts.push(`mhat=${c.mhat.map(round).join(",")}`);
  if (c.quantize !== undefined && c.quantize !== DEFAULT_CONFIG.quantize) parts.push(`quantize=${c.quantize ? 1 : 0}`);
  if (c.torque_limit !== undefined && c.torque_limit !== null) parts.push(`torque_limit=${round(c.torque_limit)}`);
  return parts.join("&");
}

function onAccepted() {
  if (!state.hashApplied) return; // never clobber a link's settings before they were applied
  const h = `#${buildHash()}`;
  if (location.hash !== h) history.replaceState(null, "", `${location.pathname}${location.search}${h}`);
}

async function applyHashOnce() {
  const parsed = parseHash();
  const status = $("share-status");
  if (parsed) {
    const errs = [];
    if (Object.keys(parsed.gains).length) {
      const r = await api.patchGains(parsed.gains);
      if (r.ok && r.data) { state.gains = r.data; state.gainsVer++; applyGains(r.data); } else errs.push(`gains: ${r.error}`);
    }
    if (Object.keys(parsed.config).length) {
      const r = await api.patchConfig(parsed.config);
      if (r.ok && r.data) { state.config = r.data.config || state.config; state.configVer++; applyConfig(state.config); if (r.data.reset) showResetNotice(); }
      else errs.push(`config: ${r.error}`);
    }
    status.textContent = errs.length ? `Link settings not applied — ${errs.join("; ")}` : "Applied the settings from the link.";
    status.classList.toggle("error", errs.length > 0);
  }
  state.hashApplied = true;
  onAccepted();
}

$("btn-copy-link").addEventListener("click", async () => {
  // the token stays out of a shared link
  const u = new URL(location.href);
  u.searchParams.delete("token");
  u.hash = buildHash();
  const status = $("share-status");
  status.classList.remove("error");
  try {
    await navigator.clipboard.writeText(u.toString());
    status.textContent = "Link copied (without the token).";
  } catch (_) {
    status.textContent = u.toString();
  }
});

// ---------------------------------------------------------------- start
setupGainRanges();
setupConfigRanges();
setupRunRanges();
applyGains(state.gains);
applyConfig(state.config);
updateButtons();
connect({ onMessage, onState: onConnState });
