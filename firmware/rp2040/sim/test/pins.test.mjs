// What the harness reads off and drives onto the pins: ESC pulse widths from a PWM slice's edges,
// the encoder's quadrature edges, and the pacing of emulated time to the wall clock.
import assert from 'node:assert/strict';
import { test } from 'node:test';
import { Pacer } from '../src/chip.mjs';
import { Encoder, MIN_EDGE_NS, quadratureState } from '../src/encoder.mjs';
import { applyPatches } from '../src/patches.mjs';
import { PulseMeter } from '../src/pins.mjs';
import { bareChip } from './support.mjs';

applyPatches();

const PWM1 = 0x40050000 + 0x14; // slice 1's CSR
const IO_GPIO_CTRL = (pin) => 0x40014000 + 8 * pin + 4;

test('a PWM slice at the ESC settings reads back as its pulse widths', () => {
  const mcu = bareChip();
  mcu.writeUint32(IO_GPIO_CTRL(2), 4); // GP2, GP3: the PWM function
  mcu.writeUint32(IO_GPIO_CTRL(3), 4);
  const right = new PulseMeter(mcu, 2);
  const left = new PulseMeter(mcu, 3);
  // 400 Hz at 125 MHz: divider 4.8125 (4 + 13/16), TOP 64934 (firmware/drivers' PwmSlice).
  const top = 64934;
  const level = (us) => Math.round((us / 2500) * (top + 1));
  mcu.writeUint32(PWM1 + 0x04, (4 << 4) | 13);
  mcu.writeUint32(PWM1 + 0x10, top);
  mcu.writeUint32(PWM1 + 0x0c, (level(1000) << 16) | level(1500)); // B left, A right
  mcu.writeUint32(PWM1, 1);
  mcu.clock.tick(20e6);
  const tick = (4.8125 / 125e6) * 1e6;
  assert.ok(Math.abs(right.width - level(1500) * tick) < 1e-3, `${right.width} µs`);
  assert.ok(Math.abs(left.width - level(1000) * tick) < 1e-3, `${left.width} µs`);
  assert.ok(Math.abs(right.width - 1500) < 0.05 && Math.abs(left.width - 1000) < 0.05);
  assert.ok(right.pulses >= 7 && right.pulses <= 8, `${right.pulses} pulses in 20 ms at 400 Hz`);
  // Compare 0: no pulses at all; after 10 ms of a quiet pin the ESC holds nothing.
  mcu.writeUint32(PWM1 + 0x0c, 0);
  mcu.clock.tick(20e6);
  assert.equal(right.width, 0);
});

test('the encoder walks the Gray code one edge at a time, A leading B forward', () => {
  const mcu = bareChip();
  const enc = new Encoder(mcu, [14, 15]);
  const pins = () => [mcu.gpio[14].rawInputValue, mcu.gpio[15].rawInputValue];
  // The pins' state, polled every microsecond: when each edge came.
  const edgeAt = [];
  const run = (ns) => {
    for (let t = 0; t < ns; t += 1000) {
      const was = pins().join();
      mcu.clock.tick(1000);
      if (pins().join() !== was) edgeAt.push(mcu.clock.nanos);
    }
  };
  assert.deepEqual(pins(), [false, false]);
  enc.moveTo(3, 1e6);
  run(1e6);
  assert.equal(enc.count, 3);
  assert.deepEqual(pins(), quadratureState(3));
  assert.deepEqual(quadratureState(1), [true, false]);
  assert.deepEqual(quadratureState(2), [true, true]);
  assert.deepEqual(quadratureState(-1), [false, true]);
  enc.moveTo(-2, 1e6);
  run(1e6);
  assert.equal(enc.count, -2);
  assert.equal(enc.edges, 8);
  assert.equal(edgeAt.length, 8, 'one pin changes per count');
  const gaps = edgeAt.slice(1).map((t, i) => t - edgeAt[i]);
  assert.ok(Math.min(...gaps) >= MIN_EDGE_NS, `edges ${gaps} ns apart`);
  // Further than a slice holds: the rest follows in the next slices, none lost.
  enc.moveTo(200, 1e6);
  mcu.clock.tick(1e6);
  assert.equal(enc.count, -2 + Math.floor(1e6 / MIN_EDGE_NS));
  mcu.clock.tick(4e6);
  assert.equal(enc.count, 200);
});

test('the pacer waits out emulated time that ran ahead, and catches up after a stall', () => {
  const p = new Pacer(1000, 0, { stallMs: 50, rebaseMs: 1000 });
  assert.equal(p.waitMs(1000, 5e6), 5, '5 ms ahead: wait 5 ms');
  assert.equal(p.waitMs(1010, 5e6), 0, 'behind: no wait');
  assert.equal(p.stalls, 0);
  assert.equal(p.waitMs(1100, 10e6), 0, '90 ms behind: a stall');
  assert.equal(p.waitMs(1101, 20e6), 0, 'still behind: the same stall');
  assert.equal(p.stalls, 1);
  assert.equal(p.maxLagMs, 90);
  assert.equal(p.waitMs(1101, 103e6), 2, 'caught up, counted from the start: no time lost');
  assert.equal(p.waitMs(3000, 103e6), 0, 'stopped for 2 s: given up');
  assert.equal(p.waitMs(3000, 104e6), 1, 'counted from there');
  assert.equal(p.stalls, 2);
  // At half speed, 5 emulated ms take 10 wall ms.
  const half = new Pacer(0, 0, { scale: 0.5 });
  assert.equal(half.waitMs(0, 5e6), 10);
  assert.equal(half.waitMs(10, 5e6), 0);
});
