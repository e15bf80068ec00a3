// run_panel.js owns the Run card and the fault banner: motion/reset/pause/step/kick buttons and their enabled state, the run status line, step/impulse ranges from the server's limits, the settings a fault ran with and "reset to defaults".

import { api, CONFIG_KEYS, GAINS_KEYS } from "./protocol.js";
import { fmt } from "./chart.js";
import { readNumber, strictField } from "./number_input.js";
import { $, gainText, ok, sameValue, showError } from "./util.js";

const GAIN_LABELS = { kp: "Kp", kd: "Kd", kbd: "Kbd", mhat: "mhat" };

/**
 * The settings in `s` that differ from `limits.defaults`, each as "Kp1 = 500 N m/rad"; a Kbd past
 * `kbdLimit` [1/s] says so.
 */
export function settingsDiff(s, limits, kbdLimit) {
  const out = [];
  if (!s || !limits) return out;
  const d = limits.defaults;
  for (const key of [...GAINS_KEYS, ...CONFIG_KEYS]) {
    if (!(key in s) || sameValue(s[key], d[key])) continue;
    const lim = limits.gains[key] || limits.config[key];
    const unit = lim && lim.unit && lim.unit !== "-" ? ` ${lim.unit}` : "";
    const name = GAIN_LABELS[key] || key;
    const one = (v) => (v === null ? "off" : typeof v === "number" ? gainText(v) : String(v));
    if (Array.isArray(s[key])) {
      s[key].forEach((v, j) => { if (!Array.isArray(d[key]) || v !== d[key][j]) out.push(`${name}${j + 1} = ${one(v)}${unit}`); });
    } else {
      const past = key === "kbd" && s.damping && ok(kbdLimit) && s.kbd > kbdLimit ? ` (past ≈ ${fmt(kbdLimit, 4)})` : "";
      out.push(`${name} = ${one(s[key])}${typeof s[key] === "number" ? unit : ""}${past}`);
    }
  }
  return out;
}

/**
 * hooks.setPath(motion) draws a motion's reference path; hooks.showFaultMetrics() puts the metrics
 * panel in its diverged state; hooks.setControlsEnabled(on) enables the gain/config inputs.
 * Returns { setupRanges, updateButtons, updateStatus, setFault, showKick, setHold }.
 */
const round2 = (x) => String(Number(x.toFixed(2)));

export function createRunPanel(state, hooks) {
  const runError = $("run-error");

  async function act(promise) {
    const r = await promise;
    showError(runError, null, r.ok ? "" : r.error);
    return r;
  }

  for (const motion of ["cubic", "circle"]) {
    $(`btn-${motion}`).addEventListener("click", async () => {
      const r = await act(api.motion(motion));
      if (r.ok) { state.motion = motion; hooks.setPath(motion); updateStatus(); }
    });
  }
  const doReset = async () => { await act(api.reset()); };
  $("btn-reset").addEventListener("click", doReset);
  $("fault-reset").addEventListener("click", doReset);
  // the fault's cause may still be set after a plain Reset: offer the server's defaults
  const resetDefaults = document.createElement("button");
  resetDefaults.type = "button"; resetDefaults.id = "fault-reset-defaults"; resetDefaults.className = "btn btn-light";
  resetDefaults.textContent = "Reset to defaults";
  resetDefaults.title = "Every gain and config field back to the server's defaults, then Reset";
  $("fault-reset").after(resetDefaults);
  resetDefaults.addEventListener("click", async () => {
    if (!state.limits) return;
    const d = state.limits.defaults, gains = {}, config = {};
    for (const k of GAINS_KEYS) if (k in d) gains[k] = d[k];
    for (const k of CONFIG_KEYS) if (k in d) config[k] = d[k];
    const r = await act(api.patchConfig(config));
    if (!r.ok) return;
    if (!(await act(api.patchGains(gains))).ok) return;
    await act(api.reset());
  });
  $("btn-pause").addEventListener("click", async () => {
    const r = await act(state.paused ? api.resume() : api.pause());
    if (r.ok && r.data && typeof r.data.paused === "boolean") { state.paused = r.data.paused; updateButtons(); }
  });
  // a typed value goes only when it reads strictly and is inside the server's range ("4o" is not 4)
  const stepField = $("step-ticks"), kickField = $("kick-impulse");
  strictField(stepField, true); strictField(kickField);
  /** The field's value, or null after showing why it can't go. */
  function fieldValue(input, errEl, label, lim, integer) {
    const r = readNumber(input.value, label, lim ? { min: lim.min, max: lim.max, unit: lim.unit } : null, { integer });
    showError(errEl, input, r.error || "");
    return r.error ? null : r.value;
  }
  const readStep = () => fieldValue(stepField, $("step-ticks-error"), "Step ticks", state.limits && state.limits.step_ticks, true);
  const readKick = () => fieldValue(kickField, $("kick-impulse-error"), "Kick impulse", state.limits && state.limits.impulse_ns, false);
  $("btn-step").addEventListener("click", () => { const n = readStep(); if (n !== null) act(api.step(n)); });
  $("btn-kick").addEventListener("click", () => { const v = readKick(); if (v !== null) act(api.kick(v)); });
  for (const [input, read, btn] of [[stepField, readStep, "btn-step"], [kickField, readKick, "btn-kick"]]) {
    input.addEventListener("change", read);
    input.addEventListener("keydown", (e) => { if (e.key === "Enter") { e.preventDefault(); if (read() !== null) $(btn).click(); } });
  }

  /** Step/impulse ranges and the tick length from `state.limits`. */
  function setupRanges() {
    const { impulse_ns: imp, step_ticks: st, dt } = state.limits;
    const k = $("kick-impulse"), n = $("step-ticks");
    if (imp) { k.min = imp.min; k.max = imp.max; k.title = `${imp.min}…${imp.max} N s; the sign is the direction`; }
    if (st) { n.min = st.min; n.max = st.max; n.title = `${st.min}…${st.max} ticks`; }
    $("step-dt").textContent = ok(dt) ? `× ${fmt(dt * 1000, 4)} ms` : "× tick";
  }

  /** What the page can do now: nothing until connected with the server's limits, gains and config. */
  function updateButtons() {
    const on = state.connected && !!state.limits && !!state.gains && !!state.config, f = !!state.fault;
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
    $("kick-impulse").disabled = !on || f;
    hooks.setControlsEnabled(on);
    updateStatus();
  }

  function updateStatus() {
    const parts = [];
    if (!state.connected) parts.push("connecting…");
    else if (!state.limits) parts.push("waiting for the server's limits…");
    else {
      parts.push(state.motion ? `motion: ${state.motion}${state.motionRunning ? " (moving)" : ""}` : "no motion yet");
      if (state.motionStartT !== null) parts.push(`started at t = ${state.motionStartT.toFixed(2)} s`);
      const k = state.lastKick;
      if (state.runKind === "kick" && k && ok(k.t) && !(state.motionStartT !== null && state.motionStartT > k.t)) {
        parts.push(`kick ${fmt(k.impulse_ns, 3)} N s at t = ${k.t.toFixed(2)} s: comparing live vs baseline from there`);
      }
      if (state.paused) parts.push("paused");
    }
    $("run-status").textContent = parts.join(" · ");
  }

  /** A kick starts a comparison (the server restarts both metric runs there). */
  function showKick(ev) {
    state.lastKick = { impulse_ns: ev.impulse_ns, t: ev.t };
    state.runKind = "kick"; state.runStartT = ok(ev.t) ? ev.t : null;
    updateStatus();
  }

  function setFault(f) {
    state.fault = f || null;
    const b = $("fault-banner");
    if (state.fault) {
      const f = state.fault;
      const t = Number.isFinite(f.t) ? f.t.toFixed(3) : "?";
      const into = Number.isFinite(f.t) && state.motionStartT !== null && f.t >= state.motionStartT
        ? ` (${(f.t - state.motionStartT).toFixed(3)} s into the ${state.motion || "motion"})` : "";
      // A fault carries every setting, flat (protocol.md: Fault = {t, reason, settings}).
      const zone = state.kbdZone || {};
      const kbdLimit = [zone.here, zone.along].filter(ok).reduce((a, x) => Math.min(a, x), Infinity);
      const diff = settingsDiff(f.settings, state.limits, Number.isFinite(kbdLimit) ? kbdLimit : null);
      hooks.showFaultMetrics();
      $("fault-text").textContent = `Run diverged at t = ${t} s${into}: ${f.reason || "unknown reason"}. `
        + (diff.length ? `It ran with ${diff.join(", ")} (all else at the defaults). ` : "It ran with the default settings. ")
        + "The plant was put back to rest and the charts keep the diverged run. "
        + (diff.length ? "Reset keeps these settings — the cause is still set and may diverge again; Reset to defaults clears them." : "Reset to run again.");
      $("fault-reset-defaults").hidden = diff.length === 0;
      b.hidden = false;
    } else b.hidden = true;
    updateButtons();
  }

  /**
   * The cubic button says where the next cubic goes from the hold posture `q` [rad] (the server's
   * rule, closed_loop::next_trajectory): back from (1, 1) to (0, 0), else to (1, 1), with a
   * transfer cubic to (0, 0) first when the arm holds elsewhere.
   */
  function setHold(q) {
    if (!Array.isArray(q) || !q.every(ok)) return;
    const at = (a, b) => Math.abs(q[0] - a) < 1e-3 && Math.abs(q[1] - b) < 1e-3;
    const p = `(${q.map((x) => round2(x)).join(", ")})`;
    const text = at(1, 1) ? "Joint-space cubic from the hold (1, 1) back to (0, 0) in 1 s"
      : at(0, 0) ? "Joint-space cubic from the hold (0, 0) to (1, 1) in 1 s"
      : `From the hold ${p}: a transfer cubic to (0, 0), then the joint-space cubic (0, 0) → (1, 1) in 1 s`;
    const b = $("btn-cubic");
    if (b.title !== text) b.title = text;
  }

  return { setupRanges, updateButtons, updateStatus, setFault, showKick, setHold };
}
