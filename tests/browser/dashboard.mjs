// dashboard.mjs owns the headless-Chromium checks of the dashboard (web/) against a running server.
//
// usage: node tests/browser/dashboard.mjs BASE_URL OUT_DIR
//   BASE_URL  e.g. http://127.0.0.1:41234/ (what `active-damping serve` prints after "Dashboard: ")
//   OUT_DIR   where the screenshots go (dashboard-1400.png, dashboard-420.png, failure-*.png)
//
// One line per check; exits 1 at the first failure with the reason. Needs /usr/bin/chromium
// (or $CHROMIUM) and `npm ci` in tests/browser. Selectors: see web/index.html.

import { join } from "node:path";
import { Checks, CHROMIUM_ARGS, apiAt, cellText, cliArgs, launchPersistent, openTab as open, screenshotTabs, sleep, until } from "./lib.mjs";

const { url: BASE, out: OUT } = cliArgs("dashboard.mjs");
const TOTAL_BUDGET_MS = 130_000; // < NODE_TIMEOUT in tests/browser.rs (150 s); the cubic alone needs ≈ 30 s to settle

// ------------------------------------------------------------------ helpers
const api = apiAt(BASE);
const getGains = () => api("GET", "/api/gains");

let browser = null; // the persistent BrowserContext
const pages = [];
const checks = new Checks({ budgetMs: TOTAL_BUDGET_MS, onFail: (n) => screenshotTabs(pages, OUT, `failure-${n}`) });
const check = (name, fn) => checks.check(name, fn);
const watch = (page, tag) => checks.watch(page, tag);
/** Set while a check provokes a 4xx on purpose. */
const allow4xx = (on) => { checks.ignore = on ? /Failed to load resource: the server responded with a status of 4\d\d/ : null; };
const openTab = (url, opts) => open(browser, checks, pages, url, opts);

/** Cheap fingerprint of a canvas: [pixels that differ from the background, checksum]. */
const canvasStats = (page, sel) => page.evaluate((s) => {
  const c = document.querySelector(s);
  const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
  let ink = 0, blue = 0, sum = 0;
  for (let i = 0; i < d.length; i += 4) {
    if (d[i + 3] > 0) ink++;
    // the live y_b series colour #1d4e89 (±24 per channel)
    if (d[i + 3] > 200 && Math.abs(d[i] - 29) < 24 && Math.abs(d[i + 1] - 78) < 24 && Math.abs(d[i + 2] - 137) < 24) blue++;
    sum = (sum * 31 + d[i] + 7 * d[i + 1] + 13 * d[i + 2] + d[i + 3]) >>> 0;
  }
  return { ink, blue, sum };
}, sel);

// ------------------------------------------------------------------ run
checks.run(async () => {
  console.log(`dashboard checks against ${BASE}`);
  // Playwright passes the fresh profile as --user-data-dir; all tabs share this one context.
  const launched = await launchPersistent("ad-chromium-", { viewport: { width: 1400, height: 900 }, args: CHROMIUM_ARGS });
  browser = launched.ctx;
  checks.close = launched.close;
  for (const p of browser.pages()) await p.close(); // the persistent context opens with one blank tab

  // a known starting point (the server may have been used before): the server's own defaults
  const LIMITS = await api("GET", "/api/limits");
  for (const k of ["defaults", "dt", "settled_hold_s"]) if (!(k in LIMITS)) throw new Error(`GET /api/limits lacks "${k}"`);
  const D = LIMITS.defaults;
  const DEFAULT_GAINS = { kp: D.kp, kd: D.kd, kbd: D.kbd, damping: D.damping };
  const { kp: _kp, kd: _kd, kbd: _kbd, damping: _damping, ...DEFAULT_CONFIG } = D;
  await api("PATCH", "/api/config", DEFAULT_CONFIG);
  await api("PATCH", "/api/gains", DEFAULT_GAINS);
  await api("POST", "/api/reset");

  await check("without the server's limits the controls stay disabled (no built-in defaults)", async () => {
    const p = await browser.newPage();
    watch(p, "nolimits");
    pages.push(p);
    allow4xx(true); // the mocked 503s below
    // a stream that opens but never says hello, and REST reads that fail
    await p.routeWebSocket(/\/api\/stream/, () => { /* never connect to the server */ });
    await p.route(/\/api\/(limits|gains|config|state|rerun)$/, (r) => r.fulfill({ status: 503, body: "not yet" }));
    await p.goto(BASE);
    await p.waitForFunction(() => document.getElementById("conn-pill")?.textContent === "connected", null, { timeout: 10_000 });
    await sleep(500);
    const s = await p.evaluate(() => ({
      kbd: document.getElementById("kbd").value, kbdDisabled: document.getElementById("kbd").disabled,
      slider: document.getElementById("kbd-slider").disabled, cfg: document.getElementById("cfg-base_stiffness").value,
      cubic: document.getElementById("btn-cubic").disabled, marks: document.querySelector('.gain[data-gain="kbd"] .marks').textContent,
      status: document.getElementById("run-status").textContent,
    }));
    if (!s.kbdDisabled || !s.slider || !s.cubic) throw new Error(`controls enabled without limits: ${JSON.stringify(s)}`);
    if (s.kbd !== "" || s.cfg !== "" || s.marks !== "") throw new Error(`built-in values shown without the server: ${JSON.stringify(s)}`);
    if (!/waiting for the server/.test(s.status)) throw new Error(`run status "${s.status}"`);
    allow4xx(false);
    await p.close();
    pages.splice(pages.indexOf(p), 1);
    checks.errors.length = 0; // the mocked 503s log resource errors
  });

  let a;
  await check("page loads, stream connected, no console errors", async () => {
    a = await openTab(BASE, { tag: "A" });
    await sleep(1500); // let some frames of samples/metrics/loop arrive and render (their console errors fail this check)
    const pill = await a.textContent("#conn-pill");
    if (pill !== "connected") throw new Error(`connection pill says "${pill}"`);
    // the loop message comes on its own clock: wait for it rather than expect it inside the 1.5 s
    await a.waitForFunction(() => document.getElementById("lh-rate").textContent !== "—", null, { timeout: 5000 })
      .catch(() => { throw new Error("loop health never filled in within 6.5 s (no `loop` message rendered)"); });
  });

  await check("ranges, marks and the default link come from GET /api/limits", async () => {
    // the unstable zone is the live analysis' limit at the hold posture (GET /api/analysis)
    const g = LIMITS.gains.kbd, stab = Number((await api("GET", "/api/analysis")).kbd_limit.toPrecision(4));
    // the zone and the hint follow the live analysis (a stream message or the page's GET), which
    // may come after the hello: until then they show the limits' approximate constant
    await a.waitForFunction((v) => (document.querySelector('.gain[data-gain="kbd"] .unstable-zone')?.textContent || "").includes(v)
      && document.getElementById("kbd-hint").textContent.includes(v), String(stab), { timeout: 5000 }).catch(() => { /* said below, with what is shown */ });
    const s = await a.evaluate(() => ({
      max: document.getElementById("kbd-slider").dataset.max, min: document.getElementById("kbd-slider").dataset.min,
      zone: document.querySelector('.gain[data-gain="kbd"] .unstable-zone')?.textContent || "",
      marks: document.querySelector('.gain[data-gain="kbd"] .marks').textContent,
      dt: document.getElementById("step-dt").textContent, hint: document.getElementById("kbd-hint").textContent,
      kickMax: document.getElementById("kick-impulse").max, hash: location.hash,
    }));
    if (Number(s.max) !== g.max || Number(s.min) !== g.min) throw new Error(`Kbd slider ${s.min}…${s.max}, server ${g.min}…${g.max}`);
    if (!s.zone.includes(String(stab)) || !s.hint.includes(String(stab))) throw new Error(`stability limit ${stab} not shown: zone "${s.zone}", hint "${s.hint}"`);
    if (!s.marks.includes(`default ${D.kbd}`)) throw new Error(`Kbd marks "${s.marks}" lack the server default ${D.kbd}`);
    if (!s.dt.includes(String(LIMITS.dt * 1000))) throw new Error(`step unit "${s.dt}" is not dt = ${LIMITS.dt} s`);
    if (Number(s.kickMax) !== LIMITS.impulse_ns.max) throw new Error(`kick max ${s.kickMax}, server ${LIMITS.impulse_ns.max}`);
    // at the defaults the link carries the gains only
    const keys = s.hash.replace(/^#/, "").split("&").map((kv) => kv.split("=")[0]).sort().join(",");
    if (keys !== "damping,kbd,kd,kp") throw new Error(`hash at the defaults is "${s.hash}"`);
    console.log(`     Kbd ${s.min}…${s.max}, "${s.zone}", step unit "${s.dt}", hash ${s.hash}`);
  });

  await check("invalid Kbd (5000) shows the range in the user's terms and changes nothing", async () => {
    const before = await getGains();
    allow4xx(true);
    await a.fill("#kbd", "5000");
    await a.press("#kbd", "Enter");
    await a.waitForSelector("#kbd-error:not([hidden])", { timeout: 3000 });
    const msg = (await a.textContent("#kbd-error")).trim();
    if (!/^Kbd = 5000 1\/s is above the allowed 0–1000 1\/s$/.test(msg)) throw new Error(`error text "${msg}" does not say the value, unit and range`);
    if ((await a.getAttribute("#kbd", "aria-invalid")) !== "true") throw new Error("#kbd is not marked aria-invalid");
    await sleep(300);
    const after = await getGains();
    if (JSON.stringify(after) !== JSON.stringify(before)) throw new Error(`gains changed: ${JSON.stringify(before)} → ${JSON.stringify(after)}`);
    allow4xx(false);
    // Escape restores the server value and clears the error
    await a.press("#kbd", "Escape");
    if (!(await a.isHidden("#kbd-error"))) throw new Error("Escape did not clear the error");
    console.log(`     page said: ${msg}`);
  });

  await check("Kbd slider (keyboard) sets GET /api/gains to the slider value", async () => {
    await a.focus("#kbd-slider");
    for (let i = 0; i < 7; i++) await a.keyboard.press("ArrowRight");
    const want = Number(await a.getAttribute("#kbd-slider", "data-value"));
    if (!(want > D.kbd)) throw new Error(`slider value ${want} did not move up from ${D.kbd}`);
    const g = await until(async () => { const x = await getGains(); return x.kbd === want ? x : null; }, 3000,
      `GET /api/gains kbd == ${want}`).catch(async (e) => { throw new Error(`${e.message}; server has ${JSON.stringify(await getGains())}`); });
    const shown = Number(await a.inputValue("#kbd"));
    if (shown !== want) throw new Error(`number field shows ${shown}, slider ${want}`);
    console.log(`     server kbd = ${g.kbd}`);
  });

  let b;
  await check("two tabs stay in sync (Kbd typed in A shows in B within 6 s, the delay printed)", async () => {
    b = await openTab(BASE, { tag: "B" });
    await a.fill("#kbd", "57");
    const typed = Date.now();
    await a.press("#kbd", "Enter");
    await b.waitForFunction(() => document.getElementById("kbd").value === "57", null, { timeout: 6000 })
      .catch(async () => { throw new Error(`tab B shows kbd ${await b.inputValue("#kbd")}, server ${JSON.stringify(await getGains())}`); });
    console.log(`     tab B showed it ${Date.now() - typed} ms after Enter in tab A`);
    await b.close();
    pages.splice(pages.indexOf(b), 1);
  });

  await check("URL hash round-trips the settings", async () => {
    const c = await openTab(`${BASE}#kp=31,32&kd=0.8,0.6&kbd=55&damping=1`, { tag: "hash" });
    await c.click("#link-apply", { timeout: 3000 }); // the link asks before it changes the server
    const clicked = Date.now();
    const g = await until(async () => { const x = await getGains(); return x.kbd === 55 && x.kp[0] === 31 && x.kp[1] === 32 ? x : null; },
      3000, "the link's kp=31,32 kbd=55 on the server").catch(async (e) => { throw new Error(`${e.message}; server has ${JSON.stringify(await getGains())}`); });
    // the inputs follow the PATCH's answer or the server's gains event (a loaded CI machine running the debug
    // server has taken over 2 s for that: CI run of 18 Dec, "#kp2 shows 32" read just after a 2 s wait)
    await c.waitForFunction(() => document.getElementById("kp2").value === "32", null, { timeout: 6000 })
      .catch(async () => { throw new Error(`#kp2 shows ${await c.inputValue("#kp2")}`); });
    const shownAfter = Date.now() - clicked;
    await c.fill("#kbd", "61");
    await c.press("#kbd", "Enter");
    await c.waitForFunction(() => /(^|[#&])kbd=61(&|$)/.test(location.hash), null, { timeout: 6000 })
      .catch(async () => { throw new Error(`hash is "${await c.evaluate(() => location.hash)}"`); });
    const hash = await c.evaluate(() => location.hash);
    if (!/kp=31,32/.test(hash)) throw new Error(`hash lost kp: "${hash}"`);
    // tab A followed through the gains event, too
    await a.waitForFunction(() => document.getElementById("kbd").value === "61", null, { timeout: 6000 })
      .catch(async () => { throw new Error(`tab A shows kbd ${await a.inputValue("#kbd")} after tab C set 61`); });
    console.log(`     hash now ${hash}  (server ${JSON.stringify(g)}; #kp2 showed 32 ${shownAfter} ms after the click)`);
    await c.close();
    pages.splice(pages.indexOf(c), 1);
    await api("PATCH", "/api/gains", DEFAULT_GAINS);
    await a.waitForFunction((v) => document.getElementById("kbd").value === v, String(D.kbd), { timeout: 6000 })
      .catch(async () => { throw new Error(`tab A shows kbd ${await a.inputValue("#kbd")} after the defaults (kbd ${D.kbd}) were set`); });
  });

  let cubicPressed = 0;
  await check("cubic: base chart draws and the metrics panel fills in", async () => {
    cubicPressed = Date.now();
    const [resp] = await Promise.all([
      a.waitForResponse((r) => /\/api\/motion$/.test(r.url()) && r.request().method() === "POST", { timeout: 5000 }),
      a.click("#btn-cubic"),
    ]);
    if (!resp.ok()) throw new Error(`POST /api/motion → ${resp.status()} ${await resp.text()}`);
    const s0 = await canvasStats(a, "#chart-base");
    // the chart redraws as the motion's samples arrive (a loaded machine may take longer than 1 s)
    let s1 = s0;
    await until(async () => { s1 = await canvasStats(a, "#chart-base"); return s1.sum !== s0.sum; }, 4000, "the base chart to change")
      .catch(() => { throw new Error("the base chart did not change in 4 s of motion"); });
    if (!(await a.isHidden("#run-error"))) throw new Error(`run error: ${await a.textContent("#run-error")}`);
    // the peak is a running maximum: read it from a report ≥ 1 s into the run (what 1 s after pressing
    // meant on an idle machine; a loaded one may show an earlier report then, with a peak still small)
    await until(async () => {
      const since = (await a.textContent("#metrics-status")).match(/([\d.]+) s since the start/);
      return since && Number(since[1]) >= 1 && (await cellText(a, "peak", 2)) !== "—" && (await cellText(a, "peak", 3)) !== "—";
    }, 5000, "the peak cells (live and baseline) of a report ≥ 1 s into the run")
      .catch(async (e) => { throw new Error(`${e.message}: badge "${await a.textContent("#metrics-status")}", peak cells "${await cellText(a, "peak", 2)}", "${await cellText(a, "peak", 3)}"`); });
    const peakLive = Number(await cellText(a, "peak", 2));
    if (!(peakLive > 1 && peakLive < 100)) throw new Error(`live peak ${peakLive} mm is implausible`);
    // the trace grows as the run goes on (≈ 3 s after pressing; a loaded machine draws later)
    let s2 = s1;
    await until(async () => { s2 = await canvasStats(a, "#chart-base"); return s2.blue > s1.blue && s2.blue > 300; }, 6000, "the live y_b trace to grow")
      .catch(() => { throw new Error(`live y_b trace did not grow (blue pixels ${s0.blue} → ${s1.blue} → ${s2.blue})`); });
    await a.waitForFunction(() => /cubic/.test(document.getElementById("metrics-status").textContent), null, { timeout: 3000 })
      .catch(async () => { throw new Error(`metrics badge says "${await a.textContent("#metrics-status")}"`); });
    const status = await a.textContent("#metrics-status");
    console.log(`     peak live ${peakLive} mm, baseline ${await cellText(a, "peak", 3)} mm; badge "${status}"`);
  });

  await check("a tab opened mid-run is backfilled (≥ 1000 base-chart points within 1 s; no gap, no duplicate)", async () => {
    const wait = cubicPressed + 3000 - Date.now();
    if (wait > 0) await sleep(wait);
    const l = await openTab(BASE, { tag: "late" }); // returns once connected and hello applied
    const since = ((Date.now() - cubicPressed) / 1000).toFixed(1);
    // the chart exposes its ring buffer as data-points / data-t-first / data-t-last (web/js/chart.js)
    const base = () => l.evaluate(() => {
      const d = document.getElementById("chart-base").dataset, tip = document.getElementById("chart-tip").dataset;
      return { points: Number(d.points || 0), t0: Number(d.tFirst), t1: Number(d.tLast), tip: Number(tip.points || 0),
        missed: Number(document.getElementById("lh-missed").textContent), status: document.getElementById("run-status").textContent };
    });
    const t0 = Date.now();
    await l.waitForFunction(() => Number(document.getElementById("chart-base").dataset.points || 0) >= 1000, null, { timeout: 1000, polling: 20 })
      .catch(async () => { throw new Error(`${since} s into the cubic, 1 s after connecting the late tab's base chart has ${(await base()).points} points (not backfilled)`); });
    const filledMs = Date.now() - t0;
    await sleep(700); // live frames append after the backfill
    const s = await base();
    const m = await api("GET", "/api/metrics");
    if (typeof m.motion_start_t === "number" && !(s.t0 <= m.motion_start_t)) throw new Error(`base chart starts at t = ${s.t0} s, after the motion start ${m.motion_start_t} s`);
    // one sample per dt: every sample in [t0, t1] is drawn once, or counted as missed
    const span = Math.round((s.t1 - s.t0) / LIMITS.dt) + 1;
    if (Math.abs(s.points + s.missed - span) > 1) throw new Error(`base chart holds ${s.points} points (+${s.missed} missed) over t ${s.t0}…${s.t1} s = ${span} samples: duplicates or a gap`);
    if (!(s.tip > 0)) throw new Error("tip chart empty after the backfill");
    if (!/started at t = /.test(s.status)) throw new Error(`run status "${s.status}" lacks the motion start`);
    const want = (await a.textContent("#run-status")).match(/started at t = [\d.]+/);
    if (want && !s.status.includes(want[0])) throw new Error(`late tab says "${s.status}", tab A "${want[0]}"`);
    console.log(`     opened ${since} s into the cubic: ${s.points} points (t ${s.t0}…${s.t1} s, ${s.missed} missed) ≥ 1000 after ${filledMs} ms; "${s.status}"`);
    await l.close();
    pages.splice(pages.indexOf(l), 1);
  });

  await check("the badge, table and markers show the server's \"settled\"; screenshot at 1400×900", async () => {
    // "settled" is the server's word: the badge follows GET /api/metrics once the live run held its band
    // (the live run settles ≈ 14 s after the start with the defaults, then holds its band for settled_hold_s)
    let m = await until(async () => { const x = await api("GET", "/api/metrics"); return x.live && x.live.status === "settled" ? x : null; },
      25_000 + 1000 * LIMITS.settled_hold_s, "the server's live.status == settled");
    // the screenshot is best with both runs settled, as in docs/dashboard.png (the baseline ≈ 9 s later)
    m = await until(async () => { const x = await api("GET", "/api/metrics"); return x.twin && x.twin.status === "settled" ? x : null; },
      15_000, "the baseline settled too").catch(() => m);
    const want = m.twin.status === "settled" ? /live settled · baseline settled/ : /live settled/;
    await a.waitForFunction((re) => new RegExp(re).test(document.getElementById("metrics-status").textContent), want.source, { timeout: 2000 })
      .catch(async () => { throw new Error(`server says live ${m.live.status} (${m.live.settling_time_s} s), baseline ${m.twin.status}; badge "${await a.textContent("#metrics-status")}"`); });
    const cell = await cellText(a, "settling", 2);
    if (Number(cell) !== Number(m.live.settling_time_s.toPrecision(3))) throw new Error(`settling cell "${cell}", server ${m.live.settling_time_s}`);
    await sleep(300);
    const status = await a.textContent("#metrics-status");
    const head = await a.textContent("#headline");
    await a.screenshot({ path: join(OUT, "dashboard-1400.png") });
    console.log(`     server: live ${m.live.status} ${m.live.settling_time_s} s, baseline ${m.twin.status} ${m.twin.settling_time_s} s; badge "${status}"; "${head}" → ${join(OUT, "dashboard-1400.png")}`);
  });

  await check("420 px wide full-page screenshot, no horizontal overflow", async () => {
    const p = await openTab(BASE, { width: 420, height: 900, tag: "narrow" });
    await sleep(1500);
    const overflow = await p.evaluate(() => document.documentElement.scrollWidth - window.innerWidth);
    await p.screenshot({ path: join(OUT, "dashboard-420.png"), fullPage: true });
    if (overflow > 1) throw new Error(`page is ${overflow} px wider than the 420 px viewport`);
    console.log(`     → ${join(OUT, "dashboard-420.png")}`);
  });
});
