// Unit tests of how the page renders without a browser: the plots' window of preallocated
// columns, the bounded-rate repaint scheduler (with a fake clock), the readouts written in a
// repaint, a plotted row, and the page's word for an empty Token field.
import { describe as suite, expect, test } from "vitest";
import { create } from "@bufbuild/protobuf";
import { Code, ConnectError } from "@connectrpc/connect";
import { SlidingColumns } from "../../src/sliding";
import { Redraw, type Clock } from "../../src/redraw";
import { Readouts } from "../../src/readouts";
import { P, plotRow } from "../../src/plots";
import { connectFailure } from "../../src/messages";
import { TelemetrySampleSchema } from "../../src/gen/tworotor/v1/telemetry_pb";

suite("SlidingColumns", () => {
  test("each column is the newest rows, oldest first, at every push across the moves", () => {
    const cap = 5;
    const w = new SlidingColumns(2, cap);
    const pushed: number[] = [];
    for (let i = 0; i < 4 * cap + 3; i++) {
      w.push([i, -10 * i]);
      pushed.push(i);
      const want = pushed.slice(-cap);
      expect(Array.from(w.column(0))).toEqual(want);
      expect(Array.from(w.column(1))).toEqual(want.map((v) => -10 * v));
      expect(w.last(0)).toBe(i);
    }
    expect(w.length).toBe(cap);
  });

  test("an hour at 1 kHz: views of the same two buffers, never a new one", () => {
    const cap = 20_001;
    const w = new SlidingColumns(3, cap);
    const bufs = [0, 1, 2].map((c) => w.column(c).buffer);
    const row = new Float64Array(3);
    for (let i = 0; i < 3_600_000; i++) {
      row[0] = i * 0.001;
      row[1] = i;
      row[2] = i % 7;
      w.push(row);
    }
    for (let c = 0; c < 3; c++) expect(w.column(c).buffer).toBe(bufs[c]);
    expect(w.column(0).byteLength).toBe(cap * 8);
    expect(w.column(0)[0]).toBeCloseTo((3_600_000 - cap) * 0.001, 9);
    expect(w.column(1)[cap - 1]).toBe(3_599_999);
    expect(w.column(2)[cap - 1]).toBe(3_599_999 % 7);
  });

  test("clear empties it; bad sizes are refused", () => {
    const w = new SlidingColumns(1, 3);
    w.push([1]);
    w.clear();
    expect(w.length).toBe(0);
    expect(w.column(0).length).toBe(0);
    expect(w.last(0)).toBeNaN();
    expect(() => new SlidingColumns(1, 0)).toThrow(/capacity 0/);
    expect(() => new SlidingColumns(0, 3)).toThrow(/columns 0/);
  });
});

/** A clock whose time moves only when told; timers run in time order. */
function fakeClock() {
  let now = 0;
  let hidden = false;
  let timers: { at: number; f: () => void }[] = [];
  const clock: Clock = {
    now: () => now,
    later: (f, ms) => void timers.push({ at: now + ms, f }),
    hidden: () => hidden,
  };
  const advance = (to: number) => {
    for (;;) {
      timers.sort((a, b) => a.at - b.at);
      const t = timers[0];
      if (!t || t.at > to) break;
      timers = timers.slice(1);
      now = t.at;
      t.f();
    }
    now = to;
  };
  return { clock, advance, setHidden: (h: boolean) => (hidden = h), pending: () => timers.length };
}

suite("Redraw", () => {
  test("41 samples a second for 10 s: at most 10 repaints a second, none later than 100 ms", () => {
    const { clock, advance } = fakeClock();
    const paints: number[] = [];
    const r = new Redraw(() => paints.push(clock.now()), 100, clock);
    const period = 1000 / 41;
    const requests: number[] = [];
    for (let k = 0; k < 410; k++) {
      advance(k * period);
      requests.push(clock.now());
      r.request();
    }
    advance(10_000 + 200);
    // Each request is painted by the first repaint at or after it, within the interval.
    for (const t of requests) {
      const p = paints.find((x) => x >= t);
      expect(p).toBeDefined();
      expect((p as number) - t).toBeLessThanOrEqual(100 + 1e-9);
    }
    for (let i = 1; i < paints.length; i++) expect(paints[i] - paints[i - 1]).toBeGreaterThanOrEqual(100 - 1e-9);
    // 10 s at 10 Hz, the first at t = 0: 101 repaints (the last request at 9.99 s is painted at 10.0 s).
    expect(paints.length).toBe(101);
    expect(r.count).toBe(101);
  });

  test("a change after a quiet interval is painted at once", () => {
    const { clock, advance } = fakeClock();
    const paints: number[] = [];
    const r = new Redraw(() => paints.push(clock.now()), 100, clock);
    advance(5000);
    r.request();
    advance(5000);
    expect(paints).toEqual([5000]);
    advance(5030);
    r.request();
    advance(5300);
    expect(paints).toEqual([5000, 5100]); // 30 ms after the last: waits out the interval
  });

  test("nothing while hidden, one repaint as soon as it shows, with what came meanwhile", () => {
    const { clock, advance, setHidden, pending } = fakeClock();
    let painted = 0;
    const r = new Redraw(() => painted++, 100, clock);
    r.request();
    advance(10);
    expect(painted).toBe(1);
    r.request(); // a timer for t = 100 is set...
    setHidden(true); // ...and the tab is hidden before it fires
    for (let t = 20; t < 60_000; t += 24) {
      advance(t);
      r.request();
    }
    expect(painted).toBe(1);
    expect(pending()).toBe(0); // no timer keeps running while hidden
    setHidden(false);
    r.visibilityChanged();
    advance(60_000);
    expect(painted).toBe(2);
    advance(70_000);
    expect(painted).toBe(2); // nothing new since
  });

  test("a bad interval is refused", () => {
    expect(() => new Redraw(() => {}, 0, fakeClock().clock)).toThrow(/interval 0 ms/);
  });
});

suite("Readouts", () => {
  test("written at the flush, the newest value only, nothing when it is already shown", () => {
    let asked = 0;
    const ro = new Readouts(() => asked++);
    const el = { textContent: "disconnected" as string | null };
    const bar = { value: 0 };
    const safety = { dataset: { state: "1" } as Record<string, string | undefined> };
    ro.text(el, "connecting…");
    ro.text(el, "connected");
    ro.value(bar, 0.4);
    ro.data(safety, "state", "2");
    expect(el.textContent).toBe("disconnected"); // not before the repaint
    expect(asked).toBe(4);
    ro.flush();
    expect(el.textContent).toBe("connected");
    expect(bar.value).toBe(0.4);
    expect(safety.dataset.state).toBe("2");
    ro.text(el, "connected");
    ro.value(bar, 0.4);
    ro.data(safety, "state", "2");
    expect(asked).toBe(4); // already shown: no repaint asked
  });

  test("a value set back to what is shown, before the flush, is what stays", () => {
    const ro = new Readouts(() => {});
    const el = { textContent: "a" as string | null };
    ro.text(el, "b");
    ro.text(el, "a");
    ro.flush();
    expect(el.textContent).toBe("a");
  });
});

test("a plotted row: the sample's values and the estimation error", () => {
  const s = create(TelemetrySampleSchema, {
    tS: 1.5,
    thetaDeg: -2.5,
    thetaRefDeg: 10,
    thetaHatDeg: -2.25,
    uR: 1100,
    uL: 1300,
    safety: 2,
  });
  const r = plotRow(s, 1234.5, new Float64Array(Object.keys(P).length));
  expect(r[P.t]).toBe(1.5);
  expect(r[P.thetaRef]).toBe(10);
  expect(r[P.error]).toBe(0.25);
  expect(r[P.uL]).toBe(1300);
  expect(r[P.wallMs]).toBe(1234.5);
});

test("an empty Token field refused by the server: the page says so in its own words", () => {
  const missing = new ConnectError("missing authorization metadata: send 'authorization: Bearer <token>'", Code.Unauthenticated);
  const f = connectFailure(missing, "");
  expect(f.kind).toBe("token");
  expect(f.text).toMatch(/Token field is empty/);
  expect(f.text).not.toMatch(/Bearer|metadata/);
  const wrong = connectFailure(new ConnectError("invalid bearer token", Code.Unauthenticated), "abc");
  expect(wrong.text).toMatch(/^Wrong token: .*invalid bearer token/);
  expect(connectFailure(new TypeError("Failed to fetch"), "").kind).toBe("gone");
});
