// sweep_job_list.js owns the Sweep & tune panel's list of the server's jobs (this tab's and others', GET /api/sweeps): each with its kind, status and progress, a "show" button and, while it runs, "cancel" (DELETE /api/sweeps/{id}).

import { request } from "./protocol.js";
import { isFinal } from "./sweep_words.js";
import { el } from "./util.js";

const KIND_WORDS = { grid: "sweep / grid", monte_carlo: "Monte Carlo", tune: "tune", compare: "compare (shown in Compare controllers)" };

/**
 * The list (`box`, a closed <details>, read when opened; the panel places it). `show(j)` shows
 * job `j` in the panel; `message` is the panel's message line. Returns {box, refreshSoon()}.
 */
export function createJobList(message, show) {
  const jobsBox = el("details", { class: "sw-jobs", id: "sw-jobs" });
  const jobsList = el("ul", { class: "sw-job-list", id: "sw-job-list" });
  jobsBox.append(el("summary", {}, "Jobs on the server"), jobsList);
  jobsBox.addEventListener("toggle", () => { if (jobsBox.open) refreshJobs(); });
  let jobsTimer = 0;
  async function refreshJobs() {
    const r = await request("GET", "/api/sweeps");
    if (!r.ok || !r.data || !Array.isArray(r.data.jobs)) return;
    jobsList.replaceChildren(...r.data.jobs.map((j) => {
      const li = el("li");
      const b = el("button", { type: "button", class: "btn btn-small sw-load", "data-job": String(j.id) }, "show");
      b.addEventListener("click", () => show(j));
      const t = new Date(j.created_at);
      li.append(b, ` #${j.id} ${KIND_WORDS[j.kind] || j.kind} · ${j.status} · ${j.progress.done}/${j.kind === "tune" && !isFinal(j.status) ? "≤" : ""}${j.progress.total} runs · ${Number.isNaN(t.getTime()) ? j.created_at : t.toLocaleTimeString(undefined, { hour12: false })} `);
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

  return { box: jobsBox, refreshSoon: refreshJobsSoon };
}
