// compare.mjs owns the headless-Chromium checks of the Compare controllers panel (web/js/compare.js,
// compare_table.js): a bad plants count is said by the field and posts nothing; a running comparison
// shows its progress and Cancel stops it; a small comparison (2 plants per candidate) fills a table of
// the five default candidates in the answer's order, the best mark on the one row the answer calls best,
// each row with its reproducing command; no horizontal scroll at 420 px.
//
// usage: node tests/browser/compare.mjs BASE_URL OUT_DIR
//   (screenshots: compare-1400.png, compare-420.png)

import { chromium } from "playwright-core";
import { join } from "node:path";
import { CHROMIUM, apiAt, cliArgs, sleep, until } from "./lib.mjs";

const { url: BASE, out: OUT } = cliArgs("compare.mjs");
const api = apiAt(BASE);
const JOB_MS = 180000; // jobs run below the loop's priority; generous for a busy machine

const browser = await chromium.launch({ executablePath: CHROMIUM, args: ["--no-sandbox", "--disable-dev-shm-usage"] });
let page;

async function shot(name) {
  const box = await page.locator("#compare-panel").boundingBox();
  const y = await page.evaluate(() => window.scrollY);
  await page.screenshot({ path: join(OUT, name), fullPage: true, clip: { x: box.x, y: box.y + y, width: box.width, height: box.height } });
}

const jobIds = async () => (await api("GET", "/api/sweeps")).jobs.map((j) => j.id);

try {
  page = await browser.newPage({ viewport: { width: 1400, height: 1000 } });
  await page.goto(BASE);
  await page.waitForSelector("#cmp-run");

  // 1. a bad count: said by the field, nothing posted
  // a POST would reach the job list only after its answer: watch the page's requests too
  const posted = [];
  const onReq = (r) => { if (r.url().endsWith("/api/sweeps") && r.method() === "POST") posted.push(r.url()); };
  page.on("request", onReq);
  await page.fill("#cmp-runs", "2x");
  await page.click("#cmp-run");
  await until(async () => page.isVisible("#cmp-runs-err"), 5000, "the plants error to show");
  const errText = await page.textContent("#cmp-runs-err");
  if (!/not a number/.test(errText)) throw new Error(`plants error says: ${errText}`);
  await sleep(300);
  page.off("request", onReq);
  if (posted.length) throw new Error(`a bad count was POSTed (${posted.length}×)`);
  if ((await jobIds()).length) throw new Error("a job was posted for a bad count");
  console.log(`ok bad count: "${errText}"`);

  // 2. a long comparison: progress shows, Cancel stops it
  await page.fill("#cmp-runs", "600");
  const [resp] = await Promise.all([
    page.waitForResponse((r) => r.url().endsWith("/api/sweeps") && r.request().method() === "POST"),
    page.click("#cmp-run"),
  ]);
  if (resp.status() !== 202) throw new Error(`POST → ${resp.status()} ${await resp.text()}`);
  const long = await resp.json();
  if (long.kind !== "compare") throw new Error(`posted a ${long.kind} job`);
  await until(async () => Number(await page.getAttribute("#cmp-progress", "value")) > 0 || (await page.$eval("#cmp-progress", (p) => p.value)) > 0, JOB_MS, "progress to show");
  const progressText = await page.textContent("#cmp-progress-text");
  await page.click("#cmp-cancel");
  await until(async () => /cancelled/.test(await page.textContent("#cmp-message")), 30000, "the cancel to be said");
  const cancelled = await api("GET", `/api/sweeps/${long.id}`);
  if (cancelled.status !== "cancelled") throw new Error(`job ${long.id} is ${cancelled.status}`);
  console.log(`ok cancel: "${progressText}" then "${await page.textContent("#cmp-message")}"`);

  // 3. a small comparison: the table
  await page.fill("#cmp-runs", "2");
  const [resp2] = await Promise.all([
    page.waitForResponse((r) => r.url().endsWith("/api/sweeps") && r.request().method() === "POST"),
    page.click("#cmp-run"),
  ]);
  if (resp2.status() !== 202) throw new Error(`POST → ${resp2.status()} ${await resp2.text()}`);
  const { id } = await resp2.json();
  const job = await until(async () => {
    const j = await api("GET", `/api/sweeps/${id}`);
    return ["done", "failed", "cancelled"].includes(j.status) ? j : null;
  }, JOB_MS, `compare job ${id} to finish`);
  if (job.status !== "done") throw new Error(`job ${id} ${job.status}: ${job.error}`);
  await page.waitForSelector("#cmp-table tbody tr");
  const rows = await page.$$eval("#cmp-table tbody tr", (trs) => trs.map((tr) => ({
    name: tr.dataset.name,
    best: tr.classList.contains("cmp-best"),
    mark: tr.querySelector(".cmp-mark").textContent,
    cells: [...tr.querySelectorAll("td")].map((td) => td.textContent),
    command: tr.querySelector(".cmp-copy") ? tr.querySelector(".cmp-copy").dataset.command : null,
  })));
  const want = job.compare.rows;
  if (rows.length !== 5 || want.length !== 5) throw new Error(`${rows.length} rows shown, ${want.length} in the answer`);
  rows.forEach((r, i) => {
    if (r.name !== want[i].candidate.name) throw new Error(`row ${i}: ${r.name}, the answer's is ${want[i].candidate.name}`);
    if (r.best !== want[i].best || (r.mark !== "") !== want[i].best) throw new Error(`row ${i} (${r.name}): best ${r.best}, the answer says ${want[i].best}`);
    if (!r.command || !r.command.startsWith("active-damping simulate ")) throw new Error(`row ${i} (${r.name}): command ${r.command}`);
    if (r.command !== [...want[i].commands, want[i].sweep_command].join("\n")) throw new Error(`row ${i}: the command is not the answer's`);
    // 4 significant digits, as the rest of the page: the peak in mm
    const peak = String(Number((want[i].nominal.peak_base_excursion_m * 1e3).toPrecision(4)));
    if (!r.cells.includes(peak)) throw new Error(`row ${i} (${r.name}): no peak ${peak} in ${r.cells}`);
  });
  if (rows.filter((r) => r.best).length !== 1) throw new Error(`${rows.filter((r) => r.best).length} rows marked best`);
  const msg = await page.textContent("#cmp-message");
  console.log(`ok table: ${rows.map((r) => `${r.best ? "★" : ""}${r.name}`).join(", ")}; "${msg}"`);
  await shot("compare-1400.png");

  // 3b. the Sweep panel's list of server jobs shows a comparison in this panel, not its own
  await page.reload();
  await page.waitForSelector("#cmp-run");
  await page.click("#sw-jobs summary");
  const showBtn = `#sw-job-list .sw-load[data-job="${id}"]`;
  await page.waitForSelector(showBtn);
  await page.click(showBtn);
  await page.waitForSelector("#cmp-table tbody tr");
  const shown = await page.$$eval("#cmp-table tbody tr", (trs) => trs.map((tr) => tr.dataset.name));
  if (shown.join() !== want.map((w) => w.candidate.name).join()) throw new Error(`"show" gave rows ${shown}`);
  const shownMsg = await page.textContent("#cmp-message");
  if (!shownMsg.includes(`Job ${id} done`)) throw new Error(`after "show": "${shownMsg}"`);
  console.log(`ok show from the job list: "${shownMsg}"`);

  // 4. narrow: no horizontal scroll of the page (the table scrolls in its card)
  await page.setViewportSize({ width: 420, height: 900 });
  await sleep(300);
  const sw = await page.evaluate(() => document.documentElement.scrollWidth);
  if (sw > 420) throw new Error(`horizontal scroll at 420 px: scrollWidth ${sw}`);
  await page.evaluate(() => { document.querySelector(".panel-base").style.position = "static"; });
  await shot("compare-420.png");
  console.log(`ok 420 px: scrollWidth ${sw}`);
  console.log("all compare panel checks passed");
} catch (e) {
  if (page) await page.screenshot({ path: join(OUT, "failure-compare.png"), fullPage: true }).catch(() => {});
  console.error(`FAIL: ${e.message}`);
  await browser.close();
  process.exit(1);
}
await browser.close();
