// protocol.js owns the wire contract of docs/protocol.md: field and key lists, message kinds, the shape of the server's limits, the REST helper and the auto-reconnecting stream.

/** Every column of a `samples` frame (Sample keys except `seq`). */
export const SAMPLE_KEYS = Object.freeze([
  "t", "y_b", "y_b_dot", "q1", "q2", "q1_dot", "q2_dot", "q1_d", "q2_d",
  "tau1", "tau2", "tip_x", "tip_y", "y_b_twin", "sigma_h12", "clipped", "jitter_us",
]);

/** Stream frame types. */
export const MSG = Object.freeze({
  HELLO: "hello", SAMPLES: "samples", EVENT: "event", METRICS: "metrics", LOOP: "loop",
  ANALYSIS: "analysis",
  NOTEBOOK: "notebook",
  SWEEP: "sweep",
  EDGES: "edges",
});

/** Fields of an `analysis` frame (and `GET/POST /api/analysis`) the page reads, besides `type`. */
export const ANALYSIS_KEYS = Object.freeze([
  "posture", "spectral_radius", "stable", "base_mode", "kbd_limit", "kbd_in_use", "kbd_margin", "kbd_limit_along",
  "motion_ends", "modes", "locus", "assumptions", "settings",
]);

/** `kind` of an `event` frame. */
export const EVENT = Object.freeze({
  GAINS: "gains", CONFIG: "config", MOTION_START: "motion_start", MOTION_END: "motion_end",
  RESET: "reset", PAUSED: "paused", RESUMED: "resumed", KICK: "kick", FAULT: "fault",
});


/** Gains fields the page reads and writes (`GET/PATCH /api/gains`, `hello.gains`, `limits.defaults`). */
export const GAINS_KEYS = Object.freeze(["kp", "kd", "kbd", "damping"]);

/** Config fields the page reads and writes (`GET/PATCH /api/config`, `hello.config`, `limits.defaults`). */
export const CONFIG_KEYS = Object.freeze([
  "tde", "damping_sign", "h12_arg", "filter_hz", "filter_order", "mhat", "torque_limit",
  "law", "lqg_base", "lqg_base_rate", "lqg_joint", "lqg_torque", "schedule_margin", "quantize",
  "base_stiffness", "base_mass", "base_damping", "friction_scale", "shaper", "shaper_wd", "shaper_zeta",
  "settling_band_abs_mm",
]);

/** Fields of the `hello` frame the page reads. */
export const HELLO_KEYS = Object.freeze([
  "type", "gains", "config", "limits", "paused", "motion", "motion_start_t", "fault", "rerun_url", "seq",
]);

/** Fields of a `metrics` frame (and `GET /api/metrics`) the page reads. */
export const METRICS_KEYS = Object.freeze([
  "type", "motion", "motion_start_t", "t_motion_s", "run", "run_start_t", "t_run_s", "live", "twin", "improvement_pct",
]);

/** Fields of a recorded run (`GET /api/runs`; `GET /api/runs/{id}` adds `trace`). */
export const RUN_KEYS = Object.freeze([
  "id", "started_at", "source", "kind", "motion", "start_q", "end_q", "direction", "kick_impulse_ns",
  "duration_s", "end", "settings", "settings_changed_at_s", "start", "live", "twin", "improvement_pct",
  "fault", "note", "tags",
]);

/** Fields of `GET /api/sweeps/{id}` (a sweep, tune or compare job). */
export const SWEEP_JOB_KEYS = Object.freeze([
  "id", "kind", "status", "progress", "created_at", "elapsed_s", "request", "kbd_limit",
  "results_from", "results", "summary", "tune", "compare", "error", "notebook_id", "notebook_error",
]);

/** Fields of one row of a compare job's `compare.rows`. */
export const COMPARE_ROW_KEYS = Object.freeze([
  "candidate", "unavailable", "nominal", "spread", "law", "past_edge", "best", "commands",
  "sweep_command",
]);

/** Fields of a compare row's `nominal` (worst over the motions, nominal plant). */
export const COMPARE_NOMINAL_KEYS = Object.freeze([
  "settling_time_s", "settling_time_abs_s", "peak_base_excursion_m", "max_abs_tau_Nm",
  "max_track_err_rad", "residual_energy_m2s", "stable",
]);

/** Fields of a compare row's `spread` (p95 over the Monte Carlo plants). */
export const COMPARE_SPREAD_KEYS = Object.freeze([
  "plants", "p95_settling_time_s", "p95_settling_time_abs_s", "p95_peak_base_excursion_m",
  "fraction_unstable",
]);

/** Fields of a `sweep` frame (a job's progress), besides `type`. */
export const SWEEP_PROGRESS_KEYS = Object.freeze(["id", "kind", "status", "progress", "results"]);

/** Fields of a `loop` frame the page reads. */
export const LOOP_KEYS = Object.freeze([
  "type", "rate_hz", "ticks", "overruns", "sim_time_s", "realtime_factor", "jitter_us", "dropped", "clients", "refused_clients", "paused",
]);

/**
 * The server's limits (`GET /api/limits`, `hello.limits`) in the shape the page uses, or null while
 * they are missing or incomplete: the page has no built-in copy of any range or default.
 * Result: {gains:{kp,kd,kbd}, config:{…}, paper:{…}, impulse_ns, step_ticks, defaults:{GAINS_KEYS…, CONFIG_KEYS…},
 * dt, settled_hold_s, studies (the study defaults: duration_s, margin, rounds, max_rounds, spreads, max_runs,
 * max_sim_seconds)}; a per-joint `paper` pair from the `paper` block overrides a scalar one.
 */
export function normalizeLimits(server) {
  const obj = (v) => (v && typeof v === "object" && !Array.isArray(v) ? v : null);
  const sv = obj(server);
  if (!sv || !obj(sv.gains) || !obj(sv.config) || !obj(sv.defaults)) return null;
  const num = (v) => (typeof v === "number" && Number.isFinite(v) ? v : null);
  const out = {
    gains: {}, config: {},
    paper: { ...(obj(sv.paper) || {}) },
    impulse_ns: obj(sv.impulse_ns), step_ticks: obj(sv.step_ticks),
    defaults: { ...sv.defaults },
    dt: num(sv.dt), settled_hold_s: num(sv.settled_hold_s),
    studies: obj(sv.studies) && obj(sv.studies.spreads) ? { ...sv.studies, spreads: { ...sv.studies.spreads } } : null,
  };
  for (const group of ["gains", "config"]) {
    for (const [key, lim] of Object.entries(sv[group])) if (obj(lim)) out[group][key] = { ...lim };
  }
  for (const [group, key] of [["gains", "kp"], ["gains", "kd"], ["config", "mhat"]]) {
    if (Array.isArray(out.paper[key]) && out[group][key]) out[group][key].paper = out.paper[key];
  }
  return out;
}

/** The sampled-loop Kbd stability limit [1/s] the server reports (`paper.kbd_stability_limit_approx`), or null. */
export function kbdStabilityLimit(limits) {
  const v = limits && limits.paper ? limits.paper.kbd_stability_limit_approx : null;
  return typeof v === "number" && Number.isFinite(v) ? v : null;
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
  // With a token set, every /api request needs it, reads included.
  if (token) headers.Authorization = `Bearer ${token}`;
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

/** `path` with the page's token in the query, for links (a link cannot carry a header). */
export function tokenUrl(path) {
  return token ? `${path}${path.includes("?") ? "&" : "?"}token=${encodeURIComponent(token)}` : path;
}

/** CSV of the last `seconds` of history (a plain GET, so a link works). */
export function historyUrl(seconds) {
  // A link cannot carry a header: the token goes in the query.
  return `/api/history?seconds=${seconds}${token ? `&token=${encodeURIComponent(token)}` : ""}`;
}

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
