// metrics_view.js owns the "Is this gain better?" panel: the metrics table and its tooltips, headline (verdict.js), status badge, warnings list, and the band/settling/peak markers and run window of the base chart; "settled" is the server's run status.

import { StripChart, fmt } from "./chart.js";
import { instabilityText, judgedFor, verdict } from "./verdict.js";
import { $, gainText, ok, setText } from "./util.js";

/** What each metric row means (its tooltip). */
const DEFINITIONS = {
  settling: "Settling time: from the start of the run (motion or kick) until the base last left the band of ±5 % of the run's peak |y_b|. "
    + "\"Settled\" = stayed inside that band for the hold time after the motion ended; \"in band since …\" = inside, hold not yet over.",
  peak: "Peak: the largest |y_b| since the start of the run (motion phase included).",
  rms: "RMS after motion: root mean square of y_b from the end of the motion (t_m) on.",
  freq: "Damped frequency: from the Schmitt-triggered upward zero crossings of y_b after the motion (2π·crossings/time).",
  zeta: "ζ (log decrement): from the heights of the positive lobes of y_b above the band after the motion, counted from the first upward zero crossing after t_m.",
  tipdev: "Max tip deviation: largest | ‖tip − centre‖ − R | during the circle (circle runs only).",
  track: "Max tracking error: the largest |q_d − q| of either joint over the run [mrad]. With damping on it always rises: "
    + "the arm moves on purpose to push the base back (the paper's Fig. 5). It is shown as that cost (amber), and the verdict does not count it as a failure.",
  tau: "Max |τ|: the largest joint torque magnitude of either joint over the run.",
};

/**
 * An improvement [%] as it reads best: "+12.3 %", or a factor once live and baseline differ by
 * 2× or more ("×18 lower", not "−1700.0 %"). `higherBetter`: the metric improves upwards (ζ).
 */
export function improvementText(imp, higherBetter = false) {
  const ratio = higherBetter ? 1 + imp / 100 : 1 - imp / 100; // live / baseline
  const f = (x) => (x < 10 ? x.toFixed(1) : x.toFixed(0));
  if (ratio >= 2) return `×${f(ratio)} higher`;
  if (ratio > 0 && ratio <= 0.5) return `×${f(1 / ratio)} lower`;
  return `${imp >= 0 ? "+" : "−"}${Math.abs(imp).toFixed(1)} %`;
}

const mm = (v) => (typeof v === "number" ? v * 1000 : null);

function pct(twin, live, higherBetter) {
  if (!ok(twin) || !ok(live) || twin === 0) return null;
  return higherBetter ? (100 * (live - twin)) / twin : (100 * (twin - live)) / twin;
}

/** The server says `settled` once the run has stayed inside its ±5 % band for `settled_hold_s` after the motion. */
const isSettled = (r) => r.status === "settled" && ok(r.settling_time_s);

/** Badge word for a run's server status. */
function statusWord(r) {
  switch (r.status) {
    case "settled": return "settled";
    case "running": return "ringing";
    case "not_settled": return "not settled";
    case "diverged": return "diverged";
    default: return "—";
  }
}

function settleCell(r) {
  if (r.status === "diverged") return "diverged";
  // a sustained or growing oscillation is not "in band" whatever its last zero crossing says
  const o = r.sustained_oscillation;
  if (o) return `${o.growing ? "growing" : "sustained"} oscillation`;
  if (isSettled(r)) return fmt(r.settling_time_s, 3);
  if (r.status === "not_settled") return "not settled";
  return ok(r.settling_time_s) ? `in band since ${fmt(r.settling_time_s, 3)}…` : "ringing";
}

/** Returns { render(metricsMsg), showFault(), clear(), updateWarnings() }; `baseChart` gets the band and markers. */
export function createMetricsView(state, baseChart) {
  const rows = {};
  for (const tr of document.querySelectorAll("#metrics tbody tr")) {
    rows[tr.dataset.metric] = tr.children;
    const d = DEFINITIONS[tr.dataset.metric];
    if (d) { tr.children[0].title = d; tr.children[0].classList.add("has-tip"); }
  }
  baseChart.opts.peakLabel = (v, t) => `run peak ${fmt(v, 3)} mm at t = ${t.toFixed(2)} s`;
  document.addEventListener("kbd-zone", () => updateWarnings());

  const markers = [];
  const markerPool = [
    { t: NaN, label: "motion start", color: "#52606d" },
    { t: NaN, label: "", color: "#1d4e89" },
    { t: NaN, label: "", color: "#6b7785" },
  ];

  /** `cost`: a rise is what damping pays (the arm moves to damp), shown but not marked bad. */
  function setRow(key, live, twin, imp, digits = 3, { higherBetter = false, cost = false, texts = null } = {}) {
    const cells = rows[key];
    setText(cells[1], texts ? texts[0] : ok(live) ? fmt(live, digits) : "—");
    setText(cells[2], texts ? texts[1] : ok(twin) ? fmt(twin, digits) : "—");
    if (ok(imp)) setText(cells[3], improvementText(imp, higherBetter), imp > 0.5 ? "good" : imp < -0.5 ? (cost ? "cost" : "bad") : "");
    else setText(cells[3], "—", "");
  }

  function render(m) {
    const live = m.live || {}, twin = m.twin || {}, imp = m.improvement_pct || {};
    // After a fault the server restarts an empty run at rest: keep the diverged run on screen.
    if (state.fault && live.status !== "diverged") { showFault(); return; }
    // before any motion or kick (and after a reset) the server reports an empty "running" run
    const kind = m.run || m.motion;
    if (!kind) { clear(); return; }
    state.metrics = m;
    if (ok(m.motion_start_t)) state.motionStartT = m.motion_start_t;
    const runStart = ok(m.run_start_t) ? m.run_start_t : ok(m.motion_start_t) ? m.motion_start_t : null;
    state.runKind = kind; state.runStartT = runStart;
    const status = live.status || "—";
    const liveOk = isSettled(live), twinOk = isSettled(twin);
    const unstable = instabilityText(live);
    const badge = $("metrics-status");
    const tr = ok(m.t_run_s) ? m.t_run_s : m.t_motion_s;
    const since = ok(tr) ? ` · ${tr.toFixed(1)} s since the ${kind === "kick" ? "kick" : "start"}` : "";
    setText(badge, `${kind}: live ${unstable ? "unstable" : statusWord(live)} · baseline ${statusWord(twin)}${since}`,
      `badge badge-${status === "diverged" || unstable ? "diverged" : liveOk ? "settled" : "running"}`);

    const st = liveOk && twinOk ? (ok(imp.settling_time) ? imp.settling_time : pct(twin.settling_time_s, live.settling_time_s, false)) : null;
    setRow("settling", null, null, st, 3, { texts: [settleCell(live), settleCell(twin)] });
    const sc = rows.settling;
    sc[1].classList.toggle("pending", !liveOk); sc[2].classList.toggle("pending", !twinOk);
    setRow("peak", mm(live.peak_base_excursion_m), mm(twin.peak_base_excursion_m),
      ok(imp.peak) ? imp.peak : pct(twin.peak_base_excursion_m, live.peak_base_excursion_m, false));
    setRow("rms", mm(live.rms_base_after_motion_m), mm(twin.rms_base_after_motion_m),
      ok(imp.rms_base) ? imp.rms_base : pct(twin.rms_base_after_motion_m, live.rms_base_after_motion_m, false));
    setRow("freq", live.base_damped_freq_rad_s, twin.base_damped_freq_rad_s, null);
    setRow("zeta", live.base_zeta_logdec, twin.base_zeta_logdec, pct(twin.base_zeta_logdec, live.base_zeta_logdec, true), 3, { higherBetter: true });
    setRow("tipdev", mm(live.max_tip_dev_from_circle_m), mm(twin.max_tip_dev_from_circle_m),
      pct(twin.max_tip_dev_from_circle_m, live.max_tip_dev_from_circle_m, false));
    const trackOf = (r) => (Array.isArray(r.max_track_err_rad) ? Math.max(...r.max_track_err_rad) : null);
    setRow("track", mm(trackOf(live)), mm(trackOf(twin)), pct(trackOf(twin), trackOf(live), false), 3, { cost: true });
    setRow("tau", live.max_abs_tau_Nm, twin.max_abs_tau_Nm, pct(twin.max_abs_tau_Nm, live.max_abs_tau_Nm, false));

    const h = $("headline");
    const tm = ok(m.t_run_s) ? m.t_run_s : ok(m.t_motion_s) ? m.t_motion_s : null;
    const hold = state.limits && ok(state.limits.settled_hold_s) ? ` for ${fmt(state.limits.settled_hold_s, 3)} s` : "";
    const v = verdict(m, { settled: isSettled, status: statusWord, hold });
    // the verdict is for the gains the run started with, which may not be the ones set now
    const judged = judgedFor(state.runGains, state.gains, state.config ? state.config.law : undefined);
    setText(h, judged ? `${v.text}${judged.text}` : v.text, `headline ${judged && judged.changed.length ? "stale" : v.cls}`);
    const label = judged ? judged.label : "";
    if (h.dataset.judged !== label) h.dataset.judged = label;

    // band + settling markers on the base chart (settling times are relative to the motion start)
    baseChart.setBand(ok(live.band_m) && live.band_m > 0 ? live.band_m * 1000 : null);
    let t0 = runStart;
    if (t0 === null && tm !== null && Number.isFinite(state.lastT)) t0 = state.lastT - tm;
    StripChart.setRunStart(t0);
    markers.length = 0;
    if (t0 !== null) {
      markerPool[0].t = t0; markerPool[0].label = kind === "kick" ? "kick" : "motion start"; markers.push(markerPool[0]);
      if (liveOk) {
        markerPool[1].t = t0 + live.settling_time_s; markerPool[1].label = `live settled +${fmt(live.settling_time_s, 3)} s`;
        markers.push(markerPool[1]);
      }
      if (twinOk) {
        markerPool[2].t = t0 + twin.settling_time_s; markerPool[2].label = `baseline settled +${fmt(twin.settling_time_s, 3)} s`;
        markers.push(markerPool[2]);
      }
    }
    baseChart.setMarkers(markers);
    updateWarnings();
  }

  function showFault() {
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

  function clear() {
    state.metrics = null;
    state.runKind = null; state.runStartT = null;
    StripChart.setRunStart(null);
    for (const key of Object.keys(rows)) setRow(key, null, null, null);
    rows.settling[1].classList.remove("pending"); rows.settling[2].classList.remove("pending");
    // the server reports an empty run 4 times a second while nothing runs: rewrite nothing then
    setText($("metrics-status"), "no run yet", "badge");
    setText($("headline"), "Start a run to compare against the damping-off baseline.", "headline neutral");
    markers.length = 0; baseChart.setMarkers(markers); baseChart.setBand(null);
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
    const unstable = m && m.live ? instabilityText(m.live) : null;
    if (unstable) w.push(`The live run is ${unstable}: lower Kbd (or the gain you raised)`);
    const g = state.gains, cfg = state.config;
    if (g && cfg) {
      const zone = state.kbdZone || {};
      const here = ok(zone.here) ? zone.here : null, along = ok(zone.along) ? zone.along : null;
      if (g.damping && cfg.damping_sign !== "paper") {
        if (here !== null && g.kbd > here) w.push(`Kbd = ${gainText(g.kbd)} 1/s is past the stability limit ≈ ${fmt(here, 4)} here: expect a growing oscillation`);
        if (along !== null && g.kbd > along && along !== here) w.push(zone.alongSimulated
          ? `Kbd = ${gainText(g.kbd)} 1/s is above ${fmt(along, 4)}, where the next motion ends in a limit cycle in simulation`
          : `Kbd = ${gainText(g.kbd)} 1/s is past the stability limit ≈ ${fmt(along, 4)} at the next motion's end posture: the next motion will end in a growing oscillation`);
      }
      for (const [key, name, what] of [["kp", "Kp", "no position feedback: the joint sags and does not track"], ["kd", "Kd", "no joint damping: expect the joint to ring"]]) {
        (g[key] || []).forEach((v, j) => { if (v === 0) w.push(`${name}${j + 1} = 0: ${what}`); });
      }
      if (cfg.tde === "raw") w.push("tde = raw (paper literal) is active: expect divergence within ~1 s");
      if (cfg.damping_sign === "paper" && g.damping) w.push("damping_sign = paper is active: active damping removes damping here (unstable past Kbd ≈ 68)");
      if (!g.damping) w.push("active damping is off: the live run equals the baseline, Kbd is ignored");
    }
    const key = w.join("\n");
    if (key === lastWarnings) return;
    lastWarnings = key;
    const ul = $("warnings");
    ul.textContent = "";
    for (const text of w) { const li = document.createElement("li"); li.textContent = text; ul.appendChild(li); }
  }

  return { render, showFault, clear, updateWarnings };
}
