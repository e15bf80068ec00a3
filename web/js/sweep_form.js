// sweep_form.js owns the Sweep & tune form: its fields for each mode (1-D sweep, grid, Monte Carlo, tune), the default ranges around the live values, and the POST /api/sweeps body read from it. No requests; the server's answers are shown by sweep_rejection.js and sweep_job.js.

import { currentValue, findSetting as findSettingIn, settable } from "./sweep_settings.js";
import { labelOf } from "./sweep_words.js";
import { parseNumber, readNumber, strictField } from "./number_input.js";
import { el, ok } from "./util.js";

// The Monte Carlo spreads offered, with their defaults (relative half-widths), the tuner's
// margin and rounds and the run length: the server's (`limits.studies`, declared in `study`),
// filled in once the limits arrive.
const SPREAD_NAMES = ["base_stiffness", "base_mass", "mhat", "friction_scale"];
const MODES = [["sweep", "1-D sweep"], ["grid", "Grid"], ["monte_carlo", "Monte Carlo"], ["tune", "Tune"]];

/** A labelled input in a `.sw-field`: returns [wrapper, input]. */
function field(id, label, attrs = {}, unit = "") {
  const wrap = el("div", { class: "sw-field" });
  const lab = el("label", { htmlFor: id }, label);
  if (unit) lab.append(" ", el("span", { class: "unit" }, `[${unit}]`));
  const input = el(attrs.tag || "input", { id, ...Object.fromEntries(Object.entries(attrs).filter(([k]) => k !== "tag")) });
  wrap.append(lab, input);
  return [wrap, input];
}

/**
 * Builds the form (not yet on the page: `modeRow` and `form` are to be placed by the panel).
 * Returns its elements and {mode (the current one), setMode(m), setupRanges(), body(), clearErrors(),
 * validate() (false: a field is wrong, shown on the form)}.
 */
export function createSweepForm(state) {
  let mode = "sweep";

  const modeRow = el("div", { class: "sw-modes", role: "radiogroup", "aria-label": "What to run" });
  const modeButtons = MODES.map(([m, text]) => {
    const b = el("button", { type: "button", class: "btn sw-mode", "data-mode": m, role: "radio" }, text);
    b.addEventListener("click", () => setMode(m));
    modeRow.append(b);
    return b;
  });
  const form = el("form", { class: "sw-form", id: "sweep-form", noValidate: true });

  const axes = [0, 1].map((i) => {
    const fs = el("fieldset", { class: "sw-group sw-axis", "data-axis": String(i) });
    const legend = el("legend", {}, i === 0 ? "Setting" : "Second setting");
    const [fp, param] = field(`sw-param${i}`, "setting", { tag: "select" });
    const [ff, from] = field(`sw-from${i}`, "from", { type: "number", step: "any" });
    const [ft, to] = field(`sw-to${i}`, "to", { type: "number", step: "any" });
    const [fn, steps] = field(`sw-steps${i}`, "points", { type: "number", step: "1", min: "1" });
    const unit = el("span", { class: "unit sw-axis-unit", id: `sw-unit${i}` });
    const use = el("input", { type: "checkbox", id: `sw-use${i}` });
    const useRow = el("div", { class: "sw-check" });
    useRow.append(use, el("label", { htmlFor: `sw-use${i}` }, "also search a second setting"));
    const err = el("p", { class: "error sw-field-error", id: `sw-error-axis${i}`, role: "alert", hidden: true });
    fs.append(legend);
    if (i === 1) fs.append(useRow);
    const row = el("div", { class: "sw-row" });
    row.append(fp, ff, ft, fn, unit);
    fs.append(row, err);
    param.addEventListener("change", () => defaultRange(i));
    use.addEventListener("change", showGroups);
    return { fs, param, from, to, steps, unit, use, useRow, err };
  });

  const mcFs = el("fieldset", { class: "sw-group sw-mc" });
  const mcLegend = el("legend", {}, "Monte Carlo");
  const [fN, mcN] = field("sw-mc-n", "runs", { type: "number", step: "1", min: "1", value: "32" });
  const [fSeed, seed] = field("sw-seed", "seed", { type: "number", step: "1", min: "0", value: "0" });
  const robustRow = el("div", { class: "sw-check" });
  const robust = el("input", { type: "checkbox", id: "sw-robust" });
  robustRow.append(robust, el("label", { htmlFor: "sw-robust" }, "robust: judge each point by the p95 over these plants"));
  robust.addEventListener("change", showGroups);
  const mcRow = el("div", { class: "sw-row" });
  mcRow.append(fN, fSeed);
  const spreadRow = el("div", { class: "sw-row" });
  const spreads = SPREAD_NAMES.map((name) => {
    const [w, input] = field(`sw-spread-${name}`, `±${name}`, { type: "number", step: "any", min: "0", max: "0.99" }, "fraction");
    spreadRow.append(w);
    return { name, input };
  });
  const mcErr = el("p", { class: "error sw-field-error", id: "sw-error-mc", role: "alert", hidden: true });
  const spreadHint = el("p", { class: "hint" }, "Each spread draws the setting uniformly from nominal × (1 ± F); 0 leaves it fixed.");
  mcFs.append(mcLegend, robustRow, mcRow, spreadHint, spreadRow, mcErr);

  const tuneFs = el("fieldset", { class: "sw-group sw-tune" });
  const [fObj, objective] = field("sw-objective", "minimise", { tag: "select" });
  for (const [v, t] of [["settling_time", "settling time"], ["rms_base", "RMS base motion after the move"], ["peak", "peak base excursion"]]) objective.append(el("option", { value: v }, t));
  const [fTau, maxTau] = field("sw-max-tau", "max |τ|", { type: "number", step: "any", min: "0", placeholder: "no limit" }, "N m");
  const [fMargin, margin] = field("sw-margin", "margin below the Kbd limit", { type: "number", step: "any", min: "0", max: "0.99" }, "fraction");
  const [fRounds, rounds] = field("sw-rounds", "refinement rounds", { type: "number", step: "1", min: "0" });
  const tuneErr = el("p", { class: "error sw-field-error", id: "sw-error-tune", role: "alert", hidden: true });
  const tuneRow = el("div", { class: "sw-row" });
  tuneRow.append(fObj, fTau, fMargin, fRounds);
  tuneFs.append(el("legend", {}, "Tuner"), tuneRow, tuneErr);

  const commonFs = el("fieldset", { class: "sw-group sw-common" });
  const [fDur, duration] = field("sw-duration", "run length", { type: "number", step: "any", min: "0" }, "s");
  const [fTraj, trajectory] = field("sw-trajectory", "motion", { tag: "select" });
  // Default: the dashboard's own cycle (the server's default motion set: both cubics and the
  // circle), so a recommendation holds on every motion the page runs; one motion can be picked.
  for (const [v, t] of [["", "every dashboard motion (cubic out, cubic back, circle)"], ["cubic", "only the cubic (0,0) → (1,1)"], ["circle", "only the circle"]]) trajectory.append(el("option", { value: v }, t));
  const commonErr = el("p", { class: "error sw-field-error", id: "sw-error-common", role: "alert", hidden: true });
  const commonRow = el("div", { class: "sw-row" });
  commonRow.append(fDur, fTraj);
  commonFs.append(el("legend", {}, "Each run"), commonRow, commonErr);

  const runBtn = el("button", { type: "submit", class: "btn btn-primary", id: "sw-run" }, "Run");
  const cancelBtn = el("button", { type: "button", class: "btn", id: "sw-cancel", disabled: true }, "Cancel");
  const progress = el("progress", { id: "sw-progress", max: 1, value: 0, "aria-label": "job progress" });
  const progressText = el("span", { class: "status-line", id: "sw-progress-text" }, "");
  const actions = el("div", { class: "btn-row sw-actions" });
  actions.append(runBtn, cancelBtn, progress, progressText);
  const formErr = el("p", { class: "error", id: "sweep-error", role: "alert", hidden: true });
  form.append(axes[0].fs, axes[1].fs, mcFs, tuneFs, commonFs, actions, formErr);

  const findSetting = (name) => findSettingIn(state, name);

  const round2 = (v) => Number(v.toPrecision(2));
  /** The current value's neighbourhood, inside the allowed range (Kbd: 0 … past the stability limit). */
  function defaultRange(i) {
    const a = axes[i];
    const s = findSetting(a.param.value);
    if (!s) return;
    const cur = currentValue(state, s);
    const { min, max } = s.lim;
    let lo, hi;
    if (s.name === "kbd") { lo = 0; hi = Math.max(150, ok(cur) ? 3 * cur : 0); }
    else if (ok(cur) && cur > 0) { lo = round2(cur * 0.5); hi = round2(cur * 2); }
    else { lo = min; hi = min + (max - min) / 10; }
    a.from.value = String(Math.max(min, lo));
    a.to.value = String(Math.min(max, hi));
    a.steps.value = String(mode === "sweep" ? 16 : mode === "grid" ? 5 : 9);
    if (s.name === "filter_order") { // a whole number: every order from 1 to 6
      a.from.value = String(min); a.to.value = String(Math.min(max, 6)); a.steps.value = String(Math.min(max, 6) - min + 1);
    }
    a.unit.textContent = s.lim.unit && s.lim.unit !== "-" ? `[${s.lim.unit}] · allowed ${s.lim.min}…${s.lim.max}` : `allowed ${s.lim.min}…${s.lim.max}`;
    a.from.min = a.to.min = String(min); a.from.max = a.to.max = String(max);
  }

  let optionsOf = "", defaulted = false;
  /** The server's limits or the live settings changed: the setting lists, and once the defaults. */
  let studyDefaults = false;
  function setupRanges() {
    const list = settable(state);
    if (!list.length) return;
    const st = state.limits && state.limits.studies;
    if (st && !studyDefaults) {
      studyDefaults = true;
      for (const s of spreads) s.input.value = String(st.spreads[s.name] ?? 0);
      margin.value = String(st.margin);
      rounds.value = String(st.rounds);
      rounds.max = String(st.max_rounds);
      duration.value = String(st.duration_s);
    }
    const names = list.map((s) => s.name).join();
    if (names !== optionsOf) {
      optionsOf = names;
      axes.forEach((a, i) => {
        const keep = a.param.value;
        a.param.replaceChildren(...list.map((s) => el("option", { value: s.name }, `${labelOf(s.name)}${s.lim.unit && s.lim.unit !== "-" ? ` [${s.lim.unit}]` : ""}`)));
        a.param.value = keep && list.some((s) => s.name === keep) ? keep : i === 0 ? "kbd" : "kp1";
        defaultRange(i);
      });
    }
    // the default ranges are around the live values: once those are known
    if (!defaulted && state.gains && state.config) { defaulted = true; setMode(mode); }
  }

  // ------------------------------------------------------------ modes
  function setMode(m) {
    mode = m;
    for (const b of modeButtons) {
      const on = b.dataset.mode === m;
      b.classList.toggle("btn-primary", on);
      b.setAttribute("aria-checked", on ? "true" : "false");
    }
    axes.forEach((_, i) => defaultRange(i));
    if (m === "tune" && axes[0].param.value === "kbd") { axes[0].from.value = "0"; axes[0].to.value = "200"; }
    clearErrors();
    showGroups();
  }

  function showGroups() {
    axes[0].fs.hidden = mode === "monte_carlo";
    axes[0].steps.closest(".sw-field").hidden = mode === "tune";
    axes[1].fs.hidden = !(mode === "grid" || mode === "tune");
    axes[1].useRow.hidden = mode !== "tune";
    const second = mode === "grid" || (mode === "tune" && axes[1].use.checked);
    for (const f of [axes[1].param, axes[1].from, axes[1].to, axes[1].steps]) f.closest(".sw-field").hidden = !second || (mode === "tune" && f === axes[1].steps);
    axes[1].unit.hidden = !second;
    mcFs.hidden = !(mode === "monte_carlo" || mode === "tune");
    robustRow.hidden = mode !== "tune";
    mcRow.hidden = spreadRow.hidden = spreadHint.hidden = mode === "tune" && !robust.checked;
    mcLegend.textContent = mode === "tune" ? "Robustness" : "Monte Carlo";
    tuneFs.hidden = mode !== "tune";
    runBtn.textContent = mode === "tune" ? "Tune" : "Run";
  }

  // every number field reads strictly ("4o" is an error, not 4); the form checks them before a request
  for (const input of form.querySelectorAll('input[type="number"]')) strictField(input, input.step === "1");

  // ------------------------------------------------------------ checking the fields
  const shown = (input) => !input.closest("[hidden]");
  /** Runs the job would make as the fields say (null when a count is unreadable or the tuner decides). */
  function plannedRuns() {
    const n = (input) => { const v = parseNumber(input.value); return Number.isInteger(v) && v > 0 ? v : null; };
    if (mode === "sweep") return n(axes[0].steps);
    if (mode === "grid") { const a = n(axes[0].steps), b = n(axes[1].steps); return a && b ? a * b : null; }
    if (mode === "monte_carlo") return n(mcN);
    return null;
  }

  /**
   * Checks every shown number field against the server's limits (each setting's range, the
   * study budget `limits.studies`): shows each problem by its group and returns false, or true
   * when the job may go. Nothing is sent on bad input.
   */
  function validate() {
    clearErrors();
    const st = (state.limits && state.limits.studies) || {};
    const maxRuns = ok(st.max_runs) ? st.max_runs : undefined, maxSim = ok(st.max_sim_seconds) ? st.max_sim_seconds : undefined;
    const budget = maxRuns ? `a server job makes at most ${maxRuns} runs` : "";
    const problems = new Map();
    const check = (input, errEl, label, lim, opts = {}) => {
      if (!shown(input)) return null;
      const r = readNumber(input.value, label, lim, opts);
      if (r.error) {
        input.setAttribute("aria-invalid", "true");
        problems.set(errEl, [...(problems.get(errEl) || []), r.error]);
        return undefined;
      }
      return r.value;
    };
    const fraction = { min: 0, max: 0.99 };
    axes.forEach((a, i) => {
      if (a.fs.hidden) return;
      const s = findSetting(a.param.value);
      const name = labelOf(a.param.value);
      const lim = s ? { min: s.lim.min, max: s.lim.max, unit: s.lim.unit } : null;
      const integer = a.param.value === "filter_order";
      check(a.from, a.err, `From (${name})`, lim, { integer });
      check(a.to, a.err, `To (${name})`, lim, { integer });
      check(a.steps, a.err, "Points", { min: 1, max: maxRuns, why: budget || undefined }, { integer: true });
    });
    if (mode === "grid" && !problems.size && maxRuns) {
      const runs = plannedRuns();
      if (runs > maxRuns) {
        problems.set(axes[1].err, [`Points: ${axes[0].steps.value} × ${axes[1].steps.value} = ${runs} runs is above the allowed ${maxRuns} (${budget})`]);
        for (const a of axes) a.steps.setAttribute("aria-invalid", "true");
      }
    }
    if (!mcFs.hidden) {
      check(mcN, mcErr, "Runs", { min: 1, max: maxRuns, why: budget || undefined }, { integer: true });
      check(seed, mcErr, "Seed", { min: 0, max: Number.MAX_SAFE_INTEGER }, { integer: true });
      for (const sp of spreads) check(sp.input, mcErr, `±${sp.name}`, fraction);
    }
    if (!tuneFs.hidden) {
      check(maxTau, tuneErr, "Max |τ|", { min: 0, unit: "N m" }, { optional: true });
      check(margin, tuneErr, "Margin below the Kbd limit", fraction);
      check(rounds, tuneErr, "Refinement rounds", { min: 0, max: ok(st.max_rounds) ? st.max_rounds : undefined }, { integer: true });
    }
    const runs = plannedRuns();
    // past the run count's own maximum, that is the problem to fix first
    const simMax = maxSim && !(runs > maxRuns) ? maxSim / (runs || 1) : undefined;
    const why = maxSim ? `the job budget: runs × run length ≤ ${maxSim} s${runs ? `, here ${runs} runs` : ""}` : undefined;
    const d = check(duration, commonErr, "Run length", { min: 0, max: simMax, unit: "s", why });
    if (d === 0) { problems.set(commonErr, ["Run length: give more than 0 s"]); duration.setAttribute("aria-invalid", "true"); }
    for (const [errEl, list] of problems) { errEl.textContent = list.join("; "); errEl.hidden = false; }
    return problems.size === 0;
  }

  // ------------------------------------------------------------ the request
  const num = (input) => (input.value.trim() === "" ? null : parseNumber(input.value));

  function axisOf(i, withSteps) {
    const a = axes[i];
    const o = { param: a.param.value, from: num(a.from), to: num(a.to) };
    if (withSteps) o.steps = num(a.steps);
    return o;
  }

  function body() {
    const b = { duration: num(duration) };
    if (trajectory.value) b.trajectory = trajectory.value;
    const mc = () => {
      b.monte_carlo = num(mcN);
      b.seed = num(seed);
      b.spread = Object.fromEntries(spreads.map((s) => [s.name, num(s.input)]).filter(([, v]) => v !== 0));
    };
    if (mode === "sweep") b.vary = [axisOf(0, true)];
    else if (mode === "grid") b.vary = [axisOf(0, true), axisOf(1, true)];
    else if (mode === "monte_carlo") mc();
    else {
      b.vary = axes[1].use.checked ? [axisOf(0, false), axisOf(1, false)] : [axisOf(0, false)];
      b.tune = { objective: objective.value, max_tau: num(maxTau), margin: num(margin), rounds: num(rounds) };
      if (robust.checked) mc();
    }
    return b;
  }

  // ------------------------------------------------------------ errors
  const errorEls = () => [axes[0].err, axes[1].err, mcErr, tuneErr, commonErr, formErr];
  function clearErrors() {
    for (const e of errorEls()) { e.textContent = ""; e.hidden = true; }
    for (const i of form.querySelectorAll("[aria-invalid]")) i.removeAttribute("aria-invalid");
  }

  return {
    modeRow, form, axes, mcN, seed, spreads, maxTau, margin, rounds, duration, trajectory,
    mcErr, tuneErr, commonErr, formErr, runBtn, cancelBtn, progress, progressText,
    get mode() { return mode; },
    setMode, setupRanges, body, clearErrors, validate,
  };
}
