// sweep_words.js owns the Sweep & tune panel's wording of values: setting labels, units, percentages, stability verdicts and which job statuses are final. No DOM, no requests.

import { findSetting } from "./sweep_settings.js";
import { gainText, ok } from "./util.js";

const LABELS = { kbd: "Kbd", kp1: "Kp1", kp2: "Kp2", kd1: "Kd1", kd2: "Kd2" };
export const STABILITY_WORDS = { stable: "stable", growing: "unstable (growing)", sustained: "unstable (sustained oscillation)", diverged: "diverged", undetermined: "undetermined (too short to judge)" };

export const labelOf = (name) => LABELS[name] || name;
export const pct = (f) => (ok(f) ? `${Math.round(f * 1000) / 10} %` : "—");
export const isFinal = (s) => s === "done" || s === "cancelled" || s === "failed" || s === "interrupted";

/** The unit of setting `name` ("" when it has none). */
export function unitOf(state, name) { const s = findSetting(state, name); return s && s.lim.unit && s.lim.unit !== "-" ? s.lim.unit : ""; }
/** "[unit]", or "" when the setting has none. */
export function unitText(state, name) { const u = unitOf(state, name); return u ? `[${u}]` : ""; }
/** "Kbd 80 1/s". */
export const withUnit = (state, name, v) => `${labelOf(name)} ${gainText(v)}${unitOf(state, name) ? ` ${unitOf(state, name)}` : ""}`;
