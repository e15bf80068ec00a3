// arm.js owns the top-view animation of the arm on its spring-mounted base (spec §1 world frame: x right, y = base axis drawn up).

import { schedule, scheduleLazy, watchVisibility } from "./frame.js";
import { PAPER, opaqueContext, paper } from "./chart_core.js";

const L1 = 0.285, L2 = 0.285;       // link lengths [m] (spec §2)
export const CIRCLE = { cx: 0.30, cy: 0.0, r: 0.2 }; // circle path [m] (spec §7.2)
const TRAIL = 3000;                  // 6 s of tip trail at 500 Hz
/** The trail grows on its layer up to TRAIL + TRAIL_SLACK samples (7 s), then is redrawn from the newest TRAIL: once a second while the arm moves. */
const TRAIL_SLACK = 500;
const RING = TRAIL + TRAIL_SLACK;
const VIEW = { x0: -0.32, x1: 0.66, y0: -0.56, y1: 0.62 }; // world window [m]
const WALL_Y = -0.50, SPRING_X = -0.15, BLOCK = { x0: -0.25, x1: 0.05, h: 0.05 };

/** The angles a pose is drawn from. */
const Q = ["q1", "q2", "q1_d", "q2_d"];
/** The y_b read-out [mm]. */
const mmText = (y) => (Number.isFinite(y) ? (y * 1000).toFixed(2) : "—");

export class ArmView {
  constructor(canvas) {
    this.canvas = canvas;
    this.ctx = opaqueContext(canvas);
    this.ex = 10;
    this.path = null; // "cubic" | "circle" | null
    this.s = { y_b: 0, q1: 0, q2: 0, q1_d: 0, q2_d: 0, has: false };
    this.tx = new Float64Array(RING); this.ty = new Float64Array(RING); this.tyb = new Float64Array(RING);
    this.head = 0; this.count = 0;
    this.total = 0;   // samples appended since the last clear (the trail's sample numbers)
    this.layer = null; // the still parts and the trail drawn so far (drawLayer)
    this.w = 0; this.h = 0; this.dpr = 1;
    this.onScreen = true; // frame.js
    this.drawn = null;    // the pose the last draw showed, and its scale [px/m]
    // the cubic's desired tip path: q1 = q2 = a, a from 0 to 1 (spec §7.1), forward kinematics
    this.cubicPath = new Float64Array(2 * 61);
    for (let i = 0; i <= 60; i++) {
      const a = i / 60;
      this.cubicPath[2 * i] = L1 * Math.cos(a) + L2 * Math.cos(2 * a);
      this.cubicPath[2 * i + 1] = L1 * Math.sin(a) + L2 * Math.sin(2 * a);
    }
    new ResizeObserver(() => this.resize()).observe(canvas);
    watchVisibility(this, canvas);
    this.resize();
  }

  resize() {
    const dpr = window.devicePixelRatio || 1;
    const w = this.canvas.clientWidth, h = this.canvas.clientHeight;
    if (!w || !h) return;
    if (w !== this.w || h !== this.h || dpr !== this.dpr) {
      this.w = w; this.h = h; this.dpr = dpr;
      this.canvas.width = Math.round(w * dpr); this.canvas.height = Math.round(h * dpr);
      paper(this.ctx);
      this.invalidate();
    }
  }

  invalidate() { schedule(this, true); }
  setExaggeration(x) { this.ex = x; this.invalidate(); }
  setPath(p) { this.path = p; this.invalidate(); }
  clear() { this.count = 0; this.head = 0; this.total = 0; this.layer = null; this.invalidate(); }

  appendFrame(cols, i0, i1) {
    if (i1 <= i0 || !cols.y_b) return;
    for (let i = i0; i < i1; i++) {
      const h = this.head;
      this.tx[h] = cols.tip_x ? cols.tip_x[i] : NaN;
      this.ty[h] = cols.tip_y ? cols.tip_y[i] : NaN;
      this.tyb[h] = cols.y_b[i];
      this.head = (h + 1) % RING;
      if (this.count < RING) this.count++;
      this.total++;
    }
    const j = i1 - 1, s = this.s;
    s.y_b = cols.y_b[j];
    s.q1 = cols.q1 ? cols.q1[j] : 0; s.q2 = cols.q2 ? cols.q2[j] : 0;
    s.q1_d = cols.q1_d ? cols.q1_d[j] : s.q1; s.q2_d = cols.q2_d ? cols.q2_d[j] : s.q2;
    s.has = true;
    // a pose that moves nothing by half a pixel (and the same y_b read-out) only aged the trail
    const d = this.drawn, ex = this.ex;
    const px = (a, b) => Number.isFinite(a) !== Number.isFinite(b) || Math.abs(a - b) * d.sc >= 0.5;
    if (!d || px(s.y_b * ex, d.y_b * ex) || [L1 + L2, L1 + L2, L1 + L2, L1 + L2].some((l, k) => px(l * s[Q[k]], l * d[Q[k]]))
      || mmText(s.y_b) !== mmText(d.y_b)) { this.stillFor = 0; schedule(this); return; }
    // still: the trail ages until every point in it is a still one, then nothing changes at all
    this.stillFor = (this.stillFor || 0) + (i1 - i0);
    if (this.stillFor <= RING + 2 * (i1 - i0)) scheduleLazy(this);
  }

  draw() {
    if (!this.w) return;
    const ctx = this.ctx, W = this.w, H = this.h;
    ctx.setTransform(this.dpr, 0, 0, this.dpr, 0, 0);
    const pad = 8, top = 26;
    const sc = Math.min((W - 2 * pad) / (VIEW.x1 - VIEW.x0), (H - top - pad) / (VIEW.y1 - VIEW.y0));
    const ox = pad + ((W - 2 * pad) - sc * (VIEW.x1 - VIEW.x0)) / 2 - VIEW.x0 * sc;
    const oy = top + ((H - top - pad) - sc * (VIEW.y1 - VIEW.y0)) / 2 + VIEW.y1 * sc;
    const X = (x) => ox + x * sc;
    const Y = (y) => oy - y * sc;
    const s = this.s, ex = this.ex;
    const yb = Number.isFinite(s.y_b) ? s.y_b * ex : 0;
    this.drawn = { sc, y_b: s.y_b, q1: s.q1, q2: s.q2, q1_d: s.q1_d, q2_d: s.q2_d };

    // the parts that do not move (wall, rails, desired path, scale, labels) and the tip trail,
    // which only grows: one layer, its trail extended by the new samples
    this.drawLayer(X, Y, sc, W, H, ex);
    ctx.save(); ctx.setTransform(1, 0, 0, 1, 0, 0); ctx.drawImage(this.layer.canvas, 0, 0); ctx.restore(); // covers the frame before

    // zig-zag spring from the wall to the block
    const y0s = WALL_Y, y1s = yb - BLOCK.h, coils = 12, amp = 0.025;
    ctx.strokeStyle = "#3e4c59"; ctx.lineWidth = 1.5;
    ctx.beginPath(); ctx.moveTo(X(SPRING_X), Y(y0s));
    const lead = 0.03, body = (y1s - y0s) - 2 * lead;
    ctx.lineTo(X(SPRING_X), Y(y0s + lead));
    for (let i = 0; i < coils; i++) {
      const yy = y0s + lead + body * (i + 0.5) / coils;
      ctx.lineTo(X(SPRING_X + (i % 2 ? -amp : amp)), Y(yy));
    }
    ctx.lineTo(X(SPRING_X), Y(y1s - lead)); ctx.lineTo(X(SPRING_X), Y(y1s)); ctx.stroke();

    // base block
    ctx.fillStyle = "#d9e2ec"; ctx.strokeStyle = "#334e68"; ctx.lineWidth = 1.5;
    ctx.fillRect(X(BLOCK.x0), Y(yb + BLOCK.h), (BLOCK.x1 - BLOCK.x0) * sc, 2 * BLOCK.h * sc);
    ctx.strokeRect(X(BLOCK.x0), Y(yb + BLOCK.h), (BLOCK.x1 - BLOCK.x0) * sc, 2 * BLOCK.h * sc);

    // desired arm (ghost) and the arm
    this.drawArm(ctx, X, Y, yb, s.q1_d, s.q2_d, "rgba(82, 96, 109, 0.35)", 3, false);
    this.drawArm(ctx, X, Y, yb, s.q1, s.q2, "#1d4e89", 6, true);

    // read-outs
    ctx.fillStyle = "#1f2933"; ctx.font = "600 13px system-ui, sans-serif"; ctx.textBaseline = "top"; ctx.textAlign = "left";
    ctx.fillText(`y_b = ${mmText(s.y_b)} mm`, 8, 6);
  }

  /**
   * The layer under the moving parts: the still parts (drawStatic) and the tip trail, drawn with
   * the same base exaggeration as the arm. The trail's samples never move once recorded, so each
   * frame strokes only the new ones onto the layer; it is drawn again from the still parts when
   * the size, path or exaggeration change, after a clear, and once it holds 7 s (then the
   * newest 6 s).
   */
  drawLayer(X, Y, sc, W, H, ex) {
    const key = `${W}|${H}|${this.dpr}|${this.path}|${ex}`;
    let L = this.layer;
    const oldest = this.total - this.count; // sample number of the ring's oldest sample
    if (!L || L.key !== key || L.from < oldest) {
      if (!this.still || this.stillKey !== key) { this.stillKey = key; this.still = this.drawStatic(X, Y, sc, W, H, ex); }
      const c = L && L.canvas.width === this.canvas.width && L.canvas.height === this.canvas.height ? L.canvas : document.createElement("canvas");
      c.width = this.canvas.width; c.height = this.canvas.height; // also clears it
      const g = c.getContext("2d");
      g.fillStyle = PAPER; g.fillRect(0, 0, c.width, c.height); // opaque: each frame copies it whole
      g.drawImage(this.still, 0, 0);
      g.setTransform(this.dpr, 0, 0, this.dpr, 0, 0);
      const from = Math.max(oldest, this.total - TRAIL);
      L = this.layer = { key, canvas: c, ctx: g, from, to: from, pen: null };
    }
    if (this.total - L.to > 0) this.strokeTrail(L, X, Y, ex);
    // full: the next frame starts it again from the newest TRAIL samples
    if (this.total - L.from >= RING) L.from = -1;
  }

  /** Strokes trail samples L.to … total-1 onto the layer: every second sample, one point per pixel (opaque: a software canvas strokes translucent paths slowly). */
  strokeTrail(L, X, Y, ex) {
    const g = L.ctx;
    g.strokeStyle = "#e07370"; g.lineWidth = 1.5; g.lineCap = "round"; g.lineJoin = "round";
    g.beginPath();
    let pen = L.pen, drew = false;
    if (pen) g.moveTo(pen.x, pen.y);
    const first = this.total - this.count;
    for (let n = L.to; n < this.total; n++) {
      if ((n - L.from) % 2 && n !== this.total - 1) continue;
      if (n < first) continue;
      const k = (this.head - (this.total - n) + RING) % RING;
      const x = this.tx[k], y = this.ty[k] + this.tyb[k] * (ex - 1);
      if (!Number.isFinite(x) || !Number.isFinite(y)) { pen = null; continue; }
      const px = X(x), py = Y(y);
      if (!pen) { g.moveTo(px, py); pen = { x: px, y: py }; continue; }
      if (Math.abs(px - pen.x) < 1 && Math.abs(py - pen.y) < 1) continue;
      g.lineTo(px, py); pen = { x: px, y: py }; drew = true;
    }
    if (drew) g.stroke();
    L.pen = pen; L.to = this.total;
  }

  /** The still parts of the picture on their own canvas (redrawn only when the size, path or exaggeration change). */
  drawStatic(X, Y, sc, W, H, ex) {
    const c = document.createElement("canvas");
    c.width = this.canvas.width; c.height = this.canvas.height;
    const ctx = c.getContext("2d");
    ctx.setTransform(this.dpr, 0, 0, this.dpr, 0, 0);
    // wall + rail + neutral mark
    ctx.strokeStyle = "#52606d"; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.moveTo(X(BLOCK.x0 - 0.02), Y(WALL_Y)); ctx.lineTo(X(BLOCK.x1 + 0.02), Y(WALL_Y)); ctx.stroke();
    ctx.lineWidth = 1;
    for (let x = BLOCK.x0 - 0.02; x < BLOCK.x1 + 0.02; x += 0.03) {
      ctx.beginPath(); ctx.moveTo(X(x), Y(WALL_Y)); ctx.lineTo(X(x - 0.02), Y(WALL_Y - 0.03)); ctx.stroke();
    }
    ctx.strokeStyle = "#cbd2d9"; ctx.setLineDash([3, 4]);
    ctx.beginPath(); ctx.moveTo(X(BLOCK.x0 - 0.015), Y(WALL_Y)); ctx.lineTo(X(BLOCK.x0 - 0.015), Y(0.5));
    ctx.moveTo(X(BLOCK.x1 + 0.015), Y(WALL_Y)); ctx.lineTo(X(BLOCK.x1 + 0.015), Y(0.5)); ctx.stroke();
    ctx.setLineDash([]);
    ctx.strokeStyle = "#7b8794";
    ctx.beginPath(); ctx.moveTo(X(BLOCK.x0 - 0.04), Y(0)); ctx.lineTo(X(BLOCK.x0 - 0.015), Y(0)); ctx.stroke();

    // desired tip path (fixed in the world; the base at rest sits at y = 0)
    ctx.strokeStyle = "#9aa5b1"; ctx.lineWidth = 1.5; ctx.setLineDash([6, 4]);
    ctx.beginPath();
    if (this.path === "circle") {
      ctx.arc(X(CIRCLE.cx), Y(CIRCLE.cy), CIRCLE.r * sc, 0, 2 * Math.PI);
    } else if (this.path === "cubic") {
      const p = this.cubicPath;
      for (let i = 0; i < p.length; i += 2) {
        if (i === 0) ctx.moveTo(X(p[i]), Y(p[i + 1])); else ctx.lineTo(X(p[i]), Y(p[i + 1]));
      }
    }
    ctx.stroke(); ctx.setLineDash([]);

    ctx.font = "12px system-ui, sans-serif"; ctx.fillStyle = "#52606d"; ctx.textAlign = "right"; ctx.textBaseline = "top";
    ctx.fillText(`base drawn ×${ex}`, W - 8, 7);
    // 0.1 m scale bar
    const bx = W - 8 - 0.1 * sc, by = H - 14;
    ctx.strokeStyle = "#1f2933"; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.moveTo(bx, by); ctx.lineTo(W - 8, by); ctx.stroke();
    ctx.textBaseline = "bottom"; ctx.fillStyle = "#1f2933"; ctx.fillText("0.1 m", W - 8, by - 3);
    ctx.textAlign = "left";
    // axis hint
    ctx.strokeStyle = "#52606d"; ctx.fillStyle = "#52606d"; ctx.lineWidth = 1.5;
    const ax = 14, ay = H - 14;
    ctx.beginPath(); ctx.moveTo(ax, ay); ctx.lineTo(ax + 26, ay); ctx.moveTo(ax, ay); ctx.lineTo(ax, ay - 26); ctx.stroke();
    ctx.textBaseline = "middle"; ctx.fillText("x", ax + 30, ay); ctx.textBaseline = "bottom"; ctx.fillText("y", ax - 3, ay - 28);
    return c;
  }

  drawArm(ctx, X, Y, yb, q1, q2, color, width, joints) {
    if (!Number.isFinite(q1) || !Number.isFinite(q2)) return;
    const ex = L1 * Math.cos(q1), ey = yb + L1 * Math.sin(q1);
    const tx = ex + L2 * Math.cos(q1 + q2), ty = ey + L2 * Math.sin(q1 + q2);
    ctx.strokeStyle = color; ctx.lineWidth = width; ctx.lineCap = "round";
    ctx.beginPath(); ctx.moveTo(X(0), Y(yb)); ctx.lineTo(X(ex), Y(ey)); ctx.lineTo(X(tx), Y(ty)); ctx.stroke();
    ctx.lineCap = "butt";
    if (!joints) return;
    ctx.fillStyle = "#ffffff"; ctx.strokeStyle = "#102a43"; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.arc(X(0), Y(yb), 7, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
    ctx.beginPath(); ctx.arc(X(ex), Y(ey), 6, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
    ctx.fillStyle = "#d64541";
    ctx.beginPath(); ctx.arc(X(tx), Y(ty), 4.5, 0, 2 * Math.PI); ctx.fill();
  }
}
