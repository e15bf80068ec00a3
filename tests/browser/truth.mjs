// truth.mjs owns the headless-Chromium checks that the dashboard tells the truth and tunes precisely (issue 13): typed input rejected in the user's terms, every key press counts (slow echoes too), a gain set elsewhere reads in 4 significant digits, a drag reaches every Kbd in the useful region, a kick starts a comparison, the Kp1 = 5 verdict names its trade-off, the chart keeps the run's peak in view 30 s in, a shared link asks before it changes the server.
//
// usage: node tests/browser/truth.mjs BASE_URL OUT_DIR
// One line per check; exits 1 at the first failure with the reason (screenshots failure-truth-*.png in OUT_DIR).

import { join } from "node:path";
import { Checks, CHROMIUM_ARGS, apiAt, cellText, cliArgs, launchPersistent, openTab as open, screenshotTabs, sleep, until } from "./lib.mjs";

const { url: BASE, out: OUT } = cliArgs("truth.mjs");
const TOTAL_BUDGET_MS = 130_000;
/** How late the slow-echo tab gets the stream's `gains` events [ms]. */
const SLOW_ECHO_MS = 200; // < NODE_TIMEOUT in tests/browser.rs; one cubic is watched for 30 s

const api = apiAt(BASE);
const getGains = () => api("GET", "/api/gains");

let browser = null;
const pages = [];
const checks = new Checks({ budgetMs: TOTAL_BUDGET_MS, onFail: (n) => screenshotTabs(pages, OUT, `failure-truth-${n}`) });
const check = (name, fn) => checks.check(name, fn);
const openTab = (url, opts) => open(browser, checks, pages, url, opts);
async function closeTab(p) { await p.close(); pages.splice(pages.indexOf(p), 1); }

/** A tab whose stream delivers every `gains` event SLOW_ECHO_MS late (in order; the rest on time), like a slow link or a busy server. */
async function openSlowEchoTab() {
  const page = await browser.newPage();
  await page.setViewportSize({ width: 1400, height: 900 });
  checks.watch(page, "slow");
  pages.push(page);
  await page.routeWebSocket(/\/api\/stream/, (ws) => {
    const server = ws.connectToServer();
    server.onMessage((m) => {
      let late = false;
      try { const x = JSON.parse(m); late = x.type === "event" && x.kind === "gains"; } catch { /* not JSON: pass it on */ }
      if (late) setTimeout(() => ws.send(m), SLOW_ECHO_MS); else ws.send(m);
    });
    ws.onMessage((m) => server.send(m));
  });
  await page.goto(BASE);
  await page.waitForFunction(() => document.getElementById("conn-pill")?.textContent === "connected", null, { timeout: 10_000 });
  await page.waitForFunction(() => document.getElementById("kbd-server")?.textContent !== "—", null, { timeout: 5_000 });
  return page;
}

/**
 * An init script for tab A: it notes the Kbd of each stream `gains` event the page is handed
 * (window.__kbdEchoes), so a check can wait for an echo instead of guessing how long it takes.
 * The page's own code is unchanged; its onmessage runs in the same dispatch, after this listener.
 */
function noteKbdEchoes() {
  const Ws = window.WebSocket;
  window.__kbdEchoes = [];
  window.WebSocket = class extends Ws {
    constructor(...args) {
      super(...args);
      this.addEventListener("message", (ev) => {
        try { const x = JSON.parse(ev.data); if (x.type === "event" && x.kind === "gains" && x.gains) window.__kbdEchoes.push(x.gains.kbd); } catch { /* not JSON */ }
      });
    }
  };
}

checks.run(async () => {
  console.log(`truth checks against ${BASE}`);
  const launched = await launchPersistent("ad-chromium-", { viewport: { width: 1400, height: 900 }, args: CHROMIUM_ARGS });
  browser = launched.ctx;
  checks.close = launched.close;
  for (const p of browser.pages()) await p.close();

  const LIMITS = await api("GET", "/api/limits");
  const D = LIMITS.defaults;
  const DEFAULT_GAINS = { kp: D.kp, kd: D.kd, kbd: D.kbd, damping: D.damping };
  const { kp: _kp, kd: _kd, kbd: _kbd, damping: _damping, ...DEFAULT_CONFIG } = D;
  const defaults = async () => {
    await api("PATCH", "/api/config", DEFAULT_CONFIG);
    await api("PATCH", "/api/gains", DEFAULT_GAINS);
    await api("POST", "/api/reset");
  };
  await defaults();

  let a;
  await check("typed input: \"4o\" and an out-of-range Kd1 are rejected in the user's terms, nothing is sent", async () => {
    a = await openTab(BASE, { tag: "A", init: noteKbdEchoes });
    const before = await getGains();
    await a.fill("#kd1", "4o");
    await a.press("#kd1", "Enter");
    await a.waitForSelector("#kd1-error:not([hidden])", { timeout: 2000 });
    const m1 = (await a.textContent("#kd1-error")).trim();
    if (!/Kd1: "4o" is not a number/.test(m1)) throw new Error(`"4o" error reads "${m1}"`);
    await a.fill("#kd1", "25");
    await a.press("#kd1", "Enter");
    await a.waitForFunction(() => /Kd1 = 25 N m s\/rad is above the allowed 0–20/.test(document.getElementById("kd1-error").textContent), null, { timeout: 2000 })
      .catch(async () => { throw new Error(`25 error reads "${await a.textContent("#kd1-error")}"`); });
    await sleep(300);
    const after = await getGains();
    if (JSON.stringify(after) !== JSON.stringify(before)) throw new Error(`gains changed: ${JSON.stringify(before)} → ${JSON.stringify(after)}`);
    await a.press("#kd1", "Escape");
    console.log(`     "${m1}" / "${(await a.textContent("#kd1-error")) || "cleared by Escape"}"`);
  });

  await check("keyboard burst: Home then 40 × ArrowRight on Kbd (no delay) ends with the server at the slider's 40", async () => {
    const echoesFrom = await a.evaluate(() => window.__kbdEchoes.length);
    await a.focus("#kbd-slider");
    await a.keyboard.press("Home");
    for (let i = 0; i < 40; i++) await a.keyboard.press("ArrowRight");
    const slider = Number(await a.getAttribute("#kbd-slider", "data-value"));
    if (slider !== 40) throw new Error(`after Home + 40 × ArrowRight the slider is at ${slider}, not 40`);
    // the server may still hold the default 40 while the burst's throttled PATCHes trail behind: wait
    // for the echo of the burst's last change; the stream is in order, so every older echo came first
    await a.waitForFunction((i) => window.__kbdEchoes.slice(i).includes(40), echoesFrom, { timeout: 5000 })
      .catch(async () => { throw new Error(`no stream echo of the burst's 40 within 5 s (echoes since: ${JSON.stringify(await a.evaluate((i) => window.__kbdEchoes.slice(i), echoesFrom))}); server has ${JSON.stringify(await getGains())}`); });
    const g = await until(async () => { const x = await getGains(); return x.kbd === slider ? x : null; }, 3000, `GET /api/gains kbd == ${slider}`)
      .catch(async (e) => { throw new Error(`${e.message}; server has ${JSON.stringify(await getGains())}`); });
    await sleep(500); // late echoes must not move it back (none can come after the one above; the window stays)
    const field = Number(await a.inputValue("#kbd")), again = (await getGains()).kbd;
    if (field !== 40 || again !== 40 || Number(await a.getAttribute("#kbd-slider", "data-value")) !== 40) {
      throw new Error(`settled at field ${field}, server ${again}`);
    }
    // Shift is a tenth of a step
    await a.keyboard.press("Shift+ArrowRight");
    await until(async () => (await getGains()).kbd === 40.1, 3000, "Shift+ArrowRight → 40.1");
    console.log(`     server kbd ${g.kbd} → 40.1 after Shift+ArrowRight`);
  });

  await check(`keyboard burst with slow echoes (the stream's gains events ${SLOW_ECHO_MS} ms late): a late echo of an older change moves neither the field nor the next key press`, async () => {
    const s = await openSlowEchoTab();
    await s.focus("#kbd-slider");
    await s.keyboard.press("Home");
    for (let i = 0; i < 40; i++) await s.keyboard.press("ArrowRight");
    const slider = Number(await s.getAttribute("#kbd-slider", "data-value"));
    if (slider !== 40) throw new Error(`after Home + 40 × ArrowRight the slider is at ${slider}, not 40 (a late echo moved the value a key press steps from)`);
    await until(async () => (await getGains()).kbd === 40, 3000, "GET /api/gains kbd == 40")
      .catch(async (e) => { throw new Error(`${e.message}; server has ${JSON.stringify(await getGains())}`); });
    // every late echo lands while this watches the field
    const seen = new Set();
    for (const end = Date.now() + SLOW_ECHO_MS + 700; Date.now() < end; await sleep(20)) seen.add(await s.inputValue("#kbd"));
    const field = await s.inputValue("#kbd");
    if (field !== "40" || seen.size !== 1) throw new Error(`after the burst the field showed ${[...seen].join(", ")} (now ${field}), not only 40`);
    console.log(`     slider and field at 40 through the late echoes`);
    await closeTab(s);
    await api("PATCH", "/api/gains", DEFAULT_GAINS);
  });

  await check("a gain set elsewhere (a tuner's or a run's value) shows 4 significant digits in the field, what the user typed every digit", async () => {
    await api("PATCH", "/api/gains", { kbd: 92.79912180370756 });
    await a.waitForFunction(() => document.getElementById("kbd").value === "92.8", null, { timeout: 3000 })
      .catch(async () => { throw new Error(`the field shows "${await a.inputValue("#kbd")}" for 92.79912180370756, not 92.8`); });
    const server = (await a.textContent("#kbd-server")).trim();
    if (!server.startsWith("92.7991")) throw new Error(`the server read-out says "${server}"`);
    await a.fill("#kbd", "41.123456");
    await a.press("#kbd", "Enter");
    await until(async () => (await getGains()).kbd === 41.123456, 3000, "the typed 41.123456 on the server");
    // its echo: the stream's gains event (noteKbdEchoes)
    await a.waitForFunction(() => window.__kbdEchoes.includes(41.123456), null, { timeout: 3000 })
      .catch(async () => { throw new Error(`no stream echo of 41.123456 within 3 s (echoes: ${JSON.stringify(await a.evaluate(() => window.__kbdEchoes.slice(-5)))})`); });
    if ((await a.inputValue("#kbd")) !== "41.123456") throw new Error(`the typed 41.123456 reads "${await a.inputValue("#kbd")}" after its echo`);
    console.log(`     92.79912180370756 → "92.8" (server read-out "${server}"); typed 41.123456 kept`);
    await api("PATCH", "/api/gains", DEFAULT_GAINS);
  });

  await check("a 1-px drag reaches every Kbd 0…150 (45 included): the useful region gets most of the travel", async () => {
    const box = await a.locator("#kbd-slider").boundingBox();
    const y = box.y + box.height / 2;
    const seen = new Set();
    await a.mouse.move(box.x + 1, y);
    await a.mouse.down();
    for (let x = box.x + 1; x <= box.x + box.width * 0.85; x += 1) {
      await a.mouse.move(x, y);
      seen.add(Number(await a.inputValue("#kbd")));
    }
    await a.mouse.up();
    const missing = [];
    for (let v = 1; v <= 150; v++) if (!seen.has(v)) missing.push(v);
    if (missing.length) throw new Error(`a drag over ${box.width.toFixed(0)} px never showed Kbd ${missing.slice(0, 12).join(", ")}${missing.length > 12 ? "…" : ""}`);
    const last = Number(await a.inputValue("#kbd"));
    await until(async () => (await getGains()).kbd === last, 3000, `the server at the drag's last value ${last}`);
    console.log(`     ${seen.size} distinct values over ${box.width.toFixed(0)} px, last ${last}`);
    await api("PATCH", "/api/gains", DEFAULT_GAINS);
  });

  await check("a kick starts a comparison: badge, live and baseline metrics, the server's run = kick", async () => {
    await api("POST", "/api/reset");
    await a.waitForFunction(() => document.getElementById("metrics-status").textContent === "no run yet", null, { timeout: 3000 })
      .catch(async () => { throw new Error(`after the reset the badge says "${await a.textContent("#metrics-status")}"`); });
    await sleep(500);
    await a.click("#btn-kick");
    await a.waitForFunction(() => /^kick: live/.test(document.getElementById("metrics-status").textContent), null, { timeout: 3000 })
      .catch(async () => { throw new Error(`badge "${await a.textContent("#metrics-status")}"`); });
    await until(async () => (await cellText(a, "peak", 2)) !== "—" && (await cellText(a, "peak", 3)) !== "—", 3000, "peak cells of the kick");
    const m = await api("GET", "/api/metrics");
    if (m.run !== "kick" || typeof m.run_start_t !== "number") throw new Error(`server metrics run ${m.run}, start ${m.run_start_t}`);
    // the run status follows the stream's kick event, which need not come before the metrics that fill the badge
    await a.waitForFunction(() => /kick .* comparing/.test(document.getElementById("run-status").textContent), null, { timeout: 3000 })
      .catch(async () => { throw new Error(`run status "${await a.textContent("#run-status")}"`); });
    const status = await a.textContent("#run-status");
    console.log(`     badge "${await a.textContent("#metrics-status")}", peak live ${await cellText(a, "peak", 2)} mm vs ${await cellText(a, "peak", 3)} mm; "${status}"`);
  });

  await check("Kp1 = 5: the verdict is a trade-off (amber) naming the peak and the overshoot, not a green win", async () => {
    // Kbd too: a drag in an earlier check may still land its trailing value
    await sleep(300);
    await api("PATCH", "/api/gains", { kp: [5, D.kp[1]], kd: D.kd, kbd: D.kbd });
    await api("POST", "/api/reset");
    // the kick's verdict must be gone before a verdict is looked for (a late reset event would let it pass for the cubic's)
    await a.waitForFunction(() => document.getElementById("metrics-status").textContent === "no run yet", null, { timeout: 3000 })
      .catch(async () => { throw new Error(`after the reset the badge says "${await a.textContent("#metrics-status")}"`); });
    await a.click("#btn-cubic");
    const h = await until(async () => {
      const x = await a.evaluate(() => ({ text: document.getElementById("headline").textContent, cls: document.getElementById("headline").className }));
      return /settled|Settles|faster|slower|nstable/i.test(x.text) && !/Running/.test(x.text) ? x : null;
    }, 20_000, "a verdict");
    // the first verdict comes once the live run settled; it must name its costs
    if (/\bgood\b/.test(h.cls)) throw new Error(`green verdict "${h.text}"`);
    if (!/\btradeoff\b/.test(h.cls) || !/but/.test(h.text) || !/peak \+\d+ %/.test(h.text) || !/joint 1 overshoots \d+ %/.test(h.text)) {
      throw new Error(`verdict "${h.text}" (${h.cls}) does not name the trade-off`);
    }
    for (const row of ["track", "tau"]) if ((await cellText(a, row, 2)) === "—") throw new Error(`table row ${row} empty`);
    console.log(`     "${h.text}" (${h.cls}); max |τ| ${await cellText(a, "tau", 2)} vs ${await cellText(a, "tau", 3)} N m`);
  });

  await check("30 s into the cubic the base chart shows the run from its start and its peak", async () => {
    const m = await until(async () => { const x = await api("GET", "/api/metrics"); return x.t_run_s >= 30 ? x : null; }, 30_000, "30 s into the run");
    // a chart whose traces no longer move by a pixel redraws lazily (web/js/frame.js, ≤ 1 s); waited
    // for up to 5 s, not 2.5: a loaded 2-core CI machine may hold the redraw back
    const d = await until(async () => {
      const x = await a.evaluate(() => ({ ...document.getElementById("chart-base").dataset }));
      return Number(x.x1) >= m.run_start_t + 30 ? x : null;
    }, 5000, "the base chart's window to reach 30 s into the run").catch(() => a.evaluate(() => ({ ...document.getElementById("chart-base").dataset })));
    const x0 = Number(d.x0), x1 = Number(d.x1), ymin = Number(d.ymin), ymax = Number(d.ymax), peak = Number(d.peak), peakT = Number(d.peakT);
    const t0 = m.run_start_t, serverPeak = m.live.peak_base_excursion_m * 1000;
    if (!(x0 <= t0 && x1 >= t0 + 30)) throw new Error(`chart window ${x0}…${x1} s does not hold the run ${t0}…${t0 + 30} s`);
    if (!(Math.abs(Math.abs(peak) - serverPeak) < 0.02 * serverPeak)) throw new Error(`chart peak ${peak} mm, server ${serverPeak} mm`);
    if (!(peak >= ymin && peak <= ymax && peakT >= x0 && peakT <= x1)) throw new Error(`peak ${peak} mm at ${peakT} s outside the axes ${x0}…${x1} s × ${ymin}…${ymax} mm`);
    console.log(`     window ${x0.toFixed(1)}…${x1.toFixed(1)} s (run from ${t0.toFixed(1)} s), y ${ymin}…${ymax} mm, peak ${peak.toFixed(2)} mm at ${peakT.toFixed(2)} s`);
    await defaults();
  });

  await check("a shared link shows its difference and changes nothing until applied", async () => {
    const before = await api("GET", "/api/config");
    const c = await openTab(`${BASE}#kp=${D.kp.join(",")}&kd=${D.kd.join(",")}&kbd=60&damping=1&filter_hz=3`, { tag: "link" });
    await c.waitForSelector("#link-diff", { timeout: 3000 });
    const rows = await c.$$eval("#link-diff tbody tr", (trs) => trs.map((tr) => [...tr.children].map((td) => td.textContent)));
    const keys = rows.map((r) => r[0].replace(/ ⟲$/, "")).sort().join(",");
    if (keys !== "filter_hz,kbd") throw new Error(`diff rows ${JSON.stringify(rows)}`);
    const kbdRow = rows.find((r) => r[0] === "kbd");
    if (kbdRow[1] !== String(D.kbd) || kbdRow[2] !== "60") throw new Error(`kbd row ${JSON.stringify(kbdRow)}`);
    await sleep(800);
    const g = await getGains(), cfg = await api("GET", "/api/config");
    if (g.kbd !== D.kbd || cfg.filter_hz !== before.filter_hz) throw new Error(`the link changed the server before asking: kbd ${g.kbd}, filter_hz ${cfg.filter_hz}`);
    await c.click("#link-apply");
    await until(async () => (await getGains()).kbd === 60 && (await api("GET", "/api/config")).filter_hz === 3, 3000, "the link's kbd 60 and filter_hz 3 after Apply");
    if (await c.$("#link-diff")) throw new Error("the diff stayed after Apply");
    console.log(`     diff ${JSON.stringify(rows)}; applied on click`);
    await closeTab(c);
    await defaults();
  });
});
