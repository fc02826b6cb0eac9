// The console page: wires the controls to the gRPC-Web clients, keeps the lease alive, streams
// telemetry into fixed rings, and repaints the plots and readouts at a bounded rate (redraw.ts).
import "uplot/dist/uPlot.min.css";
import "./style.css";
import { createClient, type Client, type Interceptor, type Transport } from "@connectrpc/connect";
import { createGrpcWebTransport } from "@connectrpc/connect-web";
import { Session } from "./gen/tworotor/v1/session_pb";
import type { Status } from "./gen/tworotor/v1/session_pb";
import type { FilterConfig } from "./gen/tworotor/v1/estimator_pb";
import type { Gains } from "./gen/tworotor/v1/controller_pb";
import { Attitude } from "./gen/tworotor/v1/attitude_pb";
import type { StepSummary } from "./gen/tworotor/v1/attitude_pb";
import { Estimator } from "./gen/tworotor/v1/estimator_pb";
import { Controller } from "./gen/tworotor/v1/controller_pb";
import { Motors, Motor } from "./gen/tworotor/v1/motors_pb";
import type { MotorStates } from "./gen/tworotor/v1/motors_pb";
import { Telemetry } from "./gen/tworotor/v1/telemetry_pb";
import type { TelemetrySample } from "./gen/tworotor/v1/telemetry_pb";
import { Structure, FilterKind } from "./gen/tworotor/v1/common_pb";
import { Ring, COLUMNS, capacityFor, fillRow } from "./ring";
import { toCsv } from "./csv";
import { describe, connectFailure, sequenceEnd, type Failure } from "./messages";
import { safetyText } from "./safety";
import { parseSteps, checkSetpoint, fmt } from "./steps";
import type { Report, Start } from "./heartbeat.worker";
import { Plots, P, plotRow, plotWindow } from "./plots";
import { Redraw } from "./redraw";
import { Readouts } from "./readouts";
import { applyIdentity } from "./identity";

const WINDOW_S = 20; // rig seconds on the plots
const RUN_ROWS = 60_000; // the CSV's run: 10 rig minutes at 100 Hz, then the oldest rows go
const TOKEN_KEY = "tworotor.token";
// At most five repaints a second: each is a frame the browser composites, a millisecond or more
// of CPU under software rendering whatever it shows, and the console's budget is 15 % of a core
// on a loaded machine (BENCHMARKS.md: 10, 8 and 5 Hz measured); the newest plotted sample is
// still a few tens of ms old when drawn, since a sample after a quiet interval is drawn at once.
const REDRAW_MS = 200;
// The angle and plot-lag numbers change in every repaint; written twice a second they stay
// readable, and a repaint without a text change skips the page's layout and paint.
const NUMBERS_MS = 500;
// Status once a second; a change of the safety state seen in the telemetry asks at once.
const STATUS_MS = 1000;

const $ = <T extends HTMLElement>(id: string): T => {
  const e = document.getElementById(id);
  if (!e) throw new Error(`missing #${id}`);
  return e as T;
};

type Clients = {
  transport: Transport;
  session: Client<typeof Session>;
  attitude: Client<typeof Attitude>;
  estimator: Client<typeof Estimator>;
  controller: Client<typeof Controller>;
  motors: Client<typeof Motors>;
  telemetry: Client<typeof Telemetry>;
};

const state = {
  clients: null as Clients | null,
  generation: 0, // bumps on every Connect: old loops stop
  envelope: 30,
  ts: 0.01,
  lease: null as { id: string; timeoutMs: number } | null,
  beats: 0,
  plot: plotWindow(capacityFor(WINDOW_S, 0.01)),
  run: new Ring(RUN_ROWS),
  row: new Float64Array(COLUMNS.length),
  plotRow: new Float64Array(Object.keys(P).length),
  lastWallMs: NaN,
  lagMs: NaN,
  drawn: 0,
  lost: 0, // samples missing between consecutive seq numbers received
  refit: true, // the plots' boxes changed size
  numbersWrittenAt: -Infinity, // when the angle and lag numbers were last written
  numbersAt: NaN, // the wall time of the sample they show
  statusSafety: -1, // the safety state of the last Status
  wakeStatus: null as (() => void) | null,
  telemetryUp: false,
  newestSub: 0,
  lastSeq: -1,
  sequence: null as AbortController | null,
};

function say(text: string, kind: Failure["kind"] | "ok" = "ok"): void {
  const m = $("message");
  m.textContent = text;
  m.dataset.kind = kind;
}

function fail(action: string, e: unknown): Failure {
  const f = describe(action, e);
  say(f.text, f.kind);
  if (f.kind === "lease") dropLease(f.text);
  return f;
}

function makeClients(token: string): Clients {
  const auth: Interceptor = (next) => (req) => {
    if (token) req.header.set("authorization", `Bearer ${token}`);
    if (state.lease) req.header.set("tworotor-lease", state.lease.id);
    return next(req);
  };
  const transport = createGrpcWebTransport({
    baseUrl: window.location.origin,
    useBinaryFormat: true,
    interceptors: [auth],
  });
  return {
    transport,
    session: createClient(Session, transport),
    attitude: createClient(Attitude, transport),
    estimator: createClient(Estimator, transport),
    controller: createClient(Controller, transport),
    motors: createClient(Motors, transport),
    telemetry: createClient(Telemetry, transport),
  };
}

const sleep = (ms: number) => new Promise((r) => setTimeout(r, ms));

async function connect(): Promise<void> {
  const token = $<HTMLInputElement>("token").value.trim();
  sessionStorage.setItem(TOKEN_KEY, token);
  const gen = ++state.generation;
  state.lastSeq = -1;
  dropLease("");
  state.clients = makeClients(token);
  show("conn", "connecting…");
  try {
    const st = await state.clients.session.getStatus({}, { timeoutMs: 3000 });
    showStatus(st);
    say("Connected.");
    void fillForms(gen, st);
    void showIdentity(gen);
  } catch (e) {
    const f = connectFailure(e, token);
    say(f.text, f.kind);
    show("conn", f.kind === "token" ? (token ? "wrong token" : "no token") : "unreachable");
    applyIdentity(document, $("who"), null);
    if (f.kind === "token") return; // retrying a wrong token would only repeat the refusal
  }
  void statusLoop(gen);
  subscribe(gen);
}

/** The user and role the server sees, and the controls that role may not use (identity.ts). */
async function showIdentity(gen: number): Promise<void> {
  const c = state.clients;
  if (!c) return;
  try {
    const id = await c.session.whoAmI({}, { timeoutMs: 3000 });
    if (gen === state.generation) applyIdentity(document, $("who"), id);
  } catch {
    // A server without WhoAmI: every control stays enabled and the server judges each call.
    if (gen === state.generation) applyIdentity(document, $("who"), null);
  }
}

/** Writes a readout in the next repaint (readouts.ts). */
function show(id: string, text: string): void {
  readouts.text($(id), text);
}

function showStatus(st: Status): void {
  state.envelope = st.envelopeDeg;
  state.statusSafety = st.safety;
  if (st.loopPeriodS > 0 && st.loopPeriodS !== state.ts) {
    state.ts = st.loopPeriodS;
    state.plot = plotWindow(capacityFor(WINDOW_S, state.ts));
  }
  show("conn", "connected");
  show("safety", safetyText(st.safety, st.latchedCause));
  readouts.data($("safety"), "state", String(st.safety));
  show("holder", st.leaseHolder || "none");
  show("envelope", String(st.envelopeDeg));
  show("period", (st.loopPeriodS * 1000).toFixed(1));
  show("overruns", String(st.overruns));
  const l = st.link;
  show("link", l
    ? `${l.connected ? "up" : `down (${l.downCause})`}, RTT ${l.rttLastUs.toFixed(0)} us ` +
      `(median ${l.rttP50Us.toFixed(0)}, max ${l.rttMaxUs.toFixed(0)}), frames tx ${l.framesTx} ` +
      `rx ${l.framesRx} lost ${l.framesLost}, corrupt ${l.corruptFrames}, timeouts ${l.timeouts}, ` +
      `not armed ${l.notArmedFrames}, latency up ${l.uplinkLatencyUs.toFixed(0)} ` +
      `down ${l.downlinkLatencyUs.toFixed(0)} us, MCU period ${l.mcuPeriodUs.toFixed(0)} us ` +
      `(jitter ${l.mcuPeriodJitterUs.toFixed(0)}), ` +
      `reconnects ${l.reconnects}, MCU ${l.mcuState || "?"} ${l.firmware}`
    : `no serial link (rig: ${st.rig})`);
}

/** The setpoint, gain and filter fields as the server has them, after a (re)connect. */
async function fillForms(gen: number, st: Status): Promise<void> {
  const c = state.clients;
  if (!c) return;
  try {
    const [g, f] = await Promise.all([
      c.controller.getGains({}, { timeoutMs: 3000 }),
      c.estimator.getFilter({}, { timeoutMs: 3000 }),
    ]);
    if (gen !== state.generation) return;
    $<HTMLInputElement>("setpoint").value = String(st.thetaRefDeg);
    showGains(g);
    showFilter(f);
  } catch (e) {
    if (gen === state.generation) fail("Read the gains and filter", e);
  }
}

function showGains(g: Gains): void {
  $<HTMLInputElement>("kd").value = String(g.kd);
  $<HTMLInputElement>("kp").value = String(g.kp);
  $<HTMLInputElement>("ki").value = String(g.ki);
  $<HTMLSelectElement>("structure").value = String(g.structure);
}

function showFilter(f: FilterConfig): void {
  $<HTMLSelectElement>("filter").value = String(f.kind);
  const field = (id: string, v: number | undefined) => ($<HTMLInputElement>(id).value = v === undefined ? "" : String(v));
  field("a_c", f.aC);
  field("q", f.q);
  field("r_a", f.rA);
  field("r_g", f.rG);
  field("q_bias", f.qBias);
}

/** Status once a second, or at once when woken; when the server goes away, says so and keeps
 *  trying. */
async function statusLoop(gen: number): Promise<void> {
  let down = false;
  while (gen === state.generation && state.clients) {
    try {
      const st = await state.clients.session.getStatus({}, { timeoutMs: 2000 });
      showStatus(st);
      if (down) {
        say("Reconnected to the server.");
        void fillForms(gen, st); // a restarted server has its defaults again
      }
      down = false;
    } catch (e) {
      const f = describe("Status", e);
      if (f.kind === "token") {
        fail("Status", e);
        show("conn", "wrong token");
        return;
      }
      if (!down) say(f.text, f.kind);
      down = true;
      show("conn", "unreachable, retrying");
      if (state.lease) dropLease("");
    }
    await new Promise<void>((r) => {
      const t = setTimeout(r, STATUS_MS);
      state.wakeStatus = down
        ? null
        : () => {
            clearTimeout(t);
            r();
          };
    });
    state.wakeStatus = null;
  }
}

function pushSample(s: TelemetrySample): void {
  const r = state.row;
  const t = s.tS;
  if (state.plot.length > 0 && t < state.plot.last(P.t)) {
    state.plot.clear(); // the server restarted: a new time line
    state.run.clear();
  }
  const wallMs = Number(s.wallTimeUnixNs / 1000n) / 1000;
  fillRow(s, r);
  state.plot.push(plotRow(s, wallMs, state.plotRow));
  state.run.push(r);
  redraw.request();
  // The loop changed the safety state (a lease ran out, another client armed): the status
  // readouts and the latched cause follow now rather than within the second.
  if (s.safety !== state.statusSafety) state.wakeStatus?.();
}

// A telemetry stream is handed over to a fresh one every ROTATE samples: a long-lived stream
// read through connect-web's async iterators retains memory per message (measured: about
// 130 bytes a sample in Chromium, freed when the call ends; BENCHMARKS.md). The new stream starts
// before the old one stops and samples are taken once by seq, so the plots have no gap.
const ROTATE = 10_000;
let subCounter = 0;

function subscribe(gen: number): void {
  const c = state.clients;
  if (!c || gen !== state.generation) return;
  const id = ++subCounter;
  const ac = new AbortController();
  let n = 0;
  void (async () => {
    try {
      for await (const s of c.telemetry.subscribe({ rateHz: 0 }, { signal: ac.signal })) {
        if (gen !== state.generation) return ac.abort();
        if (n++ === 0) state.newestSub = id;
        else if (state.newestSub !== id) return ac.abort(); // a newer stream took over
        state.telemetryUp = true;
        const seq = Number(s.seq);
        if (seq + 1000 < state.lastSeq) state.lastSeq = -1; // the server restarted
        if (seq > state.lastSeq) {
          if (state.lastSeq >= 0) state.lost += seq - state.lastSeq - 1;
          state.lastSeq = seq;
          pushSample(s);
        }
        if (n === ROTATE) subscribe(gen);
      }
    } catch (e) {
      if (ac.signal.aborted) return;
      if (describe("Telemetry", e).kind === "token") return;
    }
    if (n > 0 && state.newestSub !== id) return; // superseded
    state.telemetryUp = false;
    await sleep(1000);
    subscribe(gen);
  })();
}

function dropLease(why: string): void {
  if (state.lease) heart.postMessage(null);
  state.lease = null;
  show("heartbeat", why || "not holding control");
}

async function acquire(): Promise<void> {
  const c = state.clients;
  if (!c) return say("Connect first.", "refused");
  const takeover = $<HTMLInputElement>("takeover").checked;
  try {
    state.lease = null;
    const l = await c.session.acquireControl({ clientName: "web console", takeover });
    state.lease = { id: l.leaseId, timeoutMs: l.leaseTimeoutMs };
    state.beats = 0;
    say(`Control acquired (lease timeout ${l.leaseTimeoutMs} ms).`);
    startHeartbeat(l.leaseId, l.leaseTimeoutMs, l.heartbeatIntervalMs);
  } catch (e) {
    fail("Acquire control", e);
  }
}

// The heartbeat runs in a worker (see heartbeat.worker.ts); the page shows what it reports.
const heart = new Worker(new URL("./heartbeat.worker.ts", import.meta.url), { type: "module" });
heart.onmessage = (e: MessageEvent<Report>) => {
  const r = e.data;
  if (state.lease?.id !== r.leaseId) return;
  if ("error" in r) {
    say(r.error, "lease");
    dropLease(r.error);
    return;
  }
  state.beats = r.beats;
  show("heartbeat", `ok #${r.beats}, ${r.remainingMs} ms left`);
};

function startHeartbeat(id: string, timeoutMs: number, intervalMs: number): void {
  const token = $<HTMLInputElement>("token").value.trim();
  heart.postMessage({ baseUrl: window.location.origin, token, leaseId: id, timeoutMs, intervalMs } satisfies Start);
}

async function release(): Promise<void> {
  const c = state.clients;
  if (!c || !state.lease) return say("Not holding control.", "refused");
  const id = state.lease.id;
  try {
    await c.session.releaseControl({ leaseId: id });
    dropLease("");
    say("Control released.");
  } catch (e) {
    fail("Release control", e);
  }
}

/** Runs one command; the server's refusal is shown in words. */
async function cmd<T>(action: string, f: (c: Clients) => Promise<T>): Promise<T | undefined> {
  const c = state.clients;
  if (!c) {
    say(`${action}: connect first.`, "refused");
    return undefined;
  }
  try {
    const r = await f(c);
    say(`${action}: done.`);
    return r;
  } catch (e) {
    fail(action, e);
    return undefined;
  }
}

function num(id: string): number | undefined {
  const v = $<HTMLInputElement>(id).value.trim();
  return v === "" ? undefined : Number(v);
}

async function runSequence(paper: boolean): Promise<void> {
  const c = state.clients;
  if (!c) return say("Connect first.", "refused");
  let steps: { thetaRefDeg: number; holdS: number }[] = [];
  if (!paper) {
    try {
      steps = parseSteps($<HTMLInputElement>("steps").value, state.envelope);
    } catch (e) {
      return say(`Custom steps refused: ${(e as Error).message}`, "refused");
    }
  }
  // The paper's steps are the server's (Attitude.GetPaperSteps), not a copy of them here.
  let total = steps.length;
  if (paper) {
    try {
      total = (await c.attitude.getPaperSteps({})).steps.length;
    } catch (e) {
      fail("Run paper sequence", e);
      return;
    }
  }
  const rows = $("step-rows");
  rows.replaceChildren();
  state.run.clear();
  state.sequence?.abort();
  const ac = new AbortController();
  state.sequence = ac;
  const name = paper ? "Run paper sequence" : "Run custom steps";
  say(`${name}: running…`);
  try {
    for await (const p of c.attitude.runSequence(
      { paper, steps, progressRateHz: 20 },
      { signal: ac.signal },
    )) {
      readouts.value($<HTMLProgressElement>("progress"), Math.min(1, (p.step + (p.done ? 1 : 0)) / total));
      show("progress-text", `step ${p.step + 1} of ${total}, t ${p.tS.toFixed(1)} s, ref ${p.thetaRefDeg.toFixed(1)} deg`);
      if (p.summary) rows.append(summaryRow(p.summary));
      if (p.done) {
        readouts.value($<HTMLProgressElement>("progress"), 1);
        say(`${name}: finished.`);
      }
    }
  } catch (e) {
    if (!ac.signal.aborted) {
      const f = sequenceEnd(name, e);
      say(f.text, f.kind);
    }
  } finally {
    if (state.sequence === ac) state.sequence = null;
  }
}

function summaryRow(s: StepSummary): HTMLTableRowElement {
  const tr = document.createElement("tr");
  for (const v of [
    String(s.step + 1),
    fmt(s.fromDeg, 1),
    fmt(s.toDeg, 1),
    fmt(s.overshootPct, 1),
    fmt(s.settlingTimeS, 2, true),
    fmt(s.steadyStateErrorDeg, 3),
    fmt(s.iae, 3),
  ]) {
    const td = document.createElement("td");
    td.textContent = v;
    tr.append(td);
  }
  return tr;
}

function showMotors(m: MotorStates | undefined): void {
  if (!m) return;
  $("motor-out").textContent = m.motors
    .map((s) => `${s.motor === Motor.RIGHT ? "R" : "L"} ${s.pwmCommand.toFixed(1)}→${s.pwmTarget.toFixed(1)}`)
    .join(", ") + ` (slew ${m.slewRatePwmPerS} PWM/s)`;
}

function downloadCsv(): void {
  const blob = new Blob([toCsv(state.run)], { type: "text/csv" });
  const a = document.createElement("a");
  a.href = URL.createObjectURL(blob);
  a.download = `tworotor-run-${new Date().toISOString().replace(/[:.]/g, "-")}.csv`;
  a.click();
  setTimeout(() => URL.revokeObjectURL(a.href), 10_000);
}

// The repaint: readouts, then the plots if a sample came in or their boxes changed size.
function paint(): void {
  readouts.flush();
  let resized = false;
  if (state.refit) {
    state.refit = false;
    resized = plots.fit();
  }
  const w = state.plot;
  const fresh = w.length > 0 && w.last(P.wallMs) !== state.lastWallMs;
  if (fresh || resized) plots.draw(w);
  if (fresh) {
    state.lastWallMs = w.last(P.wallMs);
    state.lagMs = Date.now() - state.lastWallMs;
    state.drawn++;
  }
  if (w.length > 0 && state.lastWallMs !== state.numbersAt) {
    const now = performance.now();
    if (now - state.numbersWrittenAt >= NUMBERS_MS) {
      state.numbersWrittenAt = now;
      state.numbersAt = state.lastWallMs;
      $("angle").textContent = w.last(P.theta).toFixed(2);
      $("lag").textContent = state.lagMs.toFixed(0);
    } else redraw.request(); // the newest numbers are written in a later repaint
  }
}

const redraw = new Redraw(paint, REDRAW_MS, {
  now: () => performance.now(),
  later: (f, ms) => void setTimeout(f, ms),
  hidden: () => document.visibilityState === "hidden",
});
const readouts = new Readouts(() => redraw.request());
const plots = new Plots({ angle: $("plot-angle"), motors: $("plot-motors"), error: $("plot-error") });
document.addEventListener("visibilitychange", () => redraw.visibilityChanged());
new ResizeObserver(() => {
  state.refit = true;
  redraw.request();
}).observe($("plot-angle"));

// The test and benchmark hook: read-only figures of what is on the plots.
declare global {
  interface Window {
    tworotorConsole: unknown;
  }
}
window.tworotorConsole = {
  plotted: () => ({
    t: Array.from(state.plot.column(P.t)),
    thetaRef: Array.from(state.plot.column(P.thetaRef)),
    theta: Array.from(state.plot.column(P.theta)),
    safety: Array.from(state.plot.column(P.safety)),
  }),
  figures: () => ({
    lagMs: state.lagMs,
    drawn: state.drawn,
    repaints: redraw.count,
    lost: state.lost,
    rows: state.plot.length,
    capacity: state.plot.capacity,
    runRows: state.run.length,
    beats: state.beats,
    holding: state.lease !== null,
    telemetryUp: state.telemetryUp,
    subscriptions: subCounter,
  }),
};

// Wiring.
const on = (id: string, f: () => unknown) => $(id).addEventListener("click", () => void f());
$<HTMLInputElement>("token").value = sessionStorage.getItem(TOKEN_KEY) ?? "";
$<HTMLInputElement>("token").addEventListener("keydown", (e) => {
  if (e.key === "Enter") void connect();
});
on("connect", connect);
on("acquire", acquire);
on("release", release);
on("estop", () =>
  cmd("Emergency stop", (c) => c.session.emergencyStop({ reason: "web console Emergency stop" })).then(
    (st) => st && showStatus(st),
  ),
);
on("arm", () => cmd("Arm", (c) => c.session.arm({})).then((st) => st && showStatus(st)));
on("disarm", () => cmd("Disarm", (c) => c.session.disarm({})).then((st) => st && showStatus(st)));
on("clear-estop", () =>
  cmd("Clear emergency stop", (c) => c.session.clearEmergencyStop({})).then((st) => st && showStatus(st)),
);
on("set", () => {
  let deg: number;
  try {
    deg = checkSetpoint(Number($<HTMLInputElement>("setpoint").value), state.envelope);
  } catch (e) {
    return say(`Set setpoint refused: ${(e as Error).message}`, "refused");
  }
  return cmd("Set setpoint", (c) => c.attitude.setSetpoint({ thetaRefDeg: deg, ttlMs: 0 }));
});
on("paper", () => runSequence(true));
on("run-custom", () => runSequence(false));
on("cancel", () => cmd("Cancel sequence", (c) => c.attitude.cancelSequence({})));
on("csv", downloadCsv);
on("apply-filter", () =>
  cmd("Apply filter", (c) =>
    c.estimator.setFilter({
      kind: Number($<HTMLSelectElement>("filter").value) as FilterKind,
      aC: num("a_c"),
      q: num("q"),
      rA: num("r_a"),
      rG: num("r_g"),
      qBias: num("q_bias"),
    }),
  ).then((f) => f && showFilter(f)), // the fields left empty show the defaults the server took
);
on("apply-gains", () =>
  cmd("Apply gains", (c) =>
    c.controller.setGains({
      kd: num("kd") ?? NaN,
      kp: num("kp") ?? NaN,
      ki: num("ki") ?? NaN,
      structure: Number($<HTMLSelectElement>("structure").value) as Structure,
    }),
  ).then((g) => g && showGains(g)),
);
// The rig model file chosen for the design (its text goes in DesignRequest.model_toml; the
// server parses and checks it), or none: the server's own model.
const modelText = async (): Promise<string | undefined> => {
  const f = $<HTMLInputElement>("rig-model").files?.[0];
  return f ? await f.text() : undefined;
};
const design = async (apply: boolean) => {
  const modelToml = await modelText();
  return cmd(apply ? "Design and apply" : "Design gains", (c) =>
    c.controller.designGains({
      alpha1: num("alpha1") ?? NaN,
      tau: num("tau"),
      apply,
      structure: Number($<HTMLSelectElement>("structure").value) as Structure,
      modelToml,
    }),
  ).then((d) => {
    if (!d?.gains) return;
    $<HTMLInputElement>("kd").value = String(d.gains.kd);
    $<HTMLInputElement>("kp").value = String(d.gains.kp);
    $<HTMLInputElement>("ki").value = String(d.gains.ki);
    $("design-out").textContent =
      `kd ${d.gains.kd.toFixed(4)} kp ${d.gains.kp.toFixed(4)} ki ${d.gains.ki.toFixed(4)}, tau ` +
      `${d.tau.toFixed(3)} s, ${d.stable ? "stable" : "UNSTABLE"}, overshoot ` +
      `${d.overshootPiDPct.toFixed(1)} %${d.applied ? ", applied" : ""}; model ${d.modelSource}` +
      (Number.isFinite(d.overshootModelPct)
        ? `: 15 deg step ${d.overshootModelPct.toFixed(1)} % on the model, ` +
          `${d.overshootLinearPct.toFixed(1)} % on its linear part`
        : "");
  });
};
on("design", () => design(false));
on("design-apply", () => design(true));
on("enter-test", () => cmd("Enter motor test", (c) => c.motors.enterTestMode({})).then(showMotors));
on("exit-test", () => cmd("Exit motor test", (c) => c.motors.exitTestMode({})).then(showMotors));
on("set-pwm", () =>
  cmd("Set PWM", (c) =>
    c.motors.setMotorPwm({
      motor: Number($<HTMLSelectElement>("motor").value) as Motor,
      pwm: num("pwm") ?? NaN,
      ttlMs: num("ttl") ?? 0,
    }),
  ).then(showMotors),
);


