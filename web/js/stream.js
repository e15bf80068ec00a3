// stream.js owns the sample path into the charts and the arm view: chart set-up, `samples` frames (seq gaps, duplicates, new-run holds), the backfill from GET /api/history?format=json, reference paths.

import { api } from "./protocol.js";
import { StripChart, XYChart, fmt } from "./chart.js";
import { ArmView, CIRCLE } from "./arm.js";
import { $ } from "./util.js";

const BACKFILL_S = 20;          // = the strip charts' window
const BACKFILL_TIMEOUT_MS = 5000;
/** A samples frame of this many or more is a joined one, drawn in two halves (handleSamples). */
const SPLIT_MIN = 16;
/** The second half of a joined frame waits this long [ms]: the server's batch period. */
const PLAYOUT_MS = 20;
/** Spans within one frame below which the picture does not move: joints [rad], base [m]. */
const MOVE_RAD = 1e-4, MOVE_M = 2e-5;

/**
 * The charts and the arm, fed from `samples` frames and the backfill.
 * hooks.changed(backfilled) runs after new samples changed σ/clipping (warnings), with `true` after a
 * backfill, which may also have changed the run state (status line);
 * hooks.replay(msg) re-dispatches a frame queued while the backfill was in flight.
 * Returns { charts, arm, setPath, clearViews, handleSamples, flushTail, resolveHeld, startBackfill, queueDuringBackfill }.
 */
export function createStream(state, hooks) {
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
  const strips = [charts.base, charts.joints, charts.torque];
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

  $("exaggeration").addEventListener("input", (e) => {
    const x = Number(e.target.value);
    $("exaggeration-out").textContent = `×${x}`;
    arm.setExaggeration(x);
  });

  function clearViews() {
    for (const c of chartList) c.clear();
    arm.clear();
    state.clippedSeen = 0; state.samplesSeen = 0;
  }

  function appendRange(cols, i0, i1) {
    if (i1 <= i0) return;
    // after a fault the charts keep the diverged run until a reset; the arm keeps showing the plant
    if (!state.frozen) for (const c of chartList) c.appendFrame(cols, i0, i1);
    arm.appendFrame(cols, i0, i1);
  }

  /** σ(H12) and clipping counts of samples from..n-1. */
  function countSamples(cols, from, n) {
    if (cols.sigma_h12) state.sigma = cols.sigma_h12[n - 1];
    if (cols.clipped) { for (let i = from; i < n; i++) if (cols.clipped[i]) state.clippedSeen++; }
    state.samplesSeen += n - from;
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

  let changedTimer = 0;
  /**
   * The server joins its 20 ms batches two by two (≈ 20 samples every 40 ms). The views still
   * move every ≈ 20 ms: a joined frame's first half is drawn at once, its second half
   * PLAYOUT_MS later, or just before the next message of any kind (flushTail), so samples and
   * events keep their order. A frame in which sim time goes back (a new run) is taken whole.
   */
  let tail = null, tailTimer = 0;
  function flushTail() {
    if (!tail) return;
    clearTimeout(tailTimer);
    const { msg, n, start } = tail;
    tail = null;
    ingest(msg, msg.cols, n, start, n);
  }

  /** Whether the frame moves the picture (the arm, or the base by more than a hair): at rest a joined frame is drawn whole. */
  function moves(cols, n) {
    const span = (a) => {
      if (!a) return 0;
      let lo = a[0], hi = a[0];
      for (let i = 1; i < n; i++) { const v = a[i]; if (v < lo) lo = v; else if (v > hi) hi = v; }
      return hi - lo;
    };
    return span(cols.q1) > MOVE_RAD || span(cols.q2) > MOVE_RAD || span(cols.y_b) > MOVE_M || span(cols.y_b_twin) > MOVE_M;
  }

  function handleSamples(msg) {
    flushTail();
    const cols = msg.cols || {};
    const t = cols.t;
    if (!t) return;
    const n = Math.min(typeof msg.n === "number" ? msg.n : t.length, t.length);
    if (n <= 0) return;
    let split = n;
    if (n >= SPLIT_MIN && !(t[0] < state.lastT - 1e-9) && moves(cols, n)) {
      split = n >> 1;
      for (let i = 1; i < n; i++) if (t[i] < t[i - 1] - 1e-9) { split = n; break; }
    }
    ingest(msg, cols, n, 0, split);
    if (split < n) { tail = { msg, n, start: split }; tailTimer = setTimeout(flushTail, PLAYOUT_MS); }
  }

  /** Samples start..end-1 of a frame of n (start > 0: the second half of a joined frame). */
  function ingest(msg, cols, n, start, end) {
    const t = cols.t;
    const seq0 = typeof msg.seq0 === "number" ? msg.seq0 + start : msg.seq0;
    let miss = 0, i0 = start;
    if (typeof seq0 === "number" && state.expectedSeq !== null) {
      // samples the backfill already drew are skipped; a gap after what was drawn is missed
      if (seq0 < state.expectedSeq) i0 = start + state.expectedSeq - seq0;
      else miss = seq0 - state.expectedSeq;
      if (i0 >= end) return;
    } else if (start === 0 && typeof msg.missed === "number" && msg.missed > 0) miss = msg.missed;
    if (typeof seq0 === "number") state.expectedSeq = seq0 + end - start;
    if (miss) { state.missed += miss; $("lh-missed").textContent = String(state.missed); }

    // sim time goes back on a new run: hold the new run's samples until we know why (resolveHeld)
    if (state.held) resolveHeld("new run");
    let jump = -1;
    for (let i = i0; i < end; i++) {
      if (jump < 0 && t[i] < state.lastT - 1e-9) jump = i;
      state.lastT = t[i];
    }
    if (jump < 0) appendRange(cols, i0, end);
    else { appendRange(cols, i0, jump); state.held = { cols, from: jump, n: end }; }
    countSamples(cols, i0, end);
    if (!changedTimer) changedTimer = setTimeout(() => { changedTimer = 0; hooks.changed(false); }, 250);
  }

  /**
   * Backfill: after every hello the last BACKFILL_S of samples come from GET /api/history so a tab
   * opened (or reconnected) mid-run starts with full charts. While that request is in flight the
   * stream's samples and events are queued (in order, so the new-run logic still sees each event
   * right after its samples) and replayed after it; live samples the backfill already holds are
   * skipped by seq (handleSamples), so nothing is drawn twice and nothing counts as missed.
   */
  const backfill = { gen: 0, active: false, queue: [] };

  /** True when `msg` was queued because a backfill is in flight. */
  function queueDuringBackfill(msg) {
    if (!backfill.active) return false;
    backfill.queue.push(msg);
    return true;
  }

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
    for (const m of queued) hooks.replay(m);
  }

  function applyBackfill(d) {
    const cols = d.cols, t = cols.t;
    const n = Math.min(d.n, t.length);
    if (n <= 0) return;
    // t goes back at every new run (reset, resetting config change, fault restart): draw the last run
    let prev = 0, from = 0;
    for (let i = 1; i < n; i++) if (t[i] < t[i - 1] - 1e-9) { prev = from; from = i; }
    state.held = null;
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
    countSamples(cols, from, n);
    hooks.changed(true);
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

  return { charts, arm, setPath, clearViews, handleSamples, flushTail, resolveHeld, startBackfill, queueDuringBackfill };
}
