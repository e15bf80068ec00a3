// compare_table.js owns the Compare controllers table: one row per candidate of a compare job's answer (`compare.rows`, in the order the server sorted them), its metrics with 4 significant digits, the best mark (only on the row the answer calls best, and never on one past a Kbd edge or unstable), the notes ("not realisable", "past a Kbd edge", "unstable", "not available") and a "copy command" button with the commands that reproduce the row. No requests.

import { COMPARE_NOMINAL_KEYS, COMPARE_ROW_KEYS } from "./protocol.js";
import { el, gainText, ok } from "./util.js";

const num = (v, scale = 1) => (ok(v) ? gainText(v * scale) : "—");
const pct = (f) => (ok(f) ? `${gainText(100 * f)} %` : "—");

/** The columns: header, its tooltip, and the cell's text of a row that ran (`n` nominal, `s` spread). */
const COLUMNS = [
  ["settling 5 % [s]", "Worst 5 % settling time over the motions, nominal plant (— : a motion did not settle)", (n) => num(n.settling_time_s)],
  ["settling abs. band [s]", "Worst settling time in the absolute band (settling_band_abs), nominal plant", (n) => num(n.settling_time_abs_s)],
  ["peak |y_b| [mm]", "Largest peak base excursion over the motions", (n) => num(n.peak_base_excursion_m, 1e3)],
  ["max |τ| [N m]", "Largest joint torque over the motions", (n) => num(n.max_abs_tau_Nm)],
  ["tracking error [mrad]", "Largest |q_d − q| over both joints and the motions", (n) => num(n.max_track_err_rad, 1e3)],
  ["p95 settling 5 % [s]", "95th percentile over the Monte Carlo plants of each plant's worst 5 % settling time", (n, s) => (s ? num(s.p95_settling_time_s) : "—")],
  ["p95 settling abs. [s]", "95th percentile over the plants of the worst absolute-band settling time", (n, s) => (s ? num(s.p95_settling_time_abs_s) : "—")],
  ["unstable", "Fraction of the Monte Carlo plants with an unstable or diverged motion", (n, s) => (s ? pct(s.fraction_unstable) : "—")],
];

/** Marked best: the answer says so, and the row ran, is stable everywhere and not past an edge. */
export function isBest(row) {
  const n = row.nominal, s = row.spread;
  return row.best === true && !row.unavailable && !row.past_edge && !!n && n.stable === true && (!s || s.fraction_unstable === 0);
}

/** What the row's note says. */
export function noteOf(row) {
  if (row.unavailable) return row.unavailable;
  const notes = [];
  if (row.law === "lqr_ideal") notes.push("not realisable (feeds back the true state: a bound)");
  if (row.nominal && !row.nominal.stable) notes.push("unstable");
  if (row.past_edge) notes.push("past a Kbd edge");
  return notes.join(", ");
}

/** The commands that reproduce the row: each motion's `simulate`, then the Monte Carlo sweep. */
export const commandOf = (row) => [...(row.commands || []), ...(row.sweep_command ? [row.sweep_command] : [])].join("\n");

/** A row shaped as the protocol says (every key, the nominal metrics when it ran). */
const wellFormed = (row) => COMPARE_ROW_KEYS.every((k) => k in row) && (!row.nominal || COMPARE_NOMINAL_KEYS.every((k) => k in row.nominal));

/**
 * The table element for `result` (a compare job's `compare`), or a line saying why there is
 * none. `copied(text)` is told when a command was copied (or could not be).
 */
export function compareTable(result, copied) {
  if (!result || !Array.isArray(result.rows) || !result.rows.every(wellFormed)) {
    return el("p", { class: "hint" }, "The answer is not in the expected shape.");
  }
  const table = el("table", { class: "cmp-table", id: "cmp-table" });
  const head = el("tr");
  head.append(el("th", { scope: "col" }, ""), el("th", { scope: "col" }, "candidate"));
  for (const [h, tip] of COLUMNS) head.append(el("th", { scope: "col", title: tip }, h));
  head.append(el("th", { scope: "col" }, "note"), el("th", { scope: "col" }, "reproduce"));
  const thead = el("thead");
  thead.append(head);
  const body = el("tbody");
  for (const row of result.rows) {
    const best = isBest(row);
    const tr = el("tr", { class: `cmp-row${best ? " cmp-best" : ""}${row.unavailable ? " cmp-unavailable" : ""}`, "data-name": row.candidate.name });
    tr.append(el("td", { class: "cmp-mark" }, best ? "★ best" : ""));
    const who = el("th", { scope: "row", class: "cmp-name" });
    who.append(el("span", { class: "cmp-id" }, row.candidate.name), el("span", { class: "cmp-label" }, row.candidate.label));
    tr.append(who);
    for (const [, , cell] of COLUMNS) tr.append(el("td", {}, row.nominal ? cell(row.nominal, row.spread) : "—"));
    tr.append(el("td", { class: "cmp-note" }, noteOf(row)));
    const cmd = commandOf(row);
    const td = el("td");
    if (cmd) {
      const b = el("button", { type: "button", class: "btn btn-small cmp-copy", title: cmd }, "copy command");
      b.dataset.command = cmd;
      b.addEventListener("click", async () => {
        try { await navigator.clipboard.writeText(cmd); copied(`Copied the command of ${row.candidate.name}.`); }
        catch (_) { copied(`Could not copy (the browser refused); the command of ${row.candidate.name}: ${cmd}`); }
      });
      td.append(b);
    }
    tr.append(td);
    body.append(tr);
  }
  table.append(thead, body);
  const wrap = el("div", { class: "cmp-scroll" });
  wrap.append(table);
  return wrap;
}
