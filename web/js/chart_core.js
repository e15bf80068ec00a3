// chart_core.js owns the chart plumbing shared by chart.js: fonts/colours, tick steps, number formatting, and the CanvasChart base (DPR-aware sizing, dirty flags handed to frame.js, ring-buffer indexing, legend, hover read-out).

import { schedule, scheduleLazy, watchVisibility } from "./frame.js";

export const FONT = "12px system-ui, -apple-system, 'Segoe UI', Roboto, sans-serif";
export const FONT_SMALL = "11px system-ui, -apple-system, 'Segoe UI', Roboto, sans-serif";
export const AXIS = "#1f2933";
export const GRID = "#e3e7ec";
export const MUTED = "#52606d";
/**
 * What the canvases are painted on: the panels' background (style.css `--card`). The canvases
 * are opaque (`alpha: false`) and painted with it instead of cleared, so the compositor copies
 * them instead of blending them over the page (a third less of its CPU in software rendering).
 */
export const PAPER = "#ffffff";
/** An opaque 2-D context of `canvas` (see PAPER), painted with PAPER (an opaque canvas starts black). */
export function opaqueContext(canvas) {
  const ctx = canvas.getContext("2d", { alpha: false });
  paper(ctx);
  return ctx;
}

/** Paints all of `ctx`'s canvas with PAPER: after a resize cleared it to black, before its next draw. */
export function paper(ctx) {
  ctx.save(); ctx.setTransform(1, 0, 0, 1, 0, 0);
  ctx.fillStyle = PAPER; ctx.fillRect(0, 0, ctx.canvas.width, ctx.canvas.height);
  ctx.restore();
}

/** A 1-2-5 step near span/target. */
export function niceStep(span, target) {
  const raw = span / Math.max(1, target);
  const mag = Math.pow(10, Math.floor(Math.log10(raw)));
  const f = raw / mag;
  return (f < 1.5 ? 1 : f < 3.5 ? 2 : f < 7.5 ? 5 : 10) * mag;
}

export function decimalsFor(step) { return Math.max(0, Math.min(6, -Math.floor(Math.log10(step) + 1e-9))); }

/** Format a value with a sensible number of significant digits for read-outs. */
export function fmt(v, digits = 4) {
  if (v === null || v === undefined || !Number.isFinite(v)) return "—";
  const a = Math.abs(v);
  if (a !== 0 && (a < 1e-3 || a >= 1e5)) return v.toExponential(2);
  return Number(v.toPrecision(digits)).toString();
}

/** Shared canvas plumbing: DPR-aware sizing, dirty flag + frame.js scheduling, pointer tracking, legend. */
export class CanvasChart {
  constructor(canvas, opts) {
    this.canvas = canvas;
    this.ctx = opaqueContext(canvas);
    this.opts = opts;
    this.series = opts.series.map((s) => ({ visible: true, width: 1.5, dash: null, scale: 1, ...s }));
    this.capacity = opts.capacity || 10000;
    this.t = new Float64Array(this.capacity);
    this.head = 0;
    this.count = 0;
    this.w = 0; this.h = 0; this.dpr = 1;
    this.hover = null; // {x, y} in CSS px or null
    this.legendBoxes = [];
    this.dirty = true;
    this.onScreen = true; // frame.js: false while the canvas is scrolled out of view

    this.resizeObs = new ResizeObserver(() => this.resize());
    this.resizeObs.observe(canvas);
    watchVisibility(this, canvas);
    canvas.addEventListener("pointermove", (e) => {
      const r = canvas.getBoundingClientRect();
      this.hover = this.hover || { x: 0, y: 0 };
      this.hover.x = e.clientX - r.left; this.hover.y = e.clientY - r.top;
      this.invalidate();
    });
    canvas.addEventListener("pointerleave", () => { this.hover = null; this.invalidate(); });
    canvas.addEventListener("click", (e) => {
      const r = canvas.getBoundingClientRect();
      const x = e.clientX - r.left, y = e.clientY - r.top;
      for (const b of this.legendBoxes) {
        if (x >= b.x && x <= b.x + b.w && y >= b.y && y <= b.y + b.h) {
          b.series.visible = !b.series.visible; this.invalidate(); return;
        }
      }
    });
    this.resize();
  }

  resize() {
    const dpr = window.devicePixelRatio || 1;
    const w = this.canvas.clientWidth, h = this.canvas.clientHeight;
    if (w === 0 || h === 0) return;
    if (w !== this.w || h !== this.h || dpr !== this.dpr) {
      this.w = w; this.h = h; this.dpr = dpr;
      this.canvas.width = Math.round(w * dpr);
      this.canvas.height = Math.round(h * dpr);
      paper(this.ctx);
      this.invalidate();
    }
  }

  /** Redraw in the next frame (frame.js), off-screen too: what is shown changed (axes, overlays, hover, size). */
  invalidate() {
    this.dirty = true;
    schedule(this, true);
  }

  /** Redraw within a second: the new samples moved no trace by a pixel, only the picture aged. */
  invalidateLazy() {
    this.dirty = true;
    scheduleLazy(this);
  }

  /** Physical index of logical sample i (0 = oldest). */
  idx(i) { return (this.head - this.count + i + this.capacity) % this.capacity; }

  clear() { this.head = 0; this.count = 0; this.gen = (this.gen || 0) + 1; this.canvas.dataset.points = "0"; this.invalidate(); }

  /**
   * After new samples: redraw in the next frame if they `moved` a trace by a pixel or more, else
   * lazily. The count and time span are on the canvas as data-points/-t-first/-t-last (for tests).
   */
  appended(moved = true) {
    const ds = this.canvas.dataset;
    ds.points = String(this.count);
    if (this.count) { ds.tFirst = String(this.t[this.idx(0)]); ds.tLast = String(this.t[this.idx(this.count - 1)]); }
    this.dirty = true;
    if (moved) schedule(this); else scheduleLazy(this);
  }

  lastT() { return this.count ? this.t[this.idx(this.count - 1)] : 0; }

  drawLegend(ctx, x0, y0) {
    ctx.font = FONT;
    ctx.textBaseline = "middle";
    this.legendBoxes.length = 0;
    let x = x0;
    for (const s of this.series) {
      const label = s.name;
      const tw = ctx.measureText(label).width;
      if (x + tw + 26 > this.w - 4 && x > x0) break;
      ctx.globalAlpha = s.visible ? 1 : 0.35;
      ctx.strokeStyle = s.color; ctx.lineWidth = Math.max(2, s.width);
      ctx.setLineDash(s.dash || []);
      ctx.beginPath(); ctx.moveTo(x, y0); ctx.lineTo(x + 18, y0); ctx.stroke();
      ctx.setLineDash([]);
      ctx.fillStyle = AXIS; ctx.fillText(label, x + 22, y0);
      ctx.globalAlpha = 1;
      this.legendBoxes.push({ x, y: y0 - 8, w: tw + 22, h: 16, series: s });
      x += tw + 38;
    }
  }

  /** Hover read-out box at the cursor, lines[0] is the title; colors[i] a swatch or null. */
  drawReadout(ctx, px, py, lines, colors, n) {
    ctx.font = FONT;
    let tw = 0;
    for (let i = 0; i < n; i++) tw = Math.max(tw, ctx.measureText(lines[i]).width);
    const bw = tw + 28, bh = 18 * n + 8;
    let bx = px + 14, by = py + 10;
    if (bx + bw > this.w - 2) bx = px - 14 - bw;
    if (by + bh > this.h - 2) by = this.h - 2 - bh;
    if (bx < 2) bx = 2;
    if (by < 2) by = 2;
    ctx.fillStyle = "rgba(255,255,255,0.95)";
    ctx.strokeStyle = "#9aa5b1"; ctx.lineWidth = 1;
    ctx.fillRect(bx, by, bw, bh); ctx.strokeRect(bx + 0.5, by + 0.5, bw - 1, bh - 1);
    ctx.textBaseline = "middle";
    for (let i = 0; i < n; i++) {
      const y = by + 13 + 18 * i;
      if (colors[i]) { ctx.fillStyle = colors[i]; ctx.fillRect(bx + 8, y - 4, 10, 8); }
      ctx.fillStyle = AXIS;
      ctx.fillText(lines[i], bx + 22, y);
    }
  }

  /** The context for a draw (null: nothing to draw); painted over with PAPER unless `keep` (the caller paints what it redraws). */
  begin(keep = false) {
    if (!this.dirty || this.w === 0) return null;
    this.dirty = false;
    const ctx = this.ctx;
    ctx.setTransform(this.dpr, 0, 0, this.dpr, 0, 0);
    if (!keep) { ctx.fillStyle = PAPER; ctx.fillRect(0, 0, this.w, this.h); }
    return ctx;
  }
}
