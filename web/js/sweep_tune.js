// sweep_tune.js owns the tuner's answer in the Sweep & tune panel: its explanation as the API gives it, the facts (best values, objective, Kbd limit, margin, evaluations), the warning when the answer is past an edge of a dashboard motion it did not judge, and the button that applies the tuned values (asking first then).

import { fmtValue } from "./sweep_plots.js";
import { dashboardEdgeText, isFinal, pastDashboardEdge, pct, withUnit } from "./sweep_words.js";
import { el, ok } from "./util.js";

/**
 * The answer box (`box`, to be placed by the results view). `panel.job` is the job on show;
 * `apply(values, what)` sets values on the live loop. Returns {box, render(body)}.
 */
export function createTuneAnswer(state, panel, apply) {
  const tuneBox = el("div", { class: "sw-tune-result", id: "sw-tune-result", hidden: true });
  const explanation = el("p", { class: "headline sw-explanation", id: "sw-explanation" });
  const tuneFacts = el("dl", { class: "sw-facts", id: "sw-tune-facts" });
  const tuneApply = el("button", { type: "button", class: "btn btn-primary", id: "sw-tune-apply" }, "apply the tuned values");
  const edgeNote = el("p", { class: "sw-edge-note", role: "alert", id: "sw-tune-edge", hidden: true });
  tuneApply.addEventListener("click", () => {
    const job = panel.job; const t = job && job.body && job.body.tune;
    if (!t || !t.best) return;
    // a tune judged on fewer motions than the dashboard runs may be past another one's edge
    const past = pastDashboardEdge(state, t.best);
    if (past && !window.confirm(`${dashboardEdgeText(t.best.kbd, past, "the tune")} Apply it anyway?`)) return;
    apply(t.best, "the tuned values");
  });
  tuneBox.append(explanation, tuneFacts, edgeNote, tuneApply);

  function renderEdgeNote() {
    const job = panel.job; const t = job && job.body && job.body.tune;
    const past = t && t.best ? pastDashboardEdge(state, t.best) : null;
    edgeNote.hidden = !past;
    edgeNote.textContent = past ? dashboardEdgeText(t.best.kbd, past, "the tune") : "";
  }
  document.addEventListener("dashboard-edges", renderEdgeNote);

  function renderTune(b) {
    const t = b && b.tune;
    tuneFacts.replaceChildren();
    if (!t) {
      explanation.textContent = b && isFinal(b.status) ? (b.error ? `Tuning failed: ${b.error}` : "Cancelled before an answer.") : "Tuning… (the answer appears when the search ends)";
      explanation.className = "headline neutral sw-explanation";
      tuneApply.hidden = true;
      edgeNote.hidden = true;
      return;
    }
    explanation.textContent = t.explanation;
    explanation.className = `headline ${t.best ? "good" : "bad"} sw-explanation`;
    const fact = (k, v) => { tuneFacts.append(el("dt", {}, k), el("dd", {}, v)); };
    if (t.best) fact("best", Object.entries(t.best).map(([k, v]) => withUnit(state, k, v)).join(", "));
    const m = { settling_time: ["settling time", "s", 1], rms_base: ["RMS base after the move", "mm", 1e3], peak: ["peak base excursion", "mm", 1e3] }[t.objective];
    if (m) fact("objective", `${m[0]}${t.robust_runs ? " (p95 over the plants)" : ""}: ${ok(t.objective_value) ? `${fmtValue(t.objective_value * m[2], 3)} ${m[1]}` : "—"}`);
    const lim = t.limit || {};
    fact("Kbd limit", lim.limit ? `${fmtValue(lim.limit.kbd, 1)} 1/s (${String(lim.limit.source).replace(/_/g, " ")})` : "none found in the range");
    fact("margin", `${pct(lim.margin)} below the limit${ok(lim.kbd_max) ? ` → Kbd ≤ ${fmtValue(lim.kbd_max, 1)}` : ""}`);
    fact("evaluations", `${t.evaluations} runs${t.limit_evaluations ? ` + ${t.limit_evaluations} for the limit` : ""}${t.robust_runs ? ` (up to ${t.robust_runs} plants per point: one that cannot win stops early)` : ""}`);
    if (b.request && b.request.tune && ok(b.request.tune.max_tau)) fact("max |τ| allowed", `${b.request.tune.max_tau} N m`);
    tuneApply.hidden = !t.best;
    renderEdgeNote();
  }

  return { box: tuneBox, render: renderTune };
}
