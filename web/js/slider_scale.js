// slider_scale.js owns the value ↔ slider-position mapping of the gain sliders: a piecewise-linear scale that gives the useful region most of the travel, the resolution a drag rounds to, keyboard steps (Shift: fine). Typed numbers are read by number_input.js.

/** Slider positions (the range input runs 0…POSITIONS in integer steps). */
export const POSITIONS = 1000;
/** Share of the travel the useful region [min, useful] gets. */
const SPLIT = 0.8;

const pow10 = (x) => Math.pow(10, Math.floor(Math.log10(x)));
/** The 1-2-5 value at or just above `x`. */
function niceAbove(x) {
  const m = pow10(x), f = x / m;
  return (f <= 1 ? 1 : f <= 2 ? 2 : f <= 5 ? 5 : 10) * m;
}
/** The 1-2-5 value at or just below `x`. */
function niceBelow(x) {
  const m = pow10(x), f = x / m;
  return (f >= 5 ? 5 : f >= 2 ? 2 : 1) * m;
}
/** `v` rounded to a multiple of `step`, without float noise. */
export function snapTo(v, step) {
  const d = Math.max(0, -Math.floor(Math.log10(step) + 1e-9)) + 2;
  return Number((Math.round(v / step) * step).toFixed(Math.min(12, d)));
}

/**
 * A scale for a limit {min, max, step} whose useful region ends at `useful` (values past it get
 * the last 20 % of the travel). `step` is the keyboard step and the drag resolution inside the
 * useful region; past it a drag rounds to about one slider position.
 */
export function makeScale(limit, useful) {
  const { min, max } = limit;
  const step = limit.step > 0 ? limit.step : niceBelow((max - min) / POSITIONS);
  const u = Number.isFinite(useful) && useful > min && useful < max ? useful : max;
  const split = u < max ? SPLIT : 1;
  const coarse = u < max ? Math.max(step, niceAbove((max - u) / ((1 - split) * POSITIONS))) : step;
  return {
    min, max, useful: u, step,
    /** Position 0…POSITIONS of value `v` (unrounded, so a typed value shows where it is). */
    toPos(v) {
      const x = Math.min(max, Math.max(min, v));
      const f = x <= u ? ((x - min) / (u - min)) * split : split + ((x - u) / (max - u)) * (1 - split);
      return f * POSITIONS;
    },
    /** Value at position `p`, rounded to the drag resolution there. */
    fromPos(p) {
      const f = Math.min(1, Math.max(0, p / POSITIONS));
      if (f <= split) return Math.min(u, snapTo(min + (f / split) * (u - min), step));
      return Math.min(max, Math.max(u, snapTo(u + ((f - split) / (1 - split)) * (max - u), coarse)));
    },
    /** Fraction 0…1 of the travel at value `v` (for marks). */
    frac(v) { return this.toPos(v) / POSITIONS; },
    /** The value after a key: arrows ±step (Shift ±step/10), PageUp/Down ±10 steps, Home/End; null for other keys. */
    key(v, key, shift) {
      const s = shift ? step / 10 : step;
      let n;
      switch (key) {
        case "ArrowRight": case "ArrowUp": n = v + s; break;
        case "ArrowLeft": case "ArrowDown": n = v - s; break;
        case "PageUp": n = v + 10 * s; break;
        case "PageDown": n = v - 10 * s; break;
        case "Home": return min;
        case "End": return max;
        default: return null;
      }
      return Math.min(max, Math.max(min, snapTo(n, s)));
    },
  };
}
