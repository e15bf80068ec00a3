// sweep_job.js owns following a sweep job of the Sweep & tune panel: posting the form's job (POST /api/sweeps), cancelling it (DELETE), reading its news as the stream's `sweep` frames announce it or by polling GET /api/sweeps/{id}?since=, and the progress bar, badge and message it shows.

import { request, SWEEP_JOB_KEYS } from "./protocol.js";
import { fmtValue } from "./sweep_plots.js";
import { showRejection } from "./sweep_rejection.js";
import { isFinal } from "./sweep_words.js";

const POLL_MS = 500;       // fallback poll while a job of ours runs (the stream says when there is news)

/**
 * Follows the job in `panel.job` (the one on show): `f` is the form (sweep_form.js), `view` the
 * results view (sweep_results.js), `badge` and `message` the panel's status elements, `jobList`
 * the server's job list (sweep_job_list.js). Returns {onProgress(msg), load(j)}.
 */
export function createJobFollower(state, panel, { f, view, badge, message, jobList }) {
  let fetching = false, again = false, pollTimer = 0;

  f.form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    if (!f.validate()) return; // the form says what is wrong; nothing is sent
    f.runBtn.disabled = true;
    const r = await request("POST", "/api/sweeps", f.body());
    f.runBtn.disabled = false;
    if (!r.ok || !r.data) { showRejection(f, state, r); updateButtons(); return; }
    panel.job = { id: r.data.id, kind: r.data.kind, status: r.data.status, progress: { done: 0, total: r.data.total }, body: null, results: [], mode: f.mode, selected: null };
    message.textContent = `Job ${panel.job.id} ${panel.job.status}: ${r.data.total} run${r.data.total === 1 ? "" : "s"}${panel.job.kind === "tune" ? " at most" : ""}.`;
    view.out.hidden = false;
    view.render();
    updateProgress();
    fetchNow();
  });

  f.cancelBtn.addEventListener("click", async () => {
    if (!panel.job) return;
    const r = await request("DELETE", `/api/sweeps/${panel.job.id}`);
    if (!r.ok) message.textContent = `Could not cancel job ${panel.job.id}: ${r.error}`;
    fetchNow();
  });

  function updateButtons() {
    const running = panel.job && !isFinal(panel.job.status);
    f.cancelBtn.disabled = !running;
  }

  function updateProgress() {
    if (!panel.job) return;
    const { done, total } = panel.job.progress;
    f.progress.max = Math.max(1, total); f.progress.value = Math.min(done, total);
    // A tuner's total is at most: it stops points that cannot win early.
    const of = panel.job.kind === "tune" && !isFinal(panel.job.status) ? "of at most " : "/ ";
    f.progressText.textContent = `${done} ${of}${total} runs · ${panel.job.status}`;
    badge.textContent = `job ${panel.job.id}: ${panel.job.status}`;
    badge.className = `badge ${panel.job.status === "done" ? "badge-settled" : panel.job.status === "failed" ? "badge-diverged" : isFinal(panel.job.status) ? "" : "badge-running"}`;
    updateButtons();
  }

  /** Reads the job's news: new results since the ones we hold, status, summary, tuner answer. */
  async function fetchNow() {
    if (!panel.job) return;
    if (fetching) { again = true; return; }
    fetching = true;
    const me = panel.job;
    const r = await request("GET", `/api/sweeps/${me.id}?since=${me.results.length}`);
    fetching = false;
    if (me !== panel.job) { if (again) { again = false; fetchNow(); } return; }
    if (r.ok && r.data && SWEEP_JOB_KEYS.every((k) => k in r.data)) {
      const b = r.data;
      const fresh = b.results.slice(Math.max(0, me.results.length - b.results_from));
      me.results.push(...fresh);
      me.body = b; me.status = b.status; me.progress = b.progress;
      if (isFinal(b.status)) {
        jobList.refreshSoon();
        if (me.selected === null && b.summary && b.summary.best) me.selected = b.summary.best.index;
        message.textContent = b.status === "done" ? `Job ${me.id} done in ${fmtValue(b.elapsed_s, 1)} s${b.notebook_id ? ` (study ${b.notebook_id} in the notebook)` : b.notebook_error ? ` — not saved in the notebook: ${b.notebook_error}` : ""}.`
          : b.status === "failed" ? `Job ${me.id} failed: ${b.error || "unknown error"}`
          : b.status === "interrupted" ? `Job ${me.id} was interrupted by a server restart after ${b.progress.done} runs.`
          : `Job ${me.id} cancelled after ${b.progress.done} runs.`;
      }
      updateProgress();
      view.render();
    } else if (!r.ok) message.textContent = `Could not read job ${me.id}: ${r.error}`;
    clearTimeout(pollTimer);
    if (again) { again = false; fetchNow(); return; }
    if (!isFinal(me.status)) pollTimer = setTimeout(fetchNow, POLL_MS);
  }

  /** The stream's `sweep` frame: progress of a job; ours → read its news. */
  function onProgress(msg) {
    if (!panel.job || msg.id !== panel.job.id || isFinal(msg.status)) jobList.refreshSoon();
    if (!panel.job || msg.id !== panel.job.id) return;
    panel.job.progress = msg.progress;
    // "done" is shown once its results and summary are read, not before
    if (!isFinal(msg.status)) panel.job.status = msg.status;
    updateProgress();
    if (msg.results > panel.job.results.length || isFinal(msg.status)) fetchNow();
  }

  /** Shows job `j` (from the list): all its results, then follows it if it still runs. */
  function load(j) {
    clearTimeout(pollTimer);
    panel.job = { id: j.id, kind: j.kind, status: j.status, progress: j.progress, body: null, results: [], mode: null, selected: null };
    view.out.hidden = false;
    message.textContent = `Showing job ${j.id}.`;
    updateProgress();
    fetchNow();
  }

  return { onProgress, load };
}
