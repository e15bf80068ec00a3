// util.js owns the small helpers every view shares: element lookup, number checks and rounding, inline error messages.

export const $ = (id) => document.getElementById(id);

/** A finite number. */
export const ok = (v) => typeof v === "number" && Number.isFinite(v);

/** A gain or setting as the page writes it in text: 4 significant digits ("92.8", not "92.79912180370756"). */
export const gainText = (v) => (ok(v) ? String(Number(v.toPrecision(4))) : String(v));

/** Strip float noise for display and links (10 significant digits). */
export const round = (v) => (ok(v) ? Number(v.toPrecision(10)) : v);

/** Sets `el`'s text (and, if given, class) only when it differs: an unchanged read-out costs no style or paint. */
export function setText(el, text, cls) {
  if (el.textContent !== text) el.textContent = text;
  if (cls !== undefined && el.className !== cls) el.className = cls;
}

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

/** A new `tag` element: `attrs` set as properties where the element has them (`class` as its
 * class name), else as attributes; `text` as its text. */
export function el(tag, attrs = {}, text) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "class") e.className = v; else if (k in e) e[k] = v; else e.setAttribute(k, v);
  }
  if (text !== undefined) e.textContent = text;
  return e;
}
