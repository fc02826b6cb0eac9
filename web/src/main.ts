// The console page: wires the controls to the gRPC-Web clients, keeps the lease alive, streams
// telemetry into fixed rings, and redraws the plots once per animation frame.
import "uplot/dist/uPlot.min.css";
import "./style.css";
import uPlot from "uplot";
import { createClient, type Client, type Interceptor, type Transport } from "@connectrpc/connect";
import { createGrpcWebTransport } from "@connectrpc/connect-web";
import { Session } from "./gen/tworotor/v1/session_pb";
import type { Status } from "./gen/tworotor/v1/session_pb";
import { Attitude } from "./gen/tworotor/v1/attitude_pb";
import type { StepSummary } from "./gen/tworotor/v1/attitude_pb";
import { Estimator } from "./gen/tworotor/v1/estimator_pb";
import { Controller } from "./gen/tworotor/v1/controller_pb";
import { Motors, Motor } from "./gen/tworotor/v1/motors_pb";
import type { MotorStates } from "./gen/tworotor/v1/motors_pb";
import { Telemetry } from "./gen/tworotor/v1/telemetry_pb";
import type { TelemetrySample } from "./gen/tworotor/v1/telemetry_pb";
import { Structure, FilterKind } from "./gen/tworotor/v1/common_pb";
import { Ring, COL, COLUMNS, capacityFor } from "./ring";
import { toCsv } from "./csv";
import { describe, sequenceEnd, type Failure } from "./messages";
import { safetyText } from "./safety";
import { parseSteps, checkSetpoint, fmt } from "./steps";
import type { Report, Start } from "./heartbeat.worker";

const WINDOW_S = 20; // rig seconds on the plots
const RUN_ROWS = 60_000; // the CSV's run: 10 rig minutes at 100 Hz, then the oldest rows go
const TOKEN_KEY = "tworotor.token";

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
  plot: new Ring(capacityFor(WINDOW_S, 0.01)),
  run: new Ring(RUN_ROWS),
  row: new Float64Array(COLUMNS.length),
  lastWallMs: NaN,
  lagMs: NaN,
  drawn: 0,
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
  $("conn").textContent = "connecting…";
  try {
    const st = await state.clients.session.getStatus({}, { timeoutMs: 3000 });
    showStatus(st);
    say("Connected.");
  } catch (e) {
    const f = fail("Connect", e);
    $("conn").textContent = f.kind === "token" ? "wrong token" : "unreachable";
    if (f.kind === "token") return; // retrying a wrong token would only repeat the refusal
  }
  void statusLoop(gen);
  subscribe(gen);
}

function showStatus(st: Status): void {
  state.envelope = st.envelopeDeg;
  if (st.loopPeriodS > 0 && st.loopPeriodS !== state.ts) {
    state.ts = st.loopPeriodS;
    state.plot = new Ring(capacityFor(WINDOW_S, state.ts));
  }
  $("conn").textContent = "connected";
  $("safety").textContent = safetyText(st.safety, st.latchedCause);
  $("safety").dataset.state = String(st.safety);
  $("holder").textContent = st.leaseHolder || "none";
  $("envelope").textContent = String(st.envelopeDeg);
  $("period").textContent = (st.loopPeriodS * 1000).toFixed(1);
  $("overruns").textContent = String(st.overruns);
  const l = st.link;
  $("link").textContent = l
    ? `${l.connected ? "up" : `down (${l.downCause})`}, RTT ${l.rttLastUs.toFixed(0)} us ` +
      `(median ${l.rttP50Us.toFixed(0)}, max ${l.rttMaxUs.toFixed(0)}), frames tx ${l.framesTx} ` +
      `rx ${l.framesRx} lost ${l.framesLost}, corrupt ${l.corruptFrames}, timeouts ${l.timeouts}, ` +
      `not armed ${l.notArmedFrames}, latency up ${l.uplinkLatencyUs.toFixed(0)} ` +
      `down ${l.downlinkLatencyUs.toFixed(0)} us, MCU period ${l.mcuPeriodUs.toFixed(0)} us ` +
      `(jitter ${l.mcuPeriodJitterUs.toFixed(0)}), ` +
      `reconnects ${l.reconnects}, MCU ${l.mcuState || "?"} ${l.firmware}`
    : "no serial link (simulated rig)";
}

/** Status four times a second; when the server goes away, says so and keeps trying. */
async function statusLoop(gen: number): Promise<void> {
  let down = false;
  while (gen === state.generation && state.clients) {
    try {
      const st = await state.clients.session.getStatus({}, { timeoutMs: 2000 });
      showStatus(st);
      if (down) say("Reconnected to the server.");
      down = false;
    } catch (e) {
      const f = describe("Status", e);
      if (f.kind === "token") {
        fail("Status", e);
        $("conn").textContent = "wrong token";
        return;
      }
      if (!down) say(f.text, f.kind);
      down = true;
      $("conn").textContent = "unreachable, retrying";
      if (state.lease) dropLease("");
    }
    await sleep(down ? 1000 : 250);
  }
}

function pushSample(s: TelemetrySample): void {
  const r = state.row;
  const t = s.tS;
  if (state.plot.length > 0 && t < state.plot.last(COL.t_s)) {
    state.plot.clear(); // the server restarted: a new time line
    state.run.clear();
  }
  r[COL.t_s] = t;
  r[COL.seq] = Number(s.seq);
  r[COL.wall_ms] = Number(s.wallTimeUnixNs / 1000n) / 1000;
  r[COL.theta_ref_deg] = s.thetaRefDeg;
  r[COL.theta_deg] = s.thetaDeg;
  r[COL.theta_hat_deg] = s.thetaHatDeg;
  r[COL.u_r] = s.uR;
  r[COL.u_l] = s.uL;
  r[COL.u] = s.u;
  r[COL.y_a_deg] = s.yADeg;
  r[COL.y_g_dps] = s.yGDps;
  r[COL.safety] = s.safety;
  state.plot.push(r);
  state.run.push(r);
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
  $("heartbeat").textContent = why || "not holding control";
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
    startHeartbeat(l.leaseId, l.leaseTimeoutMs);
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
  $("heartbeat").textContent = `ok #${r.beats}, ${r.remainingMs} ms left`;
};

function startHeartbeat(id: string, timeoutMs: number): void {
  const token = $<HTMLInputElement>("token").value.trim();
  heart.postMessage({ baseUrl: window.location.origin, token, leaseId: id, timeoutMs } satisfies Start);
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
  const total = paper ? 5 : steps.length;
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
      $<HTMLProgressElement>("progress").value = Math.min(1, (p.step + (p.done ? 1 : 0)) / total);
      $("progress-text").textContent =
        `step ${p.step + 1} of ${total}, t ${p.tS.toFixed(1)} s, ref ${p.thetaRefDeg.toFixed(1)} deg`;
      if (p.summary) rows.append(summaryRow(p.summary));
      if (p.done) {
        $<HTMLProgressElement>("progress").value = 1;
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

// Plots: three charts over the same ring, redrawn at most once per animation frame.
function chart(el: HTMLElement, title: string, series: { label: string; stroke: string }[]): uPlot {
  const opts: uPlot.Options = {
    title,
    width: Math.max(300, el.clientWidth || 600),
    height: 170,
    scales: { x: { time: false } },
    axes: [{ label: "t (s)" }, {}],
    series: [{ label: "t" }, ...series.map((s) => ({ ...s, width: 1.5 }))],
    legend: { live: false },
    cursor: { show: false },
  };
  return new uPlot(opts, [[], ...series.map(() => [])], el);
}

const plots = {
  angle: chart($("plot-angle"), "theta, theta_ref, theta_hat (deg)", [
    { label: "theta", stroke: "#1f77b4" },
    { label: "theta_ref", stroke: "#d62728" },
    { label: "theta_hat", stroke: "#2ca02c" },
  ]),
  motors: chart($("plot-motors"), "u_R, u_L (PWM)", [
    { label: "u_R", stroke: "#9467bd" },
    { label: "u_L", stroke: "#ff7f0e" },
  ]),
  error: chart($("plot-error"), "estimation error theta_hat - theta (deg)", [
    { label: "error", stroke: "#8c564b" },
  ]),
};
let errBuf = new Float64Array(0);

function draw(): void {
  const r = state.plot;
  if (r.length > 0 && r.last(COL.wall_ms) !== state.lastWallMs) {
    const t = r.ordered(COL.t_s);
    const th = r.ordered(COL.theta_deg);
    const hat = r.ordered(COL.theta_hat_deg);
    if (errBuf.length !== r.capacity) errBuf = new Float64Array(r.capacity);
    const err = errBuf.subarray(0, r.length);
    for (let i = 0; i < err.length; i++) err[i] = hat[i] - th[i];
    plots.angle.setData([t, th, r.ordered(COL.theta_ref_deg), hat] as unknown as uPlot.AlignedData);
    plots.motors.setData([t, r.ordered(COL.u_r), r.ordered(COL.u_l)] as unknown as uPlot.AlignedData);
    plots.error.setData([t, err] as unknown as uPlot.AlignedData);
    state.lastWallMs = r.last(COL.wall_ms);
    state.lagMs = Date.now() - state.lastWallMs;
    state.drawn++;
    $("angle").textContent = r.last(COL.theta_deg).toFixed(2);
    $("lag").textContent = state.lagMs.toFixed(0);
  }
  requestAnimationFrame(draw);
}
requestAnimationFrame(draw);

// The test and benchmark hook: read-only figures of what is on the plots.
declare global {
  interface Window {
    tworotorConsole: unknown;
  }
}
window.tworotorConsole = {
  plotted: () => ({
    t: Array.from(state.plot.ordered(COL.t_s)),
    thetaRef: Array.from(state.plot.ordered(COL.theta_ref_deg)),
    theta: Array.from(state.plot.ordered(COL.theta_deg)),
    safety: Array.from(state.plot.ordered(COL.safety)),
  }),
  figures: () => ({
    lagMs: state.lagMs,
    drawn: state.drawn,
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
  ),
);
on("apply-gains", () =>
  cmd("Apply gains", (c) =>
    c.controller.setGains({
      kd: num("kd") ?? NaN,
      kp: num("kp") ?? NaN,
      ki: num("ki") ?? NaN,
      structure: Number($<HTMLSelectElement>("structure").value) as Structure,
    }),
  ),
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
      `${d.overshootFig4Pct.toFixed(1)} %${d.applied ? ", applied" : ""}; model ${d.modelSource}` +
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


