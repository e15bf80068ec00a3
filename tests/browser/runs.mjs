// runs.mjs owns the headless-Chromium checks of the run-notebook panel (web/js/runs.js) against a
// running server whose notebook already holds three headless runs (Kbd 20, 40, 80; tests/browser.rs
// records them with `simulate --db` first).
//
// usage: node tests/browser/runs.mjs BASE_URL OUT_DIR
//
// One line per check; exits 1 at the first failure with the reason (screenshot in OUT_DIR).

import { join } from "node:path";
import { Checks, apiAt, cliArgs, launchPersistent, sleep, until } from "./lib.mjs";

const { url: BASE, out: OUT } = cliArgs("runs.mjs");
const TOTAL_BUDGET_MS = 90_000;
const api = apiAt(BASE);

let browser = null, page = null;
const checks = new Checks({
  budgetMs: TOTAL_BUDGET_MS,
  onFail: (n) => page.screenshot({ path: join(OUT, `runs-failure-${n}.png`), fullPage: true }),
});
const check = (name, fn) => checks.check(name, fn);

/** Text of column `col` (1-based, as in the table) of every run row. */
const column = (col) => page.$$eval(`#runs-table tbody tr[data-run] > :nth-child(${col})`, (tds) => tds.map((td) => td.textContent.trim()));
const rowIds = () => page.$$eval("#runs-table tbody tr[data-run]", (trs) => trs.map((tr) => Number(tr.dataset.run)));
/** 1-based column of the header whose text starts with `label`. */
const columnOf = (label) => page.$$eval("#runs-table thead th", (ths, l) => ths.findIndex((th) => th.textContent.trim().startsWith(l)) + 1, label);

/**
 * Waits until the live run started after `prevStart` (the `run_start_t` of GET /api/metrics before
 * it) has run `s` seconds of simulated time; returns its metrics. Simulated, not wall-clock time:
 * a loaded machine may run the loop late.
 */
const runFor = (s, prevStart, what) => until(async () => {
  const m = await api("GET", "/api/metrics"); // null until the loop's first report after a reset
  return m && typeof m.run_start_t === "number" && m.run_start_t !== prevStart && m.t_run_s >= s ? m : null;
}, 15_000, what);

/** Pixels of the base chart within ±30 per channel of `rgb`. */
const pixelsOf = (rgb) => page.evaluate(([r, g, b]) => {
  const c = document.getElementById("chart-base");
  const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
  let k = 0;
  for (let i = 0; i < d.length; i += 4) {
    if (d[i + 3] > 200 && Math.abs(d[i] - r) < 30 && Math.abs(d[i + 1] - g) < 30 && Math.abs(d[i + 2] - b) < 30) k++;
  }
  return k;
}, rgb);

checks.run(async () => {
  console.log(`run-notebook checks against ${BASE}`);
  const launched = await launchPersistent("ad-chromium-runs-", {
    args: ["--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage"],
    acceptDownloads: true,
  });
  browser = launched.ctx;
  checks.close = launched.close;
  page = await browser.newPage();
  await page.setViewportSize({ width: 1400, height: 1000 });
  checks.watch(page);
  const before = await api("GET", "/api/runs");
  if (before.total !== 3) throw new Error(`expected the 3 prepared runs, the notebook has ${before.total}`);

  await check("the table lists the recorded runs, newest first", async () => {
    await page.goto(BASE);
    await page.waitForFunction(() => document.getElementById("conn-pill")?.textContent === "connected", null, { timeout: 10_000 });
    await page.waitForFunction(() => document.querySelectorAll("#runs-table tbody tr[data-run]").length === 3, null, { timeout: 10_000 });
    const ids = await rowIds();
    const want = before.runs.map((r) => r.id);
    if (JSON.stringify(ids) !== JSON.stringify(want)) throw new Error(`rows ${ids}, server ${want}`);
    if (!(ids[0] > ids[1] && ids[1] > ids[2])) throw new Error(`not newest first: ${ids}`);
  });

  await check("sorting by settling time orders the rows and the best value is highlighted", async () => {
    const col = await columnOf("settling");
    await page.click("#runs-table thead button:text-is('settling [s]')");
    await until(async () => {
      const v = (await column(col)).map(Number);
      return v.length === 3 && v[0] <= v[1] && v[1] <= v[2] ? v : null;
    }, 5000, "rows sorted by settling, shortest first");
    const v = (await column(col)).map(Number);
    const best = await page.$$eval(`#runs-table tbody tr[data-run] > :nth-child(${col}).best`, (tds) => tds.map((t) => t.textContent.trim()));
    if (best.length !== 1 || Number(best[0]) !== v[0]) throw new Error(`best cell ${best}, values ${v}`);
    // and back (largest first)
    await page.click("#runs-table thead button:has-text('settling [s]')");
    await until(async () => { const w = (await column(col)).map(Number); return w[0] >= w[2] ? w : null; }, 5000, "descending order");
    // every metric column sorts: peak, ascending
    const pcol = await columnOf("peak");
    await page.click("#runs-table thead button:has-text('peak [mm]')");
    await until(async () => { const w = (await column(pcol)).map(Number); return w[0] <= w[1] && w[1] <= w[2] ? w : null; }, 5000, "rows sorted by peak");
    console.log(`     settling ${v.join(", ")} s`);
  });

  await check("the note is editable and saved on the server", async () => {
    const id = (await rowIds())[0];
    const input = page.locator(`#runs-table tr[data-run="${id}"] input.run-note`);
    await input.fill("best so far");
    await input.press("Enter");
    await until(async () => (await api("GET", `/api/runs/${id}`)).note === "best so far", 5000, "the note on the server");
  });

  await check("two runs overlaid on the base chart in their own colours, with a swatch", async () => {
    const red0 = await pixelsOf([214, 39, 40]), green0 = await pixelsOf([44, 160, 44]);
    const boxes = page.locator("#runs-table input.run-overlay");
    await boxes.nth(0).check();
    await page.waitForSelector("#runs-table .swatch");
    await boxes.nth(1).check();
    await until(async () => (await page.$$("#runs-table .swatch")).length === 2, 5000, "two swatches");
    // the chart draws the overlays in its next frame (web/js/frame.js), which a loaded machine may hold back
    let red = red0, green = green0;
    await until(async () => {
      red = await pixelsOf([214, 39, 40]); green = await pixelsOf([44, 160, 44]);
      return red - red0 >= 50 && green - green0 >= 50;
    }, 5000, "both overlays drawn").catch(() => { throw new Error(`overlay pixels: red ${red0}→${red}, green ${green0}→${green}`); });
    await page.screenshot({ path: join(OUT, "runs-1400.png"), fullPage: true });
    console.log(`     overlay pixels red ${red}, green ${green} → ${join(OUT, "runs-1400.png")}`);
  });

  await check("apply restores the run's gains on the live loop", async () => {
    await api("PATCH", "/api/gains", { kbd: 55 });
    const runs = (await api("GET", "/api/runs")).runs;
    const r = runs.find((x) => x.settings.kbd === 20);
    await page.click(`#runs-table tr[data-run="${r.id}"] button.run-apply`);
    await until(async () => (await api("GET", "/api/gains")).kbd === 20, 5000, "kbd back to 20");
    await page.waitForFunction(() => /Applied the settings of run/.test(document.getElementById("runs-message").textContent), null, { timeout: 3000 });
  });

  await check("the card link downloads one self-contained HTML file with the plots and numbers", async () => {
    const r = (await api("GET", "/api/runs")).runs[0];
    const [download] = await Promise.all([
      page.waitForEvent("download", { timeout: 10_000 }),
      page.click(`#runs-table tr[data-run="${r.id}"] a.run-card`),
    ]);
    const file = join(OUT, `card-${r.id}.html`);
    await download.saveAs(file);
    const html = await (await import("node:fs")).promises.readFile(file, "utf8");
    if (!html.startsWith("<!doctype html>")) throw new Error("not an HTML file");
    if ((html.match(/<svg/g) || []).length < 2) throw new Error("no SVG plots");
    if (/<script|<link|src=/.test(html)) throw new Error("external resources or scripts in the card");
    if (!html.includes(r.live.settling_time_s.toFixed(2))) throw new Error(`no settling time ${r.live.settling_time_s}`);
    // offline: the saved file renders with no network at all
    const offline = await browser.newPage();
    await offline.route("**/*", (route) => (route.request().url().startsWith("file:") ? route.continue() : route.abort()));
    await offline.goto(`file://${file}`);
    const svgs = await offline.$$eval("svg path", (ps) => ps.length);
    await offline.screenshot({ path: join(OUT, "card.png"), fullPage: true });
    await offline.close();
    if (svgs < 4) throw new Error(`the offline card drew ${svgs} paths`);
    console.log(`     ${file} (${html.length} bytes) → ${join(OUT, "card.png")}`);
  });

  await check("a live run that ends (here by a reset) appears in the table by itself", async () => {
    const prev = (await api("GET", "/api/metrics"))?.run_start_t ?? null;
    await api("POST", "/api/motion", { trajectory: "cubic" });
    await runFor(1.2, prev, "the cubic to run 1.2 s (past its first metrics report)");
    await api("POST", "/api/reset");
    await page.waitForFunction(() => document.querySelectorAll("#runs-table tbody tr[data-run]").length === 4, null, { timeout: 10_000 });
    const r = (await api("GET", "/api/runs")).runs[0];
    if (r.source !== "live" || r.end !== "reset") throw new Error(`newest run: ${r.source} ${r.end}`);
  });

  await check("the verdict names the Kbd it judged and says when Kbd changed since", async () => {
    await api("PATCH", "/api/gains", { kbd: 20 });
    const prev = (await api("GET", "/api/metrics"))?.run_start_t ?? null;
    await api("POST", "/api/motion", { trajectory: "cubic" });
    const headline = () => page.$eval("#headline", (h) => h.textContent);
    await until(async () => { const t = await headline(); return t.endsWith("(for Kbd 20)") ? t : null; }, 5000, "headline (for Kbd 20)");
    const out = await runFor(1.2, prev, "the cubic out to be over (1.2 s of its 1 s): the arm holds (1,1)");
    await api("PATCH", "/api/gains", { kbd: 45 });
    const stale = await until(async () => { const t = await headline(); return t.includes("for Kbd 20; Kbd is now 45: run again to judge it") ? t : null; }, 5000, "headline names the change");
    console.log(`     ${stale}`);
    // the next motion is judged for the gains it starts with
    await api("POST", "/api/motion", { trajectory: "cubic" });
    await until(async () => { const t = await headline(); return t.endsWith("(for Kbd 45)") ? t : null; }, 5000, "headline (for Kbd 45)");
    await runFor(1.2, out.run_start_t, "the return cubic to run 1.2 s");
    await api("POST", "/api/reset");
  });

  await check("the list shows each cubic's direction, 'did not settle', and marks a run whose Kbd changed mid-run", async () => {
    await page.waitForFunction(() => document.querySelectorAll("#runs-table tbody tr[data-run]").length === 6, null, { timeout: 10_000 });
    const runs = (await api("GET", "/api/runs")).runs;
    const [back, out] = runs;
    if (back.direction !== "cubic (1,1) → (0,0)" || JSON.stringify(back.start_q) !== "[1,1]") throw new Error(`newest run: ${back.direction} from ${back.start_q}`);
    if (out.direction !== "cubic (0,0) → (1,1)" || out.settings_changed_at_s === null) throw new Error(`run before: ${out.direction}, changed at ${out.settings_changed_at_s}`);
    const col = await columnOf("run");
    const cell = (id) => page.$eval(`#runs-table tr[data-run="${id}"] > :nth-child(${col})`, (td) => ({ text: td.textContent, mixed: td.classList.contains("run-mixed") }));
    const b = await cell(back.id), o = await cell(out.id);
    if (!b.text.startsWith("cubic (1,1) → (0,0)") || b.mixed) throw new Error(`return cubic's cell: ${JSON.stringify(b)}`);
    if (!o.text.startsWith("cubic (0,0) → (1,1)") || !/settings changed/.test(o.text) || !o.mixed) throw new Error(`changed run's cell: ${JSON.stringify(o)}`);
    const scol = await columnOf("settling");
    const st = await page.$eval(`#runs-table tr[data-run="${back.id}"] > :nth-child(${scol})`, (td) => td.textContent);
    if (st !== "did not settle") throw new Error(`a 1 s run reads "${st}" as its settling`);
    const best = await page.$$eval(`#runs-table tr[data-run="${out.id}"] td.best`, (tds) => tds.length);
    if (best) throw new Error(`the mixed run is highlighted best in ${best} columns`);
    console.log(`     ${b.text} | ${o.text}`);
  });

  await check("420 px wide: the table scrolls inside its panel, the page does not overflow", async () => {
    await page.setViewportSize({ width: 420, height: 900 });
    await sleep(500);
    const overflow = await page.evaluate(() => document.documentElement.scrollWidth - window.innerWidth);
    await page.screenshot({ path: join(OUT, "runs-420.png"), fullPage: true });
    if (overflow > 1) throw new Error(`page is ${overflow} px wider than the 420 px viewport`);
  });
});
