// edges.mjs owns the headless-Chromium check of the simulated Kbd edge on the dashboard (issue
// 19): with Kbd 90 set and the arm at (1,1), the pre-motion warning names the return cubic's
// limit cycle in simulation (Kbd ≈ 77, below its linear limit 93.3), and the Kbd hint says so.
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
  if (errors.length) throw new Error(errors.join("\n"));
} catch (e) {
  console.error(`FAIL: ${e.message}`);
  process.exitCode = 1;
} finally {
  await browser.close();
}
