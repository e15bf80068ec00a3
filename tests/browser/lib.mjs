// lib.mjs owns what the browser scripts share: their command line, the API client, polling,
// launching Chromium, and the numbered-check runner with its budget and clean exit.
// Imported by dashboard.mjs, truth.mjs, runs.mjs, stability.mjs, rerun_viewer.mjs and page_cpu.mjs.

import { chromium } from "playwright-core";
import { mkdtempSync, mkdirSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";

export const CHROMIUM = process.env.CHROMIUM || "/usr/bin/chromium";

/** Chromium flags for a quiet, offline, sandbox-free headless run. */
export const CHROMIUM_ARGS = [
  "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
  "--disable-background-networking", "--disable-component-update", "--disable-sync",
];

/**
 * The script's `URL OUT_DIR` arguments (exits 2 with a usage line when they are wrong); creates
 * OUT_DIR. `base`: the URL is a server's base, given a trailing slash.
 */
export function cliArgs(script, { name = "BASE_URL", base = true } = {}) {
  let url = process.argv[2] || "";
  if (base) url = url.replace(/\/?$/, "/");
  const out = process.argv[3];
  if (!/^https?:\/\//.test(url) || !out) {
    console.error(`usage: node ${script} ${name} OUT_DIR`);
    process.exit(2);
  }
  mkdirSync(out, { recursive: true });
  return { url, out };
}

export const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

/** A JSON client of the server at `base`: `api(method, path, body)`; throws on a non-2xx answer. */
export function apiAt(base) {
  return async function api(method, path, body) {
    const r = await fetch(base + path.replace(/^\//, ""), {
      method,
      headers: body === undefined ? {} : { "content-type": "application/json" },
      body: body === undefined ? undefined : JSON.stringify(body),
    });
    const text = await r.text();
    let data = null;
    try { data = JSON.parse(text); } catch { data = text; }
    if (!r.ok) throw new Error(`${method} ${path} → ${r.status} ${text}`);
    return data;
  };
}

/** Polls `fn` (async, returns truthy when done) every 100 ms until `ms` elapse; returns its value. */
export async function until(fn, ms, what) {
  const end = Date.now() + ms;
  for (;;) {
    const v = await fn();
    if (v) return v;
    if (Date.now() > end) throw new Error(`timed out after ${ms} ms waiting for ${what}`);
    await sleep(100);
  }
}

/**
 * A persistent Chromium context in a fresh profile directory (prefix `prefix`): `{ ctx, close }`;
 * `close()` closes it and removes the profile.
 */
export async function launchPersistent(prefix, options = {}) {
  const dir = mkdtempSync(join(tmpdir(), prefix));
  let ctx = null;
  const close = async () => {
    try { if (ctx) await ctx.close(); } catch { /* already gone */ }
    rmSync(dir, { recursive: true, force: true });
  };
  try {
    ctx = await chromium.launchPersistentContext(dir, { executablePath: CHROMIUM, headless: true, ...options });
  } catch (e) {
    await close();
    throw e;
  }
  return { ctx, close };
}

/**
 * Numbered checks, one line each; the first failure (or `budgetMs` running out) ends the script
 * with 1 after `onFail(n)` (screenshots). Page and console errors of the pages given to `watch`
 * fail the check they happen in.
 */
export class Checks {
  constructor({ budgetMs, onFail = async () => {} }) {
    this.n = 0;
    this.started = Date.now();
    this.errors = [];
    /** A console error that matches this is not collected (a check that provokes it on purpose). */
    this.ignore = null;
    this.close = async () => {};
    this.onFail = onFail;
    this.watchdog = setTimeout(() => {
      console.log(`FAIL - the whole run exceeded ${budgetMs / 1000} s`);
      this.finish(1);
    }, budgetMs);
  }

  /** Collects `page`'s page errors and console errors, each tagged `[tag]` (if given). */
  watch(page, tag) {
    const t = tag ? `[${tag}] ` : "";
    page.on("pageerror", (e) => this.errors.push(`${t}page error: ${e.message}`));
    page.on("console", (m) => {
      if (m.type() !== "error") return;
      const text = m.text();
      if (this.ignore && this.ignore.test(text)) return;
      this.errors.push(`${t}console error: ${text}`);
    });
  }

  async check(name, fn) {
    this.n++;
    const t0 = Date.now();
    try {
      await fn();
      if (this.errors.length) throw new Error(`console errors:\n  ${this.errors.join("\n  ")}`);
      console.log(`ok   ${this.n} - ${name} (${Date.now() - t0} ms)`);
    } catch (e) {
      console.log(`FAIL ${this.n} - ${name}: ${e && e.message ? e.message : e}`);
      try { await this.onFail(this.n); } catch { /* best effort */ }
      await this.finish(1);
    }
  }

  /** Runs `body` (async); exits 0 after it, 1 if it throws outside a check. */
  run(body) {
    body().then(async () => {
      clearTimeout(this.watchdog);
      console.log(`all ${this.n} checks passed in ${((Date.now() - this.started) / 1000).toFixed(1)} s`);
      await this.finish(0);
    }, async (e) => {
      console.log(`FAIL - unexpected: ${e && e.stack ? e.stack : e}`);
      await this.finish(1);
    });
  }

  async finish(code) {
    await this.close();
    process.exit(code);
  }
}

/** Screenshots every page in `pages` as `${prefix}-tab<i>.png` in `out`; says where. */
export async function screenshotTabs(pages, out, prefix) {
  for (const [i, p] of pages.entries()) {
    try { await p.screenshot({ path: join(out, `${prefix}-tab${i}.png`), fullPage: true }); } catch { /* closed */ }
  }
  if (pages.length) console.log(`     screenshots of the open tabs: ${join(out, `${prefix}-tab*.png`)}`);
}

/**
 * Opens the dashboard at `url` in a new tab of `ctx`, watched by `checks` (tag: `tab<i>`) and
 * added to `pages`; resolves once the stream is connected and the first hello applied.
 * `init`: a script (function) the tab runs before the page's own (page.addInitScript).
 */
export async function openTab(ctx, checks, pages, url, { width = 1400, height = 900, tag = `tab${pages.length}`, init = null } = {}) {
  const page = await ctx.newPage();
  await page.setViewportSize({ width, height });
  checks.watch(page, tag);
  pages.push(page);
  if (init) await page.addInitScript(init);
  await page.goto(url);
  await page.waitForFunction(() => document.getElementById("conn-pill")?.textContent === "connected", null, { timeout: 10_000 });
  // the first hello has been applied when the server read-outs are filled in
  await page.waitForFunction(() => document.getElementById("kbd-server")?.textContent !== "—", null, { timeout: 5_000 });
  return page;
}

/** Text of column `col` of the metrics table's row `metric`. */
export const cellText = (page, metric, col) =>
  page.textContent(`#metrics tr[data-metric="${metric}"] > :nth-child(${col})`).then((s) => (s || "").trim());
