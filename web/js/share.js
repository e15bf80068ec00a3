// share.js owns the shareable experiment: reading the URL hash once, showing how its settings differ from the running server's and PATCHing them only when the user says so, keeping the hash in step with the server's settings, the Copy-link button and the CSV download link.

import { api, historyUrl, CONFIG_KEYS, GAINS_KEYS } from "./protocol.js";
import { readNumber } from "./number_input.js";
import { $, el, round, sameValue } from "./util.js";

const LINK_LABELS = { kp: "Kp", kd: "Kd", kbd: "Kbd", mhat: "mhat" };

/** Config fields whose change rebuilds the plant or the filters, so the run restarts (Settings::needs_reset). */
const RESETTING = new Set(["filter_hz", "filter_order", "base_stiffness", "base_mass", "base_damping", "friction_scale"]);

/** A value as the diff shows it. */
function show(v) {
  if (Array.isArray(v)) return v.map(show).join(", ");
  if (v === null) return "off";
  if (typeof v === "boolean") return v ? "on" : "off";
  return typeof v === "number" ? String(round(v)) : String(v);
}

const CSV_SECONDS = 60;

/** One value in a link: pairs as `a,b`, booleans 1/0, null as `off`. */
function encode(v) {
  if (Array.isArray(v)) return v.map(round).join(",");
  if (typeof v === "boolean") return v ? "1" : "0";
  if (v === null) return "off";
  if (typeof v === "number") return String(round(v));
  return encodeURIComponent(String(v));
}

/**
 * Reads link value `s` of `key` like `like` (the server's default for that key), strictly and
 * inside `lim` (the server's limit, if any): pair, boolean, number, nullable number or one of
 * `choices`. Returns {value} or {error} in the user's terms.
 */
function decode(key, s, like, lim, choices) {
  const label = LINK_LABELS[key] || key;
  const range = lim ? { min: lim.min, max: lim.max, unit: lim.unit } : null;
  const integer = key === "filter_order";
  if (Array.isArray(like)) {
    const parts = s.split(",");
    if (parts.length !== like.length) return { error: `${label} = "${s}" needs ${like.length} values, as in ${key}=${like.join(",")}` };
    const out = [];
    for (const [j, x] of parts.entries()) {
      const r = readNumber(x, `${label}${j + 1}`, range, { integer });
      if (r.error) return r;
      out.push(r.value);
    }
    return { value: out };
  }
  if (typeof like === "boolean") {
    if (["1", "true", "on"].includes(s)) return { value: true };
    if (["0", "false", "off"].includes(s)) return { value: false };
    return { error: `${label} = "${s}" is not on/off (1 or 0)` };
  }
  if (typeof like === "number") return readNumber(s, label, range, { integer });
  if (like === null) return s === "off" ? { value: null } : readNumber(s, label, range, { optional: true });
  if (typeof like === "string") {
    return !choices || choices.includes(s) ? { value: s } : { error: `${label} = "${s}" is not one of ${choices.join(", ")}` };
  }
  return { error: `${label} can't be set from a link` };
}

/**
 * hooks.gainsAccepted(gains) / hooks.configAccepted(config, reset) take the server's answers to the
 * link's PATCHes. Returns { onAccepted, applyHashOnce }.
 */
export function createShare(state, hooks) {
  const status = $("share-status");
  $("download-csv").href = historyUrl(CSV_SECONDS);

  /**
   * The settings in the link (keys the server's defaults know) and what could not be read:
   * {gains, config, problems: [text]}, or null when the hash has none.
   */
  function parseHash() {
    const h = location.hash.replace(/^#/, "");
    if (!h) return null;
    let p;
    try { p = new URLSearchParams(h); } catch (_) { return { gains: {}, config: {}, problems: ["the link's settings could not be read"] }; }
    const lim = state.limits, d = lim.defaults;
    const gains = {}, config = {}, problems = [];
    for (const [k, raw] of p) {
      const group = GAINS_KEYS.includes(k) ? gains : CONFIG_KEYS.includes(k) ? config : null;
      if (k === "token") continue;
      if (!group || !(k in d)) {
        const pair = k.replace(/[12]$/, "");
        problems.push(pair !== k && Array.isArray(d[pair]) ? `"${k}" is not a setting: a pair goes as ${pair}=${d[pair].join(",")}` : `"${k}" is not a setting`);
        continue;
      }
      const r = decode(k, raw, d[k], lim.gains[k] || lim.config[k], lim.enums && lim.enums[k]);
      if (r.error) problems.push(r.error); else group[k] = r.value;
    }
    return Object.keys(gains).length + Object.keys(config).length + problems.length ? { gains, config, problems } : null;
  }

  /** Every gain, and the config fields that differ from the server's defaults. */
  function buildHash() {
    const g = state.gains, c = state.config, d = state.limits.defaults;
    const parts = [];
    for (const k of GAINS_KEYS) if (g[k] !== undefined) parts.push(`${k}=${encode(g[k])}`);
    for (const k of CONFIG_KEYS) if (c[k] !== undefined && !sameValue(c[k], d[k])) parts.push(`${k}=${encode(c[k])}`);
    return parts.join("&");
  }

  /** After the server accepted new settings: the link follows (never before the link's own settings went out). */
  function onAccepted() {
    if (!state.hashApplied || !state.limits || !state.gains || !state.config) return;
    const h = `#${buildHash()}`;
    if (location.hash !== h) history.replaceState(null, "", `${location.pathname}${location.search}${h}`);
  }

  /** The link's settings that differ from the server's: [{group, key, now, link}]. */
  function diffOf(parsed) {
    const out = [];
    for (const [group, cur] of [["gains", state.gains], ["config", state.config]]) {
      for (const [key, v] of Object.entries(parsed[group])) {
        if (!sameValue(round(cur[key]), Array.isArray(v) ? v.map(round) : round(v))) out.push({ group, key, now: cur[key], link: v });
      }
    }
    return out;
  }

  async function applyParsed(parsed) {
    const errs = [];
    if (Object.keys(parsed.gains).length) {
      const r = await api.patchGains(parsed.gains);
      if (r.ok && r.data) hooks.gainsAccepted(r.data); else errs.push(`gains: ${r.error}`);
    }
    if (Object.keys(parsed.config).length) {
      const r = await api.patchConfig(parsed.config);
      if (r.ok && r.data) hooks.configAccepted(r.data.config || state.config, !!r.data.reset);
      else errs.push(`config: ${r.error}`);
    }
    status.textContent = errs.length ? `Link settings not applied — ${errs.join("; ")}` : "Applied the settings from the link.";
    status.classList.toggle("error", errs.length > 0);
  }

  /** Asks before the link's settings change the running server (other tabs and scripts share it). */
  function askToApply(parsed, diff) {
    const box = document.createElement("div");
    box.id = "link-diff"; box.className = "link-diff link-banner"; box.setAttribute("role", "dialog");
    box.setAttribute("aria-label", "Settings from the link");
    const p = document.createElement("p");
    p.textContent = "This link carries settings that differ from the running server's. Apply them?";
    box.appendChild(p);
    const table = document.createElement("table");
    table.innerHTML = '<thead><tr><th scope="col">setting</th><th scope="col">server now</th><th scope="col">link</th></tr></thead>';
    const body = document.createElement("tbody");
    for (const d of diff) {
      const tr = document.createElement("tr");
      tr.dataset.key = d.key;
      for (const text of [d.key + (RESETTING.has(d.key) ? " ⟲" : ""), show(d.now), show(d.link)]) {
        const td = document.createElement("td"); td.textContent = text; tr.appendChild(td);
      }
      body.appendChild(tr);
    }
    table.appendChild(body);
    box.appendChild(table);
    if (diff.some((d) => RESETTING.has(d.key))) {
      const n = document.createElement("p");
      n.className = "hint";
      n.textContent = "⟲ changes the plant or the filters: applying it resets the running experiment.";
      box.appendChild(n);
    }
    const row = document.createElement("div");
    row.className = "btn-row";
    const yes = document.createElement("button");
    yes.type = "button"; yes.id = "link-apply"; yes.className = "btn btn-primary"; yes.textContent = "Apply the link's settings";
    const no = document.createElement("button");
    no.type = "button"; no.id = "link-ignore"; no.className = "btn"; no.textContent = "Keep the server's";
    row.append(yes, no);
    box.appendChild(row);
    if (parsed.problems.length) {
      box.insertBefore(el("p", { class: "hint" }, "Ignored (the page can't use these values):"), table);
      box.insertBefore(problemList(parsed.problems), table);
    }
    document.body.appendChild(box);
    yes.focus({ preventScroll: true });
    status.textContent = `The link would change ${diff.length} setting${diff.length === 1 ? "" : "s"}; nothing is applied until you choose.`;
    return new Promise((resolve) => {
      yes.addEventListener("click", () => { box.remove(); resolve(true); });
      no.addEventListener("click", () => { box.remove(); resolve(false); });
    });
  }

  /** The link's values that were not read, as a list. */
  function problemList(problems) {
    const ul = el("ul", { class: "link-problems" });
    for (const t of problems) ul.appendChild(el("li", {}, t));
    return ul;
  }

  /** Says, at the top of the window, which of the link's values were left out (nothing of them is applied). */
  function showProblems(problems, rest) {
    const box = el("div", { id: "link-notice", class: "link-diff link-banner", role: "alert" });
    box.appendChild(el("p", {}, `This link has ${problems.length === 1 ? "a value" : "values"} the page can't use, so ${problems.length === 1 ? "it is" : "they are"} ignored${rest ? "" : " (the server's settings are kept)"}:`));
    box.appendChild(problemList(problems));
    const ok = el("button", { type: "button", id: "link-notice-ok", class: "btn" }, "OK");
    ok.addEventListener("click", () => box.remove());
    box.appendChild(ok);
    document.body.appendChild(box);
    status.textContent = `Ignored from the link: ${problems.join("; ")}.`;
    status.classList.add("error");
  }

  async function applyHashOnce() {
    const parsed = parseHash();
    if (parsed) {
      const diff = diffOf(parsed);
      if (parsed.problems.length && !diff.length) showProblems(parsed.problems, false);
      else if (!diff.length) status.textContent = "The link's settings are what the server runs.";
      else if (await askToApply(parsed, diff)) await applyParsed(parsed);
      else status.textContent = "Kept the server's settings; the link now shows them.";
    }
    state.hashApplied = true;
    onAccepted();
  }

  $("btn-copy-link").addEventListener("click", async () => {
    // the token stays out of a shared link
    const u = new URL(location.href);
    u.searchParams.delete("token");
    if (state.limits && state.gains && state.config) u.hash = buildHash();
    status.classList.remove("error");
    try {
      await navigator.clipboard.writeText(u.toString());
      status.textContent = "Link copied (without the token).";
    } catch (_) {
      status.textContent = u.toString();
    }
  });

  return { onAccepted, applyHashOnce };
}
