// controls.js owns the Gains card and the Advanced (config) card: slider/number inputs with the server's ranges and marks, the Kbd unstable zone, throttled PATCH /api/gains, PATCH /api/config, inline errors in the user's terms.

import { api, kbdStabilityLimit, paperValue, CONFIG_KEYS, GAINS_KEYS } from "./protocol.js";
import { fmt } from "./chart.js";
import { POSITIONS, makeScale } from "./slider_scale.js";
import { rangeError, readNumber, strictField } from "./number_input.js";
import { $, gainText, round, showError } from "./util.js";

const SEND_INTERVAL_MS = 50; // ~20 Hz while dragging
/** Longest a control waits for the stream's echo of its own answered change before it shows the server's newest value again [ms]. */
const ECHO_WAIT_MS = 1500;

/** The server's rejection of `label` = `v`, in the user's terms. */
function rejectionText(label, v, lim, r) {
  const range = typeof v === "number" ? rangeError(label, v, lim) : null;
  if (range) return range;
  const why = r.data && typeof r.data.error === "string" ? r.data.error : r.error;
  const unit = lim && lim.unit && lim.unit !== "-" ? ` ${lim.unit}` : "";
  return typeof v === "number" ? `${label} = ${fmt(v, 6)}${unit} was not accepted: ${why}` : `${label}: ${why}`;
}

/** The label's own text ("Kd1" of "Kd1 [N m s/rad]"). */
function labelOf(id, fallback) {
  const l = document.querySelector(`label[for="${id}"]`);
  const t = l && l.firstChild ? String(l.firstChild.textContent).trim() : "";
  return t || fallback;
}

/** Where a gain slider's useful region ends: 4× the default, for Kbd at least 1.5× the stability limit. */
function usefulEnd(field, lim, limits) {
  const d = limits.defaults[field];
  const def = Array.isArray(d) ? Math.max(...d) : d;
  let u = typeof def === "number" && def > 0 ? 4 * def : lim.max;
  const stab = field === "kbd" ? kbdStabilityLimit(limits) : null;
  if (stab !== null) u = Math.max(u, 1.5 * stab);
  // two significant digits, rounded up: 172.5 → 180
  const m = Math.pow(10, Math.floor(Math.log10(u)) - 1);
  return Math.ceil(u / m - 1e-9) * m;
}

/**
 * The controls of `state.gains` / `state.config`. The server's answers go back through
 * hooks.gainsAccepted(gains) and hooks.configAccepted(config, reset), which store them and call
 * applyGains / applyConfig. Returns { setupRanges, applyGains, applyConfig, setEnabled,
 * showResetNotice, setUnstableZone }. `state.kbdZone` = {here, along} holds the Kbd stability
 * limits [1/s] at the current posture and at the next motion's end posture (either null); a
 * `kbd-zone` event on document says it changed.
 */
export function createControls(state, hooks) {
  // ------------------------------------------------------------ gains
  // one control per scalar gain, two (`kp1`, `kp2`) per per-joint pair; `damping` is the checkbox
  const GAIN_CTRLS = GAINS_KEYS.filter((k) => k !== "damping").flatMap((field) => (
    $(`${field}1`) ? [{ id: `${field}1`, field, j: 0 }, { id: `${field}2`, field, j: 1 }] : [{ id: field, field, j: null }]
  )).map((c) => ({
    ...c, num: $(c.id), slider: $(`${c.id}-slider`), err: $(`${c.id}-error`), server: $(`${c.id}-server`),
    label: labelOf(c.id, c.id), scale: null,
    value: undefined,   // the value the control shows (the user's newest, else the server's)
    wanted: undefined,  // a value the user chose that the server has not answered yet
    chosen: undefined,  // the value the user last chose here (shown as chosen, every digit)
    echo: null,         // {v, seq, until}: the answered change whose stream echo the control waits for
    dragging: false, dirty: false, invalid: false, lastServer: undefined,
  }));
  const dampingBox = $("damping");
  // typed values are parsed strictly here ("4o" is an error, not 4): a text field, not type=number
  for (const c of GAIN_CTRLS) strictField(c.num);

  const gainOf = (g, c) => (c.j === null ? g[c.field] : g[c.field][c.j]);
  state.kbdZone = state.kbdZone || { here: null, along: null };
  let zoneSet = false;

  /** Slider position and read-outs for value `v` (a typed value keeps its exact position). */
  function showOnSlider(c, v) {
    if (!c.scale || typeof v !== "number" || !Number.isFinite(v)) return;
    c.slider.value = String(c.scale.toPos(v));
    c.slider.dataset.value = String(v);
    const lim = state.limits && state.limits.gains[c.field];
    c.slider.setAttribute("aria-valuetext", `${fmt(v, 6)} ${(lim && lim.unit) || ""}`.trim());
  }

  function setupGainRanges() {
    const limits = state.limits;
    for (const c of GAIN_CTRLS) {
      const lim = limits.gains[c.field];
      if (!lim) continue;
      c.scale = makeScale(lim, usefulEnd(c.field, lim, limits));
      c.slider.min = "0"; c.slider.max = String(POSITIONS); c.slider.step = "1";
      c.slider.dataset.min = String(lim.min); c.slider.dataset.max = String(lim.max);
      c.num.dataset.min = String(lim.min); c.num.dataset.max = String(lim.max);
      c.slider.removeAttribute("list"); // a datalist tick snaps the thumb and hides the values around it
      const paper = c.field === "kbd" ? limits.paper.kbd_paper_literal : paperValue(lim, c.j ?? 0);
      const unit = lim.unit || "";
      c.slider.title = `${lim.min}…${lim.max} ${unit}; 80 % of the travel covers ${lim.min}…${fmt(c.scale.useful, 3)}. `
        + `Arrow keys ±${c.scale.step} (Shift ±${fmt(c.scale.step / 10, 3)}), PageUp/PageDown ±${fmt(10 * c.scale.step, 3)}; type an exact value in the field`
        + `${typeof paper === "number" ? `; paper ${paper}` : ""}`;
      drawMarks(c);
      if (c.value !== undefined) showOnSlider(c, c.value);
    }
  }

  function drawMarks(c) {
    const limits = state.limits, lim = limits.gains[c.field];
    const wrap = c.slider.parentElement.querySelector(".marks");
    wrap.textContent = "";
    const addMark = (v, text, cls) => {
      if (typeof v !== "number" || v < lim.min || v > lim.max) return;
      const m = document.createElement("span");
      const pct = c.scale.frac(v) * 100;
      m.className = `mark ${cls}${pct > 75 ? " mark-end" : " mark-start"}`;
      m.style.left = `${pct}%`;
      m.textContent = text;
      wrap.appendChild(m);
    };
    // the end of the useful region: past it the scale is coarser
    if (c.scale.useful < lim.max) addMark(c.scale.useful, "", "mark-split");
    if (c.field === "kbd") {
      // the server's default (≈ the paper's 40 % result); the paper's own 300 comes from the paper block
      const d = limits.defaults.kbd;
      const def = typeof d === "number" ? d : paperValue(lim);
      const literal = limits.paper.kbd_paper_literal;
      const { here, along } = state.kbdZone;
      const lo = [here, along].filter((x) => typeof x === "number" && x < lim.max);
      if (lo.length) {
        const first = Math.min(...lo);
        const zone = document.createElement("span");
        zone.className = "unstable-zone";
        zone.style.left = `${c.scale.frac(Math.max(first, lim.min)) * 100}%`;
        zone.style.right = "0";
        const parts = [];
        if (typeof along === "number" && along !== here) parts.push(`≳ ${fmt(along, 4)} after the next motion`);
        if (typeof here === "number") parts.push(`≳ ${fmt(here, 4)}${parts.length ? " here" : ""}`);
        // the caption sits right-aligned over the whole slider, so a zone that starts late doesn't cut it
        const caption = document.createElement("span");
        caption.className = "zone-text";
        caption.textContent = `unstable ${parts.join(" · ")}`;
        zone.appendChild(caption);
        wrap.appendChild(zone);
        for (const v of lo) addMark(v, "", "mark-limit");
      }
      if (typeof def === "number") addMark(def, `default ${def}`, "mark-default");
      if (typeof literal === "number" && literal !== def) addMark(literal, `paper ${literal}`, "mark-paper");
    } else {
      const paper = paperValue(lim, c.j ?? 0);
      if (paper !== null) addMark(paper, `paper ${paper}`, "mark-paper");
    }
  }

  /**
   * The Kbd stability limits [1/s]: `limitHere` at the posture the arm holds now, `limitAlong`
   * at the end posture of the next motion (either may be null). Redraws the zone, the hint and
   * (through the `kbd-zone` event) the warnings.
   */
  function setUnstableZone(limitHere, limitAlong, alongSimulated = false) {
    const num = (v) => (typeof v === "number" && Number.isFinite(v) ? v : null);
    zoneSet = true;
    state.kbdZone = { here: num(limitHere), along: num(limitAlong), alongSimulated };
    const kbd = GAIN_CTRLS.find((c) => c.field === "kbd");
    if (kbd && kbd.scale && state.limits) drawMarks(kbd);
    updateKbdHint();
    document.dispatchEvent(new CustomEvent("kbd-zone", { detail: state.kbdZone }));
  }

  function updateKbdHint() {
    const hint = $("kbd-hint");
    const { here, along } = state.kbdZone;
    const literal = state.limits ? state.limits.paper.kbd_paper_literal : null;
    const lims = [here, along].filter((x) => x !== null);
    hint.hidden = lims.length === 0;
    if (!lims.length) return;
    const lo = Math.min(...lims);
    const where = along !== null && along !== here
      ? `stability limit ≈ ${fmt(along, 4)} ${state.kbdZone.alongSimulated ? "for the next motion (a limit cycle in simulation)" : "at the next motion's end posture"}${here !== null ? `, ≈ ${fmt(here, 4)} here` : ""}`
      : `stability limit ≈ ${fmt(lo, 4)}`;
    hint.textContent = `1/s (SI${typeof literal === "number" && literal > lo ? `; the paper's ${literal} is past this plant's ${where}` : `; ${where}`})`;
  }

  /**
   * The number field's text for `v`: as the user chose it here (a typed 40.123456 stays so), else
   * 4 significant digits (a tuned or applied 92.79912180 shows 92.8; the server read-out has 6).
   */
  const fieldText = (c, v) => (v === c.chosen ? String(v) : gainText(v));

  /**
   * The server's gains, from an answer or a GET (`ev` undefined: the newest there is) or from the
   * stream's `gains` event (`ev` = {seq}: the loop applied them at sample `seq`). Events lag the
   * answers: after this page's change was answered, an event of an older change may still come;
   * a control waiting for the echo of its own change ignores every other event until that echo
   * (same value, at or after the answer's seq) or ECHO_WAIT_MS, so a late echo cannot overwrite
   * what the user chose since (nor the value the next key press steps from).
   */
  function applyGains(g, ev) {
    const now = performance.now();
    for (const c of GAIN_CTRLS) {
      const v = round(gainOf(g, c));
      const lim = state.limits ? state.limits.gains[c.field] : null;
      c.server.textContent = `${fmt(v, 6)} ${(lim && lim.unit) || ""}`;
      const keepInvalid = c.invalid && v === c.lastServer;
      const typing = c.dirty && document.activeElement === c.num;
      c.lastServer = v;
      const w = c.echo;
      if (w && (now > w.until || (ev && v === w.v && !(ev.seq < w.seq)))) c.echo = null;
      else if (w && ev) continue;
      // a value the user chose and the server has not answered yet wins over older echoes
      if (c.dragging || typing || keepInvalid || c.wanted !== undefined) continue;
      c.value = v;
      c.num.value = fieldText(c, v);
      showOnSlider(c, v);
      if (c.invalid) { c.invalid = false; showError(c.err, c.num, ""); }
    }
    if (!dampingPending) dampingBox.checked = !!g.damping;
    document.querySelector('.gain[data-gain="kbd"]').classList.toggle("ignored", !g.damping);
    $("kbd-ignored").hidden = !!g.damping;
  }

  // throttled PATCH /api/gains: one request in flight, pending fields merged, and the trailing
  // value always goes (the newest value of every control is sent after the last change)
  let pending = null;
  const pendingCtrls = new Set();
  let inflight = false, lastSend = 0, sendTimer = 0, dampingPending = false;

  function queueGain(c, value) {
    c.value = value; c.wanted = value; c.chosen = value;
    pending = pending || {};
    if (c.j === null) pending[c.field] = value;
    else {
      const arr = pending[c.field] || GAIN_CTRLS.filter((x) => x.field === c.field)
        .sort((a, b) => a.j - b.j).map((x) => (x.wanted !== undefined ? x.wanted : state.gains[c.field][x.j]));
      arr[c.j] = value;
      pending[c.field] = arr;
    }
    pendingCtrls.add(c);
    scheduleFlush();
  }

  function scheduleFlush() {
    if (inflight || sendTimer || !pending) return;
    const wait = Math.max(0, lastSend + SEND_INTERVAL_MS - performance.now());
    sendTimer = setTimeout(flushGains, wait);
  }

  async function flushGains() {
    sendTimer = 0;
    if (inflight || !pending) return;
    const body = pending, ctrls = [...pendingCtrls];
    pending = null; pendingCtrls.clear();
    inflight = true; lastSend = performance.now();
    const hadDamping = "damping" in body;
    const r = await api.patchGains(body);
    inflight = false;
    if (hadDamping) dampingPending = false;
    // controls changed again meanwhile stay "wanted": their newer value is in `pending`
    for (const c of ctrls) if (!pendingCtrls.has(c)) c.wanted = undefined;
    if (r.ok && r.data) {
      for (const c of ctrls) { c.invalid = false; showError(c.err, c.num, ""); }
      if (hadDamping) showError($("damping-error"), null, "");
      hooks.gainsAccepted(r.data);
      // the stream's events of older changes may still be on their way: wait for this one's
      const until = performance.now() + ECHO_WAIT_MS;
      for (const c of ctrls) {
        if (pendingCtrls.has(c)) continue;
        const w = { v: round(gainOf(r.data, c)), seq: typeof r.data.seq === "number" ? r.data.seq : -Infinity, until };
        c.echo = w;
        // no echo (another change replaced it in the loop): then the newest the page knows
        setTimeout(() => { if (c.echo === w) { c.echo = null; if (state.gains) applyGains(state.gains); } }, ECHO_WAIT_MS + 10);
      }
    } else {
      const field = r.field ? String(r.field).replace(/\[.*$/, "") : null;
      let shown = false;
      const reject = (c) => {
        if (pendingCtrls.has(c)) return;
        const lim = state.limits && state.limits.gains[c.field];
        c.invalid = true; showError(c.err, c.num, rejectionText(c.label, c.value, lim, r));
        // the number field keeps the rejected text to fix; the slider goes back to what the server runs
        if (!c.dragging && c.lastServer !== undefined) { c.value = c.lastServer; showOnSlider(c, c.lastServer); }
      };
      for (const c of ctrls) {
        if (field && field !== c.field && field !== c.id) continue;
        reject(c); shown = true;
      }
      if (!shown && ctrls.length) { for (const c of ctrls) reject(c); }
      if (hadDamping) { showError($("damping-error"), null, r.error); dampingBox.checked = !!state.gains.damping; }
    }
    scheduleFlush();
  }

  function commitNumber(c) {
    if (!c.dirty) return;
    c.dirty = false;
    const lim = state.limits && state.limits.gains[c.field];
    const { value: v, error } = readNumber(c.num.value, c.label, lim);
    if (error) { c.invalid = true; showError(c.err, c.num, error); return; }
    showOnSlider(c, v); // the slider shows where the exact typed value is; the typed value is what goes
    queueGain(c, v);
  }

  for (const c of GAIN_CTRLS) {
    const fromSlider = () => (c.scale ? c.scale.fromPos(Number(c.slider.value)) : Number(c.slider.value));
    c.slider.addEventListener("pointerdown", () => { c.dragging = true; });
    c.slider.addEventListener("input", () => {
      const v = fromSlider();
      c.num.value = String(v); c.dirty = false;
      c.slider.dataset.value = String(v);
      queueGain(c, v);
    });
    const endDrag = () => {
      if (!c.dragging) return;
      c.dragging = false;
      queueGain(c, c.value !== undefined ? c.value : fromSlider()); // the final value always goes
    };
    c.slider.addEventListener("change", endDrag);
    c.slider.addEventListener("pointerup", endDrag);
    c.slider.addEventListener("pointercancel", endDrag);
    // keys step in value units (not slider positions): every press counts, Shift is fine
    c.slider.addEventListener("keydown", (e) => {
      if (!c.scale || e.altKey || e.ctrlKey || e.metaKey) return;
      const from = c.value !== undefined ? c.value : c.lastServer;
      if (typeof from !== "number") return;
      const v = c.scale.key(from, e.key, e.shiftKey);
      if (v === null) return;
      e.preventDefault();
      c.num.value = String(v);
      showOnSlider(c, v);
      queueGain(c, v);
    });
    c.num.addEventListener("input", () => { c.dirty = true; });
    c.num.addEventListener("change", () => commitNumber(c));
    c.num.addEventListener("blur", () => commitNumber(c));
    c.num.addEventListener("keydown", (e) => {
      if (e.key === "Enter") { c.dirty = true; commitNumber(c); }
      else if (e.key === "Escape") {
        c.dirty = false; c.invalid = false; showError(c.err, c.num, "");
        if (c.lastServer !== undefined) { c.value = c.lastServer; c.num.value = fieldText(c, c.lastServer); showOnSlider(c, c.lastServer); }
      }
    });
  }

  dampingBox.addEventListener("change", (e) => {
    pending = pending || {};
    pending.damping = e.target.checked;
    dampingPending = true;
    scheduleFlush();
  });

  // ------------------------------------------------------------ config
  // `cfg-KEY`, or `cfg-KEY1` / `cfg-KEY2` for a per-joint pair; the element says how to read it
  const CFG_CTRLS = CONFIG_KEYS.flatMap((key) => (
    $(`cfg-${key}`) ? [{ key, j: null, id: `cfg-${key}` }] : [{ key, j: 0, id: `cfg-${key}1` }, { key, j: 1, id: `cfg-${key}2` }]
  )).map((c) => {
    const el = $(c.id);
    const kind = el.tagName === "SELECT" ? "select" : el.type === "checkbox" ? "check"
      : "nullable" in el.dataset ? "nullable" : "number";
    if (kind === "number" || kind === "nullable") strictField(el, el.step === "1");
    return { ...c, kind, el, err: $(`${c.id}-error`), label: labelOf(c.id, c.id.replace(/^cfg-/, "")), invalid: false, dirty: false, lastServer: undefined };
  });

  function setupConfigRanges() {
    for (const c of CFG_CTRLS) {
      const lim = state.limits.config[c.key];
      if (!lim || c.kind === "select" || c.kind === "check") continue;
      c.el.min = lim.min; c.el.max = lim.max;
      const paper = paperValue(lim, c.j ?? 0);
      c.el.title = `${lim.min}…${lim.max}${lim.unit && lim.unit !== "-" ? ` ${lim.unit}` : ""}${paper !== null ? ` (paper/default ${paper})` : ""}`;
    }
  }

  const cfgValue = (cfg, c) => (c.j === null ? cfg[c.key] : (cfg[c.key] || [])[c.j]);

  function applyConfig(cfg) {
    for (const c of CFG_CTRLS) {
      const v = cfgValue(cfg, c);
      const keepInvalid = c.invalid && v === c.lastServer;
      c.lastServer = v;
      if (keepInvalid || (c.dirty && document.activeElement === c.el)) continue;
      if (c.invalid) { c.invalid = false; showError(c.err, c.el, ""); }
      if (c.kind === "check") c.el.checked = !!v;
      else if (c.kind === "nullable") c.el.value = v === null || v === undefined ? "" : String(round(v));
      else if (v !== undefined) c.el.value = String(round(v));
    }
  }

  let noticeTimer = 0;
  function showResetNotice() {
    const n = $("cfg-notice");
    n.hidden = false;
    clearTimeout(noticeTimer);
    noticeTimer = setTimeout(() => { n.hidden = true; }, 8000);
  }

  async function sendConfig(c) {
    c.dirty = false;
    let v;
    if (c.kind === "check") v = c.el.checked;
    else if (c.kind === "select") v = c.el.value;
    else {
      const lim = state.limits && state.limits.config[c.key];
      const r = readNumber(c.el.value, c.label, lim, { optional: c.kind === "nullable", integer: c.el.inputMode === "numeric" });
      if (r.error) { c.invalid = true; showError(c.err, c.el, r.error); return; }
      v = r.value;
    }
    const body = {};
    if (c.j === null) body[c.key] = v;
    else { const arr = state.config[c.key].slice(); arr[c.j] = v; body[c.key] = arr; }
    const r = await api.patchConfig(body);
    if (r.ok && r.data) {
      c.invalid = false; showError(c.err, c.el, "");
      hooks.configAccepted(r.data.config || state.config, !!r.data.reset);
    } else if (c.kind === "check" || c.kind === "select") {
      // a select/checkbox can't hold a rejected value: show the server's value again, keep the message
      applyConfig(state.config);
      showError(c.err, c.el, rejectionText(c.label, v, null, r));
    } else { c.invalid = true; showError(c.err, c.el, rejectionText(c.label, v, state.limits && state.limits.config[c.key], r)); }
  }

  for (const c of CFG_CTRLS) {
    if (c.kind === "select" || c.kind === "check") c.el.addEventListener("change", () => sendConfig(c));
    else {
      c.el.addEventListener("input", () => { c.dirty = true; });
      c.el.addEventListener("change", () => { if (c.dirty) sendConfig(c); });
      c.el.addEventListener("keydown", (e) => { if (e.key === "Enter") sendConfig(c); });
    }
  }

  /** Ranges, marks and hints from `state.limits` (call whenever new limits arrive). */
  function setupRanges() {
    // until someone (the linear analysis) says otherwise, the zone is the server's one constant
    if (!zoneSet) state.kbdZone = { here: kbdStabilityLimit(state.limits), along: null };
    setupGainRanges();
    setupConfigRanges();
    updateKbdHint();
    if (!zoneSet) document.dispatchEvent(new CustomEvent("kbd-zone", { detail: state.kbdZone }));
  }

  /** Inputs usable only while connected and the server's limits, gains and config are known. */
  function setEnabled(on) {
    for (const c of GAIN_CTRLS) { c.num.disabled = !on; c.slider.disabled = !on; }
    dampingBox.disabled = !on;
    for (const c of CFG_CTRLS) c.el.disabled = !on;
  }

  return { setupRanges, applyGains, applyConfig, setEnabled, showResetNotice, setUnstableZone };
}
