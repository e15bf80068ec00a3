// protocol.js owns the wire contract of docs/protocol.md: field names, message kinds, fallback limits, the REST helper and the auto-reconnecting stream.

/** Simulation tick [s]; sim time t = tick × DT. */
export const DT = 0.002;

/** Every column of a `samples` frame (Sample keys except `seq`). */
export const SAMPLE_KEYS = Object.freeze([
  "t", "y_b", "y_b_dot", "q1", "q2", "q1_dot", "q2_dot", "q1_d", "q2_d",
  "tau1", "tau2", "tip_x", "tip_y", "y_b_twin", "sigma_h12", "clipped", "jitter_us",
]);

/** Stream frame types. */
export const MSG = Object.freeze({
  HELLO: "hello", SAMPLES: "samples", EVENT: "event", METRICS: "metrics", LOOP: "loop",
});

/** `kind` of an `event` frame. */
export const EVENT = Object.freeze({
  GAINS: "gains", CONFIG: "config", MOTION_START: "motion_start", MOTION_END: "motion_end",
  RESET: "reset", PAUSED: "paused", RESUMED: "resumed", KICK: "kick", FAULT: "fault",
});

export const TRAJECTORIES = Object.freeze(["cubic", "circle"]);
export const TDE = Object.freeze(["filtered", "raw"]);
export const DAMPING_SIGN = Object.freeze(["flipped", "paper"]);
export const H12_ARG = Object.freeze(["qd", "q"]);

/** The default Gains (protocol.md example; also the paper's Kp, Kd, and Kbd ≈ 40 for its 40 % result). */
export const DEFAULT_GAINS = Object.freeze({ kp: [30, 30], kd: [0.8, 0.6], kbd: 40, damping: true });

/** The default Config (protocol.md example). */
export const DEFAULT_CONFIG = Object.freeze({
  tde: "filtered", damping_sign: "flipped", h12_arg: "qd", filter_hz: 4.0, filter_order: 3,
  mhat: [0.028, 0.005], torque_limit: null, quantize: true, base_stiffness: 38.67,
  base_mass: 4.0, base_damping: 1.35, friction_scale: 1.0,
});

/**
 * Fallback for `GET /api/limits` when the server sends none (same shape).
 * `paper` is the paper's value, or the spec default where the paper's is unusable: kbd 40
 * (the paper's 300 is past this plant's limit ≈ 115; it lives in FALLBACK_PAPER.kbd_paper_literal).
 */
export const FALLBACK_LIMITS = Object.freeze({
  gains: {
    kp: { min: 0, max: 500, paper: 30, unit: "N m/rad" },
    kd: { min: 0, max: 20, paper: [0.8, 0.6], unit: "N m s/rad" },
    kbd: { min: 0, max: 1000, paper: 40, unit: "1/s" },
  },
  config: {
    filter_hz: { min: 0.5, max: 100, paper: 4, unit: "Hz" },
    filter_order: { min: 1, max: 8, paper: 3, unit: "" },
    mhat: { min: 1e-4, max: 1, paper: [0.028, 0.005], unit: "kg m²" },
    torque_limit: { min: 0.01, max: 50, paper: null, unit: "N m" },
    base_stiffness: { min: 1, max: 10000, paper: 38.67, unit: "N/m" },
    base_mass: { min: 0.1, max: 100, paper: 4.0, unit: "kg" },
    base_damping: { min: 0, max: 1000, paper: 1.35, unit: "N s/m" },
    friction_scale: { min: 0, max: 10, paper: 1.0, unit: "" },
  },
});

/** Extra facts the server may send next to the ranges (`paper` block of `GET /api/limits`). */
export const FALLBACK_PAPER = Object.freeze({
  kp: [30, 30], kd: [0.8, 0.6], mhat: [0.028, 0.005],
  kbd_paper_literal: 300, kbd_stability_limit_approx: 115,
});
export const FALLBACK_IMPULSE = Object.freeze({ min: -5, max: 5, step: 0.01, unit: "N s" });
export const FALLBACK_STEP_TICKS = Object.freeze({ min: 1, max: 5000, step: 1, unit: "-" });

/**
 * Merge server limits over the fallback so a missing entry never breaks a control.
 * Result: {gains:{kp,kd,kbd}, config:{…}, paper:{kp:[2],kd:[2],mhat:[2],kbd_paper_literal,kbd_stability_limit_approx},
 * impulse_ns, step_ticks}; a per-joint `paper` pair from the `paper` block overrides a scalar one.
 */
export function mergeLimits(server) {
  const sv0 = server && typeof server === "object" ? server : {};
  const out = {
    gains: {}, config: {},
    paper: { ...FALLBACK_PAPER, ...(sv0.paper && typeof sv0.paper === "object" ? sv0.paper : {}) },
    impulse_ns: { ...FALLBACK_IMPULSE, ...(sv0.impulse_ns || {}) },
    step_ticks: { ...FALLBACK_STEP_TICKS, ...(sv0.step_ticks || {}) },
  };
  for (const group of ["gains", "config"]) {
    const fb = FALLBACK_LIMITS[group];
    const sv = (server && typeof server === "object" && server[group]) || {};
    for (const key of Object.keys(fb)) {
      const s = sv[key] && typeof sv[key] === "object" ? sv[key] : {};
      out[group][key] = { ...fb[key], ...s };
    }
  }
  for (const [group, key] of [["gains", "kp"], ["gains", "kd"], ["config", "mhat"]]) {
    if (Array.isArray(out.paper[key])) out[group][key].paper = out.paper[key];
  }
  return out;
}

/** Paper value of joint j (limits may give one number for both joints or one per joint). */
export function paperValue(limit, j = 0) {
  const p = limit ? limit.paper : null;
  if (Array.isArray(p)) return typeof p[j] === "number" ? p[j] : null;
  return typeof p === "number" ? p : null;
}

const token = new URLSearchParams(location.search).get("token");

/** Result of an API call: `ok`, HTTP `status`, parsed `data` (or null), and `error` text when not ok. */
export async function request(method, path, body) {
  const headers = {};
  if (body !== undefined) headers["Content-Type"] = "application/json";
  if (token && method !== "GET") headers.Authorization = `Bearer ${token}`;
  let resp;
  try {
    resp = await fetch(path, {
      method, headers, body: body === undefined ? undefined : JSON.stringify(body), cache: "no-store",
    });
  } catch (e) {
    return { ok: false, status: 0, data: null, error: "server unreachable" };
  }
  const text = await resp.text().catch(() => "");
  let data = null;
  try { data = text ? JSON.parse(text) : null; } catch (_) { data = null; }
  if (resp.ok) return { ok: true, status: resp.status, data, error: null };
  let error = data && typeof data.error === "string" ? data.error : "";
  if (!error) error = `HTTP ${resp.status}${text ? ": " + text.slice(0, 160) : ""}`;
  if (data && data.allowed) error += ` (allowed: ${data.allowed})`;
  return { ok: false, status: resp.status, data, error, field: data ? data.field : null };
}

export const api = {
  health: () => request("GET", "/api/health"),
  gains: () => request("GET", "/api/gains"),
  patchGains: (partial) => request("PATCH", "/api/gains", partial),
  config: () => request("GET", "/api/config"),
  patchConfig: (partial) => request("PATCH", "/api/config", partial),
  limits: () => request("GET", "/api/limits"),
  motion: (trajectory) => request("POST", "/api/motion", { trajectory }),
  reset: () => request("POST", "/api/reset"),
  pause: () => request("POST", "/api/pause"),
  resume: () => request("POST", "/api/resume"),
  step: (ticks) => request("POST", "/api/step", { ticks }),
  kick: (impulse_ns) => request("POST", "/api/kick", { impulse_ns }),
  rerun: () => request("GET", "/api/rerun"),
  /** The last `seconds` of samples as `{seq0, n, cols}` (the samples-frame shape; seq0 null when empty). */
  historyJson: (seconds) => request("GET", `/api/history?seconds=${seconds}&format=json`),
};

/** CSV of the last `seconds` of history (a plain GET, so a link works). */
export function historyUrl(seconds) { return `/api/history?seconds=${seconds}`; }

/**
 * Open `/api/stream` and keep it open: on close, retry with exponential backoff
 * (0.5 s doubling to 8 s, reset after a successful open).
 * Callbacks: onMessage(obj), onState("connecting"|"connected"|"reconnecting", detail).
 * Returns { close() }.
 */
export function connect({ onMessage, onState }) {
  let ws = null;
  let delay = 500;
  let timer = 0;
  let stopped = false;
  const base = `${location.protocol === "https:" ? "wss:" : "ws:"}//${location.host}/api/stream`;
  const url = token ? `${base}?token=${encodeURIComponent(token)}` : base;

  function open() {
    onState(ws ? "reconnecting" : "connecting", 0);
    ws = new WebSocket(url);
    ws.onopen = () => { delay = 500; onState("connected", 0); };
    ws.onmessage = (ev) => {
      let msg;
      try { msg = JSON.parse(ev.data); } catch (_) { return; }
      if (msg && typeof msg.type === "string") onMessage(msg);
    };
    ws.onclose = () => {
      if (stopped) return;
      onState("reconnecting", delay);
      clearTimeout(timer);
      timer = setTimeout(open, delay);
      delay = Math.min(delay * 2, 8000);
    };
    ws.onerror = () => { /* onclose follows and schedules the retry */ };
  }
  open();
  return {
    close() { stopped = true; clearTimeout(timer); if (ws) ws.close(); },
  };
}
