// sweeps.js owns the Sweep & tune panel as one view: its heading, badge and message line, the parts it is built from (the form: sweep_form.js; following a job: sweep_job.js; the results: sweep_results.js; the tuner's answer: sweep_tune.js; the server's jobs: sweep_job_list.js) and applying a picked point or the tuned values to the live loop. What a setting name means on the live loop (and applying it) is sweep_settings.js's.

import { applySettings } from "./sweep_settings.js";
import { createSweepForm } from "./sweep_form.js";
import { createJobFollower } from "./sweep_job.js";
import { createJobList } from "./sweep_job_list.js";
import { createSweepResults } from "./sweep_results.js";
import { createTuneAnswer } from "./sweep_tune.js";
import { withUnit } from "./sweep_words.js";
import { $, el } from "./util.js";

/**
 * Mounts the panel into `#sweeps-panel`. hooks: gainsAccepted(g), configAccepted(config, reset)
 * (the server's answers to an apply, as the other views store them), showCompare(job) (a compare
 * job of the server's list, shown in the Compare panel).
 * Returns {onProgress(msg), setupRanges()}.
 */
export function createSweeps(state, hooks) {
  const root = $("sweeps-panel");
  const panel = { job: null }; // the job on show: {id, kind, status, progress, body, results: [], mode, selected}

  const badge = el("span", { class: "badge", id: "sweep-badge" }, "idle");
  const head = el("div", { class: "metrics-head" });
  head.append(el("h2", { id: "sweeps-title" }, "Sweep & tune"), badge);
  const intro = el("p", { class: "hint" }, "Headless runs of the same experiment over a range of settings, on spare CPU (the live loop keeps its priority). Pick a point to apply it to the live loop.");
  const f = createSweepForm(state);
  const tune = createTuneAnswer(state, panel, applyValues);
  const view = createSweepResults(state, panel, tune, applyValues);
  const message = el("p", { class: "status-line", id: "sw-message", "aria-live": "polite" });
  // A comparison is shown in its own panel, whose table reads it.
  const jobList = createJobList(message, (j) => (j.kind === "compare" && hooks.showCompare ? hooks.showCompare(j) : follower.load(j)));
  const follower = createJobFollower(state, panel, { f, view, badge, message, jobList });
  root.append(head, intro, f.modeRow, f.form, message, view.out, jobList.box);

  /** Sets `values` ({name: v}) on the live loop and says what happened. */
  async function applyValues(values, what) {
    const { errors, reset } = await applySettings(state, hooks, values);
    const list = Object.entries(values).map(([k, v]) => withUnit(state, k, v)).join(", ");
    message.textContent = errors.length ? `Not applied — ${errors.join("; ")}` : `Applied ${what} to the live loop: ${list}${reset ? "; the run was reset (the plant or filters changed)" : ""}.`;
  }

  f.setMode("sweep");
  return { onProgress: follower.onProgress, setupRanges: f.setupRanges };
}
