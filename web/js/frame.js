// frame.js owns when the canvas views draw: one requestAnimationFrame per frame for all of them, at most MAX_FPS, never while a view is off-screen or the tab hidden, and "lazy" redraws (the picture only aged: a flat trace grew, the time axis moved) at most once per LAZY_MS. It draws nothing itself.

/**
 * Frame-rate cap for the live views [frames/s]: above 30 fps with a margin, below the display's
 * 60 and the stream's 50 updates/s; each frame costs the page ≈ 0.006 core in software (40 fps:
 * 0.25 core during a cubic, 32 fps: 0.20; docs/performance.md).
 */
export const MAX_FPS = 34;
/** Longest a view waits to show a change that moves no trace (a flat line growing, the time axis scrolling) [ms]. */
export const LAZY_MS = 1000;

const pending = new Set();
const forced = new Set(); // drawn even off-screen (not a stream update: an explicit change a test or a scroll may look at)
let raf = 0;
let credit = 1.5; // token bucket: one token per 1/MAX_FPS s, a frame spends one, at most 1.5 saved
let lastFrame = 0;

function frame(ts) {
  raf = 0;
  if (lastFrame) credit = Math.min(1.5, credit + (ts - lastFrame) * MAX_FPS / 1000);
  lastFrame = ts;
  // a 60 Hz display gets MAX_FPS = 34 as about four frames out of seven
  if (credit < 0.95) { raf = requestAnimationFrame(frame); return; }
  credit -= 1;
  const views = [...pending];
  pending.clear();
  const forcedNow = new Set(forced);
  forced.clear();
  for (const v of views) {
    if (v.onScreen === false && !forcedNow.has(v)) { v.deferred = true; continue; }
    try { v.draw(); } catch (e) { console.error("draw failed", e); }
  }
}

/**
 * Draws `view` (an object with draw()) in the next frame; a view off-screen draws when it comes
 * into view, unless `force`.
 */
export function schedule(view, force = false) {
  pending.add(view);
  if (force) forced.add(view);
  if (!raf) raf = requestAnimationFrame(frame);
}

/** Draws `view` within LAZY_MS (a change nobody needs to see at once); a schedule() in between takes it along. */
export function scheduleLazy(view) {
  if (view.lazyTimer) return;
  view.lazyTimer = setTimeout(() => { view.lazyTimer = 0; schedule(view); }, LAZY_MS);
}

const observer = typeof IntersectionObserver === "function" ? new IntersectionObserver((entries) => {
  for (const e of entries) {
    const v = e.target.__view;
    if (!v) continue;
    v.onScreen = e.isIntersecting;
    if (v.onScreen && v.deferred) { v.deferred = false; schedule(v); }
  }
}, { rootMargin: "100px" }) : null;

/** Tracks whether `el` (the view's canvas) is on screen: a view off-screen keeps its changes until it scrolls into view. */
export function watchVisibility(view, el) {
  if (!observer) return;
  el.__view = view;
  observer.observe(el);
}
