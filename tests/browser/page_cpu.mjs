// page_cpu.mjs owns the dashboard's CPU benchmark (issue 22 goal 1), run by hand, not a timed
// test: the page's main-thread cost (CDP Performance.getMetrics TaskDuration / wall time = cores)
// at rest, paused and during a cubic, and the frame rate during the cubic, headless Chromium,
// software rendering, 1400×900.
//
//   node tests/browser/page_cpu.mjs BASE_URL [NAME=WEB_DIR]...
//
// Each NAME=WEB_DIR serves the page's static files from WEB_DIR instead of the server's embedded
// `web/` (the API and the stream still go to the server), so one server measures several page
// versions side by side in one sitting, e.g. main's page against this one:
//
//   mkdir -p /tmp/before && git archive main web | tar -x -C /tmp/before
//   node tests/browser/page_cpu.mjs http://127.0.0.1:8080/ before=/tmp/before/web after=web
//
// Without NAME=WEB_DIR it measures the embedded page ("embedded"). Options (env): SECONDS_EACH
// (each window [s], default 10), ROUNDS (default 1; the variants alternate each round).
// The server should run nothing else (no sweep) and the machine load is printed with the figures.

import { readFileSync, readdirSync, existsSync, statSync } from "node:fs";
import { execSync } from "node:child_process";
import { join, extname, resolve } from "node:path";
import { tmpdir } from "node:os";
import { CHROMIUM_ARGS, apiAt, launchPersistent, sleep, until } from "./lib.mjs";

const url = (process.argv[2] || "").replace(/\/?$/, "/");
if (!/^https?:\/\//.test(url)) {
  console.error("usage: node tests/browser/page_cpu.mjs BASE_URL [NAME=WEB_DIR]...");
  process.exit(2);
}
const variants = process.argv.slice(3).map((a) => {
  const m = /^([^=]+)=(.+)$/.exec(a);
  if (!m || !existsSync(join(m[2], "index.html"))) { console.error(`${a}: not NAME=WEB_DIR with an index.html`); process.exit(2); }
  return { name: m[1], dir: resolve(m[2]) };
});
if (!variants.length) variants.push({ name: "embedded", dir: null });
const SECONDS = Number(process.env.SECONDS_EACH || 10);
const ROUNDS = Number(process.env.ROUNDS || 1);
const api = apiAt(url);

const MIME = { ".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8", ".css": "text/css; charset=utf-8", ".svg": "image/svg+xml", ".png": "image/png" };

/**
 * Counts the frames the page drew in: distinct animation frames in which a requestAnimationFrame
 * callback cleared, filled or copied onto a canvas (every draw starts with one of these: a
 * transparent canvas is cleared, an opaque one painted or covered by its cached layer; a frame
 * skipped by a frame cap draws nothing).
 */
const COUNT_FRAMES = () => {
  const raf = window.requestAnimationFrame.bind(window);
  const proto = CanvasRenderingContext2D.prototype;
  let now = null, counted = null;
  window.__frames = 0;
  window.requestAnimationFrame = (cb) => raf((ts) => { now = ts; try { cb(ts); } finally { now = null; } });
  for (const name of ["clearRect", "fillRect", "drawImage"]) {
    const f = proto[name];
    proto[name] = function (...a) {
      if (now !== null && now !== counted) { counted = now; window.__frames++; }
      return f.apply(this, a);
    };
  }
};

/**
 * CPU time the kernel charged [s] (utime + stime of /proc stat fields 14-15), per Chromium
 * process of this run's profile: the renderers' main threads and whole processes, and the GPU
 * process (its VizCompositorThread composites the page in software). Unlike TaskDuration this
 * does not count time a thread waited for a busy CPU, so it reads the same at any load.
 */
const TICK = 1 / Number(execSync("getconf CLK_TCK").toString().trim() || 100);
function cpuTimes() {
  const ticks = (path) => {
    try {
      const f = readFileSync(path, "utf8");
      const rest = f.slice(f.lastIndexOf(")") + 2).split(" "); // fields from 3 on
      return (Number(rest[11]) + Number(rest[12])) * TICK;
    } catch { return 0; }
  };
  const out = { renderers: new Map(), gpu: 0 };
  for (const pid of readdirSync("/proc").filter((d) => /^\d+$/.test(d))) {
    let cmd = "";
    try { cmd = readFileSync(`/proc/${pid}/cmdline`, "utf8"); } catch { continue; }
    if (!cmd.includes(`--user-data-dir=${PROFILE_PREFIX}`)) continue;
    if (cmd.includes("--type=renderer")) out.renderers.set(pid, { main: ticks(`/proc/${pid}/task/${pid}/stat`), total: ticks(`/proc/${pid}/stat`) });
    else if (cmd.includes("--type=gpu-process")) out.gpu += ticks(`/proc/${pid}/stat`);
  }
  return out;
}

/** The page's renderer (the one whose main thread worked most between `a` and `b`) and the GPU process, in cores over `wall` s. */
function cpuBetween(a, b, wall) {
  let best = { main: 0, total: 0 };
  for (const [pid, x] of b.renderers) {
    const y = a.renderers.get(pid) || { main: 0, total: 0 };
    if (x.main - y.main >= best.main) best = { main: x.main - y.main, total: x.total - y.total };
  }
  return { main: best.main / wall, renderer: best.total / wall, gpu: (b.gpu - a.gpu) / wall };
}

const load = () => execSync("uptime").toString().trim().replace(/^.*load average:\s*/, "load ");

async function openVariant(ctx, v) {
  const page = await ctx.newPage();
  await page.setViewportSize({ width: 1400, height: 900 });
  await page.addInitScript(COUNT_FRAMES);
  page.on("console", (m) => { if (m.type() === "error") console.log(`  [${v.name}] console error: ${m.text()}`); });
  page.on("pageerror", (e) => console.log(`  [${v.name}] page error: ${e.message}`));
  if (v.dir) {
    await page.route((u) => !u.pathname.startsWith("/api/"), (route) => {
      const p = new URL(route.request().url()).pathname.replace(/^\/+/, "") || "index.html";
      const f = join(v.dir, p);
      if (!f.startsWith(v.dir) || !existsSync(f) || !statSync(f).isFile()) return route.fulfill({ status: 404, body: "not found" });
      return route.fulfill({ status: 200, headers: { "content-type": MIME[extname(f)] || "application/octet-stream", "cache-control": "no-cache" }, body: readFileSync(f) });
    });
  }
  await page.goto(url);
  await page.waitForFunction(() => document.getElementById("conn-pill")?.textContent === "connected", null, { timeout: 15_000 });
  const cdp = await ctx.newCDPSession(page);
  await cdp.send("Performance.enable");
  return { page, cdp };
}

/** Main-thread cores and frame rate over `seconds` of wall time. */
async function measure({ page, cdp }, seconds) {
  const metric = async () => {
    const { metrics } = await cdp.send("Performance.getMetrics");
    const m = Object.fromEntries(metrics.map((x) => [x.name, x.value]));
    return { task: m.TaskDuration, script: m.ScriptDuration, layout: m.LayoutDuration + m.RecalcStyleDuration, wall: m.Timestamp };
  };
  const f0 = await page.evaluate(() => window.__frames), m0 = await metric(), c0 = cpuTimes();
  await sleep(seconds * 1000);
  const f1 = await page.evaluate(() => window.__frames), m1 = await metric(), c1 = cpuTimes();
  const wall = m1.wall - m0.wall;
  return { cores: (m1.task - m0.task) / wall, script: (m1.script - m0.script) / wall, layout: (m1.layout - m0.layout) / wall, fps: (f1 - f0) / wall, cpu: cpuBetween(c0, c1, wall), load: load() };
}

/** Waits until the live base and its twin are within one encoder count of rest and the arm is still. */
async function atRest() {
  const quantum = 0.25 * 2 * Math.PI / 1000; // base encoder count [m] (src/control/sensors.rs)
  await until(async () => {
    const h = await api("GET", "/api/history?format=json&seconds=1");
    const c = h.cols;
    const still = (k, tol) => c[k].every((v) => Math.abs(v - c[k][c[k].length - 1]) <= tol);
    return c.y_b.every((v) => Math.abs(v) <= quantum) && c.y_b_twin.every((v) => Math.abs(v) <= quantum) && still("q1", 1e-4) && still("q2", 1e-4);
  }, 120_000, "the plant at rest");
}

const fmtRow = (r) => `${r.cores.toFixed(3)} core (script ${r.script.toFixed(3)}, style+layout ${r.layout.toFixed(3)}), ${r.fps.toFixed(1)} fps; `
  + `CPU: main thread ${r.cpu.main.toFixed(3)}, renderer ${r.cpu.renderer.toFixed(3)}, GPU process ${r.cpu.gpu.toFixed(3)}; ${r.load}`;

// a page whose files Playwright fulfils counts as a public origin: Chromium's local-network
// checks would then block its WebSocket to 127.0.0.1
const PROFILE_PREFIX = join(tmpdir(), "page-cpu-");
const { ctx, close } = await launchPersistent("page-cpu-", { args: [...CHROMIUM_ARGS, "--disable-features=LocalNetworkAccessChecks,PrivateNetworkAccessSendPreflights,BlockInsecurePrivateNetworkRequests"], viewport: { width: 1400, height: 900 } });
const results = [];
try {
  await api("POST", "/api/resume").catch(() => {});
  for (let round = 0; round < ROUNDS; round++) {
    for (const v of variants) {
      await api("POST", "/api/reset");
      await atRest();
      const tab = await openVariant(ctx, v);
      await sleep(3000); // the backfill and the first draws
      const rest = await measure(tab, SECONDS);
      await api("POST", "/api/pause");
      await sleep(500);
      const paused = await measure(tab, SECONDS);
      await api("POST", "/api/resume");
      await api("POST", "/api/motion", { trajectory: "cubic" });
      await sleep(300);
      const run = await measure(tab, SECONDS);
      results.push({ round, name: v.name, rest, paused, run });
      console.log(`[${v.name}, round ${round + 1}]`);
      console.log(`  at rest   ${fmtRow(rest)}`);
      console.log(`  paused    ${fmtRow(paused)}`);
      console.log(`  cubic     ${fmtRow(run)}`);
      await tab.page.close();
    }
  }
  console.log("\nsummary, 1400×900, software rendering: main-thread TaskDuration [core] (the issue's figure) | CPU the kernel charged [core]: main thread / renderer / GPU process; fps during the cubic");
  console.log("variant        at rest   paused    cubic     fps (cubic) | CPU at rest          paused               cubic");
  const cpu = (c) => `${c.main.toFixed(3)}/${c.renderer.toFixed(3)}/${c.gpu.toFixed(3)}`.padEnd(20);
  for (const r of results) {
    console.log(`${(r.name + (ROUNDS > 1 ? ` #${r.round + 1}` : "")).padEnd(14)} ${r.rest.cores.toFixed(3).padEnd(9)} ${r.paused.cores.toFixed(3).padEnd(9)} ${r.run.cores.toFixed(3).padEnd(9)} ${r.run.fps.toFixed(1).padEnd(11)} | ${cpu(r.rest.cpu)} ${cpu(r.paused.cpu)} ${cpu(r.run.cpu)}`);
  }
} finally {
  await api("POST", "/api/resume").catch(() => {});
  await close();
}
