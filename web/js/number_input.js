// number_input.js owns reading a typed number strictly, for every numeric field on the page: "4o", "1,5" and "" are errors (not 4, 1 or 0), whole numbers where the setting needs one, and the message in the user's terms with the allowed range and unit. No requests.

import { fmt } from "./chart_core.js";

/** A typed number: plain decimal or exponent notation, nothing else ("4o", "1,5", "" → NaN). */
export function parseNumber(text) {
  const s = String(text).trim();
  if (!/^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$/.test(s)) return NaN;
  return Number(s);
}

const unitOf = (lim) => (lim && lim.unit && lim.unit !== "-" ? ` ${lim.unit}` : "");

/** "0–500 N m/rad", "≥ 0 N m", "≤ 20" or "" for limit `lim` = {min?, max?, unit?}. */
export function allowedText(lim) {
  if (!lim) return "";
  const u = unitOf(lim), lo = typeof lim.min === "number", hi = typeof lim.max === "number";
  if (lo && hi) return `${fmt(lim.min, 6)}${lim.min < 0 ? " to " : "–"}${fmt(lim.max, 6)}${u}`;
  if (lo) return `≥ ${fmt(lim.min, 6)}${u}`;
  if (hi) return `≤ ${fmt(lim.max, 6)}${u}`;
  return "";
}

/** "Kd1 = 25 N m s/rad is above the allowed 0–20 N m s/rad", or null when `v` is inside `lim` (`typed`: the text as typed, shown instead of `v`). */
export function rangeError(label, v, lim, typed) {
  if (!lim) return null;
  const below = typeof lim.min === "number" && v < lim.min, above = typeof lim.max === "number" && v > lim.max;
  if (!below && !above) return null;
  const why = lim.why ? ` (${lim.why})` : "";
  const shown = typed && typed.length <= 12 ? typed : fmt(v, 6);
  return `${label} = ${shown}${unitOf(lim)} is ${below ? "below" : "above"} the allowed ${allowedText(lim)}${why}`;
}

/**
 * Reads `raw` (an input's text) as the number `label` must be: `lim` = {min?, max?, unit?, why?}
 * (why: where a maximum comes from, e.g. the job budget), `integer`: a whole number, `optional`:
 * empty means null. Returns {value} or {error} (the message names the allowed range).
 */
export function readNumber(raw, label, lim, { integer = false, optional = false } = {}) {
  const s = String(raw).trim();
  const allowed = allowedText(lim);
  const tail = allowed ? ` (allowed ${allowed}${integer ? ", a whole number" : ""})` : integer ? " (a whole number)" : "";
  if (s === "") return optional ? { value: null } : { error: `${label}: enter a number${tail}` };
  const v = parseNumber(s);
  if (!Number.isFinite(v)) return { error: `${label}: "${s}" is not a number${tail}` };
  const range = rangeError(label, v, lim, s);
  if (range) return { error: range };
  if (integer && !Number.isInteger(v)) return { error: `${label} = ${fmt(v, 6)} is not a whole number${tail}` };
  return { value: v };
}

/** Makes `input` a text field that keeps what was typed ("4o" stays "4o" to be fixed, not 4). */
export function strictField(input, integer = false) {
  input.type = "text";
  input.inputMode = integer ? "numeric" : "decimal";
  input.autocomplete = "off";
  input.spellcheck = false;
  input.classList.add("num-field");
}
