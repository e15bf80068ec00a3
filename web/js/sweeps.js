// sweeps.js owns the Sweep & tune panel: the form (1-D sweep, grid, Monte Carlo, tune) posted to POST /api/sweeps, following the job (stream `sweep` frames, GET /api/sweeps/{id}?since=, DELETE to cancel), showing its results as they arrive (plots in sweep_plots.js), the tuner's answer, and the server's job list to show an earlier job again. What a setting name means on the live loop (and applying it) is sweep_settings.js's.

import { request, SWEEP_JOB_KEYS } from "./protocol.js";
import { applySettings, currentValue, findSetting as findSettingIn, settable } from "./sweep_settings.js";
import { $, el, ok } from "./util.js";
import { METRICS, axisValue, drawHeatmap, drawHistogram, drawLine, fmtValue, metricLabel, valueOf, verdictOf } from "./sweep_plots.js";

const POLL_MS = 500;       // fallback poll while a job of ours runs (the stream says when there is news)
const SPREADS = [          // the Monte Carlo spreads offered, with their defaults (relative half-widths)
  ["base_stiffness", 0.2], ["base_mass", 0.1], ["mhat", 0.3], ["friction_scale", 0.5],
];
const MODES = [["sweep", "1-D sweep"], ["grid", "Grid"], ["monte_carlo", "Monte Carlo"], ["tune", "Tune"]];
const LABELS = { kbd: "Kbd", kp1: "Kp1", kp2: "Kp2", kd1: "Kd1", kd2: "Kd2" };
const STABILITY_WORDS = { stable: "stable", growing: "unstable (growing)", sustained: "unstable (sustained oscillation)", diverged: "diverged", undetermined: "undetermined (too short to judge)" };

const labelOf = (name) => LABELS[name] || name;
const pct = (f) => (ok(f) ? `${Math.round(f * 1000) / 10} %` : "—");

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
 * Mounts the panel into `#sweeps-panel`. hooks: gainsAccepted(g), configAccepted(config, reset)
 * (the server's answers to an apply, as the other views store them).
 * Returns {onProgress(msg), setupRanges()}.
 */
export function createSweeps(state, hooks) {
  const root = $("sweeps-panel");
  let mode = "sweep";
  let job = null;          // {id, kind, status, progress, body, results: [], mode, selected}
  let fetching = false, again = false, pollTimer = 0;
  let hits = [];           // what a click on the plot is matched against

  // ------------------------------------------------------------ the form
  const badge = el("span", { class: "badge", id: "sweep-badge" }, "idle");
  const head = el("div", { class: "metrics-head" });
  head.append(el("h2", { id: "sweeps-title" }, "Sweep & tune"), badge);
  const intro = el("p", { class: "hint" }, "Headless runs of the same experiment over a range of settings, on spare CPU (the live loop keeps its priority). Pick a point to apply it to the live loop.");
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
  const spreads = SPREADS.map(([name, f]) => {
    const [w, input] = field(`sw-spread-${name}`, `±${name}`, { type: "number", step: "any", min: "0", max: "0.99", value: String(f) }, "fraction");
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
  const [fMargin, margin] = field("sw-margin", "margin below the Kbd limit", { type: "number", step: "any", min: "0", max: "0.99", value: "0.2" }, "fraction");
  const [fRounds, rounds] = field("sw-rounds", "refinement rounds", { type: "number", step: "1", min: "0", value: "2" });
  const tuneErr = el("p", { class: "error sw-field-error", id: "sw-error-tune", role: "alert", hidden: true });
  const tuneRow = el("div", { class: "sw-row" });
  tuneRow.append(fObj, fTau, fMargin, fRounds);
  tuneFs.append(el("legend", {}, "Tuner"), tuneRow, tuneErr);

  const commonFs = el("fieldset", { class: "sw-group sw-common" });
  const [fDur, duration] = field("sw-duration", "run length", { type: "number", step: "any", min: "0", value: "20" }, "s");
  const [fTraj, trajectory] = field("sw-trajectory", "motion", { tag: "select" });
  for (const [v, t] of [["cubic", "cubic (0,0) → (1,1)"], ["circle", "circle"]]) trajectory.append(el("option", { value: v }, t));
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

  // ------------------------------------------------------------ the results
  const out = el("div", { class: "sw-out", id: "sw-out", hidden: true });
  const seriesRow = el("div", { class: "inline-field sw-series" });
  const series = el("select", { id: "sw-series", "aria-label": "what to plot" });
  for (const k of Object.keys(METRICS)) series.append(el("option", { value: k }, metricLabel(k)));
  seriesRow.append(el("label", { htmlFor: "sw-series" }, "plot"), series);
  series.addEventListener("change", render);
  const canvas = el("canvas", { id: "sweep-plot", class: "sw-plot", role: "img", "aria-label": "sweep results" });
  const legend = el("p", { class: "hint sw-legend", id: "sw-legend" });
  const summary = el("div", { class: "sw-summary", id: "sw-summary" });
  const selection = el("div", { class: "sw-selection", id: "sw-selection", hidden: true });
  const prevBtn = el("button", { type: "button", class: "btn btn-small", id: "sw-prev", title: "previous point", "aria-label": "previous point" }, "◀");
  const nextBtn = el("button", { type: "button", class: "btn btn-small", id: "sw-next", title: "next point", "aria-label": "next point" }, "▶");
  const selText = el("span", { id: "sw-selected" });
  const applyBtn = el("button", { type: "button", class: "btn btn-primary btn-small", id: "sw-apply" }, "apply");
  selection.append(prevBtn, nextBtn, selText, applyBtn);
  prevBtn.addEventListener("click", () => step(-1));
  nextBtn.addEventListener("click", () => step(1));
  applyBtn.addEventListener("click", () => { const r = selectedRow(); if (r) applyValues(r.vary, `point ${r.index}`); });

  const tuneBox = el("div", { class: "sw-tune-result", id: "sw-tune-result", hidden: true });
  const explanation = el("p", { class: "headline sw-explanation", id: "sw-explanation" });
  const tuneFacts = el("dl", { class: "sw-facts", id: "sw-tune-facts" });
  const tuneApply = el("button", { type: "button", class: "btn btn-primary", id: "sw-tune-apply" }, "apply the tuned values");
  tuneApply.addEventListener("click", () => { const t = job && job.body && job.body.tune; if (t && t.best) applyValues(t.best, "the tuned values"); });
  tuneBox.append(explanation, tuneFacts, tuneApply);
  const message = el("p", { class: "status-line", id: "sw-message", "aria-live": "polite" });
  out.append(seriesRow, canvas, legend, summary, selection, tuneBox);
  const jobsBox = el("details", { class: "sw-jobs", id: "sw-jobs" });
  const jobsList = el("ul", { class: "sw-job-list", id: "sw-job-list" });
  jobsBox.append(el("summary", {}, "Jobs on the server"), jobsList);
  jobsBox.addEventListener("toggle", () => { if (jobsBox.open) refreshJobs(); });
  root.append(head, intro, modeRow, form, message, out, jobsBox);

  /** The drawn result under a mouse event (a cell, or the point within 14 px), or null. */
  function hitAt(ev) {
    const r = canvas.getBoundingClientRect();
    const x = ev.clientX - r.left, y = ev.clientY - r.top;
    let best = null, bestD = Infinity;
    for (const h of hits) {
      const d = h.w ? (x >= h.x && x < h.x + h.w && y >= h.y && y < h.y + h.h ? 0 : Infinity) : Math.hypot(h.x - x, h.y - y);
      if (d < bestD) { best = h; bestD = d; }
    }
    return best && bestD <= 14 ? best : null;
  }
  canvas.addEventListener("click", (ev) => { const h = hitAt(ev); if (h) { job.selected = h.row.index; render(); } });
  // hover: the values as the tooltip (a click picks the point for "apply")
  canvas.addEventListener("mousemove", (ev) => { const h = hitAt(ev); canvas.title = h ? describe(h.row) : ""; });
  window.addEventListener("resize", () => { if (job) render(); });

  // ------------------------------------------------------------ settable names, default ranges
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
  function setupRanges() {
    const list = settable(state);
    if (!list.length) return;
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

  // ------------------------------------------------------------ the request
  const num = (input) => (input.value.trim() === "" ? null : Number(input.value));

  function axisOf(i, withSteps) {
    const a = axes[i];
    const o = { param: a.param.value, from: num(a.from), to: num(a.to) };
    if (withSteps) o.steps = num(a.steps);
    return o;
  }

  function body() {
    const b = { duration: num(duration), trajectory: trajectory.value };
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

  // ------------------------------------------------------------ errors in the user's terms
  const errorEls = () => [axes[0].err, axes[1].err, mcErr, tuneErr, commonErr, formErr];
  function clearErrors() {
    for (const e of errorEls()) { e.textContent = ""; e.hidden = true; }
    for (const i of form.querySelectorAll("[aria-invalid]")) i.removeAttribute("aria-invalid");
  }

  /** Where the server's `field` is on the form: [error element, inputs, a label for the message]. */
  function placeOf(fieldName, text) {
    const m = /^vary(?:\[(\d)\])?(?:\.(\w+))?/.exec(fieldName || "");
    if (m) {
      let i = m[1] !== undefined ? Number(m[1]) : axes.findIndex((a, k) => !a.fs.hidden && text.startsWith(`${a.param.value} `) && k >= 0);
      if (!(i >= 0)) i = 0;
      const a = axes[i];
      // "kbd = 5000: … out of range": the end that holds the value, else both
      const said = /=\s*(-?[\d.eE+-]+)/.exec(text);
      const ends = [a.from, a.to].filter((x) => said && x.value.trim() !== "" && Number(x.value) === Number(said[1]));
      const which = { param: [a.param], from: [a.from], to: [a.to], steps: [a.steps] }[m[2]] || (ends.length ? ends : [a.from, a.to]);
      const where = i === 0 ? (mode === "grid" || (mode === "tune" && axes[1].use.checked) ? "First setting" : "Setting") : "Second setting";
      return [a.err, which, `${where} (${labelOf(a.param.value)})`];
    }
    if (fieldName === "monte_carlo") return [mcErr, [mcN], "Runs"];
    if (fieldName === "seed") return [mcErr, [seed], "Seed"];
    if (fieldName === "spread") {
      const s = spreads.find((x) => text.includes(`spread.${x.name}`));
      return [mcErr, s ? [s.input] : spreads.map((x) => x.input), "Spread"];
    }
    if (fieldName === "tune.margin") return [tuneErr, [margin], "Margin"];
    if (fieldName === "tune.max_tau") return [tuneErr, [maxTau], "Max |τ|"];
    if (fieldName === "tune.rounds") return [tuneErr, [rounds], "Rounds"];
    if (fieldName && fieldName.startsWith("tune")) return [tuneErr, [], "Tuner"];
    if (fieldName === "duration") return [commonErr, [duration], "Run length"];
    if (fieldName === "trajectory") return [commonErr, [trajectory], "Motion"];
    return [formErr, [], ""];
  }

  /** "to = 5000 1/s is outside 0 … 1000 1/s; " for a range end the limits reject (the server names a grid point, not the end typed). */
  function rangeWords(fieldName, inputs) {
    if (!/^vary/.test(fieldName || "")) return "";
    const a = axes.find((x) => inputs.includes(x.from) || inputs.includes(x.to));
    const s = a && findSetting(a.param.value);
    if (!s) return "";
    const u = s.lim.unit && s.lim.unit !== "-" ? ` ${s.lim.unit}` : "";
    const outside = [["from", a.from], ["to", a.to]].filter(([, x]) => x.value.trim() !== "" && !(Number(x.value) >= s.lim.min && Number(x.value) <= s.lim.max));
    if (!outside.length) return "";
    for (const x of [a.from, a.to]) x.removeAttribute("aria-invalid");
    for (const [, x] of outside) x.setAttribute("aria-invalid", "true");
    inputs.splice(0, inputs.length, ...outside.map(([, x]) => x));
    return `${outside.map(([n, x]) => `${n} = ${x.value}${u}`).join(" and ")} is outside the allowed ${s.lim.min} … ${s.lim.max}${u}. Server: `;
  }

  function showRejection(r) {
    clearErrors();
    if (r.status === 429) {
      formErr.textContent = "The job queue is full: other jobs are waiting behind the running one. Wait for one to finish (or cancel one in the job list below), then run again.";
      formErr.hidden = false;
      return;
    }
    const d = r.data || {};
    const text = typeof d.error === "string" ? d.error : r.error;
    const [errEl, inputs, what] = placeOf(d.field, text);
    const allowed = d.allowed && !/allowed/.test(text) && !/^\d…\d of \{/.test(d.allowed) ? ` (allowed: ${d.allowed})` : "";
    errEl.textContent = `${what ? `${what}: ` : ""}${rangeWords(d.field, inputs)}${text}${allowed}`;
    errEl.hidden = false;
    for (const i of inputs) i.setAttribute("aria-invalid", "true");
  }

  // ------------------------------------------------------------ running a job
  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    clearErrors();
    runBtn.disabled = true;
    const r = await request("POST", "/api/sweeps", body());
    runBtn.disabled = false;
    if (!r.ok || !r.data) { showRejection(r); updateButtons(); return; }
    job = { id: r.data.id, kind: r.data.kind, status: r.data.status, progress: { done: 0, total: r.data.total }, body: null, results: [], mode, selected: null };
    message.textContent = `Job ${job.id} ${job.status}: ${r.data.total} run${r.data.total === 1 ? "" : "s"}${job.kind === "tune" ? " at most" : ""}.`;
    out.hidden = false;
    render();
    updateProgress();
    fetchNow();
  });

  cancelBtn.addEventListener("click", async () => {
    if (!job) return;
    const r = await request("DELETE", `/api/sweeps/${job.id}`);
    if (!r.ok) message.textContent = `Could not cancel job ${job.id}: ${r.error}`;
    fetchNow();
  });

  const isFinal = (s) => s === "done" || s === "cancelled" || s === "failed";

  function updateButtons() {
    const running = job && !isFinal(job.status);
    cancelBtn.disabled = !running;
  }

  function updateProgress() {
    if (!job) return;
    const { done, total } = job.progress;
    progress.max = Math.max(1, total); progress.value = Math.min(done, total);
    progressText.textContent = `${done} / ${total} runs · ${job.status}`;
    badge.textContent = `job ${job.id}: ${job.status}`;
    badge.className = `badge ${job.status === "done" ? "badge-settled" : job.status === "failed" ? "badge-diverged" : isFinal(job.status) ? "" : "badge-running"}`;
    updateButtons();
  }

  /** Reads the job's news: new results since the ones we hold, status, summary, tuner answer. */
  async function fetchNow() {
    if (!job) return;
    if (fetching) { again = true; return; }
    fetching = true;
    const me = job;
    const r = await request("GET", `/api/sweeps/${me.id}?since=${me.results.length}`);
    fetching = false;
    if (me !== job) { if (again) { again = false; fetchNow(); } return; }
    if (r.ok && r.data && SWEEP_JOB_KEYS.every((k) => k in r.data)) {
      const b = r.data;
      const fresh = b.results.slice(Math.max(0, me.results.length - b.results_from));
      me.results.push(...fresh);
      me.body = b; me.status = b.status; me.progress = b.progress;
      if (isFinal(b.status)) {
        refreshJobsSoon();
        if (me.selected === null && b.summary && b.summary.best) me.selected = b.summary.best.index;
        message.textContent = b.status === "done" ? `Job ${me.id} done in ${fmtValue(b.elapsed_s, 1)} s${b.notebook_id ? ` (study ${b.notebook_id} in the notebook)` : ""}.`
          : b.status === "failed" ? `Job ${me.id} failed: ${b.error || "unknown error"}` : `Job ${me.id} cancelled after ${b.progress.done} runs.`;
      }
      updateProgress();
      render();
    } else if (!r.ok) message.textContent = `Could not read job ${me.id}: ${r.error}`;
    clearTimeout(pollTimer);
    if (again) { again = false; fetchNow(); return; }
    if (!isFinal(me.status)) pollTimer = setTimeout(fetchNow, POLL_MS);
  }

  /** The stream's `sweep` frame: progress of a job; ours → read its news. */
  function onProgress(msg) {
    if (!job || msg.id !== job.id || isFinal(msg.status)) refreshJobsSoon();
    if (!job || msg.id !== job.id) return;
    job.progress = msg.progress;
    // "done" is shown once its results and summary are read, not before
    if (!isFinal(msg.status)) job.status = msg.status;
    updateProgress();
    if (msg.results > job.results.length || isFinal(msg.status)) fetchNow();
  }

  // ------------------------------------------------------------ the server's jobs (this tab's and others')
  const KIND_WORDS = { grid: "sweep / grid", monte_carlo: "Monte Carlo", tune: "tune" };
  let jobsTimer = 0;
  async function refreshJobs() {
    const r = await request("GET", "/api/sweeps");
    if (!r.ok || !r.data || !Array.isArray(r.data.jobs)) return;
    jobsList.replaceChildren(...r.data.jobs.map((j) => {
      const li = el("li");
      const b = el("button", { type: "button", class: "btn btn-small sw-load", "data-job": String(j.id) }, "show");
      b.addEventListener("click", () => load(j));
      const t = new Date(j.created_at);
      li.append(b, ` #${j.id} ${KIND_WORDS[j.kind] || j.kind} · ${j.status} · ${j.progress.done}/${j.progress.total} runs · ${Number.isNaN(t.getTime()) ? j.created_at : t.toLocaleTimeString(undefined, { hour12: false })} `);
      if (!isFinal(j.status)) {
        const c = el("button", { type: "button", class: "btn btn-small sw-job-cancel", "data-job": String(j.id) }, "cancel");
        c.addEventListener("click", async () => {
          const r = await request("DELETE", `/api/sweeps/${j.id}`);
          if (!r.ok) message.textContent = `Could not cancel job ${j.id}: ${r.error}`;
          refreshJobs();
        });
        li.append(c);
      }
      return li;
    }));
    if (!r.data.jobs.length) jobsList.replaceChildren(el("li", { class: "hint" }, "No jobs yet."));
  }
  const refreshJobsSoon = () => { if (jobsBox.open) { clearTimeout(jobsTimer); jobsTimer = setTimeout(refreshJobs, 300); } };

  /** Shows job `j` (from the list): all its results, then follows it if it still runs. */
  function load(j) {
    clearTimeout(pollTimer);
    job = { id: j.id, kind: j.kind, status: j.status, progress: j.progress, body: null, results: [], mode: null, selected: null };
    out.hidden = false;
    message.textContent = `Showing job ${j.id}.`;
    updateProgress();
    fetchNow();
  }

  // ------------------------------------------------------------ showing it
  const rowsByIndex = () => [...job.results].sort((a, b) => a.index - b.index);
  const selectedRow = () => (job && job.selected !== null ? job.results.find((r) => r.index === job.selected) || null : null);

  function step(d) {
    const rows = rowsByIndex();
    if (!rows.length) return;
    const k = rows.findIndex((r) => r.index === job.selected);
    job.selected = rows[(k < 0 ? 0 : k + d + rows.length) % rows.length].index;
    render();
  }

  function render() {
    if (!job) return;
    const req = job.body ? job.body.request : null;
    const kind = job.kind;
    const vary = req ? req.vary : [];
    const twoD = kind === "grid" && vary.length >= 2;
    canvas.hidden = kind === "tune";
    seriesRow.hidden = kind === "tune";
    tuneBox.hidden = kind !== "tune";
    const metric = series.value;
    const b = job.body;
    const s = b && b.summary;
    if (kind === "grid" && vary.length === 1) {
      const a = vary[0];
      const limit = a.param === "kbd" && b && b.kbd_limit ? b.kbd_limit.kbd : null;
      const res = drawLine(canvas, {
        param: a.param, paramLabel: labelOf(a.param), unit: unitOf(a.param), from: a.from, to: a.to, rows: job.results, metric,
        kbdLimit: limit, traceLimit: s ? s.stability_limit : null, selected: job.selected,
      });
      hits = res.hits;
      canvas.dataset.points = String(res.hits.length);
      canvas.dataset.unstable = String(res.hits.filter((h) => h.kind === "unstable").length);
      canvas.dataset.linearLimit = ok(limit) ? String(limit) : "";
      canvas.dataset.linearLimitPx = ok(res.limitX.linear) ? res.limitX.linear.toFixed(1) : "";
      canvas.dataset.traceLimit = s && ok(s.stability_limit) ? String(s.stability_limit) : "";
      legend.textContent = `● settled · ▲ did not settle in ${req.duration} s (on the grey strip: no value) · × unstable (growing, sustained or diverged)${a.param === "kbd" ? " · dashed red: the linear analysis's Kbd limit where the motion ends · solid: the limit judged from the runs" : ""}. Click a point to pick it.`;
      summary.replaceChildren(...lineSummary(s, a));
    } else if (twoD) {
      const [ax, ay] = vary;
      const res = drawHeatmap(canvas, {
        axes: [ax, ay], labels: [`${labelOf(ax.param)} ${unitText(ax.param)}`, `${labelOf(ay.param)} ${unitText(ay.param)}`],
        rows: job.results, metric, lineLimits: s ? s.stability_limits : [], selected: job.selected,
      });
      hits = res.hits;
      canvas.dataset.cells = String(res.hits.length);
      canvas.dataset.unstable = String(res.hits.filter((h) => h.kind === "unstable").length);
      legend.textContent = `Colour: ${metricLabel(metric)} from ${fmtValue(res.range[0], 2)} (green) to ${fmtValue(res.range[1], 2)} (red); grey: no value (did not settle); dark with ×: unstable; red bar: the limit along ${labelOf(ax.param)} judged from the runs. Click a cell to pick it.`;
      summary.replaceChildren(...gridSummary(s));
    } else if (kind === "monte_carlo") {
      const p = s && s.metrics ? s.metrics[metric] : null;
      const m = METRICS[metric];
      const res = drawHistogram(canvas, { rows: job.results, metric, p50: p && ok(p.p50) ? p.p50 * m.scale : null, p95: p && ok(p.p95) ? p.p95 * m.scale : null });
      hits = [];
      canvas.dataset.runs = String(job.results.length);
      canvas.dataset.missing = String(res.missing);
      legend.textContent = `Runs per bin of ${metricLabel(metric)}; red bar "none": runs with no value (did not settle or diverged). Lines: p50 (solid) and p95 (dashed).`;
      summary.replaceChildren(...mcSummary(s, req));
    } else if (kind === "tune") {
      hits = [];
      renderTune(b);
      summary.replaceChildren();
      legend.textContent = "";
    }
    // where each result is drawn, in CSS pixels of the canvas (for scripts and the browser tests)
    canvas.sweepHits = hits.map((h) => ({ index: h.row.index, cx: h.w ? h.x + h.w / 2 : h.x, cy: h.h ? h.y + h.h / 2 : h.y }));
    renderSelection();
  }

  function unitOf(name) { const s = findSetting(name); return s && s.lim.unit && s.lim.unit !== "-" ? s.lim.unit : ""; }
  function unitText(name) { const u = unitOf(name); return u ? `[${u}]` : ""; }
  const withUnit = (name, v) => `${labelOf(name)} ${fmtValue(v, 4)}${unitOf(name) ? ` ${unitOf(name)}` : ""}`;

  function lineSummary(s, a) {
    const p = [];
    const n = job.results.length;
    const unstable = job.results.filter((r) => verdictOf(r) === "unstable").length;
    const notSettled = job.results.filter((r) => verdictOf(r) === "not_settled").length;
    p.push(el("p", { id: "sw-counts" }, `${n} of ${job.progress.total} runs: ${n - unstable - notSettled} settled, ${notSettled} did not settle, ${unstable} unstable.`));
    if (s) {
      const parts = [];
      if (s.best) parts.push(`best ${withUnit(a.param, s.best_value)}: settles in ${fmtValue(s.best_settling_time_s, 2)} s`);
      parts.push(ok(s.stability_limit) ? `unstable from ${withUnit(a.param, s.stability_limit)} (judged from the runs)` : "no unstable run in the range");
      if (ok(s.first_not_settled)) parts.push(`first not settled at ${fmtValue(s.first_not_settled, 4)}`);
      if (job.body.kbd_limit && a.param === "kbd") parts.push(`linear analysis: Kbd limit ${fmtValue(job.body.kbd_limit.kbd, 1)} 1/s at the motion's end posture`);
      p.push(el("p", { class: "sw-line", id: "sw-summary-line" }, parts.join(" · ")));
    }
    return p;
  }

  function gridSummary(s) {
    if (!s) return [el("p", {}, `${job.results.length} of ${job.progress.total} cells.`)];
    const best = s.best ? Object.entries(s.best.vary).map(([k, v]) => withUnit(k, v)).join(", ") : null;
    return [el("p", { class: "sw-line", id: "sw-summary-line" }, `${s.values} runs: ${best ? `best ${best}: settles in ${fmtValue(s.best_settling_time_s, 2)} s` : "none settled"} · ${s.unstable} unstable · ${s.not_settled} not settled.`)];
  }

  function mcSummary(s, req) {
    if (!s) return [el("p", {}, `${job.results.length} of ${job.progress.total} runs so far…`)];
    const out = [];
    const fd = s.fraction_diverged, fu = s.fraction_unstable, fn = s.fraction_not_settled;
    const robustOk = fu === 0 && fn === 0;
    const spread = req && req.monte_carlo ? req.monte_carlo.spread.map((x) => `${x.param} ±${Math.round(x.fraction * 100)} %`).join(", ") : "";
    out.push(el("p", { class: `headline ${robustOk ? "good" : "bad"} sw-verdict`, id: "sw-mc-verdict" },
      robustOk ? `Robust: all ${s.values} plants settle` : `Not robust: ${pct(fn)} of the plants do not settle${fu ? `, ${pct(fu)} unstable` : ""}`));
    const tbl = el("table", { class: "metrics-table sw-pct", id: "sw-mc-table" });
    const thead = el("thead"); const hr = el("tr");
    for (const t of ["metric", "p50", "p95", "worst"]) hr.append(el("th", { scope: "col" }, t));
    thead.append(hr);
    const tbody = el("tbody");
    for (const [k, m] of Object.entries(METRICS)) {
      const p = s.metrics && s.metrics[k];
      if (!p) continue;
      const tr = el("tr", { "data-metric": k });
      tr.append(el("th", { scope: "row" }, metricLabel(k)));
      for (const q of ["p50", "p95", "worst"]) tr.append(el("td", {}, ok(p[q]) ? fmtValue(p[q] * m.scale, m.digits) : "none"));
      tbody.append(tr);
    }
    tbl.append(thead, tbody);
    out.push(tbl);
    out.push(el("p", { id: "sw-fractions" }, `Over ${s.values} plants (${spread}): diverged ${pct(fd)} · unstable ${pct(fu)} · not settled ${pct(fn)}. "none": that rank is a run that did not settle (or diverged).`));
    return out;
  }

  function renderTune(b) {
    const t = b && b.tune;
    tuneFacts.replaceChildren();
    if (!t) {
      explanation.textContent = b && isFinal(b.status) ? (b.error ? `Tuning failed: ${b.error}` : "Cancelled before an answer.") : "Tuning… (the answer appears when the search ends)";
      explanation.className = "headline neutral sw-explanation";
      tuneApply.hidden = true;
      return;
    }
    explanation.textContent = t.explanation;
    explanation.className = `headline ${t.best ? "good" : "bad"} sw-explanation`;
    const fact = (k, v) => { tuneFacts.append(el("dt", {}, k), el("dd", {}, v)); };
    if (t.best) fact("best", Object.entries(t.best).map(([k, v]) => withUnit(k, v)).join(", "));
    const m = { settling_time: ["settling time", "s", 1], rms_base: ["RMS base after the move", "mm", 1e3], peak: ["peak base excursion", "mm", 1e3] }[t.objective];
    if (m) fact("objective", `${m[0]}${t.robust_runs ? " (p95 over the plants)" : ""}: ${ok(t.objective_value) ? `${fmtValue(t.objective_value * m[2], 3)} ${m[1]}` : "—"}`);
    const lim = t.limit || {};
    fact("Kbd limit", lim.limit ? `${fmtValue(lim.limit.kbd, 1)} 1/s (${String(lim.limit.source).replace(/_/g, " ")})` : "none found in the range");
    fact("margin", `${pct(lim.margin)} below the limit${ok(lim.kbd_max) ? ` → Kbd ≤ ${fmtValue(lim.kbd_max, 1)}` : ""}`);
    fact("evaluations", `${t.evaluations} runs${t.limit_evaluations ? ` + ${t.limit_evaluations} for the limit` : ""}${t.robust_runs ? ` (${t.robust_runs} plants per point)` : ""}`);
    if (b.request && b.request.tune && ok(b.request.tune.max_tau)) fact("max |τ| allowed", `${b.request.tune.max_tau} N m`);
    tuneApply.hidden = !t.best;
  }

  /** "Kbd 80 1/s: stable · settling time 9.3 s · peak |y_b| 16 mm · base ζ 0.1 · max |τ| 0.5 N m". */
  function describe(r) {
    const vals = Object.entries(r.vary).map(([k, v]) => withUnit(k, v)).join(", ");
    const facts = ["settling_time_s", "peak_base_excursion_m", "base_zeta_logdec", "max_abs_tau_Nm"].map((k) => {
      const v = valueOf(r, k);
      return `${METRICS[k].label} ${v === null ? (k === "settling_time_s" ? "not settled" : "—") : `${fmtValue(v, METRICS[k].digits)}${METRICS[k].unit ? ` ${METRICS[k].unit}` : ""}`}`;
    });
    return `${vals}: ${STABILITY_WORDS[r.stability] || r.stability} · ${facts.join(" · ")}`;
  }

  function renderSelection() {
    const r = selectedRow();
    const pickable = job && (job.kind === "grid");
    selection.hidden = !pickable || !r;
    if (!r || !pickable) return;
    selText.textContent = describe(r);
    applyBtn.textContent = verdictOf(r) === "unstable" ? "apply (unstable!)" : "apply";
  }

  // ------------------------------------------------------------ apply
  /** Sets `values` ({name: v}) on the live loop and says what happened. */
  async function applyValues(values, what) {
    const { errors, reset } = await applySettings(state, hooks, values);
    const list = Object.entries(values).map(([k, v]) => withUnit(k, v)).join(", ");
    message.textContent = errors.length ? `Not applied — ${errors.join("; ")}` : `Applied ${what} to the live loop: ${list}${reset ? "; the run was reset (the plant or filters changed)" : ""}.`;
  }

  setMode("sweep");
  return { onProgress, setupRanges };
}
