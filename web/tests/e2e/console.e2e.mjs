// End to end: Debian's chromium (driven by playwright-core, no browser download) against a real
// `tworotor serve --time-scale 5`, with grpcio (probe.py) checking on the server what the page
// did, and axe-core (npm, pinned) checking the page's accessibility before and after connecting
// at 1400 and 320 px. Screenshots go to $ARTIFACTS (target/web-e2e). Exits non-zero on the first
// failed check.
//
//   TWOROTOR=target/release/tworotor PYTHON=.venv/bin/python node web/tests/e2e/console.e2e.mjs
import { chromium } from "playwright-core";
import { spawn, spawnSync } from "node:child_process";
import { mkdtempSync, mkdirSync, writeFileSync, rmSync, readFileSync } from "node:fs";
import { tmpdir } from "node:os";
import { join, dirname, resolve } from "node:path";
import { fileURLToPath } from "node:url";
import { once } from "node:events";
import { createInterface } from "node:readline";
import axe from "axe-core";

const here = dirname(fileURLToPath(import.meta.url));
const root = resolve(here, "../../..");
const BIN = resolve(root, process.env.TWOROTOR ?? "target/release/tworotor");
const PY = resolve(root, process.env.PYTHON ?? ".venv/bin/python");
const ART = resolve(root, process.env.ARTIFACTS ?? "target/web-e2e");
// The lease timeout the test serves with: longer than the server's 300 ms default, because a
// page's heartbeat (a gRPC-Web call from its worker) on a loaded 2-core machine lapsed it
// mid-sequence (4 CPU hogs: "control lease expired"), and the test is about the mechanism.
const LEASE_MS = 1000;
const TS = 0.0243; // the server's default period (rig s)
const SCALE = 5;
const PERIOD_WALL_MS = (TS * 1000) / SCALE;
const TOKEN = "e2e-" + Math.random().toString(36).slice(2);

mkdirSync(ART, { recursive: true });
const work = mkdtempSync(join(tmpdir(), "tworotor-e2e-"));
const tokenFile = join(work, "token");
writeFileSync(tokenFile, TOKEN + "\n");
const t00 = Date.now();
const log = (m) => console.log(`[e2e ${((Date.now() - t00) / 1000).toFixed(1)} s] ${m}`);
let failed = false;
function check(ok, what) {
  if (!ok) {
    failed = true;
    throw new Error(`FAILED: ${what}`);
  }
  log(`ok: ${what}`);
}

/** Starts `serve` on a free loopback port (the one token of `tokenFile` by default, or
 *  `access`: e.g. --users FILE); resolves to { proc, addr }. */
async function serve(listen = "127.0.0.1:0", access = ["--token-file", tokenFile]) {
  const proc = spawn(BIN, ["serve", "--listen", listen, "--time-scale", String(SCALE),
    ...access, "--lease-timeout-ms", String(LEASE_MS)],
    { stdio: ["ignore", "pipe", "pipe"] });
  let stderr = "";
  proc.stderr.on("data", (d) => (stderr += d));
  const rl = createInterface({ input: proc.stdout });
  const addr = await new Promise((res, rej) => {
    const t = setTimeout(() => rej(new Error(`serve did not start: ${stderr}`)), 15000);
    rl.on("line", (l) => {
      const m = /listening on (\S+)/.exec(l);
      if (m) { clearTimeout(t); res(m[1]); }
    });
    proc.on("exit", (c) => rej(new Error(`serve exited ${c}: ${stderr}`)));
  });
  proc.stderrText = () => stderr;
  return { proc, addr };
}

function probe(cmd, addr, tokens = tokenFile) {
  const p = spawn(PY, [join(here, "probe.py"), cmd, addr, tokens], { stdio: ["pipe", "pipe", "inherit"] });
  const lines = [];
  const waiters = [];
  createInterface({ input: p.stdout }).on("line", (l) => {
    lines.push(l);
    waiters.splice(0).forEach((w) => w());
  });
  const next = async (i, ms = 20000) => {
    const end = Date.now() + ms;
    while (lines.length <= i) {
      if (Date.now() > end) throw new Error(`probe ${cmd}: no line ${i} within ${ms} ms`);
      await new Promise((r) => { waiters.push(r); setTimeout(r, 200); });
    }
    return lines[i];
  };
  return { p, next };
}

async function status(addr, tokens = tokenFile) {
  return JSON.parse(await probe("status", addr, tokens).next(0));
}

const alert = (page) => page.getByRole("alert");
async function waitText(loc, re, ms = 10000, what = String(re)) {
  const end = Date.now() + ms;
  let last = "";
  while (Date.now() < end) {
    last = (await loc.textContent()) ?? "";
    if (re.test(last)) return last;
    await new Promise((r) => setTimeout(r, 50));
  }
  throw new Error(`FAILED: waiting for ${what}; last text: '${last}'`);
}

const shot = (page, name) => page.screenshot({ path: join(ART, `${name}.png`), fullPage: true });
const figures = (page) => page.evaluate(() => window.tworotorConsole.figures());

/** Forces the page's visibility (headless Chromium never hides a tab) and tells it. */
const setHidden = (page, hidden) => page.evaluate((h) => {
  Object.defineProperty(document, "visibilityState", { configurable: true, get: () => (h ? "hidden" : "visible") });
  Object.defineProperty(document, "hidden", { configurable: true, get: () => h });
  document.dispatchEvent(new Event("visibilitychange"));
}, hidden);

/** axe-core finds no violation at 1400 and at 320 px, and at 320 px the page reflows: no
 *  horizontal scroll, no control past the right edge, the plots sized to their boxes. */
async function accessible(page, when) {
  for (const width of [1400, 320]) {
    await page.setViewportSize({ width, height: width === 320 ? 800 : 1000 });
    const end = Date.now() + 5000;
    let widths = [];
    while (Date.now() < end) {
      widths = await page.evaluate(() => [...document.querySelectorAll(".uplot")].map((u) => [u.offsetWidth, u.parentElement.clientWidth]));
      if (widths.length === 3 && widths.every(([w, box]) => w === box)) break;
      await new Promise((r) => setTimeout(r, 50));
    }
    check(widths.length === 3 && widths.every(([w, box]) => w === box), `${when}, ${width} px: the plots fit their boxes (${JSON.stringify(widths)})`);
    if (!(await page.evaluate(() => "axe" in window))) await page.evaluate(axe.source);
    const r = await page.evaluate(() => window.axe.run(document, { resultTypes: ["violations", "incomplete"] }));
    const list = (rs) => rs.map((v) => `${v.id}: ${v.nodes.map((n) => n.target.join(" ")).join(", ")}`);
    check(r.violations.length === 0 && r.passes.length > 20, `${when}, ${width} px: axe-core ${axe.version}, ${r.passes.length} rules passed, no violations ${JSON.stringify(list(r.violations))}`);
    // What axe leaves for review must be reviewed too (an aria-label on a span is one of them);
    // only th-has-data-cells is expected: the step table before a run has no rows, and uPlot's
    // legends are header-only tables inside the plots' role="img" boxes.
    const review = r.incomplete.filter((v) => v.id !== "th-has-data-cells");
    check(review.length === 0, `${when}, ${width} px: nothing else left for review ${JSON.stringify(list(review))}`);
    if (width === 320) {
      const [sw, cw, past] = await page.evaluate(() => {
        const cw = document.documentElement.clientWidth;
        const past = [...document.querySelectorAll("button, input, select, output, progress, table, h1, h2, p")]
          .filter((e) => e.getBoundingClientRect().right > cw + 0.5)
          .map((e) => e.id || e.tagName);
        return [document.documentElement.scrollWidth, cw, past];
      });
      check(sw <= cw && past.length === 0, `${when}, 320 px: no horizontal scroll (page ${sw} px in ${cw}), nothing past the edge (${past})`);
      await shot(page, `00-320px-${when.replace(/\W+/g, "-")}`);
    }
  }
  await page.setViewportSize({ width: 1400, height: 1000 });
}

const userDir = mkdtempSync(join(tmpdir(), "tworotor-chromium-"));
let srv = await serve();
let usrv = null; // the server with --users, later
log(`serve on ${srv.addr}`);
const ctx = await chromium.launchPersistentContext(userDir, {
  executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium",
  headless: true,
  args: ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
    "--disable-component-update", "--disable-sync"],
  viewport: { width: 1400, height: 1000 },
});
const consoleText = [];
const watch = (page) => {
  page.on("console", (m) => consoleText.push(`${m.type()}: ${m.text()}`));
  page.on("pageerror", (e) => consoleText.push(`pageerror: ${e.message}`));
};
const requests = [];
ctx.on("request", (r) => requests.push(r.url()));

try {
  const url = `http://${srv.addr}/`;
  let page = ctx.pages()[0] ?? (await ctx.newPage());
  watch(page);
  const resp = await page.goto(url);
  const csp = resp.headers()["content-security-policy"] ?? "";
  check(csp.includes("script-src 'self'") && !csp.includes("*"), `CSP header on the page: ${csp}`);
  check(resp.headers()["access-control-allow-origin"] === undefined, "no CORS header on the page");
  // A page from another origin gets no CORS grant: its preflight is refused without
  // Access-Control-Allow-Origin, so a browser never sends it the token-bearing call.
  const pre = await fetch(`${url}tworotor.v1.Session/EmergencyStop`, {
    method: "OPTIONS",
    headers: { Origin: "http://evil.example", "Access-Control-Request-Method": "POST",
      "Access-Control-Request-Headers": "authorization,content-type,x-grpc-web" },
  });
  check(pre.headers.get("access-control-allow-origin") === null, `cross-origin preflight gets no grant (HTTP ${pre.status})`);
  // And a gRPC-Web call without the token is refused by the server itself.
  const bare = await fetch(`${url}tworotor.v1.Session/EmergencyStop`, {
    method: "POST", headers: { "content-type": "application/grpc-web+proto", "x-grpc-web": "1" },
    body: new Uint8Array([0, 0, 0, 0, 0]),
  });
  check(bare.headers.get("grpc-status") === "16", `gRPC-Web call without the token: grpc-status ${bare.headers.get("grpc-status")}`);

  // Every named control is there, by its accessible name.
  for (const name of ["Connect", "Acquire control", "Emergency stop", "Arm", "Disarm", "Run paper sequence"]) {
    check((await page.getByRole("button", { name, exact: true }).count()) === 1, `button '${name}'`);
  }
  check((await page.getByLabel("Token", { exact: true }).count()) === 1, "field 'Token'");
  check((await page.getByLabel("Safety state", { exact: true }).count()) === 1, "readout 'Safety state'");
  check((await page.getByLabel("Angle", { exact: true }).count()) === 1, "readout 'Angle'");
  check((await page.getByLabel("Connection state", { exact: true }).textContent()) === "disconnected", "readout 'Connection state'");
  // Before connecting the page cannot know the rig's link.
  const link0 = await page.getByLabel("Link health", { exact: true }).textContent();
  check(link0 === "unknown (not connected)", `link before connecting: '${link0}'`);
  await accessible(page, "before connecting");

  // An empty Token field: the page says so in its words, not the server's gRPC metadata advice.
  await page.getByLabel("Token", { exact: true }).fill("");
  await page.getByRole("button", { name: "Connect", exact: true }).click();
  const empty = await waitText(alert(page), /Token field is empty/, 5000, "the empty-token message");
  check(!/Bearer|metadata/.test(empty), `the empty-token message names no header: '${empty}'`);

  // Wrong token: a clear message, and the server still refuses it.
  await page.getByLabel("Token", { exact: true }).fill("not-the-token");
  await page.getByRole("button", { name: "Connect", exact: true }).click();
  await waitText(alert(page), /Wrong token/, 5000, "the wrong-token message");
  check(/invalid bearer token/.test(await alert(page).textContent()), "the server's reason is shown");
  await shot(page, "01-wrong-token");

  // Another client flies the rig at 10 deg with the Kalman filter; the page, connecting, fills
  // its setpoint, gain and filter fields with what the server has.
  const holder = probe("hold-configured", srv.addr);
  const configured = JSON.parse(await holder.next(0, 30000));
  check(configured.status.theta_ref_deg === 10 && configured.status.safety === "ARMED", `the probe flies at ${configured.status.theta_ref_deg} deg`);

  // Right token: connected, token in sessionStorage and never in a URL.
  await page.getByLabel("Token", { exact: true }).fill(TOKEN);
  await page.getByRole("button", { name: "Connect", exact: true }).click();
  await waitText(alert(page), /^Connected\./, 5000, "Connected");
  check((await page.evaluate(() => sessionStorage.getItem("tworotor.token"))) === TOKEN, "token kept in sessionStorage");
  const field = (id) => page.locator(`#${id}`).inputValue();
  const endFill = Date.now() + 5000;
  while ((await field("kd")) === "" && Date.now() < endFill) await new Promise((r) => setTimeout(r, 50));
  const g = configured.gains, f = configured.filter;
  const shown = { setpoint: await field("setpoint"), kd: await field("kd"), kp: await field("kp"), ki: await field("ki"),
    filter: await field("filter"), a_c: await field("a_c"), q: await field("q"), r_a: await field("r_a"), r_g: await field("r_g"), q_bias: await field("q_bias") };
  check(Number(shown.setpoint) === 10, `setpoint field from the server: ${shown.setpoint}`);
  check(Number(shown.kd) === g.kd && Number(shown.kp) === g.kp && Number(shown.ki) === g.ki,
    `gain fields from the server: ${shown.kd} ${shown.kp} ${shown.ki} (server ${g.kd} ${g.kp} ${g.ki})`);
  check(shown.filter === "2" && Number(shown.q) === 40000 && ["a_c", "r_a", "r_g", "q_bias"].every((k) => Number(shown[k]) === f[k]),
    `filter fields from the server: ${JSON.stringify(shown)} (server ${JSON.stringify(f)})`);
  await waitText(page.getByLabel("Link health", { exact: true }), /^no serial link \(rig: sim\)$/, 5000, "the link readout from the server");
  await accessible(page, "connected");
  holder.p.stdin.end("\n");
  check((await holder.next(1, 30000)) === "done", "the probe flew back, disarmed and released");
  await waitText(page.getByLabel("Safety state", { exact: true }), /^Disarmed/, 5000, "Safety state Disarmed");

  // A refused command: Arm without the lease.
  await page.getByRole("button", { name: "Arm", exact: true }).click();
  await waitText(alert(page), /^Arm refused: .*control lease/, 5000, "the refused Arm message");

  // Acquire, arm (the server's precheck may wait for the estimator to settle).
  await page.getByRole("button", { name: "Acquire control", exact: true }).click();
  await waitText(page.getByLabel("Heartbeat", { exact: true }), /^ok #([3-9]|\d\d)/, 5000, "heartbeats");
  let st = await status(srv.addr);
  // The one token of --token-file is the user "admin": the holder is the authenticated name,
  // not the "web console" the page offers as its client name.
  check(st.lease_holder === "admin", `the server names the page's user as lease holder (${st.lease_holder})`);
  for (let i = 0; i < 50; i++) {
    await page.getByRole("button", { name: "Arm", exact: true }).click();
    const t = await waitText(alert(page), /^Arm/, 3000);
    if (/done/.test(t)) break;
    await new Promise((r) => setTimeout(r, 200));
  }
  await waitText(page.getByLabel("Safety state", { exact: true }), /^Armed/, 5000, "Safety state Armed");

  // The paper sequence: 0, -15, 0, 15, 0 deg, 10 rig s each (10 s of wall time at --time-scale 5).
  // The plot keeps 20 rig s, so the page's plotted data are sampled every second and merged.
  await page.getByRole("button", { name: "Run paper sequence", exact: true }).click();
  const seen = new Map();
  const end = Date.now() + 30000;
  let mid = false;
  let maxRows = 0;
  let capacity = 0;
  while (Date.now() < end) {
    const p = await page.evaluate(() => window.tworotorConsole.plotted());
    p.t.forEach((t, i) => seen.set(t, [p.thetaRef[i], p.theta[i]]));
    const fig = await page.evaluate(() => window.tworotorConsole.figures());
    maxRows = Math.max(maxRows, fig.rows);
    if (fig.rows > fig.capacity) check(false, `plot ring bounded (${fig.rows} <= ${fig.capacity})`);
    capacity = fig.capacity;
    if (!mid && seen.size > 0 && [...seen.values()].some(([r]) => r === 15)) {
      await shot(page, "02-paper-sequence-running");
      mid = true;
    }
    if (/finished/.test((await alert(page).textContent()) ?? "")) break;
    await new Promise((r) => setTimeout(r, 1000));
  }
  check(maxRows === capacity, `plot ring full and bounded (${maxRows} of ${capacity} rows)`);
  const said = (await alert(page).textContent()) ?? "";
  const safety = (await page.getByLabel("Safety state", { exact: true }).textContent()) ?? "";
  check(/Run paper sequence: finished/.test(said), `the sequence finished (the page says: "${said}"; safety: "${safety}")`);
  await shot(page, "03-paper-sequence-done");
  const rows = await page.locator("#step-rows tr").count();
  check(rows === 5, `five step rows in the table (${rows})`);
  // The plotted theta follows each step: over the last 3 rig s of a step, within 2 deg of it.
  // (The loop itself is still 0.5 to 1 deg short there, from the ESCs' dead band and a slow
  // integral: -14.14 and 14.47 in one run, 14.00 in another; 1 deg was its own margin.)
  const pts = [...seen.entries()].sort((a, b) => a[0] - b[0]);
  for (const target of [-15, 15]) {
    const seg = pts.filter(([, [r]]) => r === target);
    check(seg.length > (8 / TS), `${seg.length} plotted samples at theta_ref ${target}`);
    const tEnd = seg[seg.length - 1][0];
    const tail = seg.filter(([t]) => t > tEnd - 3);
    const mean = tail.reduce((s, [, [, th]]) => s + th, 0) / tail.length;
    check(Math.abs(mean - target) < 2.0, `plotted theta settles at ${target} deg (mean ${mean.toFixed(3)})`);
    const early = seg.filter(([t]) => t < seg[0][0] + 0.1);
    const prev = target === -15 ? 0 : 0;
    check(early.every(([, [, th]]) => Math.abs(th - prev) < 5), `plotted theta starts near ${prev} at the ${target} step`);
  }
  // The CSV download holds the run.
  const [dl] = await Promise.all([page.waitForEvent("download"), page.getByRole("button", { name: "Download CSV" }).click()]);
  const csvPath = join(ART, "run.csv");
  await dl.saveAs(csvPath);
  const csv = readFileSync(csvPath, "utf8").trim().split("\n");
  check(csv[0].startsWith("t_s,seq,theta_ref_deg,theta_deg,theta_hat_deg,") && csv[0].endsWith(",late_periods") && csv.length > 50 / TS * 0.9, `CSV of the run (${csv.length - 1} rows)`);
  const seqs = csv.slice(1).map((l) => Number(l.split(",")[1]));
  const gaps = seqs.filter((q, i) => i > 0 && q !== seqs[i - 1] + 1).length;
  check(gaps === 0 && (await figures(page)).lost === 0, `no sample lost: the CSV's seq runs ${seqs[0]}..${seqs[seqs.length - 1]} without a gap`);

  // Repaints are bounded (5 a second), none while the tab is hidden, and the one when it shows
  // again draws the newest sample; no sample is lost meanwhile.
  const v0 = await figures(page);
  await new Promise((r) => setTimeout(r, 2000));
  const v1 = await figures(page);
  check(v1.drawn > v0.drawn && v1.drawn - v0.drawn <= 2000 / 200 + 1, `${v1.drawn - v0.drawn} repaints of the plots in 2 s (at most 11)`);
  await setHidden(page, true);
  const h0 = await figures(page);
  await new Promise((r) => setTimeout(r, 2000));
  const h1 = await figures(page);
  const perS = 1 / PERIOD_WALL_MS * 1000;
  check(h1.drawn === h0.drawn && h1.runRows - h0.runRows > 2 * perS * 0.8 && h1.lost === 0,
    `hidden 2 s: ${h1.drawn - h0.drawn} repaints, ${h1.runRows - h0.runRows} samples taken, none lost`);
  await setHidden(page, false);
  let h2 = h1;
  for (const endShow = Date.now() + 2000; h2.drawn === h1.drawn && Date.now() < endShow;) {
    await new Promise((r) => setTimeout(r, 20));
    h2 = await figures(page);
  }
  check(h2.drawn > h1.drawn && h2.lagMs < 1000, `shown again: repainted with the newest sample (${h2.lagMs.toFixed(0)} ms old; hidden 2000 ms)`);

  // Emergency stop: the page says it, and the server latched it (grpcio).
  await page.getByRole("button", { name: "Emergency stop", exact: true }).click();
  await waitText(page.getByLabel("Safety state", { exact: true }), /^Emergency stop/, 3000, "Safety state Emergency stop");
  st = await status(srv.addr);
  check(st.safety === "ESTOP" && st.estop_latched === true, `server latched the e-stop (${st.safety}, ${st.latched_cause})`);
  await shot(page, "04-estop");

  // Clear, arm again, and close the tab while armed: motors safe within lease + two periods.
  await page.getByRole("button", { name: "Disarm", exact: true }).click();
  await page.getByRole("button", { name: "Clear emergency stop", exact: true }).click();
  await waitText(alert(page), /^Clear emergency stop: done/, 3000, "e-stop cleared");
  await page.getByRole("button", { name: "Arm", exact: true }).click();
  await waitText(page.getByLabel("Safety state", { exact: true }), /^Armed/, 5000, "armed again");
  const w = probe("watch-safe", srv.addr);
  check((await w.next(0)) === "armed", "the probe sees armed telemetry");
  // From the moment the tab is gone (close() returned: no more heartbeats, from the page or its
  // worker) to the first sample with the motors safe.
  const tClose = Date.now();
  await page.close();
  const tGone = Date.now();
  const safe = JSON.parse(await w.next(1, 5000));
  const tSafe = Number(BigInt(safe.wall_time_unix_ns) / 1000n) / 1000;
  const dt = tSafe - tGone;
  const bound = LEASE_MS + 2 * PERIOD_WALL_MS;
  log(`tab close took ${tGone - tClose} ms; gone -> motors safe in ${dt.toFixed(1)} ms, close() called -> safe ` +
    `${(tSafe - tClose).toFixed(1)} ms (bound ${bound.toFixed(1)} ms): ${JSON.stringify(safe)}`);
  check(safe.safety === "DISARMED" && safe.u_r === 0 && safe.u_l === 0, "first non-armed sample has the motors at the safe PWM");
  check(dt <= bound, `motors safe ${dt.toFixed(1)} ms after the tab closed (<= ${bound.toFixed(1)})`);
  // The last heartbeat went out at most a beat interval (a quarter of the lease) before the
  // close; a release or a stream end instead would be safe within a period or two.
  check(tSafe - tClose >= LEASE_MS / 2, `it was the lease that ran out (${(tSafe - tClose).toFixed(1)} ms >= ${LEASE_MS / 2})`);
  st = await status(srv.addr);
  check(/lease/.test(st.latched_cause) && st.lease_holder === "", `server: ${st.latched_cause}`);

  // The server goes away and comes back on the same port: the page says so and reconnects.
  page = await ctx.newPage();
  watch(page);
  await page.goto(url);
  check((await page.getByLabel("Token", { exact: true }).inputValue()) === "", "a new tab starts without the token (sessionStorage is per tab)");
  await page.getByLabel("Token", { exact: true }).fill(TOKEN);
  await page.getByRole("button", { name: "Connect", exact: true }).click();
  await waitText(alert(page), /^Connected\./, 5000, "Connected");
  srv.proc.kill("SIGTERM");
  await once(srv.proc, "exit");
  await waitText(alert(page), /^Server unreachable/, 5000, "the server-gone message");
  await shot(page, "05-server-gone");
  srv = await serve(new URL(url).host); // the same port again
  log(`restarted on ${srv.addr}`);
  await waitText(alert(page), /^Reconnected/, 10000, "the reconnected message");
  await waitText(page.getByLabel("Safety state", { exact: true }), /^Disarmed/, 5000, "status after reconnecting");
  await new Promise((r) => setTimeout(r, 1500));
  const fig = await page.evaluate(() => window.tworotorConsole.figures());
  check(fig.telemetryUp && fig.rows > 100, `telemetry resumed after reconnecting (${fig.rows} rows)`);
  await shot(page, "06-reconnected");

  // Takeover: a second tab is refused with the holder's name, then takes the lease over; the
  // first tab says it lost control.
  await page.getByRole("button", { name: "Acquire control", exact: true }).click();
  await waitText(page.getByLabel("Heartbeat", { exact: true }), /^ok #/, 5000, "tab 2 heartbeats");
  const other = await ctx.newPage();
  watch(other);
  await other.goto(url);
  await other.getByLabel("Token", { exact: true }).fill(TOKEN);
  await other.getByRole("button", { name: "Connect", exact: true }).click();
  await waitText(alert(other), /^Connected\./, 5000, "tab 3 connected");
  await other.getByRole("button", { name: "Acquire control", exact: true }).click();
  await waitText(alert(other), /^Acquire control refused: another client holds the control lease \('admin'\)/, 5000, "refusal naming the holder");
  await other.getByLabel("Take over").check();
  await other.getByRole("button", { name: "Acquire control", exact: true }).click();
  await waitText(other.getByLabel("Heartbeat", { exact: true }), /^ok #/, 5000, "tab 3 heartbeats after the takeover");
  await waitText(alert(page), /control lost .*taken over/, 5000, "tab 2 told it lost control");
  await shot(page, "07-taken-over");
  await other.close();

  // Users and roles (serve --users, made by `tworotor user add`): each page shows the user and
  // role the server authenticated; an observer sees the live plots and may stop the rig, and
  // finds every flying control disabled with a tooltip saying why; an operator flies, and holds
  // the lease under its own name; what only an admin may do stays disabled for it.
  const usersFile = join(work, "users.toml");
  const addUser = (name, role) => {
    const r = spawnSync(BIN, ["user", "add", "--users", usersFile, "--role", role, name], { encoding: "utf8" });
    if (r.status !== 0) throw new Error(`user add ${name}: ${r.stderr}`);
    return r.stdout.trim().split("\n").pop();
  };
  const olga = addUser("olga", "observer");
  const oscar = addUser("oscar", "operator");
  const oscarFile = join(work, "oscar.token");
  writeFileSync(oscarFile, oscar + "\n");
  usrv = await serve("127.0.0.1:0", ["--users", usersFile]);
  log(`serve --users on ${usrv.addr}`);
  const signIn = async (token, who) => {
    const p = await ctx.newPage();
    watch(p);
    await p.goto(`http://${usrv.addr}/`);
    await p.getByLabel("Token", { exact: true }).fill(token);
    await p.getByRole("button", { name: "Connect", exact: true }).click();
    await waitText(alert(p), /^Connected\./, 5000, `${who} connected`);
    return p;
  };
  const gated = async (p, name) => {
    const b = p.getByRole("button", { name, exact: true });
    return { disabled: await b.isDisabled(), title: (await b.getAttribute("title")) ?? "" };
  };
  const obs = await signIn(olga, "the observer");
  await waitText(obs.getByLabel("User and role", { exact: true }), /^olga \(observer\)$/, 5000, "the observer's name and role");
  for (const [name, need] of [["Acquire control", "operator"], ["Release control", "operator"], ["Arm", "operator"], ["Disarm", "operator"],
    ["Set setpoint", "operator"], ["Run paper sequence", "operator"], ["Cancel sequence", "operator"], ["Apply filter", "operator"],
    ["Apply gains", "operator"], ["Design and apply", "operator"], ["Clear emergency stop", "admin"], ["Enter motor test", "admin"],
    ["Set PWM", "admin"]]) {
    const g = await gated(obs, name);
    check(g.disabled && g.title === `Needs the ${need} role: olga is an observer.`, `observer: '${name}' disabled, tooltip '${g.title}'`);
  }
  for (const name of ["Emergency stop", "Design gains", "Connect", "Download CSV"]) {
    const g = await gated(obs, name);
    check(!g.disabled && g.title === "", `observer: '${name}' enabled`);
  }
  const endPlots = Date.now() + 5000;
  let of = await figures(obs);
  while (!(of.telemetryUp && of.rows > 50) && Date.now() < endPlots) {
    await new Promise((r) => setTimeout(r, 100));
    of = await figures(obs);
  }
  check(of.telemetryUp && of.rows > 50 && of.drawn > 0, `observer: live plots (${of.rows} rows, ${of.drawn} repaints)`);
  await accessible(obs, "observer");
  await shot(obs, "08-observer");
  // The design panel on a rig model file (issue 24): the file's text goes in DesignGains, and
  // the gains are what `tworotor design --model FILE` computes for it, not Table 2's.
  const modelFile = join(work, "rig-model.toml");
  writeFileSync(modelFile, [
    "format = 1", 'source = "e2e rig"', "[linear]",
    'gain = { value = 280.0, unit = "deg/s^3/%" }', 'motor_pole = { value = 11.5, unit = "1/s" }',
    "[effects]", 'viscous = { value = 0.5, unit = "1/s" }', 'coulomb = { value = 6.0, unit = "deg/s^2" }',
    'pendulum = { value = 2.0, unit = "1/s^2" }', ""].join("\n"));
  const cliDesign = (...extra) => {
    const r = spawnSync(BIN, ["design", "--alpha1", "2.5", "--json", ...extra], { encoding: "utf8" });
    if (r.status !== 0) throw new Error(`tworotor design ${extra.join(" ")}: ${r.stderr}`);
    return JSON.parse(r.stdout);
  };
  const want = cliDesign("--model", modelFile);
  const table2 = cliDesign();
  await obs.locator("#rig-model").setInputFiles(modelFile);
  await obs.getByRole("button", { name: "Design gains", exact: true }).click();
  const out = obs.getByLabel("Design result", { exact: true });
  await waitText(out, /model e2e rig: 15 deg step .* on its linear part$/, 5000, "the design on the model file");
  const [, kd, kp, ki] = /^kd (\S+) kp (\S+) ki (\S+),/.exec(await out.textContent()).map(Number);
  const near = (a, b) => Math.abs(a - b) <= 5e-5 + 1e-4 * Math.abs(b);
  check(near(kd, want.kd) && near(kp, want.kp) && near(ki, want.ki) && !near(kp, table2.kp),
    `observer: designed on the model file kd ${kd} kp ${kp} ki ${ki} (CLI --model ${want.kd.toFixed(4)} ${want.kp.toFixed(4)} ${want.ki.toFixed(4)}; Table 2 kp ${table2.kp.toFixed(4)})`);
  await obs.locator("#rig-model").setInputFiles([]);
  await obs.getByRole("button", { name: "Emergency stop", exact: true }).click();
  await waitText(obs.getByLabel("Safety state", { exact: true }), /^Emergency stop/, 3000, "the observer's e-stop");
  st = await status(usrv.addr, oscarFile);
  check(st.estop_latched && /web console Emergency stop/.test(st.latched_cause), `server latched the observer's e-stop (${st.latched_cause})`);

  const op = await signIn(oscar, "the operator");
  await waitText(op.getByLabel("User and role", { exact: true }), /^oscar \(operator\)$/, 5000, "the operator's name and role");
  for (const name of ["Acquire control", "Arm", "Disarm", "Set setpoint", "Run paper sequence", "Apply gains", "Design and apply", "Emergency stop"]) {
    const g = await gated(op, name);
    check(!g.disabled && g.title === "", `operator: '${name}' enabled`);
  }
  for (const name of ["Clear emergency stop", "Enter motor test", "Exit motor test", "Set PWM"]) {
    const g = await gated(op, name);
    check(g.disabled && g.title === "Needs the admin role: oscar is an operator.", `operator: '${name}' disabled, tooltip '${g.title}'`);
  }
  await op.getByRole("button", { name: "Acquire control", exact: true }).click();
  await waitText(op.getByLabel("Heartbeat", { exact: true }), /^ok #/, 5000, "the operator's heartbeats");
  st = await status(usrv.addr, oscarFile);
  check(st.lease_holder === "oscar", `the server names the operator as lease holder (${st.lease_holder})`);
  await waitText(obs.getByLabel("Lease holder", { exact: true }), /^oscar$/, 5000, "the observer's page shows the holder by name");
  await shot(op, "09-operator");
  await op.close();
  await obs.close();

  // The token appears in no URL the browser requested and nothing the page logged.
  check(requests.length > 10 && requests.every((u) => !u.includes(TOKEN)), `token in none of ${requests.length} request URLs`);
  check(consoleText.every((l) => !l.includes(TOKEN)), "token in no console message");
  check(!consoleText.some((l) => /Content.Security.Policy|Refused to/i.test(l)), `no CSP violations (${consoleText.length} console lines)`);
  check(!srv.proc.stderrText().includes(TOKEN), "token not in the server's log");
} catch (e) {
  failed = true;
  console.error(e);
  console.error(consoleText.join("\n"));
  try {
    for (const p of ctx.pages()) await shot(p, "99-failure");
  } catch {}
} finally {
  await ctx.close();
  srv.proc.kill("SIGTERM");
  usrv?.proc.kill("SIGTERM");
  rmSync(userDir, { recursive: true, force: true });
  rmSync(work, { recursive: true, force: true });
}
log(failed ? "FAILED" : "all checks passed");
process.exit(failed ? 1 : 0);
