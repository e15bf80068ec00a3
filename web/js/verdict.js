// verdict.js owns the headline of the "Is this gain better?" panel: one sentence that weighs settling time against peak, RMS, tracking error, max |τ| and overshoot of the live run vs the baseline, names an instability, and says whether it is good, a trade-off or bad. Pure (no DOM).

import { fmt } from "./chart.js";
import { gainText, ok } from "./util.js";

/** A cost counts when the live run is worse than the baseline by more than this [%]. */
export const WORSE_PCT = 10;
/** Overshoot past the target that is named whatever the baseline does (fraction of the move). */
export const OVERSHOOT_FRAC = 0.1;

/** 100·(live − twin)/twin: how much worse (positive) the live value is. */
function worsePct(live, twin) {
  return ok(live) && ok(twin) && twin > 0 ? (100 * (live - twin)) / twin : null;
}

/** "a", "a and b", "a, b and c". */
function listText(parts) {
  return parts.length <= 1 ? parts.join("") : `${parts.slice(0, -1).join(", ")} and ${parts[parts.length - 1]}`;
}

/** What the live run pays for its settling compared with the baseline, as phrases ("peak +85 %"); the joints' tracking error is not one (see below). */
export function costs(live, twin) {
  const out = [];
  // past double, a factor reads better than "+11277 %"
  const add = (name, a, b, scale, unit) => {
    const w = worsePct(a, b);
    if (!ok(w) || !(w > WORSE_PCT)) return;
    const f = 1 + w / 100;
    out.push(w > 100 ? `${name} ×${f < 10 ? f.toFixed(1) : f.toFixed(0)} (${fmt(a * scale, 3)} vs ${fmt(b * scale, 3)} ${unit})` : `${name} +${w.toFixed(0)} %`);
  };
  add("peak", live.peak_base_excursion_m, twin.peak_base_excursion_m, 1000, "mm");
  add("RMS", live.rms_base_after_motion_m, twin.rms_base_after_motion_m, 1000, "mm");
  // not the tracking error: with damping on the arm moves on purpose to damp the base, so its
  // tracking error always rises; the table shows it as that cost, the verdict does not count it
  add("max |τ|", live.max_abs_tau_Nm, twin.max_abs_tau_Nm, 1, "N m");
  const over = Array.isArray(live.overshoot_frac) ? live.overshoot_frac : [];
  over.forEach((o, j) => { if (ok(o) && o > OVERSHOOT_FRAC) out.push(`joint ${j + 1} overshoots ${(100 * o).toFixed(0)} %`); });
  return out;
}

/** "unstable: sustained oscillation at 14.5 rad/s (±25.0 mm)" for a run whose oscillation does not die out, else null. */
export function instabilityText(r) {
  const o = r && r.sustained_oscillation;
  if (!o || !ok(o.freq_rad_s)) return null;
  return `unstable: ${o.growing ? "growing" : "sustained"} oscillation at ${o.freq_rad_s.toFixed(1)} rad/s`
    + `${ok(o.amplitude_m) ? ` (±${fmt(o.amplitude_m * 1000, 3)} mm)` : ""}`;
}

/** The laws that do not use Kbd. */
export const KBD_FREE_LAWS = new Set(["lqg", "lqr_ideal"]);

/** Each law's name as the page shows it (`lqr_ideal` is a bound: not realisable). */
export const LAW_LABEL = Object.freeze({
  lew_moon: "Lew & Moon",
  scheduled: "scheduled Lew & Moon",
  lqg: "LQG",
  lqr_ideal: "LQR on the true state (not realisable)",
});

const pairText = (p) => (Array.isArray(p) ? p.map(gainText).join("/") : gainText(p));

/**
 * Which settings a verdict judged, and what changed since: {label, changed, text}. `judged` are
 * the gains in force when the run started, `now` the current ones (GainsView objects).
 * label: "Kbd 45"; changed: ["Kbd is now 70"]; text: the clause the headline ends with. `law`
 * (the `law` setting): for `scheduled` the Kbd setting is a cap; `lqg` and `lqr_ideal` do not
 * use Kbd, so their label is the law's name and a Kbd change is not a change.
 */
export function judgedFor(judged, now, law = "lew_moon") {
  if (!judged) return null;
  // A law change resets the run, so the run judged ran the current law.
  const usesKbd = !KBD_FREE_LAWS.has(law);
  const off = judged.damping === false ? " (damping off)" : "";
  const label = usesKbd
    ? `${law === "scheduled" ? "scheduled Kbd ≤ " : "Kbd "}${gainText(judged.kbd)}${off}`
    : LAW_LABEL[law];
  const changed = [];
  if (now) {
    if (usesKbd && now.kbd !== judged.kbd) changed.push(`Kbd${law === "scheduled" ? " cap" : ""} is now ${gainText(now.kbd)}`);
    for (const [key, name] of [["kp", "Kp"], ["kd", "Kd"]]) {
      if (pairText(now[key]) !== pairText(judged[key])) changed.push(`${name} is now ${pairText(now[key])}`);
    }
    if (now.damping !== judged.damping) changed.push(`damping is now ${now.damping ? "on" : "off"}`);
  }
  const text = changed.length ? ` — for ${label}; ${listText(changed)}: run again to judge it` : ` (for ${label})`;
  return { label, changed, text };
}

/**
 * The headline for a metrics message: {text, cls} with cls "good", "tradeoff", "bad" or
 * "neutral". `status(r)` is the badge word of a run; `settled(r)` whether the server says settled;
 * `hold` the settled hold text (" for 3 s").
 */
export function verdict(m, { settled, status, hold }) {
  const live = m.live || {}, twin = m.twin || {}, imp = m.improvement_pct || {};
  const tm = ok(m.t_run_s) ? m.t_run_s : ok(m.t_motion_s) ? m.t_motion_s : null;
  if (live.status === "diverged") {
    return { text: `Live run diverged${ok(live.diverged_at_s) ? ` ${fmt(live.diverged_at_s, 3)} s after the start` : ""} — no settling`, cls: "bad" };
  }
  const unstable = instabilityText(live);
  if (unstable) return { text: `${unstable[0].toUpperCase()}${unstable.slice(1)} — the live run does not settle`, cls: "bad" };
  const liveOk = settled(live), twinOk = settled(twin);
  const paid = costs(live, twin);
  const but = paid.length ? `, but ${listText(paid)}` : "";
  if (liveOk && twinOk) {
    const st = ok(imp.settling_time) ? imp.settling_time
      : ok(twin.settling_time_s) && twin.settling_time_s > 0 ? (100 * (twin.settling_time_s - live.settling_time_s)) / twin.settling_time_s : null;
    if (!ok(st)) return { text: "Both runs settled", cls: "neutral" };
    // past double, a factor ("×3.3 slower") reads better than "227 % slower"
    const slow = st < 0 && ok(live.settling_time_s) && ok(twin.settling_time_s) && twin.settling_time_s > 0 ? live.settling_time_s / twin.settling_time_s : 0;
    const amount = slow >= 2 ? `×${slow < 10 ? slow.toFixed(1) : slow.toFixed(0)}` : `${Math.abs(st).toFixed(0)} %`;
    const head = `${amount} ${st >= 0 ? "faster" : "slower"} settling than baseline`
      + ` (${fmt(live.settling_time_s, 3)} s vs ${fmt(twin.settling_time_s, 3)} s)`;
    // "but" joins a good result to its cost; a slower settling and a cost are both bad
    if (st < 0) return { text: `${head}${paid.length ? `, and ${listText(paid)}` : ""}`, cls: "bad" };
    return { text: paid.length ? `Settles ${Math.abs(st).toFixed(0)} % faster (${fmt(live.settling_time_s, 3)} s vs ${fmt(twin.settling_time_s, 3)} s)${but}` : head, cls: paid.length ? "tradeoff" : "good" };
  }
  if (liveOk && !twinOk && tm !== null) {
    // the baseline needs at least until now (if it is in the band, since then): a lower bound
    const twinAtLeast = ok(twin.settling_time_s) ? twin.settling_time_s : tm;
    const lb = twinAtLeast > 0 ? (100 * (twinAtLeast - live.settling_time_s)) / twinAtLeast : null;
    const tw = status(twin);
    return {
      text: `Settled in ${fmt(live.settling_time_s, 3)} s — baseline ${tw === "ringing" ? "still ringing" : tw}`
        + (ok(lb) && lb > 0 ? ` (≥ ${lb.toFixed(0)} % faster so far)` : "") + but,
      cls: paid.length ? "tradeoff" : "good",
    };
  }
  if (twinOk && !liveOk) {
    const lv = status(live);
    return { text: `Baseline settled in ${fmt(twin.settling_time_s, 3)} s — live ${lv === "ringing" ? "still ringing" : lv}`, cls: "bad" };
  }
  return { text: `Running — waiting for both runs to stay inside ±5 % of their peak${hold}…`, cls: "neutral" };
}
