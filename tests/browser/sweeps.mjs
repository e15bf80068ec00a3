// sweeps.mjs owns the headless-Chromium checks of the Sweep & tune panel (web/js/sweeps.js):
// a bad range shows the server's error by the field and queues nothing; a 1-D Kbd sweep fills
// its plot chunk by chunk, marks the linear Kbd limit and the unstable points past it, and
// "apply" on a clicked point sets the live Kbd; a Kbd × Kp1 grid draws 12 cells and a clicked
// cell applies both; a Monte Carlo shows its histogram with the summary's p50/p95; the tuner's
// explanation is shown as the API gives it and "apply" sets its Kbd; the job list shows an old job
// again; Cancel stops a job and a full queue (429) says to wait; no horizontal scroll at 420 px.
//
// usage: node tests/browser/sweeps.mjs BASE_URL OUT_DIR
//   (screenshots: sweeps-error-1400.png, sweeps-1d-1400.png, sweeps-grid-1400.png,
//    sweeps-mc-1400.png, sweeps-tune-1400.png, sweeps-1d-420.png, sweeps-mc-420.png)

import { chromium } from "playwright-core";
import { join } from "node:path";
import { CHROMIUM, apiAt, cliArgs, sleep, until } from "./lib.mjs";

const { url: BASE, out: OUT } = cliArgs("sweeps.mjs");
const api = apiAt(BASE);
const JOB_MS = 120000; // jobs run below the loop's priority; generous for a debug build on a busy machine

const UNSTABLE = new Set(["growing", "sustained", "diverged"]);
const close = (a, b, tol) => Math.abs(a - b) <= tol;
const shownNum = (v) => String(Number(v.toPrecision(4))); // how the panel writes a setting's value (web/js/util.js gainText)

const errors = [];
const browser = await chromium.launch({
  executablePath: CHROMIUM,
  args: ["--no-sandbox", "--disable-dev-shm-usage"],
});
let page;

/** Clicks mode `m`, then fills `fields` ({selector: value}; selects get selectOption). */
async function form(m, fields) {
  await page.click(`button[data-mode="${m}"]`);
  for (const [sel, v] of Object.entries(fields)) {
    const tag = await page.$eval(sel, (e) => e.tagName);
    if (tag === "SELECT") await page.selectOption(sel, v);
    else if (typeof v === "boolean") await page.setChecked(sel, v);
    else await page.fill(sel, String(v));
  }
}

/** Runs the form; returns the finished job as the API has it (all results). */
async function runJob(what) {
  const before = (await api("GET", "/api/sweeps")).jobs.map((j) => j.id);
  const [resp] = await Promise.all([
    page.waitForResponse((r) => r.url().endsWith("/api/sweeps") && r.request().method() === "POST"),
    page.click("#sw-run"),
  ]);
  if (resp.status() !== 202) throw new Error(`${what}: POST /api/sweeps → ${resp.status()} ${await resp.text()}`);
  const { id } = await resp.json();
  if (before.includes(id)) throw new Error(`${what}: job id ${id} reused`);
  const job = await until(async () => {
    const j = await api("GET", `/api/sweeps/${id}`);
    return j.status === "done" || j.status === "failed" || j.status === "cancelled" ? j : null;
  }, JOB_MS, `${what} (job ${id}) to finish`);
  if (job.status !== "done") throw new Error(`${what}: job ${id} ${job.status}: ${job.error}`);
  await until(async () => /done/.test(await page.textContent("#sweep-badge")), 10000, `${what}: the badge to say done`);
  return job;
}

/** Clicks the drawn point/cell of result `index` (positions from the plot's hit list). */
async function clickPoint(index) {
  const hit = await page.$eval("#sweep-plot", (c, i) => (c.sweepHits || []).find((h) => h.index === i) || null, index);
  if (!hit) throw new Error(`result ${index} is not drawn`);
  const box = await page.locator("#sweep-plot").boundingBox();
  await page.mouse.click(box.x + hit.cx, box.y + hit.cy);
}

/** The panel as it lies on the page (a full-page clip: the narrow layout's sticky chart stays at the top). */
async function shot(name) {
  const box = await page.locator("#sweeps-panel").boundingBox();
  const y = await page.evaluate(() => window.scrollY);
  await page.screenshot({ path: join(OUT, name), fullPage: true, clip: { x: box.x, y: box.y + y, width: box.width, height: box.height } });
}

async function liveGains() { return api("GET", "/api/gains"); }
/** Moves the live Kbd off `kbd` (when it is there) and waits until the page shows it, so that an
 *  "apply" button that sets `kbd` has something to change. */
async function offLive(kbd) {
  if ((await liveGains()).kbd !== kbd) return;
  const other = kbd === 10 ? 20 : 10;
  await api("PATCH", "/api/gains", { kbd: other });
  await until(async () => Number(await page.inputValue("#kbd")) === other, 5000, `the page to show Kbd ${other}`);
}

try {
  page = await browser.newPage({ viewport: { width: 1400, height: 1000 } });
  page.on("pageerror", (e) => errors.push(`page error: ${e.message}`));
  page.on("console", (m) => { if (m.type() === "error" && !/status of 42[29]/.test(m.text())) errors.push(`console: ${m.text()}`); });
  // the paper's gains (a rerun against the same server starts where the first did)
  const lim = await api("GET", "/api/limits");
  await api("PATCH", "/api/gains", { kbd: lim.defaults.kbd, kp: lim.defaults.kp, kd: lim.defaults.kd });
  await page.goto(BASE);
  await until(async () => (await page.$$eval("#sw-param0 option", (o) => o.map((x) => x.value))).includes("kbd"), 15000, "the settings list of the sweep form");
  await until(async () => (await page.inputValue("#sw-to0")) !== "", 5000, "a default range");
  const g0 = await liveGains();

  // 5. a bad range: the page's message by the field, with the server's limits; nothing sent or queued
  const jobs0 = (await api("GET", "/api/sweeps")).jobs.length;
  await form("sweep", { "#sw-param0": "kbd", "#sw-from0": 0, "#sw-to0": 5000, "#sw-steps0": 8 });
  const posted = [];
  const onReq = (r) => { if (r.url().endsWith("/api/sweeps") && r.method() === "POST") posted.push(r.url()); };
  page.on("request", onReq);
  await page.click("#sw-run");
  const shown = await until(async () => {
    const hidden = await page.getAttribute("#sw-error-axis0", "hidden");
    const t = (await page.textContent("#sw-error-axis0")).trim();
    return hidden === null && t ? t : null;
  }, 5000, "the error next to the setting's range");
  await sleep(300);
  page.off("request", onReq);
  if (posted.length) throw new Error(`a bad range was POSTed (${posted.length}×)`);
  const kbdLim = (await api("GET", "/api/limits")).gains.kbd;
  if (!shown.includes(`5000 1/s is above the allowed ${kbdLim.min}–${kbdLim.max} 1/s`)) throw new Error(`shown error ${JSON.stringify(shown)} lacks the value and the allowed range`);
  if ((await page.getAttribute("#sw-to0", "aria-invalid")) !== "true") throw new Error("the 'to' field is not marked invalid");
  const jobs1 = (await api("GET", "/api/sweeps")).jobs.length;
  if (jobs1 !== jobs0) throw new Error(`a rejected form changed the job list (${jobs0} → ${jobs1})`);
  await page.locator("#sweeps-panel").screenshot({ path: join(OUT, "sweeps-error-1400.png") });
  console.log(`ok bad range: "${shown}", jobs ${jobs0} → ${jobs1}`);

  // 1. a 1-D Kbd sweep: the plot fills in, the limit line, the unstable marks, apply a point
  await form("sweep", { "#sw-param0": "kbd", "#sw-from0": 0, "#sw-to0": 150, "#sw-steps0": 31, "#sw-duration": 20, "#sw-trajectory": "cubic" });
  if (await page.isVisible("#sw-error-axis0")) throw new Error("the old error stayed after changing the mode");
  // every count the plot is drawn with, as the page sets it
  await page.evaluate(() => {
    const c = document.getElementById("sweep-plot");
    window.sweepCounts = [];
    new MutationObserver(() => {
      const n = Number(c.dataset.points);
      if (window.sweepCounts[window.sweepCounts.length - 1] !== n) window.sweepCounts.push(n);
    }).observe(c, { attributes: true, attributeFilter: ["data-points"] });
  });
  const sweep = await runJob("the Kbd sweep");
  const seen = await page.evaluate(() => window.sweepCounts);
  const drawn = await until(async () => Number(await page.getAttribute("#sweep-plot", "data-points")) || null, 5000, "points drawn");
  if (drawn !== sweep.results.length || drawn !== 31) throw new Error(`${drawn} points drawn for ${sweep.results.length} results (31 asked)`);
  if (seen.some((n, i) => i && n < seen[i - 1])) throw new Error(`the drawn count went down: ${seen}`);
  // the server runs 31 runs in two chunks (2 threads × 4 lanes × 2): the plot shows the first before the second
  if (!seen.some((n) => n > 0 && n < 31)) throw new Error(`the plot did not fill in as results arrived (counts drawn: ${seen})`);
  if (!sweep.kbd_limit) throw new Error("the API gave no kbd_limit for a Kbd sweep to 150");
  const limit = sweep.kbd_limit.kbd;
  const shownLimit = Number(await page.getAttribute("#sweep-plot", "data-linear-limit"));
  if (!close(shownLimit, limit, 1e-9)) throw new Error(`limit line at Kbd ${shownLimit}, API kbd_limit ${limit}`);
  // the line is where Kbd = limit falls on the axis (48 px left margin, 10 px right), and red there
  const geo = await page.$eval("#sweep-plot", (c) => ({ w: c.clientWidth, h: c.clientHeight, px: Number(c.dataset.linearLimitPx) }));
  const want = 48 + (limit / 150) * (geo.w - 58);
  if (!close(geo.px, want, 1)) throw new Error(`limit line at x ${geo.px} px, expected ${want.toFixed(1)}`);
  const red = await page.$eval("#sweep-plot", (c, x) => {
    const g = c.getContext("2d"), dpr = c.width / c.clientWidth;
    let n = 0;
    for (let y = 40; y < c.clientHeight - 40; y++) {
      const d = g.getImageData(Math.round(x * dpr), Math.round(y * dpr), 1, 1).data;
      if (d[0] > 180 && d[1] < 90 && d[2] < 90) n++;
    }
    return n;
  }, geo.px);
  if (red < 40) throw new Error(`only ${red} red pixels along the limit line`);
  // unstable in the run's own trace, or past a known Kbd edge of a dashboard motion (issue 19)
  const apiUnstable = sweep.results.filter((r) => UNSTABLE.has(r.stability) || r.past_edge);
  const shownUnstable = Number(await page.getAttribute("#sweep-plot", "data-unstable"));
  if (shownUnstable !== apiUnstable.length) throw new Error(`${shownUnstable} unstable marks, API has ${apiUnstable.length}`);
  if (!apiUnstable.length) throw new Error("no unstable run up to Kbd 150: the sweep does not cross the limit");
  const early = apiUnstable.filter((r) => r.vary.kbd < limit - 10);
  if (early.length) throw new Error(`unstable runs well below the limit ${limit}: ${early.map((r) => r.vary.kbd)}`);
  // a settled point other than the best: click it, apply it
  const bestIdx = sweep.summary.best ? sweep.summary.best.index : -1;
  const pick = sweep.results.filter((r) => r.status === "settled" && !UNSTABLE.has(r.stability) && r.index !== bestIdx && r.vary.kbd > 0)
    .sort((a, b) => a.index - b.index)[0];
  if (!pick) throw new Error("no settled point to pick");
  const ph = await page.$eval("#sweep-plot", (c, i) => c.sweepHits.find((h) => h.index === i), pick.index);
  const pbox = await page.locator("#sweep-plot").boundingBox();
  await page.mouse.move(pbox.x + ph.cx, pbox.y + ph.cy);
  await until(async () => ((await page.getAttribute("#sweep-plot", "title")) || "").startsWith(`Kbd ${shownNum(pick.vary.kbd)} `), 3000, `hovering to show Kbd ${pick.vary.kbd}`);
  await clickPoint(pick.index);
  await until(async () => (await page.textContent("#sw-selected")).startsWith(`Kbd ${shownNum(pick.vary.kbd)} `), 3000, `the selection to show Kbd ${pick.vary.kbd}`);
  // the apply must change the live Kbd, or the check below could pass without testing it
  await offLive(pick.vary.kbd);
  await page.click("#sw-apply");
  await until(async () => (await liveGains()).kbd === pick.vary.kbd, 5000, `the live Kbd to become ${pick.vary.kbd}`);
  await until(async () => close(Number(await page.inputValue("#kbd")), pick.vary.kbd, 1e-6), 5000, "the Kbd control to follow");
  await page.locator("#sweeps-panel").screenshot({ path: join(OUT, "sweeps-1d-1400.png") });
  console.log(`ok 1-D: drawn counts ${seen.join("→")}, limit ${limit.toFixed(2)} at ${geo.px} px (${red} red px), ${shownUnstable} unstable (Kbd ${apiUnstable.map((r) => r.vary.kbd).join(", ")}), applied Kbd ${pick.vary.kbd}`);

  // 2. a Kbd × Kp1 grid: 12 cells, a clicked cell applies both
  await form("grid", { "#sw-param0": "kbd", "#sw-from0": 0, "#sw-to0": 90, "#sw-steps0": 4, "#sw-param1": "kp1", "#sw-from1": 20, "#sw-to1": 60, "#sw-steps1": 3, "#sw-duration": 15 });
  const grid = await runJob("the Kbd × Kp1 grid");
  const cells = Number(await page.getAttribute("#sweep-plot", "data-cells"));
  if (cells !== 12 || grid.results.length !== 12) throw new Error(`${cells} cells drawn, ${grid.results.length} results (12 asked)`);
  const cell = grid.results.find((r) => r.vary.kbd === 60 && r.vary.kp1 === 60) || grid.results[grid.results.length - 1];
  await clickPoint(cell.index);
  await until(async () => (await page.textContent("#sw-selected")).includes(`Kp1 ${shownNum(cell.vary.kp1)} `), 3000, "the selected cell's values");
  await page.click("#sw-apply");
  const g2 = await until(async () => { const g = await liveGains(); return g.kbd === cell.vary.kbd && g.kp[0] === cell.vary.kp1 ? g : null; }, 5000, `Kbd ${cell.vary.kbd} and Kp1 ${cell.vary.kp1} live`);
  if (g2.kp[1] !== g0.kp[1]) throw new Error(`Kp2 changed from ${g0.kp[1]} to ${g2.kp[1]}`);
  await page.locator("#sweeps-panel").screenshot({ path: join(OUT, "sweeps-grid-1400.png") });
  console.log(`ok grid: ${cells} cells, applied Kbd ${g2.kbd}, Kp ${g2.kp}`);

  // 3. Monte Carlo: the histogram, p50/p95 as the summary says
  await form("monte_carlo", { "#sw-mc-n": 12, "#sw-seed": 3, "#sw-duration": 20 });
  const mc = await runJob("the Monte Carlo");
  const runs = Number(await page.getAttribute("#sweep-plot", "data-runs"));
  if (runs !== 12) throw new Error(`histogram of ${runs} runs, 12 asked`);
  const st = mc.summary.metrics.settling_time_s;
  const cellsText = await page.$$eval('#sw-mc-table tr[data-metric="settling_time_s"] td', (t) => t.map((x) => x.textContent.trim()));
  for (const [k, i] of [["p50", 0], ["p95", 1]]) {
    const want = st[k];
    const got = cellsText[i];
    if (want === null ? got !== "none" : !close(Number(got), want, 0.006)) throw new Error(`${k} shown ${got}, summary ${want}`);
  }
  const peak = mc.summary.metrics.peak_base_excursion_m;
  const peakText = await page.$$eval('#sw-mc-table tr[data-metric="peak_base_excursion_m"] td', (t) => t.map((x) => x.textContent.trim()));
  if (!close(Number(peakText[0]), peak.p50 * 1e3, 0.006)) throw new Error(`peak p50 shown ${peakText[0]} mm, summary ${peak.p50} m`);
  const fr = await page.textContent("#sw-fractions");
  const wantFr = `not settled ${Math.round(mc.summary.fraction_not_settled * 1000) / 10} %`;
  if (!fr.includes(wantFr)) throw new Error(`fractions "${fr}" lack "${wantFr}"`);
  const bars = await page.$eval("#sweep-plot", (c) => {
    const g = c.getContext("2d"), d = g.getImageData(0, 0, c.width, c.height).data;
    let n = 0;
    for (let i = 0; i < d.length; i += 4) if (d[i + 2] > 180 && d[i] < 110 && d[i + 1] < 160) n++;
    return n;
  });
  if (bars < 200) throw new Error(`the histogram has almost no bars (${bars} blue pixels)`);
  await page.locator("#sweeps-panel").screenshot({ path: join(OUT, "sweeps-mc-1400.png") });
  console.log(`ok Monte Carlo: ${runs} runs, settling p50 ${cellsText[0]} / p95 ${cellsText[1]} s, ${fr.trim()}`);

  // 4. the tuner (from the paper's gains again): its explanation as the API gives it, apply sets its Kbd
  await api("PATCH", "/api/gains", { kbd: lim.defaults.kbd, kp: lim.defaults.kp, kd: lim.defaults.kd });
  await until(async () => (await page.inputValue("#kp1")) === String(lim.defaults.kp[0]), 5000, "the page to see the paper's gains");
  await form("tune", { "#sw-param0": "kbd", "#sw-from0": 0, "#sw-to0": 200, "#sw-rounds": 1, "#sw-margin": 0.2, "#sw-use1": false, "#sw-robust": false, "#sw-duration": 20 });
  const tune = await runJob("the tuner");
  if (!tune.tune || !tune.tune.best) throw new Error(`the tuner found nothing: ${JSON.stringify(tune.tune)}`);
  const expl = (await page.textContent("#sw-explanation")).trim();
  if (expl !== tune.tune.explanation) throw new Error(`explanation shown ${JSON.stringify(expl)}, API ${JSON.stringify(tune.tune.explanation)}`);
  await offLive(tune.tune.best.kbd);
  await page.click("#sw-tune-apply");
  await until(async () => (await liveGains()).kbd === tune.tune.best.kbd, 5000, `the live Kbd to become ${tune.tune.best.kbd}`);
  await page.locator("#sweeps-panel").screenshot({ path: join(OUT, "sweeps-tune-1400.png") });
  console.log(`ok tune: "${expl}", applied Kbd ${tune.tune.best.kbd}`);

  // the server's job list brings the 1-D sweep back into the plot
  await page.click("#sw-jobs summary");
  await page.click(`#sw-job-list button[data-job="${sweep.id}"]`);
  await until(async () => Number(await page.getAttribute("#sweep-plot", "data-points")) === 31 && !(await page.isHidden("#sweep-plot")), 10000, `job ${sweep.id}'s 31 points drawn again`);
  console.log(`ok job list: job ${sweep.id} shown again`);

  // Cancel stops the page's job; with the queue full, Run says to wait and queues nothing
  await form("monte_carlo", { "#sw-mc-n": 2000, "#sw-seed": 0, "#sw-duration": 10 });
  const [longResp] = await Promise.all([
    page.waitForResponse((r) => r.url().endsWith("/api/sweeps") && r.request().method() === "POST"),
    page.click("#sw-run"),
  ]);
  const longId = (await longResp.json()).id;
  await until(async () => !(await page.isDisabled("#sw-cancel")), 5000, "Cancel to be enabled while the job runs");
  await page.click("#sw-cancel");
  await until(async () => (await api("GET", `/api/sweeps/${longId}?since=100000`)).status === "cancelled", 60000, `job ${longId} cancelled`);
  await until(async () => /cancelled/.test(await page.textContent("#sweep-badge")), 10000, "the badge to say cancelled");
  const filler = [];
  for (let i = 0; i <= 4; i++) filler.push((await api("POST", "/api/sweeps", { monte_carlo: 2000, spread: { mhat: 0.3 }, duration: 10 })).id);
  const nJobs = (await api("GET", "/api/sweeps")).jobs.length;
  const [full] = await Promise.all([
    page.waitForResponse((r) => r.url().endsWith("/api/sweeps") && r.request().method() === "POST"),
    page.click("#sw-run"),
  ]);
  if (full.status() !== 429) throw new Error(`with the queue full, POST → ${full.status()}, expected 429`);
  const waitText = await until(async () => (await page.isVisible("#sweep-error")) && (await page.textContent("#sweep-error")), 5000, "the full-queue message");
  if (!/wait/.test(waitText)) throw new Error(`full-queue message "${waitText}" does not say to wait`);
  if ((await api("GET", "/api/sweeps")).jobs.length !== nJobs) throw new Error("a refused job changed the job list");
  for (const id of filler) await api("DELETE", `/api/sweeps/${id}`);
  await until(async () => (await api("GET", "/api/sweeps")).jobs.every((j) => ["done", "cancelled", "failed"].includes(j.status)), 60000, "the filler jobs to stop");
  console.log(`ok cancel and full queue: job ${longId} cancelled; "${waitText}"`);

  // 6. narrow: no horizontal scroll; a 1-D sweep and a Monte Carlo drawn at 420 px
  await page.setViewportSize({ width: 420, height: 900 });
  await sleep(300);
  const sw = async () => page.evaluate(() => document.documentElement.scrollWidth);
  if ((await sw()) > 420) throw new Error(`horizontal scroll at 420 px: scrollWidth ${await sw()}`);
  await form("sweep", { "#sw-param0": "kbd", "#sw-from0": 0, "#sw-to0": 150, "#sw-steps0": 11, "#sw-duration": 15 });
  await runJob("the narrow Kbd sweep");
  if ((await sw()) > 420) throw new Error(`horizontal scroll at 420 px with a sweep drawn: scrollWidth ${await sw()}`);
  // for the pictures only: the narrow layout's sticky base chart would cover part of the panel
  await page.evaluate(() => { document.querySelector(".panel-base").style.position = "static"; });
  await shot("sweeps-1d-420.png");
  await form("monte_carlo", { "#sw-mc-n": 8, "#sw-seed": 1, "#sw-duration": 15 });
  await runJob("the narrow Monte Carlo");
  if ((await sw()) > 420) throw new Error(`horizontal scroll at 420 px with a histogram: scrollWidth ${await sw()}`);
  await shot("sweeps-mc-420.png");
  console.log(`ok 420 px: scrollWidth ${await sw()}`);

  if (errors.length) throw new Error(errors.join("\n"));
  console.log("all sweep panel checks passed");
} catch (e) {
  if (page) await page.screenshot({ path: join(OUT, "failure-sweeps.png"), fullPage: true }).catch(() => {});
  console.error(`FAIL: ${e.message}`);
  await browser.close();
  process.exit(1);
}
await browser.close();
