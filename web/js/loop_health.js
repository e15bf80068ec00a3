// loop_health.js owns how the header's loop-health read-out is judged: amber when overruns rise, red when they rise fast or the p99 jitter exceeds a period; the tooltips and the hint that say what each number and colour means and what to do.

import { ok } from "./util.js";

/** Seconds an overrun keeps the read-out amber. */
const RECENT_S = 10;
/** Overruns per second that make it red. */
const MANY_PER_S = 5;

const TIPS = {
  "lh-rate": "Achieved loop rate over the last second (nominal 1/dt).",
  "lh-simtime": "Simulation time of the current run (restarts at 0 on a reset).",
  "lh-jitter": "How late the loop's ticks start: 99th percentile and maximum since the server started [µs]. Red when p99 exceeds one period.",
  "lh-overruns": "Ticks that started more than one period late, since the server started. Amber when it rose in the last 10 s, red at ≥ 5 per second.",
  "lh-dropped": "Samples or events the server dropped because a consumer (this page, Rerun) was slow.",
  "lh-missed": "Samples this page missed (it lagged behind the stream).",
};

/** What the read-out measures, and what amber and red mean (the whole read-out's tooltip). */
const ABOUT = "Loop health: how punctually the server's 500 Hz simulation loop runs on this machine (not how well the arm is damped). "
  + "Amber: some ticks started late in the last 10 s; red: many per second, or the p99 lateness exceeds a period. "
  + "Either means the machine is busy (other programs, builds, too many browser tabs). "
  + "The simulation stays exact (it steps a fixed dt and catches up late ticks); only the live view and the real-time pace slip. "
  + "To clear it: close or pause other heavy programs, or run the server on a quieter machine.";

/** The line shown next to the read-out while it is amber or red. */
const HINT = {
  warn: "loop late now and then: the machine is busy; results are still exact (hover for more)",
  bad: "loop falling behind: the machine is busy; close other heavy programs (results are still exact; hover for more)",
};

/** Judges the `loop` frames. Returns { update(loopMsg, dtSeconds) }: sets the classes and tooltips. */
export function createLoopHealth(root) {
  for (const [id, tip] of Object.entries(TIPS)) {
    const el = document.getElementById(id);
    const row = el && el.closest("div");
    if (row) row.title = `${tip}\n\n${ABOUT}`;
  }
  root.title = ABOUT;
  const hint = document.getElementById("lh-hint");
  if (hint) hint.title = ABOUT;
  let prev = null, lastRise = -Infinity;
  function update(l, dt) {
    const now = performance.now() / 1000;
    const period = (ok(dt) ? dt : 0.002) * 1e6;
    const j = l.jitter_us || {};
    let rise = 0;
    if (prev && ok(l.overruns) && ok(prev.overruns) && l.overruns >= prev.overruns) rise = l.overruns - prev.overruns;
    const secs = prev ? Math.max(0.5, now - prev.at) : 1;
    if (rise > 0) lastRise = now;
    prev = { overruns: l.overruns, at: now };
    const jitterBad = ok(j.p99) && j.p99 > period;
    const overrunsBad = rise / secs >= MANY_PER_S;
    const overrunsWarn = now - lastRise <= RECENT_S;
    const level = jitterBad || overrunsBad ? "bad" : overrunsWarn ? "warn" : "ok";
    root.classList.toggle("lh-warn", level === "warn");
    root.classList.toggle("lh-bad", level === "bad");
    const mark = (id, cls) => {
      const row = document.getElementById(id)?.closest("div");
      if (!row) return;
      row.classList.toggle("lh-item-bad", cls === "bad");
      row.classList.toggle("lh-item-warn", cls === "warn");
    };
    mark("lh-jitter", jitterBad ? "bad" : "ok");
    mark("lh-overruns", overrunsBad ? "bad" : overrunsWarn ? "warn" : "ok");
    if (root.dataset.level !== level) {
      root.dataset.level = level;
      if (hint) { hint.textContent = HINT[level] || ""; hint.hidden = !HINT[level]; hint.className = `lh-hint lh-hint-${level}`; }
    }
    return level;
  }
  return { update };
}
