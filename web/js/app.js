// app.js owns the page state and the message dispatch: hello/event/metrics/loop frames and REST re-reads go into `state`, then to the views (stream, controls, metrics, run panel, share, sweeps, compare); connection and loop-health read-outs.

import { api, connect, normalizeLimits, request, EVENT, MSG } from "./protocol.js";
import { createStream } from "./stream.js";
import { createControls } from "./controls.js";
import { createMetricsView } from "./metrics_view.js";
import { createRunPanel } from "./run_panel.js";
import { createShare } from "./share.js";
import { createStability } from "./stability.js";
import { createLoopHealth } from "./loop_health.js";
import { createRunsPanel } from "./runs.js";
import { createCompare } from "./compare.js";
import { createSweeps } from "./sweeps.js";
import { readNumber } from "./number_input.js";
import { $, ok, setText, showError } from "./util.js";

const state = {
  limits: null,         // the server's limits (hello / GET /api/limits, see normalizeLimits); null until then
  gains: null,          // the server's gains and config; null until the first hello or GET
  config: null,
  connected: false,
  paused: false,
  motion: null,         // last started trajectory
  motionRunning: false,
  runGains: null,       // the gains at the current run's start (its verdict is for them)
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

// ---------------------------------------------------------------- views
const stream = createStream(state, {
  changed: (backfilled) => { metrics.updateWarnings(); if (backfilled) run.updateStatus(); },
  replay: (msg) => onMessage(msg),
});
const metrics = createMetricsView(state, stream.charts.base);
const controls = createControls(state, {
  gainsAccepted: (g) => setGains(g),
  configAccepted: (cfg, reset) => { setConfig(cfg); if (reset) controls.showResetNotice(); },
  showCompare: (j) => compare.show(j),
});
const run = createRunPanel(state, {
  setPath: stream.setPath,
  showFaultMetrics: metrics.showFault,
  setControlsEnabled: controls.setEnabled,
});
const loopHealth = createLoopHealth($("loop-health"));
const share = createShare(state, {
  gainsAccepted: (g) => setGains(g),
  configAccepted: (cfg, reset) => { setConfig(cfg); if (reset) controls.showResetNotice(); },
  showCompare: (j) => compare.show(j),
});

const stability = createStability(state, {
  setUnstableZone: (here, along, simulated) => { if (controls.setUnstableZone) controls.setUnstableZone(here, along, simulated); updateRunWarning(); },
  previewFields: () => previewFields(),
  holdPosture: (q) => run.setHold(q),
});

/** Control ids whose drags preview the analysis, each with the patch its current value means. */
function previewFields() {
  // a preview only of a value the field would send (strict, inside the server's range)
  const num = (id, key) => {
    const lim = state.limits && (state.limits.gains[key] || state.limits.config[key]);
    const r = readNumber($(id).value, key, lim, { integer: key === "filter_order" });
    return r.error ? null : r.value;
  };
  const map = {};
  const scalar = (id, key, src) => { map[id] = { patch: () => { const v = num(src || id, key); return v === null ? null : { [key]: v }; } }; };
  const pair = (id, key, j, from) => {
    map[id] = { patch: () => {
      const v = num(id.replace("-slider", ""), key); const cur = from()[key];
      if (v === null || !Array.isArray(cur)) return null;
      const p = [...cur]; p[j] = v; return { [key]: p };
    } };
  };
  for (const k of ["kbd"]) { scalar(k, k); scalar(`${k}-slider`, k, k); }
  for (const [k, j] of [["kp", 0], ["kp", 1], ["kd", 0], ["kd", 1]]) {
    const id = `${k}${j + 1}`;
    pair(id, k, j, () => state.gains || {}); pair(`${id}-slider`, k, j, () => state.gains || {});
  }
  pair("cfg-mhat1", "mhat", 0, () => state.config || {}); pair("cfg-mhat2", "mhat", 1, () => state.config || {});
  for (const k of ["filter_hz", "filter_order", "base_stiffness", "base_mass", "base_damping", "friction_scale"]) scalar(`cfg-${k}`, k);
  for (const k of ["tde", "damping_sign", "h12_arg"]) map[`cfg-${k}`] = { patch: () => ({ [k]: $(`cfg-${k}`).value }) };
  return map;
}

/** The warning shown before a motion whose path passes a posture where the settings are predicted unstable. */
function updateRunWarning() {
  const el = $("run-warning");
  const w = ["cubic", "circle"].map((m) => stability.warningFor(m)).filter(Boolean);
  el.textContent = [...new Set(w)].join(" ");
  el.hidden = w.length === 0;
}
const runs = createRunsPanel(state, { chart: stream.charts.base });
const compare = createCompare();
const sweeps = createSweeps(state, {
  gainsAccepted: (g) => setGains(g),
  configAccepted: (cfg, reset) => { setConfig(cfg); if (reset) controls.showResetNotice(); },
  showCompare: (j) => compare.show(j),
});

// ---------------------------------------------------------------- state updates
const LIMITS_MISSING = "The server's limits lack gains/config/defaults: the controls stay disabled.";

function setLimits(raw) {
  const lim = normalizeLimits(raw);
  const err = $("run-error");
  if (!lim) {
    if (!state.limits) showError(err, null, LIMITS_MISSING);
    return;
  }
  if (err.textContent === LIMITS_MISSING) showError(err, null, "");
  state.limits = lim;
  controls.setupRanges();
  run.setupRanges();
  run.updateButtons();
  sweeps.setupRanges();
}

/** The server's gains (hello, event, PATCH answer, GET): controls, warnings and the link follow; `ev` = {seq} for a stream event (controls.applyGains). */
function setGains(g, ev) {
  state.gains = g; state.gainsVer++;
  controls.applyGains(g, ev);
  metrics.updateWarnings();
  share.onAccepted();
  run.updateButtons();
  sweeps.setupRanges();
}

function setConfig(cfg) {
  state.config = cfg; state.configVer++;
  controls.applyConfig(cfg);
  metrics.updateWarnings();
  share.onAccepted();
  run.updateButtons();
  sweeps.setupRanges();
}

// ---------------------------------------------------------------- stream frames
function handleEvent(ev) {
  switch (ev.kind) {
    case EVENT.GAINS:
      if (ev.gains) setGains(ev.gains, { seq: typeof ev.seq === "number" ? ev.seq : Infinity });
      break;
    case EVENT.CONFIG:
      if (ev.config) setConfig(ev.config);
      if (ev.reset) { controls.showResetNotice(); stream.resolveHeld("reset"); }
      break;
    case EVENT.MOTION_START:
      // the gains this run (and so its verdict) is for: the events arrive in loop order
      state.runGains = state.gains ? { ...state.gains } : null;
      state.motion = ev.motion || state.motion; state.motionRunning = true;
      state.motionStartT = ok(ev.t) ? ev.t : null;
      state.motionDuration = ok(ev.duration) ? ev.duration : null;
      stream.charts.tip.clear();
      stream.setPath(state.motion);
      break;
    case EVENT.MOTION_END:
      state.motionRunning = false;
      // a tab that joined mid-motion never saw motion_start's duration
      if (state.motionDuration === null && state.motionStartT !== null && ok(ev.t)) state.motionDuration = ev.t - state.motionStartT;
      break;
    case EVENT.RESET:
      stream.resolveHeld("reset");
      state.motionRunning = false; state.motionStartT = null; state.motionDuration = null;
      state.motion = null; stream.setPath(null); state.runGains = null;
      metrics.clear();
      run.setFault(null);
      break;
    case EVENT.PAUSED: state.paused = true; break;
    case EVENT.RESUMED: state.paused = false; break;
    case EVENT.KICK: state.runGains = state.gains ? { ...state.gains } : null; run.showKick(ev); return;
    case EVENT.FAULT:
      stream.resolveHeld("fault");
      state.motionRunning = false;
      run.setFault(ev.fault || { t: ev.t, reason: "fault" });
      break;
    default: return;
  }
  run.updateButtons();
}

function handleHello(h) {
  if (h.limits) setLimits(h.limits);
  if (h.gains) setGains(h.gains);
  if (h.config) setConfig(h.config);
  state.paused = !!h.paused;
  // hello describes the run as it is now (a reconnect may have missed a reset or a new motion)
  const startT = ok(h.motion_start_t) ? h.motion_start_t : null;
  if ((h.motion || null) !== state.motion || startT !== state.motionStartT) { state.motionDuration = null; state.motionRunning = false; }
  state.motion = h.motion || null; stream.setPath(state.motion);
  // a tab that joins mid-run never saw its start: the gains now are the best it knows
  if (state.motion && !state.runGains && state.gains) state.runGains = { ...state.gains };
  state.motionStartT = startT;
  state.expectedSeq = null;
  setRerun(h.rerun_url);
  run.setFault(h.fault);
  stream.startBackfill();
  if (!state.gotHello && state.limits) { state.gotHello = true; share.applyHashOnce(); }
}

function onMessage(msg) {
  // the held half of a joined samples frame goes in before anything that follows it
  if (msg.type !== MSG.SAMPLES) stream.flushTail();
  if ((msg.type === MSG.SAMPLES || msg.type === MSG.EVENT) && stream.queueDuringBackfill(msg)) return;
  switch (msg.type) {
    case MSG.HELLO: handleHello(msg); break;
    case MSG.SAMPLES: stream.handleSamples(msg); break;
    case MSG.EVENT: handleEvent(msg); break;
    case MSG.METRICS: metrics.render(msg); stability.measured(msg); break;
    case MSG.ANALYSIS: stability.onAnalysis(msg); break;
    case MSG.LOOP: renderLoop(msg); break;
    case MSG.NOTEBOOK: runs.onNotebook(msg); break;
    case MSG.SWEEP: sweeps.onProgress(msg); compare.onProgress(msg); break;
    case MSG.EDGES: stability.onEdges(msg); break;
    default: break;
  }
}

// ---------------------------------------------------------------- header: link, loop health, Rerun
function renderLoop(l) {
  setText($("lh-rate"), ok(l.rate_hz) ? l.rate_hz.toFixed(1) : "—");
  setText($("lh-simtime"), ok(l.sim_time_s) ? l.sim_time_s.toFixed(1) : "—");
  const j = l.jitter_us || {};
  setText($("lh-jitter"), `${ok(j.p99) ? j.p99.toFixed(1) : "—"} / ${ok(j.max) ? j.max.toFixed(0) : "—"}`);
  setText($("lh-overruns"), ok(l.overruns) ? String(l.overruns) : "—");
  setText($("lh-dropped"), ok(l.dropped) ? String(l.dropped) : "—");
  loopHealth.update(l, state.limits ? state.limits.dt : null);
}

function setRerun(url) {
  const a = $("rerun-link");
  if (typeof url === "string" && url) { a.href = url; a.hidden = false; } else a.hidden = true;
}

async function refetchAll() {
  const gv = state.gainsVer, cv = state.configVer;
  const [lim, g, cfg, rr, st] = await Promise.all([api.limits(), api.gains(), api.config(), api.rerun(), request("GET", "/api/state")]);
  if (lim.ok && lim.data) setLimits(lim.data);
  // hello or an event may have brought something newer while these were in flight
  if (g.ok && g.data && state.gainsVer === gv) setGains(g.data);
  if (cfg.ok && cfg.data && state.configVer === cv) setConfig(cfg.data);
  if (rr.ok && rr.data && rr.data.viewer_url) setRerun(rr.data.viewer_url);
  if (st.ok && st.data && st.data.fault) run.setFault(st.data.fault);
  stability.refresh();
  // a hello that came before any limits could not apply the link yet
  if (!state.gotHello && state.limits && state.gains && state.config) { state.gotHello = true; share.applyHashOnce(); }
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
  if (state.connected) { refetchAll(); runs.refresh(); }
  run.updateButtons();
}

// ---------------------------------------------------------------- start
metrics.clear();
run.updateButtons();
connect({ onMessage, onState: onConnState });
