// controls.js owns the Gains card and the Advanced (config) card: slider/number inputs with the server's ranges and marks, throttled PATCH /api/gains, PATCH /api/config, inline errors.

import { api, kbdStabilityLimit, paperValue, CONFIG_KEYS, GAINS_KEYS } from "./protocol.js";
import { fmt } from "./chart.js";
import { $, round, showError } from "./util.js";

const SEND_INTERVAL_MS = 50; // ~20 Hz while dragging

/**
 * The controls of `state.gains` / `state.config`. The server's answers go back through
 * hooks.gainsAccepted(gains) and hooks.configAccepted(config, reset), which store them and call
 * applyGains / applyConfig. Returns { setupRanges, applyGains, applyConfig, setEnabled, showResetNotice }.
 */
export function createControls(state, hooks) {
  // ------------------------------------------------------------ gains
  // one control per scalar gain, two (`kp1`, `kp2`) per per-joint pair; `damping` is the checkbox
  const GAIN_CTRLS = GAINS_KEYS.filter((k) => k !== "damping").flatMap((field) => (
    $(`${field}1`) ? [{ id: `${field}1`, field, j: 0 }, { id: `${field}2`, field, j: 1 }] : [{ id: field, field, j: null }]
  )).map((c) => ({
    ...c, num: $(c.id), slider: $(`${c.id}-slider`), err: $(`${c.id}-error`), server: $(`${c.id}-server`),
    dragging: false, dirty: false, invalid: false, lastServer: undefined,
  }));
  const dampingBox = $("damping");

  const gainOf = (g, c) => (c.j === null ? g[c.field] : g[c.field][c.j]);
  const niceStep = (span) => Math.pow(10, Math.floor(Math.log10(span / 1000)));

  function setupGainRanges() {
    const limits = state.limits;
    for (const c of GAIN_CTRLS) {
      const lim = limits.gains[c.field];
      if (!lim) continue;
      const step = lim.step || niceStep(lim.max - lim.min);
      for (const el of [c.slider, c.num]) { el.min = lim.min; el.max = lim.max; }
      c.slider.step = step;
      const wrap = c.slider.parentElement.querySelector(".marks");
      wrap.textContent = "";
      const span = lim.max - lim.min;
      const addMark = (v, text, cls) => {
        if (typeof v !== "number" || v < lim.min || v > lim.max) return;
        const m = document.createElement("span");
        const pct = ((v - lim.min) / span) * 100;
        m.className = `mark ${cls}${pct > 75 ? " mark-end" : " mark-start"}`;
        m.style.left = `${pct}%`;
        m.textContent = text;
        wrap.appendChild(m);
      };
      const paper = c.field === "kbd" ? limits.paper.kbd_paper_literal : paperValue(lim, c.j ?? 0);
      const unit = lim.unit || "";
      c.slider.title = `${lim.min}…${lim.max} ${unit}${typeof paper === "number" ? `, paper ${paper}` : ""}`;
      if (c.field === "kbd") {
        // the server's default (≈ the paper's 40 % result); the paper's own 300 comes from the paper block
        const d = limits.defaults.kbd;
        const def = typeof d === "number" ? d : paperValue(lim);
        const literal = limits.paper.kbd_paper_literal;
        const stab = kbdStabilityLimit(limits);
        if (stab !== null && stab < lim.max) {
          const zone = document.createElement("span");
          zone.className = "unstable-zone";
          zone.style.left = `${((Math.max(stab, lim.min) - lim.min) / span) * 100}%`;
          zone.style.right = "0";
          zone.textContent = `unstable ≳ ${stab}`;
          wrap.appendChild(zone);
          addMark(stab, "", "mark-limit");
        }
        if (typeof def === "number") addMark(def, `default ${def}`, "mark-default");
        if (typeof literal === "number" && literal !== def) addMark(literal, `paper ${literal}`, "mark-paper");
      } else if (paper !== null) {
        addMark(paper, `paper ${paper}`, "mark-paper");
      }
      // native ticks too (datalist)
      let dl = document.getElementById(`${c.id}-ticks`);
      if (!dl) { dl = document.createElement("datalist"); dl.id = `${c.id}-ticks`; document.body.appendChild(dl); }
      dl.textContent = "";
      if (typeof paper === "number") { const o = document.createElement("option"); o.value = paper; o.label = "paper"; dl.appendChild(o); }
      c.slider.setAttribute("list", dl.id);
    }
  }

  function applyGains(g) {
    for (const c of GAIN_CTRLS) {
      const v = round(gainOf(g, c));
      const lim = state.limits ? state.limits.gains[c.field] : null;
      c.server.textContent = `${fmt(v, 6)} ${(lim && lim.unit) || ""}`;
      const keepInvalid = c.invalid && v === c.lastServer;
      const typing = c.dirty && document.activeElement === c.num;
      c.lastServer = v;
      if (c.dragging || typing || keepInvalid) continue;
      c.num.value = String(v);
      c.slider.value = String(v);
      if (c.invalid) { c.invalid = false; showError(c.err, c.num, ""); }
    }
    if (!dampingPending) dampingBox.checked = !!g.damping;
    document.querySelector('.gain[data-gain="kbd"]').classList.toggle("ignored", !g.damping);
    $("kbd-ignored").hidden = !!g.damping;
  }

  // throttled PATCH /api/gains: one request in flight, trailing send, pending fields merged
  let pending = null;
  const pendingCtrls = new Set();
  let inflight = false, lastSend = 0, sendTimer = 0, dampingPending = false;

  function queueGain(c, value) {
    pending = pending || {};
    if (c.j === null) pending[c.field] = value;
    else {
      const arr = pending[c.field] || state.gains[c.field].slice();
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
    if (r.ok && r.data) {
      for (const c of ctrls) { c.invalid = false; showError(c.err, c.num, ""); }
      if (hadDamping) showError($("damping-error"), null, "");
      hooks.gainsAccepted(r.data);
    } else {
      const field = r.field ? String(r.field).replace(/\[.*$/, "") : null;
      let shown = false;
      const reject = (c) => {
        c.invalid = true; showError(c.err, c.num, r.error);
        // the number field keeps the rejected text to fix; the slider goes back to what the server runs
        if (!c.dragging && c.lastServer !== undefined) c.slider.value = String(c.lastServer);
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
    const raw = c.num.value.trim();
    const v = Number(raw);
    if (raw === "" || !Number.isFinite(v)) {
      c.invalid = true; showError(c.err, c.num, "enter a number"); return;
    }
    c.slider.value = String(v); // the slider snaps visually; the typed value is what goes
    queueGain(c, v);
  }

  for (const c of GAIN_CTRLS) {
    c.slider.addEventListener("pointerdown", () => { c.dragging = true; });
    c.slider.addEventListener("input", () => {
      c.num.value = c.slider.value; c.dirty = false;
      queueGain(c, Number(c.slider.value));
    });
    const endDrag = () => {
      if (!c.dragging) return;
      c.dragging = false;
      queueGain(c, Number(c.slider.value)); // the final value always goes
    };
    c.slider.addEventListener("change", endDrag);
    c.slider.addEventListener("pointerup", endDrag);
    c.slider.addEventListener("pointercancel", endDrag);
    c.num.addEventListener("input", () => { c.dirty = true; });
    c.num.addEventListener("change", () => commitNumber(c));
    c.num.addEventListener("blur", () => commitNumber(c));
    c.num.addEventListener("keydown", (e) => {
      if (e.key === "Enter") { c.dirty = true; commitNumber(c); }
      else if (e.key === "Escape") {
        c.dirty = false; c.invalid = false; showError(c.err, c.num, "");
        if (c.lastServer !== undefined) { c.num.value = String(c.lastServer); c.slider.value = String(c.lastServer); }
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
    return { ...c, kind, el, err: $(`${c.id}-error`), invalid: false, dirty: false, lastServer: undefined };
  });

  function setupConfigRanges() {
    for (const c of CFG_CTRLS) {
      const lim = state.limits.config[c.key];
      if (!lim || c.kind === "select" || c.kind === "check") continue;
      c.el.min = lim.min; c.el.max = lim.max;
      const paper = paperValue(lim, c.j ?? 0);
      c.el.title = `${lim.min}…${lim.max} ${lim.unit || ""}${paper !== null ? ` (paper/default ${paper})` : ""}`;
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
      const raw = c.el.value.trim();
      if (c.kind === "nullable" && raw === "") v = null;
      else {
        v = Number(raw);
        if (raw === "" || !Number.isFinite(v)) { c.invalid = true; showError(c.err, c.el, "enter a number"); return; }
      }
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
      showError(c.err, c.el, r.error);
    } else { c.invalid = true; showError(c.err, c.el, r.error); }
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
    setupGainRanges();
    setupConfigRanges();
    const stab = kbdStabilityLimit(state.limits), literal = state.limits.paper.kbd_paper_literal;
    const hint = $("kbd-hint");
    hint.hidden = stab === null;
    if (stab !== null) {
      hint.textContent = `1/s (SI${typeof literal === "number" && literal > stab ? `; the paper's ${literal} is past this plant's stability limit ≈ ${stab}` : `; stability limit ≈ ${stab}`})`;
    }
  }

  /** Inputs usable only while connected and the server's limits, gains and config are known. */
  function setEnabled(on) {
    for (const c of GAIN_CTRLS) { c.num.disabled = !on; c.slider.disabled = !on; }
    dampingBox.disabled = !on;
    for (const c of CFG_CTRLS) c.el.disabled = !on;
  }

  return { setupRanges, applyGains, applyConfig, setEnabled, showResetNotice };
}
