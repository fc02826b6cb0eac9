// Unit tests of the page logic that does not need a browser: the telemetry ring, the CSV, the
// failure messages, the step parser, the safety readout and the heartbeat period.
import { describe as suite, expect, test } from "vitest";
import { Code, ConnectError } from "@connectrpc/connect";
import { create } from "@bufbuild/protobuf";
import { Ring, COL, COLUMNS, capacityFor, fillRow } from "../../src/ring";
import { toCsv } from "../../src/csv";
import { TELEMETRY_COLUMNS } from "../../src/gen_columns";
import { FilterKind, SafetyState } from "../../src/gen/tworotor/v1/common_pb";
import { TelemetrySampleSchema } from "../../src/gen/tworotor/v1/telemetry_pb";
import { describe, sequenceEnd } from "../../src/messages";
import { parseSteps, checkSetpoint, fmt } from "../../src/steps";
import { safetyText } from "../../src/safety";

/** A column of the ring, oldest first. */
const col = (r: Ring, c: number) => Array.from({ length: r.length }, (_, i) => r.at(c, i));

const row = (t: number, theta = 0) => {
  const r = new Array<number>(COLUMNS.length).fill(0);
  r[COL.t_s] = t;
  r[COL.theta_deg] = theta;
  r[COL.safety] = 2;
  return r;
};

suite("Ring", () => {
  test("keeps the newest capacity rows, oldest first, across the wrap", () => {
    const r = new Ring(4);
    for (let i = 0; i < 10; i++) r.push(row(i, 10 * i));
    expect(r.length).toBe(4);
    expect(col(r, COL.t_s)).toEqual([6, 7, 8, 9]);
    expect(col(r, COL.theta_deg)).toEqual([60, 70, 80, 90]);
    expect(r.last(COL.t_s)).toBe(9);
    expect(r.at(COL.t_s, 0)).toBe(6);
  });

  test("before it is full it holds exactly what was pushed", () => {
    const r = new Ring(5);
    r.push(row(1));
    r.push(row(2));
    expect(col(r, COL.t_s)).toEqual([1, 2]);
    r.clear();
    expect(r.length).toBe(0);
    expect(r.last(COL.t_s)).toBeNaN();
  });

  test("an hour of samples at 1 kHz: the newest window, oldest first", () => {
    const r = new Ring(capacityFor(20, 0.001));
    for (let i = 0; i < 3_600_000; i++) r.push(row(i * 0.001));
    expect(r.length).toBe(20_001);
    expect(r.at(COL.t_s, 0)).toBeCloseTo(3_599_999 * 0.001 - 20, 9);
    expect(r.last(COL.t_s)).toBeCloseTo(3_599_999 * 0.001, 9);
  });

  test("capacity covers the window at the loop period", () => {
    expect(capacityFor(20, 0.0243)).toBe(825);
    expect(() => capacityFor(0, 0.01)).toThrow(/positive/);
    expect(() => new Ring(0)).toThrow(/positive integer/);
  });
});

test("CSV: header of the columns, one row per sample, safety by name", () => {
  const r = new Ring(3);
  r.push(row(0.5, -1.25));
  r.push(row(1.0, 2.5));
  const lines = toCsv(r).trim().split("\n");
  // The telemetry CSV's columns, as `tworotor log export --csv` and the Python client write them.
  expect(lines[0]).toBe(TELEMETRY_COLUMNS.join(","));
  expect(lines[0].startsWith("t_s,seq,theta_ref_deg,theta_deg,theta_hat_deg,")).toBe(true);
  expect(lines).toHaveLength(3);
  const cells = lines[2].split(",");
  expect(Number(cells[COL.t_s])).toBe(1.0);
  expect(Number(cells[COL.theta_deg])).toBe(2.5);
  expect(cells[COL.safety]).toBe("Armed");
});

test("CSV of a sample: every field, enums by name, the wall clock to the nanosecond", () => {
  const s = create(TelemetrySampleSchema, {
    tS: 12.5,
    seq: 7n,
    thetaRefDeg: -15,
    thetaDeg: -14.25,
    filter: FilterKind.KALMAN,
    safety: SafetyState.ARMED,
    wallTimeUnixNs: 1_734_567_890_123_456_789n,
    rigHealthy: true,
    latePeriods: 3n,
  });
  const row = new Float64Array(COLUMNS.length);
  fillRow(s, row);
  const r = new Ring(2);
  r.push(row);
  const [header, line] = toCsv(r).trim().split("\n");
  const cells = Object.fromEntries(header.split(",").map((c, i) => [c, line.split(",")[i]]));
  expect(cells).toMatchObject({
    t_s: "12.5",
    seq: "7",
    theta_ref_deg: "-15",
    theta_deg: "-14.25",
    filter: "KALMAN",
    safety: "Armed",
    wall_time_unix_ns: "1734567890123456789",
    rig_healthy: "true",
    late_periods: "3",
  });
  expect(Object.keys(cells)).toEqual([...TELEMETRY_COLUMNS]);
});

suite("failure messages", () => {
  test("a wrong token", () => {
    const f = describe("Connect", new ConnectError("invalid bearer token", Code.Unauthenticated));
    expect(f.kind).toBe("token");
    expect(f.text).toMatch(/^Wrong token: .*invalid bearer token/);
  });
  test("a server that is gone (fetch failing) and a loop that does not answer", () => {
    expect(describe("Status", new TypeError("Failed to fetch")).kind).toBe("gone");
    expect(describe("Arm", new ConnectError("loop busy", Code.Unavailable)).text).toMatch(/^Server unreachable/);
  });
  test("a refused command names the action and the server's reason", () => {
    const f = describe("Arm", new ConnectError("estimator not settled", Code.FailedPrecondition));
    expect(f).toEqual({ kind: "refused", text: "Arm refused: estimator not settled" });
  });
  test("a lost lease", () => {
    expect(describe("Heartbeat", new ConnectError("expired", Code.Aborted)).kind).toBe("lease");
  });
  test("a sequence the server cancelled is cancelled, not a lost server", () => {
    const f = sequenceEnd("Run paper sequence", new ConnectError("cancelled by its client 'web console'", Code.Canceled));
    expect(f).toEqual({ kind: "refused", text: "Run paper sequence: cancelled (cancelled by its client 'web console')." });
    expect(sequenceEnd("Run paper sequence", new ConnectError("the server is shutting down", Code.Unavailable)).kind).toBe("gone");
  });
});

suite("steps", () => {
  test("parses deg:seconds pairs", () => {
    expect(parseSteps("10:5, -7.5:2.5 0:1", 30)).toEqual([
      { thetaRefDeg: 10, holdS: 5 },
      { thetaRefDeg: -7.5, holdS: 2.5 },
      { thetaRefDeg: 0, holdS: 1 },
    ]);
  });
  test("refuses what the server would refuse, with the reason", () => {
    expect(() => parseSteps("31:5", 30)).toThrow(/step 1 31 deg: outside the envelope of ±30/);
    expect(() => parseSteps("10:0", 30)).toThrow(/hold 0 s/);
    expect(() => parseSteps("10", 30)).toThrow(/deg:seconds/);
    expect(() => parseSteps("", 30)).toThrow(/no steps/);
    expect(() => checkSetpoint(NaN, 30)).toThrow(/not a number/);
    expect(checkSetpoint(-30, 30)).toBe(-30);
  });
  test("summary figures", () => {
    expect(fmt(NaN)).toBe("n/a");
    expect(fmt(-1, 2, true)).toBe("not settled");
    expect(fmt(1.234, 1)).toBe("1.2");
  });
});

test("safety readout with the latched cause", () => {
  expect(safetyText(1, "")).toBe("Disarmed");
  expect(safetyText(4, "emergency stop: x")).toBe("Emergency stop (latched: emergency stop: x)");
  expect(safetyText(3, "")).toBe("Motor test");
});

