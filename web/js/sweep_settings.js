// sweep_settings.js owns what a sweep's setting names mean on the live loop: the numeric settings a sweep may vary (from the server's limits, pairs split into kp1/kp2 …), their live values, and setting a point's values with PATCH /api/gains and /api/config. No drawing, no panel state.

import { api } from "./protocol.js";

/** The numeric settings a sweep may vary, with their limits: [{name, lim, group, key, j}] (j: the joint of a pair, else null). */
export function settable(state) {
  const lim = state.limits;
  if (!lim) return [];
  const out = [];
  for (const group of ["gains", "config"]) {
    for (const [key, l] of Object.entries(lim[group])) {
      if (!l || typeof l.min !== "number" || typeof l.max !== "number") continue;
      if (Array.isArray(lim.defaults[key])) for (const j of [0, 1]) out.push({ name: `${key}${j + 1}`, lim: l, group, key, j });
      else out.push({ name: key, lim: l, group, key, j: null });
    }
  }
  return out;
}

/** The setting a sweep name refers to, or null. */
export const findSetting = (state, name) => settable(state).find((s) => s.name === name) || null;

/** The live value of setting `s` (from `state.gains` / `state.config`), or null. */
export function currentValue(state, s) {
  const src = s.group === "gains" ? state.gains : state.config;
  const v = src ? src[s.key] : null;
  return s.j === null ? v : Array.isArray(v) ? v[s.j] : null;
}

/**
 * Sets `values` ({name: v}, names as the sweep API spells them) on the live loop: one PATCH of
 * the gains, one of the config (a pair keeps its other joint's live value). The server's answers
 * go to hooks.gainsAccepted(g) / hooks.configAccepted(config, reset).
 * Returns {errors: [text], reset} (reset: the config change restarted the run).
 */
export async function applySettings(state, hooks, values) {
  const gains = {}, config = {};
  for (const [name, v] of Object.entries(values)) {
    const s = findSetting(state, name);
    if (!s) return { errors: [`${name} is not a live setting`], reset: false };
    const target = s.group === "gains" ? gains : config;
    if (s.j === null) target[s.key] = v;
    else {
      const live = (s.group === "gains" ? state.gains : state.config) || {};
      const pair = target[s.key] || [...(live[s.key] || [])];
      pair[s.j] = v; target[s.key] = pair;
    }
  }
  const errors = [];
  let reset = false;
  if (Object.keys(gains).length) {
    const r = await api.patchGains(gains);
    if (r.ok && r.data) hooks.gainsAccepted(r.data); else errors.push(`gains: ${r.error}`);
  }
  if (Object.keys(config).length) {
    const r = await api.patchConfig(config);
    if (r.ok && r.data) { reset = !!r.data.reset; hooks.configAccepted(r.data.config || state.config, reset); } else errors.push(`config: ${r.error}`);
  }
  return { errors, reset };
}
