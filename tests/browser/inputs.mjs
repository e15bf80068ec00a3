// inputs.mjs owns the headless-Chromium checks that every numeric field validates and that the
// page reads well at 420 px: "4o", "", "-5" and "1e9" typed into each field show an error and send
// no request; a garbage link shows a message; the link's prompt is inside the window; at 420 px the
// chart, the verdict and the run buttons come first and no card is wider than the screen.
//
// usage: node tests/browser/inputs.mjs BASE_URL OUT_DIR   (screenshots: inputs-*.png, failure-*.png)

import { join } from "node:path";
import { Checks, CHROMIUM_ARGS, apiAt, cliArgs, launchPersistent, openTab as open, screenshotTabs, sleep } from "./lib.mjs";

const { url: BASE, out: OUT } = cliArgs("inputs.mjs");
const api = apiAt(BASE);
const pages = [];
const checks = new Checks({ budgetMs: 140_000, onFail: (n) => screenshotTabs(pages, OUT, `failure-${n}`) });
const check = (name, fn) => checks.check(name, fn);

const BAD = ["4o", "", "-5", "1e9"];

/**
 * Values a field may take by the server's own limits, so they are not typing mistakes there:
 * the kick's −5 N s (the range is −5…5, the sign is the direction), an empty torque limit or
 * max |τ| (= off / no limit), and a seed of 1e9 (any whole number ≥ 0 seeds).
 */
const VALID_THERE = { "kick-impulse": ["-5"], "cfg-torque_limit": [""], "sw-max-tau": ["", "1e9"], "sw-seed": ["1e9"] };

/** The non-GET /api requests `page` sends while `fn` runs. */
async function requestsDuring(page, fn) {
  const sent = [];
  const on = (r) => { if (/\/api\//.test(r.url()) && r.method() !== "GET") sent.push(`${r.method()} ${new URL(r.url()).pathname}`); };
  page.on("request", on);
  try { await fn(); await sleep(150); } finally { page.off("request", on); }
  return sent;
}

/** Types `value` into `#id`, commits it with `commit()`, and checks an error shows in `errSel` and nothing is sent. */
async function expectRejected(page, id, value, commit, errSel) {
  const before = await page.inputValue(`#${id}`);
  const sent = await requestsDuring(page, async () => {
    await page.fill(`#${id}`, value);
    await commit();
  });
  const err = await page.evaluate((sel) => [...document.querySelectorAll(sel)].filter((e) => !e.hidden).map((e) => e.textContent).join(" | "), errSel);
  const invalid = await page.getAttribute(`#${id}`, "aria-invalid");
  if (sent.length) throw new Error(`#${id} = "${value}" sent ${sent.join(", ")}`);
  if (!err) throw new Error(`#${id} = "${value}" shows no error`);
  if (invalid !== "true") throw new Error(`#${id} = "${value}" is not marked invalid`);
  // the message says what is allowed (a range, a maximum or a whole number), in words
  if (!/allowed|whole number|more than/.test(err)) throw new Error(`#${id} = "${value}": "${err}" names no allowed range`);
  // put the value back without an input event, so leaving the field sends nothing either
  await page.$eval(`#${id}`, (e, v) => { e.value = v; }, before);
  return err;
}

checks.run(async () => {
  console.log(`input checks against ${BASE}`);
  const launched = await launchPersistent("ad-inputs-", { viewport: { width: 1400, height: 900 }, args: CHROMIUM_ARGS });
  const ctx = launched.ctx;
  checks.close = launched.close;
  for (const p of ctx.pages()) await p.close();
  const LIMITS = await api("GET", "/api/limits");
  const D = LIMITS.defaults;
  await api("PATCH", "/api/gains", { kp: D.kp, kd: D.kd, kbd: D.kbd, damping: D.damping });

  const a = await open(ctx, checks, pages, BASE);
  let tried = 0;
  const skipped = [];
  const each = async (ids, commit, errSel) => {
    for (const id of ids) {
      for (const v of BAD) {
        if ((VALID_THERE[id] || []).includes(v)) { skipped.push(`${id}="${v}"`); continue; }
        const msg = await expectRejected(a, id, v, () => commit(id), errSel(id));
        tried++;
        if (v === "4o" && ids.indexOf(id) === 0) console.log(`     #${id} "4o": "${msg}"`);
      }
    }
  };

  await check("gains and config: \"4o\", \"\", \"-5\", \"1e9\" each show an error with the range and send nothing", async () => {
    await each(["kp1", "kp2", "kd1", "kd2", "kbd"], (id) => a.press(`#${id}`, "Enter"), (id) => `#${id}-error`);
    await a.click("#advanced > summary");
    const cfg = ["filter_hz", "filter_order", "mhat1", "mhat2", "torque_limit", "base_stiffness", "base_mass", "base_damping", "friction_scale"].map((k) => `cfg-${k}`);
    await each(cfg, (id) => a.press(`#${id}`, "Enter"), (id) => `#${id}-error`);
    // a whole-number field says so
    const m = await expectRejected(a, "cfg-filter_order", "2.5", () => a.press("#cfg-filter_order", "Enter"), "#cfg-filter_order-error");
    if (!/whole number/.test(m)) throw new Error(`filter_order 2.5: "${m}"`);
    await a.click("#advanced > summary");
  });

  await check("kick impulse and step ticks: bad values show the server's range and send nothing (Kick / Step / Enter)", async () => {
    const msg = await expectRejected(a, "kick-impulse", "4o", () => a.click("#btn-kick"), "#kick-impulse-error");
    const imp = LIMITS.impulse_ns;
    if (!msg.includes(`${imp.min} to ${imp.max} N s`)) throw new Error(`kick message "${msg}" lacks the server's ${imp.min}…${imp.max} N s`);
    await each(["kick-impulse"], () => a.press("#kick-impulse", "Enter"), () => "#kick-impulse-error");
    await api("POST", "/api/pause");
    await a.waitForFunction(() => !document.getElementById("btn-step").disabled, null, { timeout: 3000 });
    await each(["step-ticks"], () => a.click("#btn-step"), () => "#step-ticks-error");
    const m = await expectRejected(a, "step-ticks", "2.5", () => a.press("#step-ticks", "Enter"), "#step-ticks-error");
    if (!/whole number/.test(m) || !m.includes(String(LIMITS.step_ticks.max))) throw new Error(`step 2.5: "${m}"`);
    // a good value still goes
    // the request may leave after requestsDuring's 150 ms on a loaded machine: wait for it
    const stepSent = a.waitForRequest((r) => r.method() === "POST" && new URL(r.url()).pathname === "/api/step", { timeout: 3000 }).catch(() => null);
    const sent = await requestsDuring(a, () => a.click("#btn-step"));
    if (!(await stepSent)) throw new Error(`a good step sent ${sent.join(", ") || "nothing"} within 3 s`);
    await api("POST", "/api/resume");
  });

  await check("Sweep & tune: every field of every mode rejects bad values before a request, naming the budget", async () => {
    const modes = {
      sweep: ["sw-from0", "sw-to0", "sw-steps0", "sw-duration"],
      grid: ["sw-from0", "sw-to0", "sw-steps0", "sw-from1", "sw-to1", "sw-steps1", "sw-duration"],
      monte_carlo: ["sw-mc-n", "sw-seed", ...Object.keys(LIMITS.studies.spreads).map((n) => `sw-spread-${n}`), "sw-duration"],
      tune: ["sw-from0", "sw-to0", "sw-max-tau", "sw-margin", "sw-rounds", "sw-duration"],
    };
    for (const [mode, ids] of Object.entries(modes)) {
      await a.click(`.sw-mode[data-mode="${mode}"]`);
      await each(ids, () => a.click("#sw-run"), () => ".sw-form .error");
    }
    // 100 000 points: the message gives the server's maximum
    await a.click('.sw-mode[data-mode="sweep"]');
    const m = await expectRejected(a, "sw-steps0", "100000", () => a.click("#sw-run"), ".sw-form .error");
    if (!m.includes(String(LIMITS.studies.max_runs))) throw new Error(`100000 points: "${m}" lacks the maximum ${LIMITS.studies.max_runs}`);
    const d = await expectRejected(a, "sw-duration", "1e6", () => a.click("#sw-run"), ".sw-form .error");
    if (!d.includes(String(LIMITS.studies.max_sim_seconds))) throw new Error(`run length 1e6: "${d}" lacks the budget ${LIMITS.studies.max_sim_seconds} s`);
    console.log(`     ${tried} bad values rejected in total; valid there by the server's limits: ${skipped.join(", ")}`);
    console.log(`     "${m}"`);
  });

  await check("a garbage link (#kbd=4o&kp1=-5) shows a message in the window and sends nothing", async () => {
    const p = await a.context().newPage();
    await p.setViewportSize({ width: 1400, height: 900 });
    checks.watch(p, "garbage");
    pages.push(p);
    const sent = await requestsDuring(p, async () => {
      await p.goto(`${BASE}#kbd=4o&kp1=-5`);
      await p.waitForSelector("#link-notice", { timeout: 8000 });
    });
    const t = await p.textContent("#link-notice");
    if (!/"4o" is not a number/.test(t) || !/kp1/.test(t)) throw new Error(`notice "${t}"`);
    const box = await p.$eval("#link-notice-ok", (e) => e.getBoundingClientRect().bottom);
    if (box > 900) throw new Error(`the notice's OK is at y = ${box}, below the 900 px window`);
    if (sent.some((s) => /gains|config/.test(s))) throw new Error(`the garbage link sent ${sent.join(", ")}`);
    await p.screenshot({ path: join(OUT, "inputs-garbage-link.png") });
    await p.click("#link-notice-ok");
    await p.close(); pages.splice(pages.indexOf(p), 1);
  });

  await check("a link that changes settings asks inside the 1400×900 window (Apply/Keep visible without scrolling)", async () => {
    const p = await a.context().newPage();
    await p.setViewportSize({ width: 1400, height: 900 });
    checks.watch(p, "prompt");
    pages.push(p);
    await p.goto(`${BASE}#kbd=${D.kbd + 5}`);
    await p.waitForSelector("#link-diff", { timeout: 8000 });
    for (const id of ["link-apply", "link-ignore"]) {
      const r = await p.$eval(`#${id}`, (e) => { const b = e.getBoundingClientRect(); return { top: b.top, bottom: b.bottom }; });
      if (r.top < 0 || r.bottom > 900) throw new Error(`#${id} at y ${r.top}…${r.bottom}, outside the window`);
    }
    await p.click("#link-ignore");
    await p.close(); pages.splice(pages.indexOf(p), 1);
  });

  await check("420 px: chart, verdict and Run card first (verdict within two screens); no card wider than the screen", async () => {
    const p = await open(ctx, checks, pages, BASE, { width: 420, height: 900, tag: "narrow" });
    await sleep(800);
    const r = await p.evaluate(() => {
      const y = (sel) => document.querySelector(sel).getBoundingClientRect().top + window.scrollY;
      const wide = [...document.querySelectorAll(".card, .panel")]
        .filter((e) => e.offsetParent !== null)
        .map((e) => ({ e, b: e.getBoundingClientRect() }))
        .filter(({ e, b }) => b.right > window.innerWidth + 1 || b.left < -1 || e.scrollWidth > e.clientWidth + 1)
        .map(({ e, b }) => `${e.id || e.className} (${Math.round(b.left)}…${Math.round(b.right)}, scroll ${e.scrollWidth} > ${e.clientWidth})`);
      return {
        chart: y("#chart-base"), verdict: y("#headline"), run: y("#btn-cubic"), gains: y("#kbd"), stability: y("#stability"),
        sweeps: y("#sweeps-panel"), notebook: y("#runs-panel"), page: document.documentElement.scrollWidth, wide,
      };
    });
    if (r.verdict > 2 * 900) throw new Error(`the verdict is at y = ${r.verdict}, past two 900 px screens`);
    if (!(r.chart < r.verdict && r.verdict < r.run && r.run < r.gains)) throw new Error(`order chart ${r.chart}, verdict ${r.verdict}, run ${r.run}, gains ${r.gains}`);
    for (const k of ["stability", "sweeps", "notebook"]) if (r[k] < r.verdict) throw new Error(`${k} (y ${r[k]}) comes before the verdict (y ${r.verdict})`);
    if (r.page > 420) throw new Error(`the page is ${r.page} px wide`);
    if (r.wide.length) throw new Error(`cards wider than the screen: ${r.wide.join("; ")}`);
    console.log(`     y: chart ${Math.round(r.chart)}, verdict ${Math.round(r.verdict)}, run ${Math.round(r.run)}, gains ${Math.round(r.gains)}, stability ${Math.round(r.stability)}`);
    await p.screenshot({ path: join(OUT, "inputs-420.png"), fullPage: true });
  });
});
