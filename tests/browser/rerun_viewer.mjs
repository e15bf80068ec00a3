// rerun_viewer.mjs owns the headless-Chromium check that the Rerun web viewer served by
// `active-damping serve --rerun web` loads: a <canvas> appears and the page shows no error.
//
// usage: node tests/browser/rerun_viewer.mjs VIEWER_URL OUT_DIR
//   VIEWER_URL e.g. http://127.0.0.1:9090/?url=rerun%2Bhttp://127.0.0.1:9876/proxy
//   OUT_DIR    where rerun-viewer.png (and failure-rerun.png) go
// Exits 1 with the reason when the viewer did not come up (canvas + recording stream open) within 40 s.

import { writeFileSync } from "node:fs";
import { join } from "node:path";
import { CHROMIUM_ARGS, cliArgs, launchPersistent, sleep } from "./lib.mjs";

const { url: URL_, out: OUT } = cliArgs("rerun_viewer.mjs", { name: "VIEWER_URL", base: false });
const WAIT_MS = 40_000;

// What the viewer's loading screen / egui says when it cannot start or connect.
const ERROR_TEXT = /(error|failed|panicked|unsupported|not supported|could not|couldn't)/i;

/**
 * Screenshot through CDP: Playwright's page.screenshot waits for document.fonts.ready, which the
 * busy wasm viewer (software WebGL on a small CI machine) can hold off past any sane timeout.
 */
async function screenshot(page, path) {
  const cdp = await page.context().newCDPSession(page);
  const shot = cdp.send("Page.captureScreenshot", { format: "png", optimizeForSpeed: true });
  const timeout = new Promise((_, rej) => setTimeout(() => rej(new Error("screenshot timed out after 30 s")), 30_000));
  const { data } = await Promise.race([shot, timeout]);
  writeFileSync(path, Buffer.from(data, "base64"));
}

let ctx = null;
let close = async () => {};
async function finish(code) {
  await close();
  process.exit(code);
}
const watchdog = setTimeout(() => { console.log("FAIL - rerun viewer check exceeded 110 s"); finish(1); }, 110_000);

(async () => {
  ({ ctx, close } = await launchPersistent("ad-chromium-rerun-", {
    viewport: { width: 1400, height: 900 },
    // the viewer needs WebGL (or WebGPU); without a GPU that is SwiftShader
    args: [...CHROMIUM_ARGS, "--use-angle=swiftshader", "--enable-unsafe-swiftshader"],
  }));
  // a fresh tab: the persistent context's initial about:blank tab may never get a frame to capture
  const page = await ctx.newPage();
  for (const p of ctx.pages()) if (p !== page) await p.close();
  const problems = [];
  page.on("pageerror", (e) => problems.push(`page error: ${e.message}`));
  page.on("console", (m) => { if (m.type() === "error") problems.push(`console error: ${m.text()}`); });
  page.on("crash", () => problems.push("the page crashed"));

  // The viewer connects to the recording given by ?url=… with a gRPC-web POST …/ReadMessages.
  const grpcUrl = new URL(URL_).searchParams.get("url") || "";
  const grpcHost = (grpcUrl.match(/^rerun(?:\+https?)?:\/\/([^/]+)/) || [])[1] || null;
  let grpcStatus = null;
  page.on("response", (r) => {
    if (/MessageProxyService\/ReadMessages/.test(r.url()) && (!grpcHost || r.url().includes(grpcHost))) grpcStatus = r.status();
  });

  console.log(`opening ${URL_}`);
  const t0 = Date.now();
  const resp = await page.goto(URL_, { waitUntil: "domcontentloaded", timeout: WAIT_MS });
  if (!resp || !resp.ok()) throw new Error(`GET ${URL_} → ${resp ? resp.status() : "no response"}`);

  // Real seconds: the wasm viewer downloads, compiles and starts its event loop.
  let state = null;
  while (Date.now() - t0 < WAIT_MS) {
    state = await page.evaluate(() => {
      const cs = [...document.querySelectorAll("canvas")];
      const big = cs.find((c) => c.width > 100 && c.height > 100 && c.getBoundingClientRect().width > 100);
      // visible text outside the canvas (the loading / error screens are plain HTML)
      const text = (document.body ? document.body.innerText : "").trim();
      return { canvases: cs.length, big: !!big, text: text.slice(0, 400) };
    }).catch((e) => ({ canvases: 0, big: false, text: `evaluate failed: ${e.message}` }));
    const fatal = problems.find((p) => /panicked|RuntimeError|unreachable|crashed/i.test(p));
    if (fatal) throw new Error(`the viewer failed: ${fatal}`);
    if (state.big && !ERROR_TEXT.test(state.text) && (grpcStatus === 200 || !grpcHost)) {
      console.log(`     canvas and gRPC stream (HTTP ${grpcStatus}) after ${((Date.now() - t0) / 1000).toFixed(1)} s`);
      await sleep(5000); // software WebGL: let it receive data and paint the panels
      const again = await page.evaluate(() => (document.body ? document.body.innerText : "").trim().slice(0, 400));
      if (ERROR_TEXT.test(again)) throw new Error(`the viewer shows an error: "${again}"`);
      break;
    }
    await sleep(500);
  }
  if (!state || !state.big) {
    throw new Error(`no <canvas> after ${WAIT_MS / 1000} s (canvases: ${state ? state.canvases : 0}; page text: "${state ? state.text : ""}")`);
  }
  if (grpcHost && grpcStatus !== 200) {
    throw new Error(`the viewer did not open the recording stream at ${grpcUrl} within ${WAIT_MS / 1000} s (ReadMessages status: ${grpcStatus})`);
  }
  if (ERROR_TEXT.test(state.text)) throw new Error(`the viewer shows an error: "${state.text}"`);
  const shot = join(OUT, "rerun-viewer.png");
  // The check is that the page loads and streams; the picture is a bonus a loaded machine may not
  // render in time, so a slow screenshot is reported, not failed.
  try {
    await screenshot(page, shot);
  } catch (e) {
    console.log(`note: no screenshot (${e && e.message ? e.message : e}); the viewer itself is up`);
  }
  // Offline CI: examples manifest, web fonts and telemetry (app.rerun.io, fonts.googleapis.com, tel.rerun.io) fail to fetch.
  const serious = problems.filter((p) => !/Failed to load resource|Failed to fetch|favicon|WebGPU|webgpu|GPU/i.test(p));
  if (serious.length) console.log(`note: the viewer logged:\n  ${serious.slice(0, 10).map((x) => x.split("\n")[0]).join("\n  ")}`);
  console.log(`ok - rerun web viewer shows its canvas after ${((Date.now() - t0) / 1000).toFixed(1)} s → ${shot}`);
  clearTimeout(watchdog);
  await finish(0);
})().catch(async (e) => {
  console.log(`FAIL - rerun web viewer: ${e && e.message ? e.message : e}`);
  try {
    const p = ctx && ctx.pages()[0];
    if (p) { await screenshot(p, join(OUT, "failure-rerun.png")); console.log(`     screenshot: ${join(OUT, "failure-rerun.png")}`); }
  } catch { /* closed */ }
  await finish(1);
});
