// run_panel.js owns the Run card and the fault banner: motion/reset/pause/step/kick buttons and their enabled state, the run status line, step/impulse ranges from the server's limits.

import { api, kbdStabilityLimit } from "./protocol.js";
import { fmt } from "./chart.js";
import { $, ok, showError } from "./util.js";

/**
 * hooks.setPath(motion) draws a motion's reference path; hooks.showFaultMetrics() puts the metrics
 * panel in its diverged state; hooks.setControlsEnabled(on) enables the gain/config inputs.
 * Returns { setupRanges, updateButtons, updateStatus, setFault, showKick }.
 */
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
  $("btn-pause").addEventListener("click", async () => {
    const r = await act(state.paused ? api.resume() : api.pause());
    if (r.ok && r.data && typeof r.data.paused === "boolean") { state.paused = r.data.paused; updateButtons(); }
  });
  $("btn-step").addEventListener("click", () => act(api.step(Math.round(Number($("step-ticks").value) || 1))));
  $("btn-kick").addEventListener("click", () => act(api.kick(Number($("kick-impulse").value) || 0)));

  /** Step/impulse ranges and the tick length from `state.limits`. */
  function setupRanges() {
    const { impulse_ns: imp, step_ticks: st, dt } = state.limits;
    const k = $("kick-impulse"), n = $("step-ticks");
    if (imp) { k.min = imp.min; k.max = imp.max; k.step = imp.step || 0.01; }
    if (st) { n.min = st.min; n.max = st.max; n.step = st.step || 1; }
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
      if (state.paused) parts.push("paused");
    }
    $("run-status").textContent = parts.join(" · ");
  }

  function showKick(ev) {
    $("run-status").textContent = `kick ${fmt(ev.impulse_ns, 3)} N s at t = ${ok(ev.t) ? ev.t.toFixed(2) : "?"} s`;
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
      const cfg = f.settings || {}, g = f.settings || {};
      const culprits = [];
      if (cfg.tde === "raw") culprits.push("tde = raw");
      if (cfg.damping_sign === "paper") culprits.push("damping_sign = paper");
      const stab = kbdStabilityLimit(state.limits);
      if (g.damping && ok(g.kbd) && stab !== null && g.kbd > stab) culprits.push(`Kbd = ${g.kbd} 1/s > ≈${stab}`);
      hooks.showFaultMetrics();
      $("fault-text").textContent = `Run diverged at t = ${t} s${into}: ${f.reason || "unknown reason"}`
        + `${culprits.length ? ` [${culprits.join(", ")}]` : ""}. The plant was put back to rest and the charts keep the diverged run; Reset to run again.`;
      b.hidden = false;
    } else b.hidden = true;
    updateButtons();
  }

  return { setupRanges, updateButtons, updateStatus, setFault, showKick };
}
