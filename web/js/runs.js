// runs.js owns the run-notebook panel: the table of recorded runs (newest first, sortable by any metric column on the server, best per metric highlighted, note editable), the overlay of up to four recorded runs' y_b on the base chart, and each run's apply / card / CSV / delete actions.

import { request, tokenUrl } from "./protocol.js";
import { $, el, gainText, ok } from "./util.js";

/** Overlay colours: distinct from the live (blue) and baseline (grey) traces. */
const PALETTE = ["#d62728", "#2ca02c", "#9467bd", "#e67e00"];
const MAX_OVERLAYS = PALETTE.length;
const PAGE = 200;

const num = (v, scale = 1, d = 2) => (ok(v) ? (v * scale).toFixed(d) : "—");
const pair = (p) => (Array.isArray(p) ? p.map(gainText).join("/") : "—");

/** Table columns: `sort` is the server's sort key; `best` marks the best value per metric. */
/** The live run never settled (mirrors `RunRecord::did_not_settle`): its settling time is not one. */
export const didNotSettle = (r) => r.live.status !== "settled" || !!r.live.sustained_oscillation || !!r.fault;
/** A setting changed during the run: its metrics mix two settings. */
const mixed = (r) => ok(r.settings_changed_at_s);
/** What the run was: "cubic (1,1) → (0,0)", plus "(headless)" and a mark when a setting changed mid-run. */
function runText(r) {
  const what = r.direction || r.motion;
  const src = r.source === "simulate" ? " (headless)" : "";
  return `${what}${src}${mixed(r) ? ` · settings changed ${r.settings_changed_at_s.toFixed(1)} s in` : ""}`;
}

const COLUMNS = [
  { label: "#", sort: "started_at", text: (r) => String(r.id) },
  { label: "started", sort: "started_at", text: (r) => localTime(r.started_at) },
  { label: "run", text: runText },
  { label: "Kbd [1/s]", sort: "settings.kbd", text: (r) => `${gainText(r.settings.kbd)}${r.settings.damping ? "" : " (off)"}` },
  { label: "Kp", sort: "settings.kp[0]", text: (r) => pair(r.settings.kp) },
  { label: "Kd", sort: "settings.kd[0]", text: (r) => pair(r.settings.kd) },
  { label: "settling [s]", sort: "live.settling_time_s", best: "min", value: (r) => (didNotSettle(r) ? null : r.live.settling_time_s), text: (r) => (didNotSettle(r) ? "did not settle" : num(r.live.settling_time_s)) },
  { label: "baseline [s]", sort: "twin.settling_time_s", value: (r) => r.twin.settling_time_s, text: (r) => num(r.twin.settling_time_s) },
  { label: "improvement [%]", sort: "improvement_pct.settling_time", best: "max", value: (r) => (didNotSettle(r) ? null : r.improvement_pct.settling_time), text: (r) => (didNotSettle(r) ? "—" : num(r.improvement_pct.settling_time, 1, 1)) },
  { label: "peak [mm]", sort: "live.peak_base_excursion_m", best: "min", value: (r) => r.live.peak_base_excursion_m, text: (r) => num(r.live.peak_base_excursion_m, 1e3) },
  { label: "RMS after [mm]", sort: "live.rms_base_after_motion_m", best: "min", value: (r) => r.live.rms_base_after_motion_m, text: (r) => num(r.live.rms_base_after_motion_m, 1e3, 3) },
  { label: "ζ", sort: "live.base_zeta_logdec", best: "max", value: (r) => r.live.base_zeta_logdec, text: (r) => num(r.live.base_zeta_logdec, 1, 4) },
  { label: "max |τ| [N m]", sort: "live.max_abs_tau_Nm", best: "min", value: (r) => r.live.max_abs_tau_Nm, text: (r) => num(r.live.max_abs_tau_Nm, 1, 3) },
  { label: "end", sort: "duration_s", text: (r) => (r.fault ? `fault: ${r.fault.reason}` : r.end.replace("_", " ")) },
];

function localTime(iso) {
  const d = new Date(iso);
  return Number.isNaN(d.getTime()) ? String(iso) : d.toLocaleString(undefined, { hour12: false });
}

/** Short gains label for legends: `#3 Kbd 40, Kp 30/30, Kd 0.8/0.6`. */
export function runLabel(r) {
  const s = r.settings;
  return `#${r.id} Kbd ${gainText(s.kbd)}${s.damping ? "" : " (off)"}, Kp ${pair(s.kp)}, Kd ${pair(s.kd)}`;
}

/**
 * Mounts the panel into `#runs-panel`. deps: {chart} (the base StripChart with setOverlays).
 * Returns {refresh(), onNotebook(msg)}.
 */
export function createRunsPanel(state, { chart }) {
  const root = $("runs-panel");
  const status = el("span", { class: "runs-status", id: "runs-status" }, "—");
  const message = el("p", { class: "status-line", id: "runs-message", "aria-live": "polite" });
  const warn = el("p", { class: "error", id: "runs-warning", role: "alert", hidden: true });
  const head = el("div", { class: "runs-head" });
  head.append(el("h2", { id: "runs-title" }, "Run notebook"), status);
  const table = el("table", { class: "runs-table", id: "runs-table" });
  const thead = el("thead"), tbody = el("tbody");
  table.append(thead, tbody);
  const wrap = el("div", { class: "runs-scroll" });
  wrap.append(table);
  root.append(head, warn, message, wrap);

  let runs = [];
  let sort = "started_at", descending = true;
  let off = false;
  const overlays = new Map(); // id → {label, color, t, v}
  let timer = 0;
  let total = 0;

  function header() {
    const tr = el("tr");
    tr.append(el("th", { scope: "col", title: `overlay y_b on the base chart (up to ${MAX_OVERLAYS})` }, "overlay"));
    for (const c of COLUMNS) {
      const th = el("th", { scope: "col" });
      if (c.sort) {
        const b = el("button", { type: "button", class: "sort-btn", title: `sort by ${c.label}` }, c.label);
        if (sort === c.sort) { b.textContent += descending ? " ▼" : " ▲"; th.setAttribute("aria-sort", descending ? "descending" : "ascending"); }
        b.addEventListener("click", () => {
          if (sort === c.sort) descending = !descending;
          // a new column starts at its best end (newest first for the start time)
          else { sort = c.sort; descending = c.best === "max" || c.sort === "started_at"; }
          refresh();
        });
        th.append(b);
      } else th.textContent = c.label;
      tr.append(th);
    }
    tr.append(el("th", { scope: "col" }, "note"), el("th", { scope: "col" }, ""));
    thead.replaceChildren(tr);
  }

  /** Index sets of the best value per metric column among the loaded runs. */
  function bests() {
    const out = new Map();
    COLUMNS.forEach((c, j) => {
      if (!c.best || runs.length < 2) return;
      // a run whose settings changed mid-run measured two settings: never "best"
      const vals = runs.filter((r) => !mixed(r)).map((r) => c.value(r)).filter(ok);
      if (!vals.length) return;
      const best = c.best === "min" ? Math.min(...vals) : Math.max(...vals);
      out.set(j, best);
    });
    return out;
  }

  function render() {
    header();
    const best = bests();
    const rows = runs.map((r) => {
      const tr = el("tr", { "data-run": String(r.id), "data-direction": r.direction || "" });
      const box = el("input", { type: "checkbox", class: "run-overlay", title: "overlay this run's y_b" });
      box.checked = overlays.has(r.id);
      box.disabled = !box.checked && overlays.size >= MAX_OVERLAYS;
      box.addEventListener("change", () => toggleOverlay(r, box));
      const td0 = el("td"); td0.append(box);
      const sw = overlays.get(r.id);
      if (sw) {
        const chip = el("span", { class: "swatch" });
        chip.style.background = sw.color; // CSSOM, allowed by the page's CSP
        td0.append(chip);
      }
      tr.append(td0);
      COLUMNS.forEach((c, j) => {
        const td = el("td", {}, c.text(r));
        if (best.has(j) && !mixed(r) && c.value(r) === best.get(j)) { td.classList.add("best"); td.title = `best ${c.label}`; }
        if (c.text === runText && mixed(r)) { td.classList.add("run-mixed"); td.title = "a setting changed during this run: its metrics mix two settings (not ranked best)"; }
        tr.append(td);
      });
      const note = el("input", { type: "text", class: "run-note", maxLength: 2000, value: r.note, "aria-label": `note of run ${r.id}` });
      note.addEventListener("change", () => saveNote(r, note));
      const tdn = el("td"); tdn.append(note); tr.append(tdn);
      const acts = el("td", { class: "run-actions" });
      const apply = el("button", { type: "button", class: "btn btn-small run-apply", title: "restore this run's settings on the live loop" }, "apply");
      apply.addEventListener("click", () => applyRun(r));
      const card = el("a", { class: "run-card", href: tokenUrl(`/api/runs/${r.id}/card`), download: `active-damping-run-${r.id}.html`, title: "self-contained HTML experiment card" }, "card");
      const csv = el("a", { class: "run-csv", href: tokenUrl(`/api/runs/${r.id}/csv`), download: `active-damping-run-${r.id}.csv` }, "CSV");
      const del = el("button", { type: "button", class: "btn btn-small run-delete", title: "delete (click twice)" }, "delete");
      del.addEventListener("click", () => deleteRun(r, del));
      acts.append(apply, " ", card, " ", csv, " ", del);
      tr.append(acts);
      return tr;
    });
    tbody.replaceChildren(...rows);
    if (!runs.length) {
      const tr = el("tr"), td = el("td", { colSpan: COLUMNS.length + 3, class: "muted" }, "No runs yet: every motion run is recorded here once it settles (or ends).");
      tr.append(td); tbody.replaceChildren(tr);
    }
  }

  function showStatus(nb) {
    const skipped = nb && nb.skipped ? ` · ${nb.skipped} motion(s) under 250 ms not recorded` : "";
    status.textContent = `${total} run${total === 1 ? "" : "s"}${nb && nb.path ? ` · ${nb.path}` : ""}${skipped}`;
    const problems = [];
    if (nb && nb.last_error) problems.push(`the last write failed: ${nb.last_error}`);
    if (nb && nb.dropped) problems.push(`${nb.dropped} run(s) dropped (database behind)`);
    if (nb && nb.studies_failed) problems.push(`${nb.studies_failed} sweep job result(s) not saved`);
    warn.textContent = problems.length ? `Run notebook: ${problems.join("; ")} — the loop keeps running.` : "";
    warn.hidden = !problems.length;
  }

  async function refresh() {
    // Ask first whether there is a notebook at all (always 200), so `--db none` is not an error.
    const info = await request("GET", "/api/notebook");
    if (info.ok && info.data && !info.data.enabled) {
      off = true; runs = []; table.hidden = true;
      status.textContent = "off";
      message.textContent = "Runs are not recorded: the server was started with --db none.";
      return;
    }
    const q = `/api/runs?limit=${PAGE}&sort=${encodeURIComponent(sort)}&order=${descending ? "desc" : "asc"}`;
    const res = await request("GET", q);
    if (!res.ok) {
      off = res.status === 503;
      message.textContent = off ? `Run notebook unavailable: ${res.error}` : `Could not load runs: ${res.error}`;
      if (off) { runs = []; status.textContent = "off"; table.hidden = true; }
      return;
    }
    off = false; table.hidden = false;
    runs = Array.isArray(res.data.runs) ? res.data.runs : [];
    total = res.data.total;
    showStatus(res.data.notebook);
    render();
  }

  function scheduleRefresh() { clearTimeout(timer); timer = setTimeout(refresh, 150); }

  function applyOverlays() {
    chart.setOverlays([...overlays.values()], () => state.motionStartT);
  }

  async function toggleOverlay(r, box) {
    if (!box.checked) { overlays.delete(r.id); applyOverlays(); render(); return; }
    if (overlays.size >= MAX_OVERLAYS) { box.checked = false; return; }
    const res = await request("GET", `/api/runs/${r.id}`);
    if (!res.ok || !res.data || !res.data.trace) { message.textContent = `Could not load run ${r.id}: ${res.error || "no trace"}`; box.checked = false; return; }
    const tr = res.data.trace;
    const used = new Set([...overlays.values()].map((o) => o.color));
    const color = PALETTE.find((c) => !used.has(c)) || PALETTE[0];
    const t = Float64Array.from(tr.t || []);
    const v = Float64Array.from((tr.y_b || []).map((y) => (ok(y) ? y * 1000 : NaN)));
    overlays.set(r.id, { id: r.id, label: runLabel(r), color, t, v });
    applyOverlays();
    render();
  }

  async function saveNote(r, input) {
    const res = await request("PATCH", `/api/runs/${r.id}`, { note: input.value });
    if (res.ok) { r.note = res.data.note; message.textContent = `Saved the note of run ${r.id}.`; }
    else { message.textContent = `Note not saved: ${res.error}`; input.value = r.note; }
  }

  async function applyRun(r) {
    const res = await request("POST", `/api/runs/${r.id}/apply`);
    message.textContent = res.ok
      ? `Applied the settings of run ${r.id} (${runLabel(r)})${res.data.reset ? "; the run was reset for the filter/plant change" : ""}.`
      : `Could not apply run ${r.id}: ${res.error}`;
  }

  async function deleteRun(r, btn) {
    if (!btn.dataset.armed) {
      btn.dataset.armed = "1"; btn.textContent = "sure?";
      setTimeout(() => { delete btn.dataset.armed; btn.textContent = "delete"; }, 3000);
      return;
    }
    const res = await request("DELETE", `/api/runs/${r.id}`);
    if (res.ok) { overlays.delete(r.id); applyOverlays(); message.textContent = `Deleted run ${r.id}.`; refresh(); }
    else message.textContent = `Could not delete run ${r.id}: ${res.error}`;
  }

  /** The stream's `notebook` message: a run was recorded (reload), or could not be (warn). */
  function onNotebook(msg) {
    if (msg.status) showStatus(msg.status);
    if (msg.event === "recorded") {
      message.textContent = `Recorded run ${msg.id}.`;
      scheduleRefresh();
    }
  }

  header();
  return { refresh, onNotebook };
}
