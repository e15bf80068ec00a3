// sweep_rejection.js owns showing the server's 4xx answer to a sweep job on the form, in the user's terms: by the field it names, with the allowed range of a rejected end, or "wait" for a full queue.

import { findSetting } from "./sweep_settings.js";
import { labelOf } from "./sweep_words.js";

/** Where the server's `field` is on the form: [error element, inputs, a label for the message]. */
function placeOf(f, fieldName, text) {
  const { axes, mcErr, mcN, seed, spreads, tuneErr, margin, maxTau, rounds, commonErr, duration, trajectory, formErr } = f;
  const mode = f.mode;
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
function rangeWords(f, state, fieldName, inputs) {
  const { axes } = f;
  if (!/^vary/.test(fieldName || "")) return "";
  const a = axes.find((x) => inputs.includes(x.from) || inputs.includes(x.to));
  const s = a && findSetting(state, a.param.value);
  if (!s) return "";
  const u = s.lim.unit && s.lim.unit !== "-" ? ` ${s.lim.unit}` : "";
  const outside = [["from", a.from], ["to", a.to]].filter(([, x]) => x.value.trim() !== "" && !(Number(x.value) >= s.lim.min && Number(x.value) <= s.lim.max));
  if (!outside.length) return "";
  for (const x of [a.from, a.to]) x.removeAttribute("aria-invalid");
  for (const [, x] of outside) x.setAttribute("aria-invalid", "true");
  inputs.splice(0, inputs.length, ...outside.map(([, x]) => x));
  return `${outside.map(([n, x]) => `${n} = ${x.value}${u}`).join(" and ")} is outside the allowed ${s.lim.min} … ${s.lim.max}${u}. Server: `;
}

/** Shows the server's rejection `r` of the form's job by the field it names (a full queue: wait). */
export function showRejection(f, state, r) {
  const { formErr } = f;
  f.clearErrors();
  if (r.status === 429) {
    formErr.textContent = "The job queue is full: other jobs are waiting behind the running one. Wait for one to finish (or cancel one in the job list below), then run again.";
    formErr.hidden = false;
    return;
  }
  const d = r.data || {};
  const text = typeof d.error === "string" ? d.error : r.error;
  const [errEl, inputs, what] = placeOf(f, d.field, text);
  const allowed = d.allowed && !/allowed/.test(text) && !/^\d…\d of \{/.test(d.allowed) ? ` (allowed: ${d.allowed})` : "";
  errEl.textContent = `${what ? `${what}: ` : ""}${rangeWords(f, state, d.field, inputs)}${text}${allowed}`;
  errEl.hidden = false;
  for (const i of inputs) i.setAttribute("aria-invalid", "true");
}
