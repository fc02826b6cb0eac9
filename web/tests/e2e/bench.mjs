// BENCHMARKS.md figures of the console: the browser's CPU and memory over a telemetry run at
// the loop rate, how far behind the loop the plotted samples are, and the loop's own lateness
// with and without the page. Debian chromium (headless, `--disable-gpu`, 1400x1000), a real
// `tworotor serve --record`, the page connected and receiving every sample.
//
//   BENCH_SECONDS=600 SCALE=1 node web/tests/e2e/bench.mjs     (after cargo build --release)
//   PAGES=before=/tmp/main-dist,after ROUNDS=2 node web/tests/e2e/bench.mjs
//
// PAGES: the pages to measure in this one run, in turn (ROUNDS times over, so that a shared
// machine's load falls on all of them alike): `label` is the server's own embedded page,
// `label=DIR` serves DIR/index.html and DIR/assets/ (another build of web/dist, e.g. main's) in
// place of the server's files while the page loads; the interception ends before measuring.
// For each page: BASELINE_SECONDS loaded and not connected, BENCH_SECONDS connected, then, for
// the server's page, HIDDEN_SECONDS connected with document.visibilityState forced to "hidden"
// (headless Chromium never hides a tab itself) and the catch-up when it shows again.
//
// The browser is driven over its DevTools pipe with a few commands of our own (Target,
// Runtime, Fetch while loading, Performance, HeapProfiler), not through playwright: playwright
// keeps the Network domain on, and the browser then reports every received chunk of the
// telemetry stream to it, which cost 5 to 9 % of a core by itself (measured: 31 % through
// playwright, 22 to 26 % bare, the same page).
//
// CPU: the CPU time (utime + stime from /proc/PID/stat) of every process of this browser (the
// browser and all its children: renderer, GPU and network services) over wall time, in percent
// of one core, also split by process type; the renderer main thread's busy time (CDP
// Performance.getMetrics TaskDuration: the wall time of its tasks, so it counts the time a
// loaded machine takes the CPU away too); memory: the JS heap (CDP; also after a forced full GC
// at the start and end) and the summed RSS of the browser's processes. The loop: from the
// server's recording, per phase, the periods that started a whole period late (the loop's
// `late_periods`) and the distribution of each period's start lateness (`loop_late_us`); the
// first phase is the loop alone, before the browser starts.
import { spawn, execFileSync } from "node:child_process";
import { mkdtempSync, writeFileSync, rmSync, mkdirSync, readFileSync, readdirSync } from "node:fs";
import { tmpdir } from "node:os";
import { join, dirname, resolve } from "node:path";
import { fileURLToPath } from "node:url";
import { createInterface } from "node:readline";
import { once } from "node:events";

const here = dirname(fileURLToPath(import.meta.url));
const root = resolve(here, "../../..");
const BIN = resolve(root, process.env.TWOROTOR ?? "target/release/tworotor");
const RUN_S = Number(process.env.BENCH_SECONDS ?? 600);
const BASE_S = Number(process.env.BASELINE_SECONDS ?? 30);
const HIDDEN_S = Number(process.env.HIDDEN_SECONDS ?? 0);
const ALONE_S = Number(process.env.ALONE_SECONDS ?? BASE_S);
const ROUNDS = Number(process.env.ROUNDS ?? 1);
const SCALE = Number(process.env.SCALE ?? 1);
const PAGES = (process.env.PAGES ?? "server").split(",").map((p) => {
  const [label, dir] = p.split("=");
  return { label, dir: dir ? resolve(dir) : null };
});
const TOKEN = "bench-" + Math.random().toString(36).slice(2);
const work = mkdtempSync(join(tmpdir(), "tworotor-bench-"));
writeFileSync(join(work, "token"), TOKEN);
const record = join(work, "record"); // serve --record writes its .mcap files here
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const log = (m) => console.error(`[bench ${new Date().toISOString().slice(11, 19)}] ${m}`);

const srv = spawn(BIN, ["serve", "--listen", "127.0.0.1:0", "--time-scale", String(SCALE),
  "--token-file", join(work, "token"), "--record", record], { stdio: ["ignore", "pipe", "inherit"] });
const addr = await new Promise((res) => createInterface({ input: srv.stdout }).on("line", (l) => { const m = /listening on (\S+)/.exec(l); if (m) res(m[1]); }));
const userDir = join(work, "profile");
mkdirSync(userDir);

/** The browser, with a DevTools protocol client on its pipe (fds 3 and 4). */
function launch() {
  const proc = spawn(process.env.CHROMIUM ?? "/usr/bin/chromium", ["--headless", "--no-sandbox", "--disable-gpu",
    "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run",
    "--remote-debugging-pipe", `--user-data-dir=${userDir}`, "--window-size=1400,1000", "about:blank"],
  { stdio: ["ignore", "ignore", "ignore", "pipe", "pipe"] });
  const [, , , toBrowser, fromBrowser] = proc.stdio;
  let id = 0, buf = "";
  const waiting = new Map(), listeners = [];
  fromBrowser.on("data", (d) => {
    buf += d.toString();
    for (let i; (i = buf.indexOf("\0")) >= 0; buf = buf.slice(i + 1)) {
      const m = JSON.parse(buf.slice(0, i));
      if (m.id !== undefined) {
        const w = waiting.get(m.id);
        waiting.delete(m.id);
        if (m.error) w.reject(new Error(`${w.method}: ${m.error.message}`));
        else w.resolve(m.result);
      } else for (const l of listeners) l(m);
    }
  });
  const send = (method, params = {}, sessionId = undefined) => new Promise((resolve, reject) => {
    waiting.set(++id, { resolve, reject, method });
    toBrowser.write(JSON.stringify({ id, method, params, sessionId }) + "\0");
  });
  return { proc, send, on: (f) => listeners.push(f) };
}

/** utime + stime of one process, in seconds (from /proc, clock ticks of 1/100 s). */
function cpuSeconds(stat) {
  const f = stat.slice(stat.lastIndexOf(")") + 2).split(" ");
  return (Number(f[11]) + Number(f[12])) / 100;
}

/** CPU seconds (in all and by process type) and RSS (MiB) of the browser whose command line
 *  names our profile, and of its children. */
function procs() {
  const rows = [];
  for (const d of readdirSync("/proc")) {
    if (!/^\d+$/.test(d)) continue;
    try {
      const stat = readFileSync(`/proc/${d}/stat`, "utf8");
      const f = stat.slice(stat.lastIndexOf(")") + 2).split(" ");
      // NUL-separated, or one string once a zygote child has set its process title.
      const args = readFileSync(`/proc/${d}/cmdline`, "utf8").replace(/\0/g, " ");
      rows.push({ pid: +d, ppid: +f[1], rssPages: +f[21], cpu: cpuSeconds(stat), args });
    } catch {} // it ended between the listing and the read
  }
  const ours = (r) => r.args.includes(`--user-data-dir=${userDir} `);
  const mine = new Set(rows.filter((r) => ours(r) && !rows.some((p) => p.pid === r.ppid && ours(p))).map((r) => r.pid));
  for (let grew = true; grew;) {
    grew = false;
    for (const r of rows) if (!mine.has(r.pid) && mine.has(r.ppid)) { mine.add(r.pid); grew = true; }
  }
  const byType = {};
  let cpu = 0, rss = 0, n = 0;
  for (const r of rows.filter((r) => mine.has(r.pid))) {
    const type = (/--type=(\S+)/.exec(r.args) ?? [0, "browser"])[1];
    byType[type] = (byType[type] ?? 0) + r.cpu;
    cpu += r.cpu;
    rss += (r.rssPages * 4096) / 2 ** 20;
    n++;
  }
  return { cpu, byType, rssMiB: rss, n };
}
const median = (a) => { const s = [...a].sort((x, y) => x - y); return s.length ? s[Math.floor(s.length / 2)] : NaN; };
const pct = (a, p) => { const s = [...a].sort((x, y) => x - y); return s[Math.min(s.length - 1, Math.floor(p * s.length))]; };
const r1 = (x) => Math.round(x * 10) / 10;

const phases = [];
log(`serve on ${addr}; the loop alone for ${ALONE_S} s`);
{
  const t0 = Date.now();
  await sleep(ALONE_S * 1000);
  phases.push({ page: "-", phase: "loop alone (no browser)", t0, t1: Date.now() });
}
const browser = launch();

/** A new tab showing the console (from `dir` if given), its session and an evaluator. */
async function openPage({ label, dir }) {
  const { targetId } = await browser.send("Target.createTarget", { url: "about:blank" });
  const { sessionId } = await browser.send("Target.attachToTarget", { targetId, flatten: true });
  const send = (method, params) => browser.send(method, params, sessionId);
  const evaluate = async (expression) => {
    const r = await send("Runtime.evaluate", { expression, returnByValue: true, awaitPromise: true });
    if (r.exceptionDetails) throw new Error(`${expression}: ${r.exceptionDetails.text}`);
    return r.result.value;
  };
  if (dir) {
    // Only the page's own files come from DIR; the gRPC-Web calls go to the server.
    browser.on((m) => {
      if (m.sessionId !== sessionId || m.method !== "Fetch.requestPaused") return;
      const p = new URL(m.params.request.url).pathname;
      const type = p === "/" ? "text/html" : p.endsWith(".css") ? "text/css" : "text/javascript";
      void send("Fetch.fulfillRequest", {
        requestId: m.params.requestId, responseCode: 200,
        responseHeaders: [{ name: "content-type", value: type }],
        body: readFileSync(join(dir, p === "/" ? "index.html" : p)).toString("base64"),
      });
    });
    await send("Fetch.enable", { patterns: [{ urlPattern: `http://${addr}/` }, { urlPattern: `http://${addr}/assets/*` }] });
  }
  await send("Page.navigate", { url: `http://${addr}/` });
  for (let i = 0; i < 200; i++) {
    const ready = await evaluate("document.readyState === 'complete' && typeof window.tworotorConsole === 'object'").catch(() => false);
    if (ready) break;
    await sleep(50);
  }
  if (dir) await send("Fetch.disable");
  log(`${label}: page loaded${dir ? ` from ${dir}` : ""}`);
  return { targetId, send, evaluate };
}

const figures = (page) => page.evaluate("window.tworotorConsole.figures()");

async function measure(page, label, name, seconds, withLag) {
  await page.send("Performance.enable");
  const metrics = async () => Object.fromEntries((await page.send("Performance.getMetrics")).metrics.map((m) => [m.name, m.value]));
  const liveHeap = async () => {
    await page.send("HeapProfiler.collectGarbage");
    return (await metrics()).JSHeapUsedSize / 2 ** 20;
  };
  const live0 = await liveHeap();
  const f0 = await figures(page);
  const p0 = procs(), m0 = await metrics(), t0 = Date.now();
  const lags = [], heap = [], rss = [], live = [];
  while (Date.now() - t0 < seconds * 1000) {
    await sleep(1000);
    if (withLag) {
      const f = await figures(page);
      if (Number.isFinite(f.lagMs)) lags.push(f.lagMs);
    }
    const m = await metrics();
    heap.push(m.JSHeapUsedSize / 2 ** 20);
    if (heap.length % 10 === 0) rss.push(procs().rssMiB);
    if (heap.length % 60 === 0) live.push(+(await liveHeap()).toFixed(2));
  }
  const p1 = procs(), m1 = await metrics(), t1 = Date.now(), wall = (t1 - t0) / 1000;
  const f1 = await figures(page);
  const live1 = await liveHeap();
  const byType = Object.fromEntries(Object.keys(p1.byType).map((k) => [k, r1((100 * (p1.byType[k] - (p0.byType[k] ?? 0))) / wall)]));
  const res = {
    page: label, phase: name, t0, t1, wall,
    cpuPct: (100 * (p1.cpu - p0.cpu)) / wall, cpuByType: byType,
    mainPct: (100 * (m1.TaskDuration - m0.TaskDuration)) / wall,
    drawsPerS: (f1.drawn - f0.drawn) / wall,
    samples: f1.runRows - f0.runRows, lost: (f1.lost ?? NaN) - (f0.lost ?? NaN),
    liveHeapFirst: live0, liveHeapLast: live1, liveHeapEachMinute: live,
    heapFirst: heap[0], heapLast: heap[heap.length - 1], heapMax: Math.max(...heap),
    rssFirst: rss[0] ?? p0.rssMiB, rssLast: p1.rssMiB, procs: p1.n,
    lagMedian: median(lags), lagP95: pct(lags, 0.95), lagMax: lags.length ? Math.max(...lags) : NaN, lagN: lags.length,
    nodesLast: m1.Nodes,
  };
  phases.push(res);
  log(`${label} ${name}: CPU ${res.cpuPct.toFixed(1)} % (${JSON.stringify(byType)}), main ${res.mainPct.toFixed(1)} %, ` +
    `${res.drawsPerS.toFixed(1)} redraws/s, lag median ${r1(res.lagMedian)} ms`);
  return res;
}

/** Forces the page's visibility (headless Chromium never hides a tab) and tells it. */
const setHidden = (page, hidden) => page.evaluate(`(() => {
  Object.defineProperty(document, "visibilityState", { configurable: true, get: () => ${hidden ? '"hidden"' : '"visible"'} });
  Object.defineProperty(document, "hidden", { configurable: true, get: () => ${hidden} });
  document.dispatchEvent(new Event("visibilitychange"));
})()`);

const catchUps = [];
for (let round = 0; round < ROUNDS; round++) {
  for (const p of PAGES) {
    const page = await openPage(p);
    await measure(page, p.label, "loaded, not connected", BASE_S, false);
    await page.evaluate(`(() => {
      document.getElementById("token").value = ${JSON.stringify(TOKEN)};
      document.getElementById("connect").click();
    })()`);
    await sleep(2000);
    await measure(page, p.label, "connected, at the loop rate", RUN_S, true);
    if (HIDDEN_S > 0 && !p.dir) {
      await setHidden(page, true);
      await sleep(500);
      await measure(page, p.label, "connected, tab hidden", HIDDEN_S, false);
      const before = await figures(page);
      const tShow = Date.now();
      await setHidden(page, false);
      let after = before;
      while (after.drawn === before.drawn && Date.now() - tShow < 2000) {
        await sleep(10);
        after = await figures(page);
      }
      catchUps.push({ page: p.label, msToRedraw: Date.now() - tShow, lagMs: after.lagMs, lost: after.lost });
    }
    await browser.send("Target.closeTarget", { targetId: page.targetId });
  }
}
await browser.send("Browser.close").catch(() => {});
await once(browser.proc, "exit");
srv.kill("SIGTERM");
await once(srv, "exit");

// The loop's own timing, per phase, from its recording.
const rows = [];
for (const f of readdirSync(record).filter((f) => f.endsWith(".mcap")).sort()) {
  const csvPath = join(work, `${f}.csv`);
  execFileSync(BIN, ["log", "export", join(record, f), "--csv", csvPath], { stdio: "ignore" });
  const lines = readFileSync(csvPath, "utf8").trim().split("\n");
  const head = lines[0].split(",");
  const [cWall, cLate, cLatePeriods] = ["wall_time_unix_ns", "loop_late_us", "late_periods"].map((c) => head.indexOf(c));
  for (const l of lines.slice(1)) {
    const c = l.split(",");
    rows.push({ ms: Number(BigInt(c[cWall]) / 1000000n), late: Number(c[cLate]), periods: Number(c[cLatePeriods]) });
  }
}
for (const ph of phases) {
  const sel = rows.filter((r) => r.ms >= ph.t0 && r.ms < ph.t1);
  const late = sel.map((r) => r.late);
  ph.loop = {
    samples: sel.length,
    latePeriods: sel.length ? sel[sel.length - 1].periods - sel[0].periods : NaN,
    lateUsMedian: r1(median(late)), lateUsP99: r1(pct(late, 0.99)), lateUsMax: r1(Math.max(...late)),
    over1ms: late.filter((x) => x > 1000).length,
  };
}
rmSync(work, { recursive: true, force: true });
const res = { scale: SCALE, loopHz: (1 / 0.0243) * SCALE, phases, catchUps };
console.log(JSON.stringify(res, null, 1));
for (const ph of phases) {
  log(`${ph.page} | ${ph.phase} | CPU ${ph.cpuPct === undefined ? "-" : r1(ph.cpuPct) + " %"} | lag median ` +
    `${ph.lagMedian === undefined ? "-" : r1(ph.lagMedian)} | loop: ${JSON.stringify(ph.loop)}`);
}
