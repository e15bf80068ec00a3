// compare.js owns the Compare controllers panel: the "Compare controllers" button that posts the default compare job (POST /api/sweeps {"kind": "compare"}, with the plants per candidate if typed), its progress and Cancel (DELETE), following it by the stream's `sweep` frames and by polling GET /api/sweeps/{id}, and showing its answer as the table of compare_table.js.

import { request, SWEEP_JOB_KEYS } from "./protocol.js";
import { compareTable } from "./compare_table.js";
import { readNumber, strictField } from "./number_input.js";
import { isFinal } from "./sweep_words.js";
import { $, el, gainText, showError } from "./util.js";

const POLL_MS = 500; // fallback poll while our job runs (the stream says when there is news)

/** Mounts the panel into `#compare-panel`. Returns {onProgress(msg)} (the stream's `sweep` frames) and show(job). */
export function createCompare() {
  const root = $("compare-panel");
  let job = null; // {id, status, progress}
  let pollTimer = 0, fetching = false;

  const badge = el("span", { class: "badge", id: "cmp-badge" }, "idle");
  const head = el("div", { class: "metrics-head" });
  head.append(el("h2", { id: "compare-title" }, "Compare controllers"), badge);
  const intro = el("p", { class: "hint" }, "Lew–Moon at its tuned Kbd, scheduled Lew–Moon, LQG, ZV shaper + PD only and ZVD + Lew–Moon on the dashboard's motions, on the nominal plant and over Monte Carlo plants (k_b ±20 %, M̂ ±30 %, friction ±50 %), from the current settings. Headless, on spare CPU.");

  const runs = el("input", { id: "cmp-runs", name: "cmp-runs", placeholder: "default", "aria-describedby": "cmp-runs-err" });
  strictField(runs, true);
  const runsErr = el("p", { class: "error sw-field-error", id: "cmp-runs-err", role: "alert", hidden: true });
  const runsField = el("label", { class: "sw-field" });
  runsField.append("Monte Carlo plants per candidate", runs);
  const runBtn = el("button", { type: "submit", class: "btn btn-primary", id: "cmp-run" }, "Compare controllers");
  const cancelBtn = el("button", { type: "button", class: "btn", id: "cmp-cancel", disabled: true }, "Cancel");
  const progress = el("progress", { id: "cmp-progress", max: 1, value: 0 });
  const progressText = el("span", { class: "hint", id: "cmp-progress-text" }, "");
  const actions = el("div", { class: "btn-row sw-actions" });
  actions.append(runBtn, cancelBtn, progress, progressText);
  const form = el("form", { class: "sw-form", id: "cmp-form", novalidate: true });
  const row = el("div", { class: "sw-row" });
  row.append(runsField);
  form.append(row, runsErr, actions);
  const message = el("p", { class: "status-line", id: "cmp-message", "aria-live": "polite" });
  const out = el("div", { class: "cmp-out", id: "cmp-out" });
  root.append(head, intro, form, message, out);

  /** The body: the default comparison, with the plants per candidate if typed; null when the field is wrong (it says why). */
  function body() {
    const r = readNumber(runs.value, "Plants per candidate", { min: 0 }, { integer: true, optional: true });
    showError(runsErr, runs, r.error || "");
    if (r.error) return null;
    return r.value === null ? { kind: "compare" } : { kind: "compare", runs: r.value };
  }

  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const b = body();
    if (!b) return;
    runBtn.disabled = true;
    const r = await request("POST", "/api/sweeps", b);
    runBtn.disabled = false;
    if (!r.ok || !r.data) {
      if (r.field === "runs") showError(runsErr, runs, r.error);
      message.textContent = `Not started — ${r.error}`;
      return;
    }
    job = { id: r.data.id, status: r.data.status, progress: { done: 0, total: r.data.total } };
    message.textContent = `Job ${job.id} ${job.status}: ${r.data.total} runs.`;
    out.replaceChildren();
    update();
    fetchNow();
  });

  cancelBtn.addEventListener("click", async () => {
    if (!job) return;
    const r = await request("DELETE", `/api/sweeps/${job.id}`);
    if (!r.ok) message.textContent = `Could not cancel job ${job.id}: ${r.error}`;
    fetchNow();
  });

  function update() {
    if (!job) return;
    const { done, total } = job.progress;
    progress.max = Math.max(1, total); progress.value = Math.min(done, total);
    progressText.textContent = `${done} / ${total} runs · ${job.status}`;
    badge.textContent = `job ${job.id}: ${job.status}`;
    badge.className = `badge ${job.status === "done" ? "badge-settled" : job.status === "failed" ? "badge-diverged" : isFinal(job.status) ? "" : "badge-running"}`;
    cancelBtn.disabled = isFinal(job.status);
  }

  async function fetchNow() {
    if (!job || fetching) return;
    fetching = true;
    const me = job;
    const r = await request("GET", `/api/sweeps/${me.id}?since=0`);
    fetching = false;
    if (me !== job) return;
    clearTimeout(pollTimer);
    if (r.ok && r.data && SWEEP_JOB_KEYS.every((k) => k in r.data)) {
      const b = r.data;
      me.status = b.status; me.progress = b.progress;
      if (isFinal(b.status)) {
        if (b.status === "done") {
          out.replaceChildren(compareTable(b.compare, (t) => { message.textContent = t; }));
          const plants = b.compare && b.compare.rows.find((x) => x.spread);
          message.textContent = `Job ${me.id} done in ${gainText(b.elapsed_s)} s: ${b.compare.evaluations} runs${plants ? `, ${plants.spread.plants} Monte Carlo plants per candidate` : ""}${b.notebook_id ? ` (study ${b.notebook_id} in the notebook)` : b.notebook_error ? ` — not saved in the notebook: ${b.notebook_error}` : ""}. Sorted by settling in the absolute band; ★ marks the best stable row.`;
        } else {
          message.textContent = b.status === "failed" ? `Job ${me.id} failed: ${b.error || "unknown error"}`
            : b.status === "interrupted" ? `Job ${me.id} was interrupted by a server restart after ${b.progress.done} runs.`
            : `Job ${me.id} cancelled after ${b.progress.done} runs.`;
        }
      }
      update();
    } else if (!r.ok) message.textContent = `Could not read job ${me.id}: ${r.error}`;
    if (!isFinal(me.status)) pollTimer = setTimeout(fetchNow, POLL_MS);
  }

  /** The stream's `sweep` frame: progress of our job → shown; its end → read the answer. */
  function onProgress(msg) {
    if (!job || msg.id !== job.id) return;
    job.progress = msg.progress;
    if (!isFinal(msg.status)) job.status = msg.status; // "done" is shown once its answer is read
    update();
    if (isFinal(msg.status)) fetchNow();
  }

  /** Shows job `j` (a compare job of the Sweep panel's list): its answer, or follows it while it runs. */
  function show(j) {
    clearTimeout(pollTimer);
    job = { id: j.id, status: j.status, progress: j.progress };
    message.textContent = `Showing job ${j.id}.`;
    out.replaceChildren();
    update();
    fetchNow();
    root.scrollIntoView({ block: "start" });
  }

  return { onProgress, show };
}
