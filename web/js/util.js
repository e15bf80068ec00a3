// util.js owns the small helpers every view shares: element lookup, number checks and rounding, inline error messages.

export const $ = (id) => document.getElementById(id);

/** A finite number. */
export const ok = (v) => typeof v === "number" && Number.isFinite(v);

/** Strip float noise for display and links (10 significant digits). */
export const round = (v) => (ok(v) ? Number(v.toPrecision(10)) : v);

/** Show (or, with empty `text`, hide) an inline error; marks `input` aria-invalid while shown. */
export function showError(el, input, text) {
  if (text) { el.textContent = text; el.hidden = false; } else { el.textContent = ""; el.hidden = true; }
  if (input) {
    if (text) input.setAttribute("aria-invalid", "true"); else input.removeAttribute("aria-invalid");
  }
}

/** Deep equality of the JSON values the API uses (numbers, strings, booleans, null, arrays). */
export function sameValue(a, b) {
  if (Array.isArray(a) || Array.isArray(b)) {
    return Array.isArray(a) && Array.isArray(b) && a.length === b.length && a.every((x, i) => sameValue(x, b[i]));
  }
  return a === b;
}
