// edges.mjs owns the headless-Chromium check of the simulated Kbd edge on the dashboard (issue
// 19): with Kbd 90 set and the arm at (1,1), the pre-motion warning names the return cubic's
// limit cycle in simulation (Kbd ≈ 77, below its linear limit 93.3), and the Kbd hint says so;
// a tune judged on the first cubic only, whose answer is past that edge, says so and asks before
// its apply (screenshot edges-tune-1400.png); so does a sweep point's apply.
//
// usage: node tests/browser/edges.mjs BASE_URL OUT_DIR   (screenshot: edges-1400.png)

import { chromium } from "playwright-core";
import { join } from "node:path";
import { CHROMIUM, apiAt, cliArgs, until } from "./lib.mjs";

const { url: BASE, out: OUT } = cliArgs("edges.mjs");
const api = apiAt(BASE);

const errors = [];
const browser = await chromium.launch({ executablePath: CHROMIUM, args: ["--no-sandbox", "--disable-dev-shm-usage"] });
try {
  const page = await browser.newPage({ viewport: { width: 1400, height: 1000 } });
  page.on("pageerror", (e) => errors.push(`page error: ${e.message}`));
  await page.goto(BASE);
  // to (1,1) with the cubic, then Kbd 90 (the edges do not depend on Kbd: no rescan)
  await api("POST", "/api/motion", { trajectory: "cubic" });
  await until(async () => {
    const a = await api("GET", "/api/analysis");
    return a && a.posture && Math.abs(a.posture[0] - 1) < 1e-6 && Math.abs(a.posture[1] - 1) < 1e-6 ? a : null;
  }, 20000, "the hold posture (1,1)");
  await api("PATCH", "/api/gains", { kbd: 90 });
  const warning = await until(async () => {
    const el = await page.$("#run-warning");
    const t = el ? ((await el.textContent()) || "").trim() : "";
    return (await el.isVisible()) && /return cubic/.test(t) && /in simulation/.test(t) ? t : null;
  }, 240000, "the pre-motion warning for the return cubic's simulated edge");
  const m = warning.match(/Kbd 90 is above ([\d.]+)/);
  if (!m || !(Number(m[1]) < 90 && Number(m[1]) > 60)) throw new Error(`warning ${JSON.stringify(warning)} names no edge below 90`);
  const hint = (await page.textContent("#kbd-hint")).trim();
  if (!/in simulation/.test(hint)) throw new Error(`the Kbd hint does not name the simulated edge: ${JSON.stringify(hint)}`);
  await page.screenshot({ path: join(OUT, "edges-1400.png") });
  console.log(`ok warning: ${JSON.stringify(warning)}; hint ${JSON.stringify(hint)}`);

  // A tune judged on only the cubic (0,0) → (1,1) recommends a Kbd its own motion allows; past the
  // dashboard's lowest edge (the return cubic's limit cycle), the answer says so and its apply asks.
  // the edge the warning named (the edges reach the page by the stream only)
  const binding = { kbd: Number(m[1]), motion: "cubic@1,1" };
  const dialogs = [];
  let acceptDialogs = false;
  page.on("dialog", async (d) => { dialogs.push(d.message()); if (acceptDialogs) await d.accept(); else await d.dismiss(); });
  await page.click('button[data-mode="tune"]');
  await page.selectOption("#sw-param0", "kbd");
  for (const [sel, v] of [["#sw-from0", Math.ceil(binding.kbd) + 1], ["#sw-to0", 94], ["#sw-rounds", 1], ["#sw-duration", 10]]) await page.fill(sel, String(v));
  await page.setChecked("#sw-robust", false);
  await page.selectOption("#sw-trajectory", "cubic");
  const [resp] = await Promise.all([
    page.waitForResponse((r) => r.url().endsWith("/api/sweeps") && r.request().method() === "POST"),
    page.click("#sw-run"),
  ]);
  if (resp.status() !== 202) throw new Error(`the tune's POST → ${resp.status()} ${await resp.text()}`);
  const { id } = await resp.json();
  const job = await until(async () => { const j = await api("GET", `/api/sweeps/${id}`); return ["done", "failed", "cancelled"].includes(j.status) ? j : null; }, 240000, `tune job ${id}`);
  const best = job.tune && job.tune.best;
  if (!best || !(best.kbd >= binding.kbd)) throw new Error(`the tune's best ${JSON.stringify(best)} is not at or past the binding edge ${binding.kbd}`);
  const note = await until(async () => ((await page.isVisible("#sw-tune-edge")) ? (await page.textContent("#sw-tune-edge")).trim() : null), 10000, "the tune's note on the dashboard's edge");
  if (!note.includes("return cubic") || !note.includes("did not judge")) throw new Error(`note ${JSON.stringify(note)} names neither the return cubic nor what the tune judged`);
  const before = (await api("GET", "/api/gains")).kbd;
  await page.click("#sw-tune-apply");
  await until(async () => dialogs.length === 1, 5000, "the apply to ask first");
  await new Promise((r) => setTimeout(r, 500));
  if ((await api("GET", "/api/gains")).kbd !== before) throw new Error("a declined apply changed the live Kbd");
  acceptDialogs = true;
  await page.click("#sw-tune-apply");
  await until(async () => (await api("GET", "/api/gains")).kbd === best.kbd, 5000, `the live Kbd to become ${best.kbd} once accepted`);
  await page.locator("#sweeps-panel").screenshot({ path: join(OUT, "edges-tune-1400.png") });
  console.log(`ok tune on the cubic only: best Kbd ${best.kbd} ≥ binding ${binding.kbd} (${binding.motion}); note ${JSON.stringify(note)}; asked ${JSON.stringify(dialogs[0])}`);

  // The same for a sweep on the first cubic only: its best point (pre-selected) is past the
  // dashboard's edge though not its own motion's, so its apply asks too.
  await api("PATCH", "/api/gains", { kbd: 40 });
  await until(async () => Number(await page.inputValue("#kbd")) === 40, 5000, "the page to show Kbd 40");
  await page.click('button[data-mode="sweep"]');
  await page.selectOption("#sw-param0", "kbd");
  for (const [sel, v] of [["#sw-from0", Math.ceil(binding.kbd) + 1], ["#sw-to0", 94], ["#sw-steps0", 3], ["#sw-duration", 10]]) await page.fill(sel, String(v));
  await page.selectOption("#sw-trajectory", "cubic");
  const [sresp] = await Promise.all([
    page.waitForResponse((r) => r.url().endsWith("/api/sweeps") && r.request().method() === "POST"),
    page.click("#sw-run"),
  ]);
  if (sresp.status() !== 202) throw new Error(`the sweep's POST → ${sresp.status()} ${await sresp.text()}`);
  const sid = (await sresp.json()).id;
  const sweep = await until(async () => { const j = await api("GET", `/api/sweeps/${sid}`); return ["done", "failed", "cancelled"].includes(j.status) ? j : null; }, 240000, `sweep job ${sid}`);
  const sbest = sweep.summary && sweep.summary.best;
  if (!sbest) throw new Error(`the sweep names no best point: ${JSON.stringify(sweep.summary)}`);
  const row = sweep.results.find((r) => r.index === sbest.index);
  if (row.past_edge) throw new Error(`the best point is past its own motion's edge: ${JSON.stringify(row)}`);
  // the summary says its best is no safe pick for the dashboard, naming the binding motion
  const bestNote = await until(async () => ((await page.isVisible("#sw-best-edge")) ? (await page.textContent("#sw-best-edge")).trim() : null), 10000, "the sweep summary's note on the dashboard's edge");
  for (const want of ["Not a safe pick for the dashboard", "return cubic", "this sweep did not judge"]) {
    if (!bestNote.includes(want)) throw new Error(`the sweep's edge note ${JSON.stringify(bestNote)} lacks ${JSON.stringify(want)}`);
  }
  const line = (await page.textContent("#sw-summary-line")).trim();
  if (!line.startsWith("best on this sweep's motions only")) throw new Error(`the summary calls a point past the dashboard's edge plain best: ${JSON.stringify(line)}`);
  await page.locator("#sw-out").screenshot({ path: join(OUT, "edges-sweep-1400.png") });
  console.log(`ok sweep summary: ${bestNote}`);
  await until(async () => page.isVisible("#sw-apply"), 10000, "the selected point's apply");
  acceptDialogs = false;
  const asked = dialogs.length;
  await page.click("#sw-apply");
  await until(async () => dialogs.length === asked + 1, 5000, "the sweep point's apply to ask first");
  if (!dialogs[asked].includes("this study did not judge")) throw new Error(`asked ${JSON.stringify(dialogs[asked])}`);
  await new Promise((r) => setTimeout(r, 500));
  if ((await api("GET", "/api/gains")).kbd !== 40) throw new Error("a declined point apply changed the live Kbd");
  acceptDialogs = true;
  await page.click("#sw-apply");
  await until(async () => (await api("GET", "/api/gains")).kbd === row.vary.kbd, 5000, `the live Kbd to become ${row.vary.kbd} once accepted`);
  console.log(`ok sweep on the cubic only: best point Kbd ${row.vary.kbd}; asked ${JSON.stringify(dialogs[asked])}`);
  if (errors.length) throw new Error(errors.join("\n"));
} catch (e) {
  console.error(`FAIL: ${e.message}`);
  process.exitCode = 1;
} finally {
  await browser.close();
}
