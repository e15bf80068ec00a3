// stability.js owns the Stability panel: the server's linear analysis (stream `analysis` messages, GET/POST /api/analysis) as predicted-vs-measured base ζ and ω_d, the Kbd limit and margin, warnings, and the s-plane pole plot with the root locus of Kbd; previews what-ifs while a control is dragged.

import { request, ANALYSIS_KEYS } from "./protocol.js";
import { $, gainText, ok } from "./util.js";
import { KBD_FREE_LAWS, LAW_LABEL } from "./verdict.js";

const PREVIEW_MIN_MS = 30; // at most one preview in flight, and no more often than this
const KIND_COLOUR = {
  base: "#1f6feb", joint1: "#d97706", joint2: "#b45309",
  tde_filter: "#6b7280", base_filter: "#0891b2", torque_memory: "#9ca3af",
};
const KIND_LABEL = {
  base: "base", joint1: "joint 1", joint2: "joint 2",
  tde_filter: "TDE filter", base_filter: "base-velocity filter", torque_memory: "torque memory",
};

const fmtNum = (v, d = 2) => (ok(v) ? v.toFixed(d) : "—");

/**
 * The Stability panel. hooks.setUnstableZone(limitHere, limitAlong) marks the Kbd slider;
 * hooks.previewFields() lists the control ids whose drags are previewed with their setting name;
 * hooks.holdPosture(q) gets the analysed hold posture [rad].
 * Returns { onAnalysis(msg), refresh(), measured(metricsMsg), warningFor(motion) }.
 */
export function createStability(state, hooks) {
  const canvas = $("pole-plot");
  let current = null;   // the live analysis (stream / GET)
  let preview = null;   // a what-if shown while dragging, null otherwise
  let measured = null;  // the last run's live metrics
  let edges = null;     // the simulated edges of the dashboard's motions (stream `edges`)

  /** The simulated edge of the next `motion` from the analysed posture, or null (none known,
   * a scan running, or that motion is not one of the dashboard's cycle from here). */
  function simEdge(motion) {
    const a = current;
    if (!a || !edges || edges.computing || !edges.edges) return null;
    for (const m of edges.edges.motions || []) {
      const [kind, at] = String(m.motion).split("@");
      const [x, y] = (at || "").split(",").map(Number);
      if (kind === motion && Math.abs(x - a.posture[0]) < 0.01 && Math.abs(y - a.posture[1]) < 0.01 && m.simulated) return m.simulated;
    }
    return null;
  }
  const motionWords = (motion) => {
    const a = current;
    if (motion === "cubic" && a && Math.abs(a.posture[0] - 1) < 0.01 && Math.abs(a.posture[1] - 1) < 0.01) return "the return cubic";
    return `the ${motion}`;
  };
  const kbdText = (x) => (Number.isInteger(x) ? String(x) : gainText(x));
  const simText = (motion, kbd, sim) => `Kbd ${kbdText(kbd)} is above ${kbdText(sim.kbd)}, where ${motionWords(motion)} ends in ${sim.stability === "sustained" ? "a limit cycle" : "a growing oscillation"} in simulation${sim.quantisation ? " (about one base-encoder count, 1.57 mm: the gain amplifies sensor quantisation)" : ""}.`;
  let inFlight = false, queued = null, lastSent = 0, previewTimer = null;

  function setText(id, text) { const el = $(id); if (el && el.textContent !== text) el.textContent = text; }
  let drawn = { a: null, w: 0, h: 0 }; // what the pole plot shows: it redraws only for a new analysis or size

  function limitsOf(a) {
    const along = a && a.kbd_limit_along;
    return { here: a ? a.kbd_limit : null, cubic: along ? along.cubic : null, circle: along ? along.circle : null };
  }

  /** The kind of the next motion (the one last run, as the slider's mark assumes). */
  const nextKind = () => (state.motion === "circle" ? "circle" : "cubic");
  /** The lowest edge of the next motion: the linear limit at its end posture or its simulated
   * limit from here, whichever is lower; {kbd: null} when neither is known. */
  function nextEdge(a) {
    const ends = a.motion_ends || {};
    const k = nextKind();
    const lin = ends[k] && ok(ends[k].kbd_limit) ? ends[k].kbd_limit : null;
    const sim = simEdge(k);
    if (sim && (lin === null || sim.kbd < lin)) return { kbd: sim.kbd, simulated: true };
    return { kbd: lin, simulated: false };
  }

  function render() {
    const a = preview || current;
    if (!a) return;
    const kbd = a.settings ? a.settings.kbd : null;
    const damping = a.settings ? a.settings.damping : true;
    const base = a.base_mode;
    setText("st-posture", `q = (${fmtNum(a.posture[0])}, ${fmtNum(a.posture[1])}) rad`);
    setText("st-zeta-pred", base ? fmtNum(base.zeta, 4) : "—");
    setText("st-wd-pred", base ? fmtNum(base.damped_freq_rad_s, 3) : "—");
    const m = measured;
    setText("st-zeta-meas", m && ok(m.base_zeta_logdec) ? m.base_zeta_logdec.toFixed(4) : "—");
    setText("st-wd-meas", m && ok(m.base_damped_freq_rad_s) ? m.base_damped_freq_rad_s.toFixed(3) : "—");
    const L = limitsOf(a);
    const law = (a.settings && a.settings.law) || "lew_moon";
    const usesKbd = !KBD_FREE_LAWS.has(law);
    // The Kbd the law applies here: the setting, or for `scheduled` the table's value under it.
    const kin = ok(a.kbd_in_use) ? a.kbd_in_use : kbd;
    setText("st-limit", !usesKbd ? `Kbd not used by ${LAW_LABEL[law]}` : L.here === null ? "none up to the range" : `${fmtNum(L.here, 1)} 1/s`);
    setText("st-along", `cubic ${L.cubic === null ? "—" : fmtNum(L.cubic, 1)} · circle ${L.circle === null ? "—" : fmtNum(L.circle, 1)}`);
    let margin;
    if (!a.stable) margin = "unstable now";
    else if (!usesKbd) margin = `${LAW_LABEL[law]} does not use Kbd: predicted base ζ ${base ? fmtNum(base.zeta, 4) : "—"}, stable here (ρ = ${fmtNum(a.spectral_radius, 4)})`;
    else if (!damping) margin = "damping off: Kbd has no effect";
    else if (law === "scheduled" && ok(kin) && kin > 0 && ok(a.kbd_margin)) margin = `scheduled Kbd ${fmtNum(kin, 1)} here (the Kbd setting ${gainText(kbd)} caps it): the limit here is ×${a.kbd_margin.toFixed(2)} higher`;
    else if (ok(kbd) && kbd > 0 && ok(nextEdge(a).kbd)) margin = `Kbd can rise ×${(nextEdge(a).kbd / kbd).toFixed(2)} before the next ${nextKind()}'s edge (${nextEdge(a).simulated ? "a limit cycle in simulation" : "the linear limit at its end posture"})`;
    else if (ok(a.kbd_margin)) margin = `Kbd can rise ×${a.kbd_margin.toFixed(2)} before the loop goes unstable here`;
    else if (L.here === null) margin = "stable over the whole Kbd range here";
    else margin = "Kbd 0: any Kbd below the limit is stable";
    setText("st-margin", margin);
    setText("st-rho", `ρ = ${fmtNum(a.spectral_radius, 5)}`);
    const warn = $("st-warning");
    const w = [];
    if (!a.stable) {
      const um = (a.modes || []).filter((x) => x.magnitude >= 1);
      const kinds = [...new Set(um.map((x) => KIND_LABEL[x.kind] || x.kind))].join(", ");
      w.push(`Predicted unstable${preview ? " (preview)" : ""}: ${kinds || "a mode"} outside the unit circle (ρ = ${fmtNum(a.spectral_radius, 4)}).`);
    } else if (usesKbd && damping && ok(kbd) && a.motion_ends) {
      for (const [name, end] of Object.entries(a.motion_ends)) {
        const k = end && ok(end.kbd_in_use) ? end.kbd_in_use : kbd;
        if (end && ok(end.kbd_limit) && k >= end.kbd_limit) w.push(`${law === "scheduled" ? "The scheduled Kbd" : "Kbd"} ${fmtNum(k, 1)} is past the limit ${fmtNum(end.kbd_limit, 1)} at the posture the next ${name} ends in, (${fmtNum(end.posture[0])}, ${fmtNum(end.posture[1])}) rad: that run will end in a sustained or growing oscillation.`);
        else {
          const sim = simEdge(name);
          if (sim && kbd >= sim.kbd) w.push(simText(name, kbd, sim));
        }
      }
    }
    warn.textContent = w.join(" ");
    warn.hidden = w.length === 0;
    setText("st-source", preview ? "preview (not applied)" : "current settings");
    const ends = a.motion_ends || {};
    const endText = (k) => { const e = ends[k]; return e ? `${k} → (${fmtNum(e.posture[0])}, ${fmtNum(e.posture[1])}): ${ok(e.kbd_limit) ? fmtNum(e.kbd_limit, 1) : "none"}` : `${k} —`; };
    setText("st-ends", `${endText("cubic")} · ${endText("circle")}`);
    // the slider's second mark: the limit where the next run of the current kind ends
    const traj = state.motion === "circle" ? "circle" : "cubic";
    const ne = nextEdge(a);
    hooks.setUnstableZone(L.here, ne.kbd, ne.simulated);
    if (current && hooks.holdPosture) hooks.holdPosture(current.posture);
    if (drawn.a !== a || drawn.w !== canvas.clientWidth || drawn.h !== canvas.clientHeight) {
      drawn = { a, w: canvas.clientWidth, h: canvas.clientHeight };
      draw(a);
    }
  }

  // --------------------------------------------------------------- pole plot (s-plane, upper half)
  function draw(a) {
    const dpr = window.devicePixelRatio || 1;
    const w = canvas.clientWidth || 300, h = canvas.clientHeight || 220;
    if (canvas.width !== Math.round(w * dpr)) { canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr); }
    const g = canvas.getContext("2d");
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.clearRect(0, 0, w, h);
    const sOf = (z) => { // s = ln z / T
      const r = Math.hypot(z[0], z[1]);
      if (r < 1e-9) return null;
      const dt = state.limits && ok(state.limits.dt) ? state.limits.dt : 0.002;
      return [Math.log(r) / dt, Math.atan2(z[1], z[0]) / dt];
    };
    // scale: show the slow modes; faster ones are counted, not drawn
    const wMax = 60, xMin = -70, xMax = 10;
    const pad = 28;
    const X = (re) => pad + ((re - xMin) / (xMax - xMin)) * (w - pad - 6);
    const Y = (im) => h - pad - (im / wMax) * (h - pad - 6);
    g.font = "11px system-ui, sans-serif";
    g.strokeStyle = "#d1d5db"; g.fillStyle = "#6b7280"; g.lineWidth = 1;
    // ζ rays, labelled where they leave the plot (labels that would crowd are skipped)
    let lastLabelX = Infinity;
    for (const z of [0.05, 0.2, 0.5]) {
      const ang = Math.acos(z);
      const L = 200;
      g.beginPath(); g.moveTo(X(0), Y(0)); g.lineTo(X(-L * Math.cos(ang)), Y(L * Math.sin(ang))); g.stroke();
      const lx = X(-wMax * 0.9 / Math.tan(ang));
      if (lx > X(xMin) && lastLabelX - lx > 36) { g.fillText(`ζ ${z}`, lx - 34, Y(wMax * 0.9)); lastLabelX = lx; }
    }
    // axes
    g.strokeStyle = "#9ca3af";
    g.beginPath(); g.moveTo(pad, Y(0)); g.lineTo(w - 6, Y(0)); g.stroke();
    g.strokeStyle = "#dc2626"; g.lineWidth = 1.5;
    g.beginPath(); g.moveTo(X(0), Y(0)); g.lineTo(X(0), 6); g.stroke();
    g.lineWidth = 1; g.fillStyle = "#374151";
    // the axis titles on rows of their own: "Re s" under the tick labels, "Im s" above the plot
    g.textAlign = "right"; g.textBaseline = "alphabetic";
    g.fillText("Re s [1/s]", w - 6, h - 3);
    g.textAlign = "left";
    g.fillText("Im s [rad/s]", pad + 4, 13);
    g.textAlign = "center";
    for (const re of [-60, -40, -20, 0]) g.fillText(String(re), X(re), h - pad + 12);
    g.textAlign = "left";
    for (const im of [20, 40]) g.fillText(String(im), 4, Y(im) + 4);
    // root locus, faint
    const locus = (a.locus || []);
    g.fillStyle = "rgba(107,114,128,0.35)";
    for (const p of locus) {
      for (const z of p.poles) {
        const s = sOf(z);
        if (!s || s[1] < 0 || s[0] < xMin || s[0] > xMax || s[1] > wMax) continue;
        g.fillRect(X(s[0]) - 1, Y(s[1]) - 1, 2, 2);
      }
    }
    // the base mode along the locus, as a line
    g.strokeStyle = "rgba(31,111,235,0.45)"; g.lineWidth = 2; g.beginPath();
    let started = false;
    for (const p of locus) {
      const s = p.base_mode && p.base_mode.s;
      if (!s) continue;
      if (!started) { g.moveTo(X(s[0]), Y(Math.abs(s[1]))); started = true; } else g.lineTo(X(s[0]), Y(Math.abs(s[1])));
    }
    g.stroke(); g.lineWidth = 1;
    // current poles
    let off = 0;
    for (const m of a.modes || []) {
      if (!m.s) { off++; continue; }
      const [re, im] = [m.s[0], Math.abs(m.s[1])];
      if (re < xMin || re > xMax || im > wMax) { off++; continue; }
      g.fillStyle = m.magnitude >= 1 ? "#dc2626" : (KIND_COLOUR[m.kind] || "#111827");
      g.beginPath(); g.arc(X(re), Y(im), m.kind === "base" ? 5 : 3.5, 0, 2 * Math.PI); g.fill();
      if (m.kind === "base") { g.strokeStyle = "#111827"; g.stroke(); }
    }
    g.fillStyle = "#6b7280";
    // on the bottom row, left of "Re s" (the top rows hold the ζ labels)
    if (off) g.fillText(`${off} faster mode${off > 1 ? "s" : ""} off-scale`, 4, h - 3);
    drawBaseZoom(g, a, locus, w, h);
    canvas.dataset.poles = String((a.modes || []).length - off);
    const base = a.base_mode && a.base_mode.s;
    canvas.dataset.base = base ? `${base[0].toFixed(4)},${Math.abs(base[1]).toFixed(4)}` : "";
  }

  /** Inset: the base mode's neighbourhood, where Kbd moves it (its locus as a line). */
  function drawBaseZoom(g, a, locus, w, h) {
    const base = a.base_mode && a.base_mode.s;
    if (!base) return;
    const bw = Math.min(170, w * 0.38), bh = 92, x0 = w - bw - 8, y0 = 8;
    const pts = locus.map((p) => p.base_mode && p.base_mode.s).filter(Boolean).map((s) => [s[0], Math.abs(s[1])]);
    pts.push([base[0], Math.abs(base[1])]);
    let reMin = Math.min(...pts.map((p) => p[0]), -0.05), reMax = Math.max(...pts.map((p) => p[0]), 0.05);
    let imMin = Math.min(...pts.map((p) => p[1])), imMax = Math.max(...pts.map((p) => p[1]));
    const padRe = (reMax - reMin) * 0.15 || 0.1, padIm = (imMax - imMin) * 0.15 || 0.1;
    reMin -= padRe; reMax += padRe; imMin -= padIm; imMax += padIm;
    const X = (re) => x0 + 4 + ((re - reMin) / (reMax - reMin)) * (bw - 8);
    const Y = (im) => y0 + bh - 14 - ((im - imMin) / (imMax - imMin)) * (bh - 24);
    g.fillStyle = "rgba(255,255,255,0.95)"; g.strokeStyle = "#9ca3af";
    g.fillRect(x0, y0, bw, bh); g.strokeRect(x0, y0, bw, bh);
    g.fillStyle = "#374151"; g.fillText("base mode (zoom)", x0 + 4, y0 + bh - 3);
    if (reMax > 0) { g.strokeStyle = "#dc2626"; g.beginPath(); g.moveTo(X(0), y0 + 2); g.lineTo(X(0), y0 + bh - 14); g.stroke(); }
    g.strokeStyle = "rgba(31,111,235,0.6)"; g.lineWidth = 2; g.beginPath();
    pts.slice(0, -1).forEach((p, i) => (i ? g.lineTo(X(p[0]), Y(p[1])) : g.moveTo(X(p[0]), Y(p[1]))));
    g.stroke(); g.lineWidth = 1;
    g.fillStyle = a.base_mode.magnitude >= 1 ? "#dc2626" : "#1f6feb";
    g.beginPath(); g.arc(X(base[0]), Y(Math.abs(base[1])), 4.5, 0, 2 * Math.PI); g.fill();
    g.strokeStyle = "#111827"; g.stroke();
    g.fillStyle = "#374151";
    g.fillText(`ζ ${fmtNum(a.base_mode.zeta, 3)}`, x0 + 4, y0 + 12);
  }

  // --------------------------------------------------------------- what-if previews while dragging
  async function send(patch) {
    inFlight = true; lastSent = performance.now();
    const r = await request("POST", "/api/analysis", { settings: patch, locus: "auto" });
    inFlight = false;
    if (r.ok && r.data && ANALYSIS_KEYS.every((k) => k in r.data)) { preview = r.data; render(); }
    if (queued) { const q = queued; queued = null; schedule(q); }
  }

  function schedule(patch) {
    if (inFlight) { queued = patch; return; }
    const wait = Math.max(0, PREVIEW_MIN_MS - (performance.now() - lastSent));
    clearTimeout(previewTimer);
    previewTimer = setTimeout(() => send(patch), wait);
  }

  /** Every number of `patch` inside the server's range (an out-of-range value is the controls' to report). */
  function inRange(patch) {
    const lim = state.limits;
    if (!lim) return false;
    return Object.entries(patch).every(([k, v]) => {
      const l = (lim.gains && lim.gains[k]) || (lim.config && lim.config[k]);
      const vals = Array.isArray(v) ? v : [v];
      if (!l || typeof l.min !== "number") return vals.every((x) => typeof x !== "number" || Number.isFinite(x));
      return vals.every((x) => typeof x !== "number" || (x >= l.min && x <= l.max));
    });
  }

  /** A control moved: preview the analysis with its value (not applied by us). */
  function onInput(ev) {
    const t = ev.target;
    if (!t || !t.id) return;
    const map = hooks.previewFields();
    const f = map[t.id];
    if (!f) return;
    requestAnimationFrame(() => {
      const patch = f.patch();
      if (patch && inRange(patch)) schedule(patch);
    });
  }
  document.addEventListener("input", onInput, true);
  // released: the live analysis takes over again once it arrives
  document.addEventListener("change", () => { setTimeout(() => { if (!inFlight && !queued) { preview = null; render(); } }, 800); }, true);

  return {
    onAnalysis(msg) { current = msg; if (!inFlight && !queued) preview = null; render(); },
    onEdges(msg) {
      edges = msg;
      // the lowest edge of the dashboard's motions at the live settings (Kbd aside), for the
      // tuner's apply; null while a scan runs
      state.dashboardEdges = msg && !msg.computing && msg.edges ? msg.edges : null;
      document.dispatchEvent(new CustomEvent("dashboard-edges"));
      if (current) render();
    },
    async refresh() {
      const r = await request("GET", "/api/analysis");
      if (r.ok && r.data) { current = r.data; render(); }
    },
    measured(msg) {
      if (!msg || !msg.live || !ok(msg.live.base_zeta_logdec)) return;
      const changed = !measured || measured.base_zeta_logdec !== msg.live.base_zeta_logdec || measured.base_damped_freq_rad_s !== msg.live.base_damped_freq_rad_s;
      measured = msg.live;
      if (changed) render();
    },
    /** A warning before starting `motion`, or null: Kbd past the predicted limit where it ends. */
    warningFor(motion) {
      const a = current;
      if (!a || !a.settings || !a.settings.damping) return null;
      if (!a.stable) return "The loop is predicted unstable at the current posture.";
      // The LQG laws do not use Kbd: no Kbd edge to warn of (their stability is above).
      if (KBD_FREE_LAWS.has(a.settings.law)) return null;
      const end = a.motion_ends && a.motion_ends[motion];
      const k = end && ok(end.kbd_in_use) ? end.kbd_in_use : a.settings.kbd;
      if (end && ok(end.kbd_limit) && k >= end.kbd_limit) {
        return `Before you run the ${motion}: ${a.settings.law === "scheduled" ? "the scheduled Kbd" : "Kbd"} ${gainText(k)} is past the predicted stability limit ${end.kbd_limit.toFixed(1)} at its end posture (${fmtNum(end.posture[0])}, ${fmtNum(end.posture[1])}) rad; the run will end in a sustained or growing oscillation.`;
      }
      const sim = simEdge(motion);
      if (sim && a.settings.kbd >= sim.kbd) return `Before you run ${motionWords(motion)}: ${simText(motion, a.settings.kbd, sim)}`;
      return null;
    },
  };
}
