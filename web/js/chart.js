// chart.js owns the two chart kinds: the strip chart (values vs sim time, band, markers) and the equal-aspect XY chart with a reference path; it knows nothing of the protocol beyond column names.

import { AXIS, CanvasChart, FONT, FONT_SMALL, GRID, MUTED, PAPER, decimalsFor, fmt, niceStep } from "./chart_core.js";

export { fmt };

/** Longest a run is shown from its start before the window scrolls [s]. */
export const RUN_WINDOW_S = 60;
/** Samples a strip chart keeps: RUN_WINDOW_S at 500 Hz, with room for the lead-in. */
const STRIP_CAPACITY = 32768;
/** The run's window grows and scrolls in steps of this [s]. */
const RUN_STEP_S = 5;
/** Shown before the run start [s]. */
const RUN_LEAD_S = 1;
const strips = new Set();

/**
 * Strip chart: several series sharing one sim-time ring buffer.
 * opts: {series:[{name,key,color,scale,dash,width}], xLabel, yLabel, unit, window [s], capacity, minSpan,
 * peakLabel(value, t) (draws the run's peak of series 0)}.
 * Without a run the chart shows the last `window` seconds. With a run (StripChart.setRunStart)
 * it shows the run from its start, growing to RUN_WINDOW_S, then scrolls (not while notebook
 * overlays are shown: they start at the run start); the y-axis always
 * includes the run's extremes, so the peak stays in range after it scrolled off.
 */
export class StripChart extends CanvasChart {
  constructor(canvas, opts) {
    super(canvas, { capacity: STRIP_CAPACITY, ...opts });
    this.window = opts.window || 20;
    this.runStart = null;
    this.runCovered = false;
    this.runMin = new Float64Array(this.series.length).fill(Infinity);
    this.runMax = new Float64Array(this.series.length).fill(-Infinity);
    this.peak = { v: NaN, t: NaN }; // largest |value| of series 0 since the run start
    strips.add(this);
    this.vals = this.series.map(() => new Float64Array(this.capacity));
    this.band = null;      // half-width in display units, drawn as ±band around 0
    this.markers = [];     // [{t, label, color}]
    this.colMin = null; this.colMax = null;
    this.readLines = new Array(this.series.length + 1);
    this.readColors = new Array(this.series.length + 1);
    // what the last draw showed: each series' newest value and the y scale [px per unit]
    this.ref = new Float64Array(this.series.length).fill(NaN);
    this.refSy = 0;
    this.appendedTotal = 0; // samples ever appended (the y-range cache's sample numbers)
    this.yRange = null;
  }

  /** Append samples i0..i1-1 of a columnar frame; `cols.t` is the sim time. */
  appendFrame(cols, i0, i1) {
    const tcol = cols.t;
    if (!tcol) return;
    const cap = this.capacity;
    // a sample that moves its trace by half a pixel or more from what was drawn last redraws at once
    const ref = this.ref, sy = this.refSy;
    let moved = this.count === 0 || !(sy > 0);
    for (let i = i0; i < i1; i++) {
      const h = this.head;
      this.t[h] = tcol[i];
      for (let s = 0; s < this.series.length; s++) {
        const ser = this.series[s];
        const col = cols[ser.key];
        const v = col ? col[i] : NaN;
        const y = (v === null || v === undefined) ? NaN : v * ser.scale;
        this.vals[s][h] = y;
        if (!moved && (Number.isFinite(y) !== Number.isFinite(ref[s]) || Math.abs(y - ref[s]) * sy >= 0.5)) moved = true;
      }
      if (this.runStart !== null && tcol[i] >= this.runStart) this.extend(h);
      this.head = (h + 1) % cap;
      if (this.count < cap) this.count++;
      this.appendedTotal++;
    }
    this.appended(moved);
  }

  /** The run's extremes take in physical sample k. */
  extend(k) {
    for (let s = 0; s < this.series.length; s++) {
      const y = this.vals[s][k];
      if (!Number.isFinite(y)) continue;
      if (y < this.runMin[s]) this.runMin[s] = y;
      if (y > this.runMax[s]) this.runMax[s] = y;
      if (s === 0 && !(Math.abs(y) <= Math.abs(this.peak.v))) { this.peak.v = y; this.peak.t = this.t[k]; }
    }
  }

  /** Every strip chart shows the run that started at sim time `t` [s] (null: no run, the last `window` seconds). */
  static setRunStart(t) { for (const c of strips) c.setRunStart(t); }

  setRunStart(t) {
    const rs = typeof t === "number" && Number.isFinite(t) ? t : null;
    if (rs === this.runStart) return;
    this.runStart = rs; this.runCovered = false;
    this.runMin.fill(Infinity); this.runMax.fill(-Infinity);
    this.peak.v = NaN; this.peak.t = NaN;
    if (rs !== null) for (let i = this.lowerBound(rs); i < this.count; i++) this.extend(this.idx(i));
    this.invalidate();
  }

  clear() {
    super.clear();
    this.markers = []; this.band = null;
    this.runStart = null; this.runCovered = false;
    this.runMin.fill(Infinity); this.runMax.fill(-Infinity);
    this.peak.v = NaN; this.peak.t = NaN;
  }

  /** The time axis [x0, x1] [s]: the run from its start (growing to RUN_WINDOW_S), else the last `window` s. */
  /** The buffer reaches back to the run start (a tab that joined late holds only the backfill). */
  coversRunStart() {
    // sticky: once the run start was in the buffer, the peak found since is the run's, even after
    // the ring (≈ 65 s) dropped the start
    if (!this.runCovered) this.runCovered = this.runStart !== null && this.count > 0 && this.t[this.idx(0)] <= this.runStart + 1e-9;
    return this.runCovered;
  }

  timeRange() {
    const tLast = this.lastT();
    // a late joiner shows the run from its first sample
    const rs = this.runStart === null ? null : this.coversRunStart() ? this.runStart : Math.max(this.runStart, this.t[this.idx(0)] + RUN_LEAD_S);
    // the run's window grows, then scrolls, in RUN_STEP_S steps: between steps a frame only adds
    // samples, so it redraws just their columns (draw())
    const step = (d) => Math.ceil(d / RUN_STEP_S - 1e-9) * RUN_STEP_S;
    if (rs !== null && tLast >= rs && tLast - rs <= RUN_WINDOW_S) {
      const x0 = rs - RUN_LEAD_S;
      return [x0, x0 + Math.max(this.window, step(tLast - x0))];
    }
    if (rs !== null && tLast >= rs) {
      const x1 = rs + step(tLast - rs);
      // notebook overlays are drawn from the run start: while they are shown the window keeps it
      // (growing past RUN_WINDOW_S) instead of scrolling them out of view
      return [this.overlays && this.overlays.length ? Math.min(x1 - RUN_WINDOW_S, rs - RUN_LEAD_S) : x1 - RUN_WINDOW_S, x1];
    }
    const x1 = Math.max(this.window, tLast);
    return [x1 - this.window, x1];
  }

  setBand(half) { if (half !== this.band) { this.band = half; this.invalidate(); } }
  setMarkers(list) {
    const key = list.map((m) => `${m.t}|${m.label}|${m.color}`).join("\n");
    if (list === this.markers && key === this.markersKey) return;
    this.markers = list; this.markersKey = key; this.invalidate();
  }

  /** Logical index of the first sample with t >= t0 (binary search; t is monotonic within a run). */
  lowerBound(t0) {
    let lo = 0, hi = this.count;
    while (lo < hi) {
      const mid = (lo + hi) >> 1;
      if (this.t[this.idx(mid)] < t0) lo = mid + 1; else hi = mid;
    }
    return lo;
  }

  draw() {
    const ctx = this.begin(true);
    if (!ctx) return;
    const W = this.w, H = this.h;
    const L = 62, R = 14, T = 30, B = 40;
    const pw = Math.max(10, W - L - R), ph = Math.max(10, H - T - B);

    const [x0, x1] = this.timeRange();
    const i0 = this.count ? Math.max(0, this.lowerBound(x0) - 1) : 0;

    // y range over the visible window; a window that only gained samples extends the last range
    // (sample numbers count every append, so they survive the ring dropping its oldest)
    const vis = this.series.map((q) => q.visible).join();
    const a0 = this.appendedTotal - this.count + i0, a1 = this.appendedTotal;
    const yr = this.yRange;
    let ymin = Infinity, ymax = -Infinity, from = i0;
    if (yr && yr.gen === this.gen && yr.vis === vis && yr.a0 === a0 && yr.a1 <= a1) { ymin = yr.min; ymax = yr.max; from = i0 + (yr.a1 - a0); }
    for (let s = 0; s < this.series.length; s++) {
      if (!this.series[s].visible) continue;
      const v = this.vals[s];
      for (let i = from; i < this.count; i++) {
        const y = v[this.idx(i)];
        if (y < ymin) ymin = y;
        if (y > ymax) ymax = y;
      }
    }
    this.yRange = { gen: this.gen, vis, a0, a1, min: ymin, max: ymax };
    if (this.band !== null && Number.isFinite(this.band)) {
      ymin = Math.min(ymin, -this.band); ymax = Math.max(ymax, this.band);
    }
    // the run's extremes stay in range after they scrolled off
    for (let s = 0; s < this.series.length; s++) {
      if (!this.series[s].visible || !(this.runMin[s] <= this.runMax[s])) continue;
      ymin = Math.min(ymin, this.runMin[s]); ymax = Math.max(ymax, this.runMax[s]);
    }
    if (this.overlays && this.overlays.length) [ymin, ymax] = this.overlayRange(x0, x1, ymin, ymax);
    if (!Number.isFinite(ymin) || !Number.isFinite(ymax)) { ymin = -1; ymax = 1; }
    const minSpan = this.opts.minSpan || 1e-6;
    if (ymax - ymin < minSpan) { const c = (ymax + ymin) / 2; ymin = c - minSpan / 2; ymax = c + minSpan / 2; }
    const pad = (ymax - ymin) * 0.08;
    ymin -= pad; ymax += pad;
    const ystep = niceStep(ymax - ymin, Math.max(2, Math.floor(ph / 40)));
    ymin = Math.floor(ymin / ystep) * ystep; ymax = Math.ceil(ymax / ystep) * ystep;

    const sx = pw / (x1 - x0), sy = ph / (ymax - ymin);
    this.refSy = sy;
    for (let s = 0; s < this.series.length; s++) this.ref[s] = this.count ? this.vals[s][this.idx(this.count - 1)] : NaN;
    const X = (t) => L + (t - x0) * sx;
    const Y = (v) => T + ph - (v - ymin) * sy;
    const ds = this.canvas.dataset; // the axes, for tests
    const set = (k, v) => { if (ds[k] !== v) ds[k] = v; };
    set("x0", String(x0)); set("x1", String(x1)); set("ymin", String(ymin)); set("ymax", String(ymax));
    if (Number.isFinite(this.peak.v) && this.coversRunStart()) { set("peak", String(this.peak.v)); set("peakT", String(this.peak.t)); } else { delete ds.peak; delete ds.peakT; }

    // Only new samples since the last draw, same axes and decorations: redraw just the columns
    // they touch (everything is drawn as before, clipped), so a frame costs a strip, not the chart.
    const tNew = this.count ? this.t[this.idx(this.count - 1)] : NaN;
    const sig = [W, H, this.dpr, x0, x1, ymin, ymax, this.band, this.markersKey, this.series.map((q) => q.visible).join(),
      this.peak.v, this.peak.t, this.overlaysGen, this.overlays && this.overlays.length ? this.overlayX0(x0) : "", this.gen, this.count > 0].join("|");
    const last = this.drawnAt;
    let clip = null;
    if (last && last.sig === sig && !this.hover && !last.hover && tNew >= last.t) {
      const xa = Math.max(0, Math.floor(X(last.t)) - 4), xb = Math.min(W, Math.ceil(X(tNew)) + 4);
      if (xb - xa < pw / 2) clip = [xa, xb];
    }
    this.drawnAt = { sig, t: tNew, hover: !!this.hover };
    // a clipped draw strokes the series from a few columns left of the clip on
    const iDraw = clip ? Math.max(i0, this.lowerBound(x0 + (clip[0] - 3 - L) / sx) - 1) : i0;
    if (clip) {
      ctx.save(); ctx.beginPath(); ctx.rect(clip[0], 0, clip[1] - clip[0], H); ctx.clip();
      ctx.fillStyle = PAPER; ctx.fillRect(clip[0], 0, clip[1] - clip[0], H);
    } else { ctx.fillStyle = PAPER; ctx.fillRect(0, 0, W, H); }
    // a clipped draw skips the text and marks wholly outside the clip (text costs most to draw)
    const inClip = (a, b) => !clip || (b >= clip[0] && a <= clip[1]);

    // grid + ticks
    ctx.font = FONT_SMALL; ctx.lineWidth = 1;
    ctx.fillStyle = MUTED; ctx.strokeStyle = GRID;
    ctx.textAlign = "right"; ctx.textBaseline = "middle";
    const yd = decimalsFor(ystep);
    for (let v = ymin; v <= ymax + ystep * 0.5; v += ystep) {
      const y = Math.round(Y(v)) + 0.5;
      ctx.beginPath(); ctx.moveTo(L, y); ctx.lineTo(L + pw, y); ctx.stroke();
      if (inClip(0, L)) ctx.fillText((Math.abs(v) < ystep * 1e-6 ? 0 : v).toFixed(yd), L - 6, y);
    }
    const xstep = niceStep(x1 - x0, Math.max(2, Math.floor(pw / 70)));
    const xd = decimalsFor(xstep);
    ctx.textAlign = "center"; ctx.textBaseline = "top";
    for (let t = Math.ceil(x0 / xstep) * xstep; t <= x1 + 1e-9; t += xstep) {
      const x = Math.round(X(t)) + 0.5;
      ctx.beginPath(); ctx.moveTo(x, T); ctx.lineTo(x, T + ph); ctx.stroke();
      if (inClip(x - 40, x + 40)) ctx.fillText(t.toFixed(xd), x, T + ph + 5);
    }
    // zero line
    if (ymin < 0 && ymax > 0) {
      ctx.strokeStyle = "#c1c9d2"; const y = Math.round(Y(0)) + 0.5;
      ctx.beginPath(); ctx.moveTo(L, y); ctx.lineTo(L + pw, y); ctx.stroke();
    }
    // axis titles
    ctx.fillStyle = AXIS; ctx.font = FONT;
    ctx.textAlign = "center"; ctx.textBaseline = "bottom";
    if (inClip(L + pw / 2 - 150, L + pw / 2 + 150)) ctx.fillText(this.opts.xLabel || "sim time t [s]", L + pw / 2, H - 3);
    if (inClip(0, 30)) {
      ctx.save(); ctx.translate(13, T + ph / 2); ctx.rotate(-Math.PI / 2);
      ctx.textBaseline = "middle"; ctx.fillText(this.opts.yLabel || "", 0, 0); ctx.restore();
    }

    ctx.save();
    ctx.beginPath(); ctx.rect(L, T, pw, ph); ctx.clip();
    // settling band
    if (this.band !== null && Number.isFinite(this.band) && this.band > 0) {
      ctx.fillStyle = "rgba(46, 160, 67, 0.13)";
      const yt = Y(this.band), yb = Y(-this.band);
      ctx.fillRect(L, yt, pw, yb - yt);
      ctx.strokeStyle = "rgba(46, 160, 67, 0.55)"; ctx.setLineDash([4, 3]);
      ctx.beginPath(); ctx.moveTo(L, yt); ctx.lineTo(L + pw, yt); ctx.moveTo(L, yb); ctx.lineTo(L + pw, yb); ctx.stroke();
      ctx.setLineDash([]);
    }
    // series, min/max per pixel column
    for (let s = this.series.length - 1; s >= 0; s--) {
      const ser = this.series[s];
      if (!ser.visible) continue;
      const v = this.vals[s];
      ctx.strokeStyle = ser.color; ctx.lineWidth = ser.width; ctx.setLineDash(ser.dash || []);
      ctx.lineJoin = "round";
      ctx.beginPath();
      // one column per device pixel: first, min and max in time order, last
      const dpr = this.dpr;
      let col = -1e9, cmin = 0, cmax = 0, clast = 0, minFirst = true, started = false;
      for (let i = iDraw; i < this.count; i++) {
        const k = this.idx(i);
        const y = v[k];
        if (!Number.isFinite(y)) continue;
        const c = Math.floor(X(this.t[k]) * dpr) / dpr;
        if (c !== col) {
          if (started) {
            if (minFirst) { ctx.lineTo(col, Y(cmin)); ctx.lineTo(col, Y(cmax)); } else { ctx.lineTo(col, Y(cmax)); ctx.lineTo(col, Y(cmin)); }
            ctx.lineTo(col, Y(clast));
          }
          col = c; cmin = cmax = clast = y; minFirst = true;
          if (!started) { ctx.moveTo(c, Y(y)); started = true; } else ctx.lineTo(c, Y(y));
        } else {
          if (y < cmin) { cmin = y; minFirst = false; }
          if (y > cmax) { cmax = y; minFirst = true; }
          clast = y;
        }
      }
      if (started) {
        if (minFirst) { ctx.lineTo(col, Y(cmin)); ctx.lineTo(col, Y(cmax)); } else { ctx.lineTo(col, Y(cmax)); ctx.lineTo(col, Y(cmin)); }
        ctx.lineTo(col, Y(clast));
      }
      ctx.stroke();
      ctx.setLineDash([]);
    }
    // a short (mini) chart draws the lines of markers, band and peak but not their labels
    const compact = H < 240;
    // the run's peak of series 0: a dot where it is in view, a dashed level line once it scrolled off
    if (this.opts.peakLabel && Number.isFinite(this.peak.v) && this.series[0].visible && this.coversRunStart()) {
      const py = Y(this.peak.v), inView = this.peak.t >= x0 && this.peak.t <= x1;
      const label = this.opts.peakLabel(this.peak.v, this.peak.t) + (inView ? "" : " (scrolled off)");
      ctx.font = FONT_SMALL; ctx.textBaseline = this.peak.v >= 0 ? "bottom" : "top";
      ctx.strokeStyle = this.series[0].color; ctx.fillStyle = this.series[0].color; ctx.lineWidth = 1;
      let lx;
      if (inView) {
        const px = X(this.peak.t);
        ctx.beginPath(); ctx.arc(px, py, 3.5, 0, 2 * Math.PI); ctx.stroke();
        lx = Math.min(px + 6, L + pw - ctx.measureText(label).width - 4);
      } else {
        ctx.setLineDash([2, 4]);
        ctx.beginPath(); ctx.moveTo(L, py); ctx.lineTo(L + pw, py); ctx.stroke(); ctx.setLineDash([]);
        lx = L + 6;
      }
      const tw = ctx.measureText(label).width, ly = this.peak.v >= 0 ? py - 3 : py + 3;
      if (!compact) {
        ctx.fillStyle = "rgba(255,255,255,0.85)";
        ctx.fillRect(lx - 2, this.peak.v >= 0 ? ly - 13 : ly, tw + 4, 13);
        ctx.fillStyle = this.series[0].color; ctx.textAlign = "left";
        ctx.fillText(label, lx, ly);
      }
    }
    if (this.overlays && this.overlays.length) this.drawOverlays(ctx, X, Y, x0, x1, L, T, pw, ph);
    // band label over the traces, on a light backing so it stays readable
    if (!compact && this.band !== null && Number.isFinite(this.band) && this.band > 0 && this.opts.bandLabel && inClip(L + pw - 300, W)) {
      ctx.font = FONT_SMALL; ctx.textAlign = "right"; ctx.textBaseline = "bottom";
      const label = this.opts.bandLabel(this.band), lw = ctx.measureText(label).width, yt = Y(this.band);
      ctx.fillStyle = "rgba(255,255,255,0.85)"; ctx.fillRect(L + pw - 6 - lw, yt - 15, lw + 4, 13);
      ctx.fillStyle = "#1e6b2f";
      ctx.fillText(label, L + pw - 4, yt - 2);
    }
    ctx.restore();

    // vertical markers with labels
    ctx.font = FONT_SMALL; ctx.textBaseline = "top";
    let labelRow = 0;
    for (const m of this.markers) {
      if (!Number.isFinite(m.t) || m.t < x0 || m.t > x1) continue;
      const x = Math.round(X(m.t)) + 0.5;
      ctx.strokeStyle = m.color; ctx.lineWidth = 1.5; ctx.setLineDash([5, 3]);
      ctx.beginPath(); ctx.moveTo(x, T); ctx.lineTo(x, T + ph); ctx.stroke(); ctx.setLineDash([]);
      if (compact || !inClip(x - 400, x + 400)) continue;
      const tw = ctx.measureText(m.label).width;
      const right = x + 4 + tw < L + pw;
      const lx = right ? x + 4 : x - 4 - tw, ly = T + 4 + 16 * labelRow++;
      ctx.fillStyle = "rgba(255,255,255,0.85)"; ctx.fillRect(lx - 2, ly - 1, tw + 4, 15);
      ctx.fillStyle = m.color; ctx.textAlign = "left"; ctx.fillText(m.label, lx, ly);
    }

    ctx.strokeStyle = "#9aa5b1"; ctx.lineWidth = 1;
    ctx.strokeRect(L + 0.5, T + 0.5, pw - 1, ph - 1);
    ctx.textAlign = "left";
    if (!clip || !(this.legendRight < clip[0])) this.drawLegend(ctx, L, 14);
    if (!clip) this.legendRight = this.legendBoxes.reduce((r, b) => Math.max(r, b.x + b.w + 4), 0);

    if (this.count === 0) {
      ctx.fillStyle = MUTED; ctx.font = FONT; ctx.textAlign = "center"; ctx.textBaseline = "middle";
      ctx.fillText("waiting for samples…", L + pw / 2, T + ph / 2); ctx.textAlign = "left";
    }

    // hover cursor + read-out
    const hv = this.hover;
    if (hv && this.count && hv.x >= L && hv.x <= L + pw && hv.y >= T && hv.y <= T + ph) {
      const tc = x0 + (hv.x - L) / sx;
      let i = this.lowerBound(tc);
      if (i >= this.count) i = this.count - 1;
      if (i > 0 && Math.abs(this.t[this.idx(i - 1)] - tc) < Math.abs(this.t[this.idx(i)] - tc)) i--;
      const k = this.idx(i);
      const x = Math.round(X(this.t[k])) + 0.5;
      ctx.strokeStyle = "#3e4c59"; ctx.lineWidth = 1;
      ctx.beginPath(); ctx.moveTo(x, T); ctx.lineTo(x, T + ph); ctx.stroke();
      const lines = this.readLines, colors = this.readColors;
      lines[0] = `t = ${this.t[k].toFixed(3)} s`; colors[0] = null;
      let n = 1;
      for (let s = 0; s < this.series.length; s++) {
        const ser = this.series[s];
        if (!ser.visible) continue;
        const y = this.vals[s][k];
        lines[n] = `${ser.name}: ${fmt(y)} ${this.opts.unit || ""}`; colors[n] = ser.color; n++;
        if (Number.isFinite(y)) {
          ctx.fillStyle = ser.color; ctx.beginPath(); ctx.arc(x, Y(y), 3, 0, 2 * Math.PI); ctx.fill();
        }
      }
      this.drawReadout(ctx, hv.x, hv.y, lines, colors, n);
    }
    if (clip) ctx.restore();
  }
}

// ---------------------------------------------------------------- overlays (recorded runs)
Object.assign(StripChart.prototype, {
  /**
   * Lines of recorded runs over the live series: list = [{label, color, t: Float64Array [s since
   * their motion start], v: Float64Array (display units)}]; `origin()` gives the sim time their
   * t = 0 is drawn at (null: the window's start). An empty list removes them.
   */
  setOverlays(list, origin) {
    this.overlays = list || [];
    this.overlaysGen = (this.overlaysGen || 0) + 1;
    this.overlayOrigin = origin || (() => null);
    this.invalidate();
  },

  overlayX0(x0) {
    const o = this.overlayOrigin ? this.overlayOrigin() : null;
    return Number.isFinite(o) ? o : x0;
  },

  /** The y range widened to the overlays' values inside [x0, x1]. */
  overlayRange(x0, x1, ymin, ymax) {
    const t0 = this.overlayX0(x0);
    for (const o of this.overlays) {
      for (let i = 0; i < o.t.length; i++) {
        const t = t0 + o.t[i], v = o.v[i];
        if (t < x0 || t > x1 || !Number.isFinite(v)) continue;
        if (v < ymin) ymin = v;
        if (v > ymax) ymax = v;
      }
    }
    return [ymin, ymax];
  },

  /** Draw hook (inside the plot clip): each overlay as a thin line, and its legend bottom-left. */
  drawOverlays(ctx, X, Y, x0, x1, L, T, pw, ph) {
    const t0 = this.overlayX0(x0);
    ctx.lineWidth = 1.3; ctx.lineJoin = "round";
    for (const o of this.overlays) {
      ctx.strokeStyle = o.color; ctx.setLineDash([]);
      ctx.beginPath();
      let pen = false;
      for (let i = 0; i < o.t.length; i++) {
        const t = t0 + o.t[i], v = o.v[i];
        if (t < x0 - 1 || t > x1 + 1 || !Number.isFinite(v)) { pen = false; continue; }
        if (pen) ctx.lineTo(X(t), Y(v)); else { ctx.moveTo(X(t), Y(v)); pen = true; }
      }
      ctx.stroke();
    }
    ctx.font = FONT_SMALL; ctx.textAlign = "left"; ctx.textBaseline = "middle";
    this.overlays.forEach((o, k) => {
      const y = T + ph - 12 - 15 * (this.overlays.length - 1 - k);
      const w = ctx.measureText(o.label).width;
      ctx.fillStyle = "rgba(255,255,255,0.85)"; ctx.fillRect(L + 4, y - 7, w + 30, 14);
      ctx.strokeStyle = o.color; ctx.lineWidth = 2;
      ctx.beginPath(); ctx.moveTo(L + 8, y); ctx.lineTo(L + 26, y); ctx.stroke();
      ctx.fillStyle = o.color; ctx.fillText(o.label, L + 30, y);
    });
  },
});

/**
 * XY chart with equal aspect ratio: one data trace (x key, y key) plus an optional reference path.
 * opts: {series:[{name,color}] (0 = data, 1 = reference), xKey, yKey, scale, xLabel, yLabel, unit, capacity}
 */
export class XYChart extends CanvasChart {
  constructor(canvas, opts) {
    super(canvas, opts);
    this.xs = new Float64Array(this.capacity);
    this.ys = new Float64Array(this.capacity);
    this.ref = null; // Float64Array [x0,y0,x1,y1,...] in display units
    this.readLines = new Array(4); this.readColors = new Array(4);
  }

  appendFrame(cols, i0, i1) {
    const cx = cols[this.opts.xKey], cy = cols[this.opts.yKey], ct = cols.t;
    if (!cx || !cy || !ct) return;
    const sc = this.opts.scale || 1;
    // a point off the last drawn one by half a pixel, or outside the drawn data's box, redraws at once
    const r = this.refBox;
    let moved = this.count === 0 || !r;
    for (let i = i0; i < i1; i++) {
      const h = this.head;
      const x = cx[i] * sc, y = cy[i] * sc;
      this.t[h] = ct[i]; this.xs[h] = x; this.ys[h] = y;
      this.head = (h + 1) % this.capacity;
      if (this.count < this.capacity) this.count++;
      if (!moved && Number.isFinite(x) && Number.isFinite(y)
        && (x < r.xmin || x > r.xmax || y < r.ymin || y > r.ymax || Math.abs(x - r.x) * r.s >= 0.5 || Math.abs(y - r.y) * r.s >= 0.5)) moved = true;
    }
    this.appended(moved);
  }

  setReference(points) { this.ref = points; this.invalidate(); }

  draw() {
    const ctx = this.begin();
    if (!ctx) return;
    const W = this.w, H = this.h;
    const L = 58, R = 12, T = 30, B = 40;
    const pw = Math.max(10, W - L - R), ph = Math.max(10, H - T - B);
    let xmin = Infinity, xmax = -Infinity, ymin = Infinity, ymax = -Infinity;
    const refOn = this.ref && this.series[1] && this.series[1].visible;
    if (refOn) {
      for (let i = 0; i < this.ref.length; i += 2) {
        const x = this.ref[i], y = this.ref[i + 1];
        if (x < xmin) xmin = x; if (x > xmax) xmax = x;
        if (y < ymin) ymin = y; if (y > ymax) ymax = y;
      }
    }
    if (this.series[0].visible) {
      for (let i = 0; i < this.count; i++) {
        const k = this.idx(i), x = this.xs[k], y = this.ys[k];
        if (!Number.isFinite(x) || !Number.isFinite(y)) continue;
        if (x < xmin) xmin = x; if (x > xmax) xmax = x;
        if (y < ymin) ymin = y; if (y > ymax) ymax = y;
      }
    }
    if (!Number.isFinite(xmin)) { xmin = 0; xmax = 0.6; ymin = -0.3; ymax = 0.3; }
    // equal aspect: one scale for both axes, 10 % margin
    const s = Math.min(pw / Math.max(xmax - xmin, 1e-3), ph / Math.max(ymax - ymin, 1e-3)) / 1.1;
    const cxm = (xmin + xmax) / 2, cym = (ymin + ymax) / 2;
    const X = (x) => L + pw / 2 + (x - cxm) * s;
    const Y = (y) => T + ph / 2 - (y - cym) * s;
    const vx0 = cxm - pw / 2 / s, vx1 = cxm + pw / 2 / s, vy0 = cym - ph / 2 / s, vy1 = cym + ph / 2 / s;
    const kl = this.count ? this.idx(this.count - 1) : -1;
    this.refBox = kl < 0 ? null : { xmin, xmax, ymin, ymax, s, x: this.xs[kl], y: this.ys[kl] };

    const step = niceStep(Math.max(vx1 - vx0, vy1 - vy0), Math.max(3, Math.floor(Math.max(pw, ph) / 60)));
    const d = decimalsFor(step);
    ctx.font = FONT_SMALL; ctx.lineWidth = 1; ctx.strokeStyle = GRID; ctx.fillStyle = MUTED;
    ctx.textAlign = "center"; ctx.textBaseline = "top";
    for (let x = Math.ceil(vx0 / step) * step; x <= vx1; x += step) {
      const px = Math.round(X(x)) + 0.5;
      ctx.beginPath(); ctx.moveTo(px, T); ctx.lineTo(px, T + ph); ctx.stroke();
      ctx.fillText((Math.abs(x) < step * 1e-6 ? 0 : x).toFixed(d), px, T + ph + 5);
    }
    ctx.textAlign = "right"; ctx.textBaseline = "middle";
    for (let y = Math.ceil(vy0 / step) * step; y <= vy1; y += step) {
      const py = Math.round(Y(y)) + 0.5;
      ctx.beginPath(); ctx.moveTo(L, py); ctx.lineTo(L + pw, py); ctx.stroke();
      ctx.fillText((Math.abs(y) < step * 1e-6 ? 0 : y).toFixed(d), L - 6, py);
    }
    ctx.fillStyle = AXIS; ctx.font = FONT; ctx.textAlign = "center"; ctx.textBaseline = "bottom";
    ctx.fillText(this.opts.xLabel, L + pw / 2, H - 3);
    ctx.save(); ctx.translate(13, T + ph / 2); ctx.rotate(-Math.PI / 2);
    ctx.textBaseline = "middle"; ctx.fillText(this.opts.yLabel, 0, 0); ctx.restore();

    ctx.save(); ctx.beginPath(); ctx.rect(L, T, pw, ph); ctx.clip();
    if (refOn) {
      const rs = this.series[1];
      ctx.strokeStyle = rs.color; ctx.lineWidth = rs.width; ctx.setLineDash(rs.dash || []);
      ctx.beginPath();
      for (let i = 0; i < this.ref.length; i += 2) {
        const px = X(this.ref[i]), py = Y(this.ref[i + 1]);
        if (i === 0) ctx.moveTo(px, py); else ctx.lineTo(px, py);
      }
      ctx.stroke(); ctx.setLineDash([]);
    }
    if (this.series[0].visible && this.count) {
      const ds = this.series[0];
      ctx.strokeStyle = ds.color; ctx.lineWidth = ds.width; ctx.lineJoin = "round";
      ctx.beginPath();
      let lx = -1e9, ly = -1e9, started = false;
      for (let i = 0; i < this.count; i++) {
        const k = this.idx(i);
        const px = X(this.xs[k]), py = Y(this.ys[k]);
        if (!Number.isFinite(px) || !Number.isFinite(py)) continue;
        if (started && Math.abs(px - lx) < 0.7 && Math.abs(py - ly) < 0.7) continue; // same pixel
        if (!started) { ctx.moveTo(px, py); started = true; } else ctx.lineTo(px, py);
        lx = px; ly = py;
      }
      ctx.stroke();
      const k = this.idx(this.count - 1);
      ctx.fillStyle = ds.color; ctx.beginPath(); ctx.arc(X(this.xs[k]), Y(this.ys[k]), 4, 0, 2 * Math.PI); ctx.fill();
    }
    ctx.restore();
    ctx.strokeStyle = "#9aa5b1"; ctx.strokeRect(L + 0.5, T + 0.5, pw - 1, ph - 1);
    ctx.textAlign = "left";
    this.drawLegend(ctx, L, 14);

    const hv = this.hover;
    if (hv && hv.x >= L && hv.x <= L + pw && hv.y >= T && hv.y <= T + ph) {
      const lines = this.readLines, colors = this.readColors;
      const unit = this.opts.unit || "";
      lines[0] = `cursor (${fmt((hv.x - X(0)) / s, 3)}, ${fmt((Y(0) - hv.y) / s, 3)}) ${unit}`; colors[0] = null;
      let n = 1;
      if (this.count) {
        let best = -1, bd = 400; // nearest sample within 20 px
        for (let i = 0; i < this.count; i++) {
          const k = this.idx(i);
          const dx = X(this.xs[k]) - hv.x, dy = Y(this.ys[k]) - hv.y, dd = dx * dx + dy * dy;
          if (dd < bd) { bd = dd; best = k; }
        }
        if (best >= 0) {
          lines[n] = `t = ${this.t[best].toFixed(3)} s`; colors[n++] = null;
          lines[n] = `tip (${fmt(this.xs[best], 4)}, ${fmt(this.ys[best], 4)}) ${unit}`; colors[n++] = this.series[0].color;
          ctx.strokeStyle = AXIS; ctx.beginPath(); ctx.arc(X(this.xs[best]), Y(this.ys[best]), 5, 0, 2 * Math.PI); ctx.stroke();
        }
      }
      this.drawReadout(ctx, hv.x, hv.y, lines, colors, n);
    }
  }
}
