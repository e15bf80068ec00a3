// sweep_plots.js owns the drawings of the Sweep & tune panel: a metric against one setting (points by verdict, the Kbd limits as vertical lines), the heatmap of a two-setting grid and the histogram of a Monte Carlo study; each returns the hit boxes a click is matched against. Drawing only: no requests, no page state.

import { ok } from "./util.js";

/** The metrics a sweep can plot: label, unit and the factor from SI to the shown unit. */
export const METRICS = Object.freeze({
  settling_time_s: { label: "settling time", unit: "s", scale: 1, digits: 2 },
  peak_base_excursion_m: { label: "peak |y_b|", unit: "mm", scale: 1e3, digits: 2 },
  base_zeta_logdec: { label: "base ζ", unit: "", scale: 1, digits: 3 },
  rms_base_after_motion_m: { label: "RMS y_b after motion", unit: "mm", scale: 1e3, digits: 3 },
  max_abs_tau_Nm: { label: "max |τ|", unit: "N m", scale: 1, digits: 2 },
});

const UNSTABLE = new Set(["growing", "sustained", "diverged"]);
const INK = "#374151", GRID = "#e5e7eb", AXIS = "#9ca3af";
const C_OK = "#1f6feb", C_NOT = "#d97706", C_BAD = "#dc2626", C_SEL = "#111827";

/** How a result row is judged: "unstable" (past a known Kbd limit included), "not_settled" or "settled". */
export function verdictOf(row) {
  if (UNSTABLE.has(row.stability) || row.status === "diverged" || row.past_edge) return "unstable";
  if (row.status !== "settled" || !ok(row.settling_time_s)) return "not_settled";
  return "settled";
}

/** The value of `metric` in the shown unit, or null (a run that did not settle has no settling time). */
export function valueOf(row, metric) {
  const m = METRICS[metric];
  let v = row[metric];
  if (metric === "settling_time_s" && verdictOf(row) !== "settled") v = null;
  return ok(v) ? v * m.scale : null;
}

/** A label with its unit: "settling time [s]". */
export function metricLabel(metric) {
  const m = METRICS[metric];
  return m.unit ? `${m.label} [${m.unit}]` : m.label;
}

export function fmtValue(v, digits = 3) {
  if (!ok(v)) return "—";
  const a = Math.abs(v);
  if (a !== 0 && (a >= 1e5 || a < 1e-3)) return v.toExponential(2);
  return String(Number(v.toFixed(digits)));
}

/** A 2-D context sized to the canvas's CSS box (device pixels underneath). */
function setup(canvas) {
  const dpr = window.devicePixelRatio || 1;
  const w = canvas.clientWidth || 300, h = canvas.clientHeight || 240;
  if (canvas.width !== Math.round(w * dpr) || canvas.height !== Math.round(h * dpr)) {
    canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr);
  }
  const g = canvas.getContext("2d");
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.clearRect(0, 0, w, h);
  g.font = "11px system-ui, sans-serif";
  g.lineWidth = 1;
  return { g, w, h };
}

/** About `n` round tick values covering [lo, hi]. */
function ticks(lo, hi, n = 5) {
  if (!(hi > lo)) return [lo];
  const raw = (hi - lo) / n;
  const mag = Math.pow(10, Math.floor(Math.log10(raw)));
  const step = [1, 2, 2.5, 5, 10].map((k) => k * mag).find((s) => s >= raw) || 10 * mag;
  const out = [];
  for (let v = Math.ceil(lo / step - 1e-9) * step; v <= hi + 1e-9 * step; v += step) out.push(Number(v.toPrecision(12)));
  return out;
}

function cross(g, x, y, r) {
  g.beginPath(); g.moveTo(x - r, y - r); g.lineTo(x + r, y + r); g.moveTo(x - r, y + r); g.lineTo(x + r, y - r); g.stroke();
}

function triangle(g, x, y, r) {
  g.beginPath(); g.moveTo(x, y - r); g.lineTo(x + r, y + r * 0.8); g.lineTo(x - r, y + r * 0.8); g.closePath(); g.stroke();
}

function vline(g, x, top, bottom, colour, dashed) {
  g.save();
  g.strokeStyle = colour; g.lineWidth = 1.5;
  if (dashed) g.setLineDash([5, 4]);
  g.beginPath(); g.moveTo(x, top); g.lineTo(x, bottom); g.stroke();
  g.restore();
}

/**
 * `metric` against one setting. opts: {param, paramLabel, unit, from, to, rows, metric,
 * kbdLimit (linear analysis, drawn on a Kbd axis), traceLimit (the summary's), selected (index)}.
 * Points: settled ●, not settled ▲ (on the top strip when there is no value), unstable × (red).
 * Returns {hits: [{x, y, row}], limitX: {linear, trace} (pixels, or null)}.
 */
export function drawLine(canvas, opts) {
  const { g, w, h } = setup(canvas);
  const { rows, metric } = opts;
  const lo = Math.min(opts.from, opts.to), hi = Math.max(opts.from, opts.to);
  const span = hi > lo ? hi - lo : Math.max(Math.abs(lo), 1);
  const x0 = hi > lo ? lo : lo - span / 2, x1 = hi > lo ? hi : lo + span / 2;
  const vals = rows.map((r) => valueOf(r, metric)).filter(ok);
  let yMax = vals.length ? Math.max(...vals) : 1;
  let yMin = Math.min(0, ...vals);
  if (!(yMax > yMin)) yMax = yMin + 1;
  yMax += (yMax - yMin) * 0.08;
  const L = 48, R = 10, T = 30, B = 34, STRIP = 12; // the strip above the axes holds the "no value" marks
  const X = (v) => L + ((v - x0) / (x1 - x0)) * (w - L - R);
  const Y = (v) => h - B - ((v - yMin) / (yMax - yMin)) * (h - B - T);
  // grid and axes
  g.strokeStyle = GRID; g.fillStyle = INK;
  for (const t of ticks(yMin, yMax, 4)) {
    g.beginPath(); g.moveTo(L, Y(t)); g.lineTo(w - R, Y(t)); g.stroke();
    g.fillText(fmtValue(t, 3), 4, Y(t) + 4);
  }
  const xt = ticks(x0, x1, Math.max(2, Math.floor((w - L - R) / 70)));
  for (const t of xt) {
    g.beginPath(); g.moveTo(X(t), T); g.lineTo(X(t), h - B); g.stroke();
    const s = fmtValue(t, 3);
    g.fillText(s, X(t) - g.measureText(s).width / 2, h - B + 13);
  }
  g.strokeStyle = AXIS;
  g.strokeRect(L, T, w - L - R, h - B - T);
  // the strip above the axes: runs with no value (did not settle) are drawn there
  g.fillStyle = "#f3f4f6"; g.fillRect(L, T - STRIP, w - L - R, STRIP - 1);
  g.fillStyle = "#6b7280";
  const nv = "grey strip: no value";
  g.fillText(nv, w - R - g.measureText(nv).width, 11);
  g.fillStyle = INK;
  const xl = `${opts.paramLabel}${opts.unit ? ` [${opts.unit}]` : ""}`;
  g.fillText(xl, w - R - g.measureText(xl).width, h - 4);
  g.fillText(metricLabel(metric), L, 11);
  // the limits
  const limitX = { linear: null, trace: null };
  let labelRight = -Infinity;
  const label = (x, text, colour, row) => {
    g.fillStyle = colour;
    const tw = g.measureText(text).width;
    const tx = Math.min(Math.max(L + 2, x + 4), w - R - tw - 2);
    const ty = T + 12 + (row || (tx < labelRight ? 1 : 0)) * 13;
    g.fillText(text, tx, ty);
    labelRight = tx + tw + 6;
  };
  if (ok(opts.kbdLimit) && opts.kbdLimit >= x0 && opts.kbdLimit <= x1) {
    limitX.linear = X(opts.kbdLimit);
    vline(g, limitX.linear, T, h - B, C_BAD, true);
    label(limitX.linear, `linear limit ${fmtValue(opts.kbdLimit, 1)}`, C_BAD, 0);
  }
  if (ok(opts.traceLimit) && opts.traceLimit >= x0 && opts.traceLimit <= x1) {
    limitX.trace = X(opts.traceLimit);
    vline(g, limitX.trace, T, h - B, "#7f1d1d", false);
    label(limitX.trace, `trace limit ${fmtValue(opts.traceLimit, 1)}`, "#7f1d1d", null);
  }
  // the settled points joined, in order of the setting
  const pts = rows.map((r) => ({ row: r, v: r.vary[opts.param], y: valueOf(r, metric), kind: verdictOf(r) }))
    .filter((p) => ok(p.v)).sort((a, b) => a.v - b.v);
  g.strokeStyle = "rgba(31,111,235,0.35)"; g.lineWidth = 1.5; g.beginPath();
  let started = false;
  for (const p of pts) {
    if (p.y === null || p.kind === "unstable") { started = false; continue; }
    if (!started) { g.moveTo(X(p.v), Y(p.y)); started = true; } else g.lineTo(X(p.v), Y(p.y));
  }
  g.stroke(); g.lineWidth = 1.6;
  const hits = [];
  for (const p of pts) {
    const x = X(p.v), y = p.y === null ? T - STRIP / 2 - 1 : Y(p.y);
    if (p.kind === "unstable") { g.strokeStyle = C_BAD; cross(g, x, y, 4.5); }
    else if (p.kind === "not_settled") { g.strokeStyle = C_NOT; triangle(g, x, y, 4.5); }
    else { g.fillStyle = C_OK; g.beginPath(); g.arc(x, y, 3.5, 0, 2 * Math.PI); g.fill(); }
    if (opts.selected === p.row.index) { g.strokeStyle = C_SEL; g.lineWidth = 1.5; g.beginPath(); g.arc(x, y, 7.5, 0, 2 * Math.PI); g.stroke(); g.lineWidth = 1.6; }
    hits.push({ x, y, row: p.row, kind: p.kind });
  }
  g.lineWidth = 1;
  return { hits, limitX };
}

/** Green (fast) → yellow → red (slow) for t in [0, 1]. */
function ramp(t) {
  const stops = [[26, 152, 80], [254, 224, 139], [215, 48, 39]];
  const u = Math.min(Math.max(t, 0), 1) * 2, i = Math.min(1, Math.floor(u)), f = u - i;
  const c = stops[i].map((a, k) => Math.round(a + (stops[i + 1][k] - a) * f));
  return `rgb(${c[0]},${c[1]},${c[2]})`;
}

/** Value k of an axis. */
export function axisValue(a, k) {
  return a.steps > 1 ? a.from + ((a.to - a.from) * k) / (a.steps - 1) : a.from;
}

/**
 * Heatmap of `metric` over two axes (x: axes[0], y: axes[1]); unstable cells dark with a red ×,
 * not settled ones grey. opts: {axes, labels: [x, y], rows, metric, lineLimits, selected}.
 * Returns {hits: [{x, y, w, h, row}], range: [lo, hi] of the coloured values}.
 */
export function drawHeatmap(canvas, opts) {
  const { g, w, h } = setup(canvas);
  const [ax, ay] = opts.axes;
  const nx = ax.steps, ny = ay.steps;
  const L = 56, R = 8, T = 8, B = 34;
  const cw = (w - L - R) / nx, ch = (h - T - B) / ny;
  const cell = (v, a) => (a.steps > 1 ? Math.round(((v - a.from) / (a.to - a.from)) * (a.steps - 1)) : 0);
  const vals = opts.rows.map((r) => valueOf(r, opts.metric)).filter(ok);
  const lo = vals.length ? Math.min(...vals) : 0, hi = vals.length ? Math.max(...vals) : 1;
  const hits = [];
  // empty cells (not run yet): hatched background
  g.fillStyle = "#f3f4f6"; g.fillRect(L, T, nx * cw, ny * ch);
  for (const r of opts.rows) {
    const i = cell(r.vary[ax.param], ax), j = cell(r.vary[ay.param], ay);
    if (!(i >= 0 && i < nx && j >= 0 && j < ny)) continue;
    const x = L + i * cw, y = T + (ny - 1 - j) * ch;
    const kind = verdictOf(r), v = valueOf(r, opts.metric);
    g.fillStyle = kind === "unstable" ? "#4b5563" : v === null ? "#d1d5db" : ramp(hi > lo ? (v - lo) / (hi - lo) : 0);
    g.fillRect(x + 0.5, y + 0.5, cw - 1, ch - 1);
    if (kind === "unstable") { g.strokeStyle = "#f87171"; g.lineWidth = 2; cross(g, x + cw / 2, y + ch / 2, Math.min(cw, ch) * 0.22); g.lineWidth = 1; }
    else if (cw >= 34 && ch >= 16) {
      const s = v === null ? "–" : fmtValue(v, v >= 100 ? 0 : 1);
      g.fillStyle = v !== null && hi > lo && (v - lo) / (hi - lo) > 0.8 ? "#fff" : "#111827";
      g.fillText(s, x + cw / 2 - g.measureText(s).width / 2, y + ch / 2 + 4);
    }
    if (opts.selected === r.index) { g.strokeStyle = C_SEL; g.lineWidth = 2.5; g.strokeRect(x + 1.5, y + 1.5, cw - 3, ch - 3); g.lineWidth = 1; }
    hits.push({ x, y, w: cw, h: ch, row: r, kind });
  }
  // the trace-judged limit along x for each y row: a red bar at the first unstable cell's left edge
  g.strokeStyle = C_BAD; g.lineWidth = 3;
  for (const ll of opts.lineLimits || []) {
    if (!ok(ll.limit) || !ll.at || !ok(ll.at[ay.param])) continue;
    const i = cell(ll.limit, ax), j = cell(ll.at[ay.param], ay);
    const x = L + i * cw, y = T + (ny - 1 - j) * ch;
    g.beginPath(); g.moveTo(x, y + 1); g.lineTo(x, y + ch - 1); g.stroke();
  }
  g.lineWidth = 1;
  // axes: a tick label per column/row when they fit
  g.fillStyle = INK; g.strokeStyle = AXIS;
  g.strokeRect(L, T, nx * cw, ny * ch);
  const everyX = Math.max(1, Math.ceil(38 / cw)), everyY = Math.max(1, Math.ceil(14 / ch));
  for (let i = 0; i < nx; i += everyX) {
    const s = fmtValue(axisValue(ax, i), 3);
    g.fillText(s, L + i * cw + cw / 2 - g.measureText(s).width / 2, T + ny * ch + 13);
  }
  for (let j = 0; j < ny; j += everyY) {
    const s = fmtValue(axisValue(ay, j), 3);
    g.fillText(s, Math.max(2, L - 4 - g.measureText(s).width), T + (ny - 1 - j) * ch + ch / 2 + 4);
  }
  const [lx, ly] = opts.labels;
  g.fillText(lx, w - R - g.measureText(lx).width, h - 4);
  g.save(); g.translate(11, T + (ny * ch) / 2 + g.measureText(ly).width / 2); g.rotate(-Math.PI / 2); g.fillText(ly, 0, 0); g.restore();
  return { hits, range: [lo, hi], ramp };
}

/**
 * Histogram of `metric` over Monte Carlo runs, with the p50 / p95 marks and one extra bar for
 * runs with no value (not settled or diverged). opts: {rows, metric, p50, p95} (p in the shown unit).
 * Returns {bins, missing}.
 */
export function drawHistogram(canvas, opts) {
  const { g, w, h } = setup(canvas);
  const vals = opts.rows.map((r) => valueOf(r, opts.metric)).filter(ok);
  const missing = opts.rows.length - vals.length;
  const n = Math.min(20, Math.max(5, Math.ceil(Math.sqrt(vals.length || 1)) + 2));
  let lo = vals.length ? Math.min(...vals) : 0, hi = vals.length ? Math.max(...vals) : 1;
  if (!(hi > lo)) { lo -= 0.5; hi += 0.5; }
  const pad = (hi - lo) * 0.05; lo -= pad; hi += pad;
  const bins = new Array(n).fill(0);
  for (const v of vals) bins[Math.min(n - 1, Math.floor(((v - lo) / (hi - lo)) * n))]++;
  const L = 36, R = 10, T = 22, B = 34;
  const missW = missing ? Math.max(26, (w - L - R) / (n + 3)) : 0;
  const plotW = w - L - R - (missing ? missW + 10 : 0);
  const top = Math.max(1, ...bins, missing);
  const Y = (c) => h - B - (c / top) * (h - B - T);
  const X = (v) => L + ((v - lo) / (hi - lo)) * plotW;
  g.strokeStyle = GRID; g.fillStyle = INK;
  for (const t of ticks(0, top, 4).filter((t) => Number.isInteger(t))) {
    g.beginPath(); g.moveTo(L, Y(t)); g.lineTo(L + plotW, Y(t)); g.stroke();
    g.fillText(String(t), 6, Y(t) + 4);
  }
  g.fillStyle = "rgba(31,111,235,0.75)";
  bins.forEach((c, i) => { if (c) g.fillRect(L + (i * plotW) / n + 1, Y(c), plotW / n - 2, h - B - Y(c)); });
  g.strokeStyle = AXIS; g.strokeRect(L, T, plotW, h - B - T);
  g.fillStyle = INK;
  for (const t of ticks(lo, hi, Math.max(2, Math.floor(plotW / 70)))) {
    const s = fmtValue(t, 3);
    g.fillText(s, X(t) - g.measureText(s).width / 2, h - B + 13);
  }
  const xl = metricLabel(opts.metric);
  g.fillText(xl, L + plotW - g.measureText(xl).width, h - 4);
  g.fillText("runs", 4, 12);
  if (missing) {
    const x = L + plotW + 10;
    g.fillStyle = C_BAD; g.fillRect(x, Y(missing), missW, h - B - Y(missing));
    g.fillStyle = INK; g.fillText("none", x, h - B + 13);
    g.fillText(String(missing), x + missW / 2 - 4, Y(missing) - 3);
  }
  let lastLabel = -Infinity;
  for (const [name, v, dashed] of [["p50", opts.p50, false], ["p95", opts.p95, true]]) {
    if (!ok(v) || v < lo || v > hi) continue;
    const x = X(v);
    vline(g, x, T, h - B, "#111827", dashed);
    const s = `${name} ${fmtValue(v, 2)}`;
    g.fillStyle = "#111827";
    const tx = Math.min(x + 3, L + plotW - g.measureText(s).width);
    g.fillText(s, tx, tx < lastLabel ? T + 12 : T - 6);
    lastLabel = tx + g.measureText(s).width;
  }
  return { bins, missing };
}
