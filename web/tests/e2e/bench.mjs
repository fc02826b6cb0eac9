// BENCHMARKS.md figures of the console: the browser's CPU and memory over a telemetry run at
// the loop rate, and how far behind the loop the plotted samples are. Debian chromium (headless,
// playwright-core), a real `tworotor serve`, the page connected and receiving every sample.
//
//   BENCH_SECONDS=600 SCALE=1 node web/tests/e2e/bench.mjs     (after cargo build --release)
//
// CPU: the CPU time of every process of this browser (from /proc, the browser and all its
// children, so the renderer, the heartbeat worker's thread, GPU and network services) over wall
// time; the renderer main thread's own busy time (CDP Performance.getMetrics TaskDuration);
// memory: the JS heap (CDP; also after a forced full GC at the start and end) and the summed RSS of the browser's processes. A baseline of the
// same page, loaded but not connected, is measured first in the same run.
import { chromium } from "playwright-core";
import { spawn, execFileSync } from "node:child_process";
import { mkdtempSync, writeFileSync, rmSync, mkdirSync } from "node:fs";
import { tmpdir } from "node:os";
import { join, dirname, resolve } from "node:path";
import { fileURLToPath } from "node:url";
import { createInterface } from "node:readline";

const here = dirname(fileURLToPath(import.meta.url));
const root = resolve(here, "../../..");
const BIN = resolve(root, process.env.TWOROTOR ?? "target/release/tworotor");
const RUN_S = Number(process.env.BENCH_SECONDS ?? 600);
const BASE_S = Number(process.env.BASELINE_SECONDS ?? 30);
const SCALE = Number(process.env.SCALE ?? 1);
const TOKEN = "bench-" + Math.random().toString(36).slice(2);
const work = mkdtempSync(join(tmpdir(), "tworotor-bench-"));
writeFileSync(join(work, "token"), TOKEN);
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

const srv = spawn(BIN, ["serve", "--listen", "127.0.0.1:0", "--time-scale", String(SCALE), "--token-file", join(work, "token")], { stdio: ["ignore", "pipe", "inherit"] });
const addr = await new Promise((res) => createInterface({ input: srv.stdout }).on("line", (l) => { const m = /listening on (\S+)/.exec(l); if (m) res(m[1]); }));
const userDir = join(work, "profile");
mkdirSync(userDir);
const ctx = await chromium.launchPersistentContext(userDir, {
  executablePath: "/usr/bin/chromium", headless: true,
  args: ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update", "--disable-sync"],
  viewport: { width: 1400, height: 1000 },
});
const page = ctx.pages()[0] ?? (await ctx.newPage());
const cdp = await ctx.newCDPSession(page);
await cdp.send("Performance.enable");

/** CPU seconds and RSS (MiB) of the browser whose command line names our profile, and its children. */
function procs() {
  const out = execFileSync("ps", ["-eo", "pid=,ppid=,rss=,cputimes=,args="], { encoding: "utf8" });
  const rows = out.trim().split("\n").map((l) => {
    const [pid, ppid, rss, cpu, ...a] = l.trim().split(/\s+/);
    return { pid: +pid, ppid: +ppid, rss: +rss, cpu: +cpu, args: a.join(" ") };
  });
  const roots = rows.filter((r) => r.args.includes(userDir) && !rows.some((p) => p.pid === r.ppid && p.args.includes(userDir)));
  const mine = new Set(roots.map((r) => r.pid));
  let grew = true;
  while (grew) {
    grew = false;
    for (const r of rows) if (!mine.has(r.pid) && mine.has(r.ppid)) { mine.add(r.pid); grew = true; }
  }
  const sel = rows.filter((r) => mine.has(r.pid));
  return { cpu: sel.reduce((s, r) => s + r.cpu, 0), rssMiB: sel.reduce((s, r) => s + r.rss, 0) / 1024, n: sel.length };
}
async function metrics() {
  const { metrics } = await cdp.send("Performance.getMetrics");
  return Object.fromEntries(metrics.map((m) => [m.name, m.value]));
}
const median = (a) => { const s = [...a].sort((x, y) => x - y); return s.length ? s[Math.floor(s.length / 2)] : NaN; };
const pct = (a, p) => { const s = [...a].sort((x, y) => x - y); return s[Math.min(s.length - 1, Math.floor(p * s.length))]; };

/** The JS heap (MiB) still live after a full garbage collection. */
async function liveHeap() {
  await cdp.send("HeapProfiler.collectGarbage");
  return (await metrics()).JSHeapUsedSize / 2 ** 20;
}

async function phase(seconds, withLag) {
  const live0 = await liveHeap();
  const p0 = procs(), m0 = await metrics(), t0 = Date.now();
  const lags = [], heap = [], rss = [], live = [];
  let rows0 = null;
  while (Date.now() - t0 < seconds * 1000) {
    await sleep(1000);
    if (withLag) {
      const f = await page.evaluate(() => window.tworotorConsole.figures());
      if (Number.isFinite(f.lagMs)) lags.push(f.lagMs);
      rows0 ??= f;
    }
    const m = await metrics();
    heap.push(m.JSHeapUsedSize / 2 ** 20);
    if (heap.length % 10 === 0) rss.push(procs().rssMiB);
    if (heap.length % 60 === 0) live.push(+(await liveHeap()).toFixed(2));
  }
  const p1 = procs(), m1 = await metrics(), wall = (Date.now() - t0) / 1000;
  const live1 = await liveHeap();
  return {
    liveHeapFirst: live0, liveHeapLast: live1, liveHeapEachMinute: live,
    wall,
    cpuPct: (100 * (p1.cpu - p0.cpu)) / wall,
    mainPct: (100 * (m1.TaskDuration - m0.TaskDuration)) / wall,
    heapFirst: heap[0], heapLast: heap[heap.length - 1], heapMax: Math.max(...heap),
    rssFirst: rss[0] ?? p0.rssMiB, rssLast: p1.rssMiB, procs: p1.n,
    lagMedian: median(lags), lagP95: pct(lags, 0.95), lagMax: Math.max(...lags), lagN: lags.length,
    nodesLast: m1.Nodes,
  };
}

await page.goto(`http://${addr}/`);
const base = await phase(BASE_S, false);
await page.getByLabel("Token", { exact: true }).fill(TOKEN);
await page.getByRole("button", { name: "Connect", exact: true }).click();
await sleep(2000);
const run = await phase(RUN_S, true);
const fig = await page.evaluate(() => window.tworotorConsole.figures());
await ctx.close();
srv.kill("SIGTERM");
rmSync(work, { recursive: true, force: true });
const res = { scale: SCALE, loopHz: (1 / 0.0243) * SCALE, base, run, fig };
console.log(JSON.stringify(res, null, 1));
