// share.js owns the shareable experiment: reading the URL hash once, showing how its settings differ from the running server's and PATCHing them only when the user says so, keeping the hash in step with the server's settings, the Copy-link button and the CSV download link.

import { api, historyUrl, CONFIG_KEYS, GAINS_KEYS } from "./protocol.js";
import { $, round, sameValue } from "./util.js";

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

/** Read `s` like `like` (the server's default for that key): pair, boolean, number, nullable number or text; undefined when unreadable. */
function decode(s, like) {
  const num = (x) => { const v = Number(x); return x !== "" && Number.isFinite(v) ? v : undefined; };
  if (Array.isArray(like)) {
    const a = s.split(",").map(Number);
    return a.length === like.length && a.every(Number.isFinite) ? a : undefined;
  }
  if (typeof like === "boolean") return s === "1" || s === "true";
  if (typeof like === "number") return num(s);
  if (like === null) return s === "off" || s === "" ? null : num(s);
  if (typeof like === "string") return s;
  return undefined;
}

/**
 * hooks.gainsAccepted(gains) / hooks.configAccepted(config, reset) take the server's answers to the
 * link's PATCHes. Returns { onAccepted, applyHashOnce }.
 */
export function createShare(state, hooks) {
  const status = $("share-status");
  $("download-csv").href = historyUrl(CSV_SECONDS);

  /** The settings in the link (keys the server's defaults know), or null when the hash has none. */
  function parseHash() {
    const h = location.hash.replace(/^#/, "");
    if (!h) return null;
    const p = new URLSearchParams(h);
    const d = state.limits.defaults;
    const read = (keys) => {
      const out = {};
      for (const k of keys) {
        if (!p.has(k) || !(k in d)) continue;
        const v = decode(p.get(k), d[k]);
        if (v !== undefined) out[k] = v;
      }
      return out;
    };
    const gains = read(GAINS_KEYS), config = read(CONFIG_KEYS);
    return Object.keys(gains).length + Object.keys(config).length ? { gains, config } : null;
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
    box.id = "link-diff"; box.className = "link-diff"; box.setAttribute("role", "group");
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
    status.after(box);
    status.textContent = `The link would change ${diff.length} setting${diff.length === 1 ? "" : "s"}; nothing is applied until you choose.`;
    return new Promise((resolve) => {
      yes.addEventListener("click", () => { box.remove(); resolve(true); });
      no.addEventListener("click", () => { box.remove(); resolve(false); });
    });
  }

  async function applyHashOnce() {
    const parsed = parseHash();
    if (parsed) {
      const diff = diffOf(parsed);
      if (!diff.length) status.textContent = "The link's settings are what the server runs.";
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
