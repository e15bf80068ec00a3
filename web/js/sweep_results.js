// sweep_results.js owns the Sweep & tune panel's results view: the plot of a 1-D sweep, grid or Monte Carlo (drawn by sweep_plots.js) with its legend and summary (the Monte Carlo percentile table included), and picking a result (click, hover, ◀ ▶) to apply it. The tuner's answer is sweep_tune.js's.

import { METRICS, drawHeatmap, drawHistogram, drawLine, fmtValue, metricLabel, valueOf, verdictOf } from "./sweep_plots.js";
import { STABILITY_WORDS, dashboardEdgeText, labelOf, pastDashboardEdge, pct, unitOf as unitOfIn, unitText as unitTextIn, withUnit as withUnitIn } from "./sweep_words.js";
import { el, ok } from "./util.js";

/**
 * The results view (`out`, hidden until a job is shown; the panel places it). `panel.job` is
 * the job on show, `tune` the tuner's answer box (sweep_tune.js), `apply(values, what)` sets
 * values on the live loop. Returns {out, render()}.
 */
export function createSweepResults(state, panel, tune, apply) {
  let hits = [];           // what a click on the plot is matched against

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
  applyBtn.addEventListener("click", () => {
    const r = selectedRow();
    if (!r) return;
    // A point past a known Kbd limit is never pre-selected; applying one asks first.
    if (r.past_edge && !window.confirm(`Point ${r.index} is past the ${r.past_edge === "simulated" ? "simulated" : "linear"} Kbd limit of one of its motions: it will oscillate. Apply it anyway?`)) return;
    // a study on fewer motions than the dashboard runs may be past another one's edge
    const past = r.past_edge ? null : pastDashboardEdge(state, r.vary);
    if (past && !window.confirm(`${dashboardEdgeText(r.vary.kbd, past, "this study")} Apply it anyway?`)) return;
    apply(r.vary, `point ${r.index}`);
  });

  out.append(seriesRow, canvas, legend, summary, selection, tune.box);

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
  canvas.addEventListener("click", (ev) => { const h = hitAt(ev); if (h) { panel.job.selected = h.row.index; render(); } });
  // hover: the values as the tooltip (a click picks the point for "apply")
  canvas.addEventListener("mousemove", (ev) => { const h = hitAt(ev); canvas.title = h ? describe(h.row) : ""; });
  window.addEventListener("resize", () => { if (panel.job) render(); });
  // the live edge scan decides whether the best point is past a dashboard motion's edge
  document.addEventListener("dashboard-edges", () => { if (panel.job) render(); });

  const rowsByIndex = () => [...panel.job.results].sort((a, b) => a.index - b.index);
  const selectedRow = () => (panel.job && panel.job.selected !== null ? panel.job.results.find((r) => r.index === panel.job.selected) || null : null);

  function step(d) {
    const job = panel.job;
    const rows = rowsByIndex();
    if (!rows.length) return;
    const k = rows.findIndex((r) => r.index === job.selected);
    job.selected = rows[(k < 0 ? 0 : k + d + rows.length) % rows.length].index;
    render();
  }

  function render() {
    const job = panel.job;
    if (!job) return;
    const req = job.body ? job.body.request : null;
    const kind = job.kind;
    const vary = req ? req.vary : [];
    const twoD = kind === "grid" && vary.length >= 2;
    canvas.hidden = kind === "tune";
    seriesRow.hidden = kind === "tune";
    tune.box.hidden = kind !== "tune";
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
      tune.render(b);
      summary.replaceChildren();
      legend.textContent = "";
    }
    // where each result is drawn, in CSS pixels of the canvas (for scripts and the browser tests)
    canvas.sweepHits = hits.map((h) => ({ index: h.row.index, cx: h.w ? h.x + h.w / 2 : h.x, cy: h.h ? h.y + h.h / 2 : h.y }));
    renderSelection();
  }

  const unitOf = (name) => unitOfIn(state, name);
  const unitText = (name) => unitTextIn(state, name);
  const withUnit = (name, v) => withUnitIn(state, name, v);

  function lineSummary(s, a) {
    const job = panel.job;
    const p = [];
    const n = job.results.length;
    const unstable = job.results.filter((r) => verdictOf(r) === "unstable").length;
    const notSettled = job.results.filter((r) => verdictOf(r) === "not_settled").length;
    p.push(el("p", { id: "sw-counts" }, `${n} of ${job.progress.total} runs: ${n - unstable - notSettled} settled, ${notSettled} did not settle, ${unstable} unstable.`));
    if (s) {
      const parts = [];
      // best on this sweep's motions, but past the edge of another motion the dashboard runs?
      const past = s.best && a.param === "kbd" ? pastDashboardEdge(state, { kbd: s.best_value }) : null;
      if (s.best) parts.push(`${past ? "best on this sweep's motions only" : "best"} ${withUnit(a.param, s.best_value)}: settles in ${fmtValue(s.best_settling_time_s, 2)} s`);
      parts.push(ok(s.stability_limit) ? `unstable from ${withUnit(a.param, s.stability_limit)} (judged from the runs)` : "no unstable run in the range");
      if (ok(s.first_not_settled)) parts.push(`first not settled at ${fmtValue(s.first_not_settled, 4)}`);
      if (job.body.kbd_limit && a.param === "kbd") parts.push(`linear analysis: Kbd limit ${fmtValue(job.body.kbd_limit.kbd, 1)} 1/s at the motion's end posture`);
      p.push(el("p", { class: "sw-line", id: "sw-summary-line" }, parts.join(" · ")));
      if (past) p.push(el("p", { class: "sw-edge-note", role: "alert", id: "sw-best-edge" }, `Not a safe pick for the dashboard: ${dashboardEdgeText(s.best_value, past, "this sweep")}`));
    }
    return p;
  }

  function gridSummary(s) {
    const job = panel.job;
    if (!s) return [el("p", {}, `${job.results.length} of ${job.progress.total} cells.`)];
    const best = s.best ? Object.entries(s.best.vary).map(([k, v]) => withUnit(k, v)).join(", ") : null;
    return [el("p", { class: "sw-line", id: "sw-summary-line" }, `${s.values} runs: ${best ? `best ${best}: settles in ${fmtValue(s.best_settling_time_s, 2)} s` : "none settled"} · ${s.unstable} unstable · ${s.not_settled} not settled.`)];
  }

  function mcSummary(s, req) {
    const job = panel.job;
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

  /** "Kbd 80 1/s: stable · settling time 9.3 s · peak |y_b| 16 mm · base ζ 0.1 · max |τ| 0.5 N m". */
  function describe(r) {
    const vals = Object.entries(r.vary).map(([k, v]) => withUnit(k, v)).join(", ");
    const facts = ["settling_time_s", "peak_base_excursion_m", "base_zeta_logdec", "max_abs_tau_Nm"].map((k) => {
      const v = valueOf(r, k);
      return `${METRICS[k].label} ${v === null ? (k === "settling_time_s" ? "not settled" : "—") : `${fmtValue(v, METRICS[k].digits)}${METRICS[k].unit ? ` ${METRICS[k].unit}` : ""}`}`;
    });
    const edge = r.past_edge ? ` · past the ${r.past_edge} Kbd limit of a dashboard motion` : "";
    return `${vals}: ${STABILITY_WORDS[r.stability] || r.stability}${edge} · ${facts.join(" · ")}`;
  }

  function renderSelection() {
    const job = panel.job;
    const r = selectedRow();
    const pickable = job && (job.kind === "grid");
    selection.hidden = !pickable || !r;
    if (!r || !pickable) return;
    selText.textContent = describe(r);
    applyBtn.textContent = verdictOf(r) === "unstable" ? "apply (unstable!)" : "apply";
  }

  return { out, render };
}
