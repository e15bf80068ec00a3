// rerun_lag.mjs owns the measurement of how far behind live the served Rerun web viewer is: it
// opens the viewer in headless Chromium (software WebGL, as on a machine without a GPU) and, every
// EVERY seconds for SECONDS, reads the viewer's newest ingested `sim_time` (through the page's
// the viewer's own JS `WebHandle`) next to the server's (`GET /api/state`: seq × 2 ms).
// A measurement, not a test: it prints a table and a JSON summary and exits 0 unless the page
// failed to start.
//
// usage: node tests/browser/rerun_lag.mjs VIEWER_URL API_URL [SECONDS=90] [EVERY=5]
//   VIEWER_URL e.g. http://127.0.0.1:9090/?url=rerun%2Bhttp://127.0.0.1:9876/proxy
//   API_URL    the server's base URL, e.g. http://127.0.0.1:8080 (append ?token=… if it has one)
//   ALSO_OPEN=URL (env): open this page too (e.g. the dashboard) in the same browser, before the
//              viewer, and keep it open: a user follows the dashboard's Rerun link with it open.
// Columns: t (s since the page was opened), server and viewer sim_time [s], lag = server − viewer
// [s] (the server is read just after the viewer, so lag errs high by the page's answer time),
// the viewer's time cursor and the oldest sim_time it holds [s] (with the history sent newest
// first, that one falls while the history comes in) and the 1-minute load average.

import { chromium } from "playwright-core";
import { mkdtempSync, rmSync } from "node:fs";
import { loadavg, tmpdir } from "node:os";
import { join } from "node:path";

const VIEWER = process.argv[2];
const API = process.argv[3];
const SECONDS = Number(process.argv[4] || 90);
const EVERY = Number(process.argv[5] || 5);
if (!/^https?:\/\//.test(VIEWER || "") || !/^https?:\/\//.test(API || "") || !(SECONDS > 0) || !(EVERY > 0)) {
  console.error("usage: node rerun_lag.mjs VIEWER_URL API_URL [SECONDS=90] [EVERY=5]");
  process.exit(2);
}
const CHROMIUM = process.env.CHROMIUM || "/usr/bin/chromium";
const TIMELINE = "sim_time";
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

function apiUrl(path) {
  const u = new URL(API);
  u.pathname = path;
  return u.toString();
}

/** The server's newest sim_time [s]: the timeline is sample seq × 2 ms (see README, Rerun). */
async function serverSimTime() {
  const r = await fetch(apiUrl("/api/state"));
  if (!r.ok) throw new Error(`GET /api/state → ${r.status}`);
  const s = await r.json();
  return s.seq == null ? null : s.seq * 0.002;
}

/** A timeline value from the viewer [s]; a duration timeline counts nanoseconds. */
function toSeconds(v) {
  if (v == null) return null;
  const n = typeof v === "bigint" ? Number(v) : Number(v);
  return Number.isFinite(n) ? n / 1e9 : null;
}

const userDataDir = mkdtempSync(join(tmpdir(), "ad-chromium-rerunlag-"));
let ctx = null;
async function finish(code) {
  try { if (ctx) await ctx.close(); } catch { /* gone */ }
  rmSync(userDataDir, { recursive: true, force: true });
  process.exit(code);
}

(async () => {
  const server0 = await serverSimTime();
  console.log(`server up for ${server0 == null ? "?" : server0.toFixed(1)} s of sim_time; opening ${VIEWER}`);
  ctx = await chromium.launchPersistentContext(userDataDir, {
    executablePath: CHROMIUM,
    headless: true,
    viewport: { width: 1400, height: 900 },
    args: [
      "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
      "--disable-background-networking", "--disable-component-update", "--disable-sync",
      "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
    ],
  });
  const page = await ctx.newPage();
  for (const p of ctx.pages()) if (p !== page) await p.close();
  if (process.env.ALSO_OPEN) {
    const other = await ctx.newPage();
    await other.goto(process.env.ALSO_OPEN, { waitUntil: "domcontentloaded", timeout: 40_000 });
    console.log(`also open: ${process.env.ALSO_OPEN}`);
    await page.bringToFront();
  }
  let fatal = null;
  page.on("pageerror", (e) => { if (/panicked|RuntimeError|unreachable/i.test(e.message)) fatal = e.message; });
  page.on("crash", () => { fatal = "the page crashed"; });

  const t0 = Date.now();
  const resp = await page.goto(VIEWER, { waitUntil: "domcontentloaded", timeout: 40_000 });
  if (!resp || !resp.ok()) throw new Error(`GET ${VIEWER} → ${resp ? resp.status() : "no response"}`);

  const rows = [];
  console.log("    t   server   viewer      lag   cursor   oldest  load1");
  for (let k = 1; k * EVERY <= SECONDS; k++) {
    const due = t0 + k * EVERY * 1000;
    if (Date.now() < due) await sleep(due - Date.now());
    if (fatal) throw new Error(`the viewer failed: ${fatal}`);
    const v = await page.evaluate((timeline) => {
      // The page keeps its WebHandle in a local; it calls has_panicked() on it every second,
      // so wrapping that method on the class's prototype catches the instance.
      if (!window.__adHandle && typeof wasm_bindgen !== "undefined" && wasm_bindgen.WebHandle) {
        const proto = wasm_bindgen.WebHandle.prototype;
        if (!proto.__adWrapped) {
          const orig = proto.has_panicked;
          proto.has_panicked = function () { window.__adHandle = this; return orig.call(this); };
          proto.__adWrapped = true;
        }
      }
      const h = window.__adHandle || window._handle;
      if (!h) return { ready: false };
      const rec = h.get_active_recording_id();
      if (!rec) return { ready: true, rec: null };
      const range = h.get_timeline_time_range(rec, timeline);
      const cursor = h.get_time_for_timeline(rec, timeline);
      const plain = (x) => (typeof x === "bigint" ? Number(x) : x);
      let min = null, max = null;
      if (range instanceof Map) { min = plain(range.get("min")); max = plain(range.get("max")); }
      else if (range && typeof range === "object") { min = plain(range.min); max = plain(range.max); }
      return { ready: true, rec, min, max, cursor: plain(cursor), raw: JSON.stringify(range, (_, x) => (typeof x === "bigint" ? Number(x) : x)) };
    }, TIMELINE).catch((e) => ({ ready: false, error: e.message }));
    const server = await serverSimTime();
    const t = (Date.now() - t0) / 1000;
    const viewer = toSeconds(v.max);
    const row = {
      t: Number(t.toFixed(1)),
      server: server == null ? null : Number(server.toFixed(2)),
      viewer: viewer == null ? null : Number(viewer.toFixed(2)),
      viewer_min: toSeconds(v.min),
      lag: viewer == null || server == null ? null : Number((server - viewer).toFixed(2)),
      cursor: toSeconds(v.cursor),
      load1: Number(loadavg()[0].toFixed(2)),
    };
    if (k === 1 && v.raw) console.log(`     (time range as the viewer reports it: ${v.raw})`);
    rows.push(row);
    const f = (x, w) => (x == null ? "—" : x.toFixed(1)).padStart(w);
    console.log(`${f(row.t, 5)} ${f(row.server, 8)} ${f(row.viewer, 8)} ${f(row.lag, 8)} ${f(row.cursor, 8)} ${f(row.viewer_min, 8)} ${f(row.load1, 6)}${v.error ? `  (page did not answer: ${v.error.split("\n")[0]})` : v.ready ? "" : "  (viewer not started)"}`);
  }
  const at = (s) => rows.reduce((best, r) => (Math.abs(r.t - s) < Math.abs(best.t - s) ? r : best), rows[0]);
  const summary = {
    server_uptime_s: server0,
    lag_at_60s: rows.length ? at(60).lag : null,
    lag_at_end: rows.length ? rows[rows.length - 1].lag : null,
    load: loadavg().map((x) => Number(x.toFixed(2))),
    rows,
  };
  console.log(`RESULT ${JSON.stringify(summary)}`);
  await finish(0);
})().catch(async (e) => {
  console.log(`FAIL - rerun lag measurement: ${e && e.message ? e.message : e}`);
  await finish(1);
});
