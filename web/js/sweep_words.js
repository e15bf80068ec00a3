// sweep_words.js owns the Sweep & tune panel's wording of values: setting labels, units, percentages, stability verdicts, which job statuses are final, motion names, and whether a value is past the dashboard's edge. No DOM, no requests.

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

/** A motion's name as the API gives it (`cubic`, `cubic@1,1`, `circle@0,0`) in words. */
export function motionWords(name) {
  const [kind, at] = String(name).split("@");
  const [x, y] = (at || "0,0").split(",").map(Number);
  if (kind === "cubic") return x === 1 && y === 1 ? "the return cubic (1,1) → (0,0)" : x === 0 && y === 0 ? "the cubic (0,0) → (1,1)" : `the cubic from (${x},${y})`;
  return x === 0 && y === 0 ? `the ${kind}` : `the ${kind} from (${x},${y})`;
}

/**
 * The lowest edge of the dashboard's motions (`state.dashboardEdges`: the server's scan at the
 * live settings) that `values` ({name: v}) set Kbd at or past, or null: below it, no scan known,
 * damping off, or the values change more than Kbd (the scan is for the live settings, so it
 * cannot judge other values).
 */
export function pastDashboardEdge(state, values) {
  const e = state.dashboardEdges, g = state.gains;
  if (!e || !e.binding || !g || !g.damping || !values || !ok(values.kbd)) return null;
  if (Object.keys(values).some((k) => k !== "kbd")) return null;
  return values.kbd >= e.binding.kbd ? e.binding : null;
}

/** Says that Kbd `kbd` is at or past the dashboard's binding edge `b`, which `who` did not judge. */
export const dashboardEdgeText = (kbd, b, who) => `Kbd ${gainText(kbd)} is at or above ${gainText(b.kbd)}, where ${motionWords(b.motion)} — a motion the dashboard runs — ${b.source === "simulated" ? "ends in a limit cycle in simulation" : "is past its linear stability limit"}: ${who} did not judge that motion.`;
