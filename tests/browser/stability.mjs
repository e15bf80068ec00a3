// stability.mjs owns the headless-Chromium checks of the Stability panel (web/js/stability.js):
// predicted base ζ and ω_d shown, dragging the Kbd slider moves the poles (a POST /api/analysis
// preview), changing M̂ moves the Kbd slider's unstable zone and the limit, and a Kbd past the
// limit along the cubic shows a warning before the motion; with law = lqg no Kbd margin is
// stated, the law's predicted base ζ and stability are.
//
// usage: node tests/browser/stability.mjs BASE_URL OUT_DIR   (screenshots: stability-1400.png, stability-420.png)

import { chromium } from "playwright-core";
import { join } from "node:path";
import { CHROMIUM, apiAt, cliArgs, sleep, until } from "./lib.mjs";

const { url: BASE, out: OUT } = cliArgs("stability.mjs");
const api = apiAt(BASE);

const errors = [];
const browser = await chromium.launch({
  executablePath: CHROMIUM,
  args: ["--no-sandbox", "--disable-dev-shm-usage"],
});
let page;
try {
  page = await browser.newPage({ viewport: { width: 1400, height: 1000 } });
  page.on("pageerror", (e) => errors.push(`page error: ${e.message}`));
  page.on("console", (m) => { if (m.type() === "error") errors.push(`console: ${m.text()}`); });
  await page.goto(BASE);

  // 1. the panel fills in from the live analysis
  const zeta = await until(async () => {
    const t = (await page.textContent("#st-zeta-pred")).trim();
    return /^\d/.test(t) ? Number(t) : null;
  }, 15000, "a predicted base ζ");
  if (!(zeta > 0.05 && zeta < 0.2)) throw new Error(`predicted ζ ${zeta} out of the plausible range`);
  const wd = Number((await page.textContent("#st-wd-pred")).trim());
  if (!(Math.abs(wd - 2.85) < 0.1)) throw new Error(`predicted ω_d ${wd}`);
  const poles = Number(await page.getAttribute("#pole-plot", "data-poles"));
  if (!(poles >= 3)) throw new Error(`only ${poles} poles drawn`);
  console.log(`ok panel: base ζ ${zeta}, ω_d ${wd} rad/s, ${poles} poles on the plot`);

  // 2. dragging the Kbd slider moves the poles (preview through POST /api/analysis)
  const base0 = await page.getAttribute("#pole-plot", "data-base");
  const box = await page.locator("#kbd-slider").boundingBox();
  let previews = 0;
  page.on("request", (r) => { if (r.method() === "POST" && r.url().includes("/api/analysis")) previews++; });
  await page.mouse.move(box.x + 2, box.y + box.height / 2);
  await page.mouse.down();
  for (let i = 1; i <= 10; i++) { await page.mouse.move(box.x + (box.width * 0.1 * i) / 10, box.y + box.height / 2); await sleep(40); }
  const base1 = await until(async () => {
    const b = await page.getAttribute("#pole-plot", "data-base");
    return b && b !== base0 ? b : null;
  }, 5000, "the base pole to move while dragging");
  await page.mouse.up();
  if (previews < 1) throw new Error("no POST /api/analysis preview while dragging");
  console.log(`ok drag: base pole s ${base0} → ${base1} (${previews} previews)`);

  // 3. changing M̂ moves the unstable zone and the limit
  const zoneLeft = () => page.evaluate(() => { const z = document.querySelector(".unstable-zone"); return z ? z.style.left : null; });
  const limit0 = (await page.textContent("#st-limit")).trim();
  const left0 = await zoneLeft();
  await api("PATCH", "/api/config", { mhat: [0.028 * 0.5, 0.005] });
  const limit1 = await until(async () => {
    const t = (await page.textContent("#st-limit")).trim();
    return t !== limit0 ? t : null;
  }, 10000, "the limit to follow M̂");
  const left1 = await until(async () => { const l = await zoneLeft(); return l && l !== left0 ? l : null; }, 5000, "the unstable zone to move with M̂");
  // …and it is M̂'s new limit that moved it (not, say, a rescan of the simulated edges): the
  // zone's caption names the limit the panel now shows
  const newLimit = Number((limit1.match(/[0-9]+(\.[0-9]+)?/) || [])[0]);
  const names = (cap) => (cap.match(/[0-9]+(\.[0-9]+)?/g) || []).map(Number).some((x) => Math.abs(x - newLimit) <= 0.01 * newLimit);
  await until(async () => names((await page.textContent(".unstable-zone .zone-text")) || ""), 5000, `the zone's caption to name the new limit ${newLimit}`)
    .catch(async (e) => { throw new Error(`${e.message}: caption "${await page.textContent(".unstable-zone .zone-text")}"`); });
  console.log(`ok M̂: limit ${limit0} → ${limit1}, zone left ${left0} → ${left1}`);
  await api("PATCH", "/api/config", { mhat: [0.028, 0.005] });

  // 4. at (1, 1) after a cubic, Kbd 100 is stable (limit ≈ 118.7) but past the limit where the
  //    return cubic ends ((0, 0): ≈ 93.3): a warning before that motion
  await api("POST", "/api/motion", { trajectory: "cubic" });
  await until(async () => (await api("GET", "/api/analysis")).posture[0] === 1, 10000, "the hold posture (1, 1)");
  await api("PATCH", "/api/gains", { kbd: 100 });
  const warn = await until(async () => {
    const hidden = await page.getAttribute("#run-warning", "hidden");
    const t = (await page.textContent("#run-warning")).trim();
    return hidden === null && /cubic/.test(t) ? t : null;
  }, 10000, "a warning before the return cubic at Kbd 100");
  console.log(`ok warning: ${warn}`);
  await api("PATCH", "/api/gains", { kbd: 40 });
  await until(async () => (await page.getAttribute("#run-warning", "hidden")) !== null, 10000, "the warning to clear at Kbd 40");

  // 5. law = lqg does not use Kbd: no Kbd margin, the law's predicted base ζ and stability
  await api("PATCH", "/api/config", { law: "lqg" });
  const lqgMargin = await until(async () => {
    const t = (await page.textContent("#st-margin")).trim();
    return /LQG/.test(t) ? t : null;
  }, 15000, "the margin text for law = lqg");
  if (/Kbd can rise|×\d/.test(lqgMargin) || !/ζ \d/.test(lqgMargin) || !/stable/.test(lqgMargin)) throw new Error(`law = lqg: margin "${lqgMargin}"`);
  const lqgLimit = (await page.textContent("#st-limit")).trim();
  if (!/not used/.test(lqgLimit)) throw new Error(`law = lqg: limit "${lqgLimit}"`);
  console.log(`ok lqg: "${lqgMargin}"; limit "${lqgLimit}"`);
  await api("PATCH", "/api/config", { law: "lew_moon" });
  await until(async () => /Kbd/.test((await page.textContent("#st-margin")).trim()) ? true : null, 15000, "the Kbd margin back for lew_moon");

  await page.locator("#stability").screenshot({ path: join(OUT, "stability-1400.png") });
  await page.setViewportSize({ width: 420, height: 900 });
  await sleep(300);
  await page.locator("#stability").screenshot({ path: join(OUT, "stability-420.png") });
  const overflow = await page.evaluate(() => document.querySelector("#stability").scrollWidth > document.querySelector("#stability").clientWidth + 1);
  if (overflow) throw new Error("the stability panel overflows at 420 px");
  console.log("ok 420 px: no horizontal overflow");
  if (errors.length) throw new Error(errors.join("\n"));
  console.log("all stability checks passed");
} catch (e) {
  if (page) await page.screenshot({ path: join(OUT, "failure-stability.png"), fullPage: true }).catch(() => {});
  console.error(`FAIL: ${e.message}`);
  await browser.close();
  process.exit(1);
}
await browser.close();
