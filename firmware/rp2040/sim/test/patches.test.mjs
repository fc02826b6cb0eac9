// The patched emulator does what the chip does, for each patch of src/patches.mjs. Each test
// fails on upstream rp2040js 1.4.3 (test/upstream.test.mjs shows upstream's behaviour).
import assert from 'node:assert/strict';
import { test } from 'node:test';
import { setTimeout as sleep } from 'node:timers/promises';
import { applyPatches, EmulatorHalt, HANG_ALARMS, installedVersion, PINNED } from '../src/patches.mjs';
import * as t from './support.mjs';

applyPatches();

test('the patches are for the installed rp2040js', () => {
  assert.equal(installedVersion(), PINNED);
});

test('an armed USB OUT buffer stays AVAILABLE until the host data lands', () => {
  const mcu = t.bareChip();
  const usb = mcu.usbCtrl;
  usb.writeUint32(0x40, 1); // MAIN_CTRL: controller on, device mode
  mcu.writeUint32(t.DPRAM + 0x0c, (1 << 31) | 0x180); // EP1 OUT control: enabled, buffer at 0x180
  let asked = null;
  usb.onEndpointRead = (ep, len) => (asked = [ep, len]);
  mcu.writeUint32(t.DPRAM + 0x8c, (1 << 10) | 64); // EP1 OUT buffer control: AVAILABLE, 64 bytes
  assert.deepEqual(asked, [1, 64], 'the host learns of the armed buffer');
  const ctrl = () => mcu.readUint32(t.DPRAM + 0x8c);
  assert.ok(ctrl() & (1 << 10), 'AVAILABLE holds while no data came');
  mcu.clock.tick(1e6);
  assert.ok(ctrl() & (1 << 10), 'still, a millisecond later');
  usb.endpointReadDone(1, new Uint8Array([7, 8, 9]));
  mcu.clock.tick(20e3);
  assert.equal(ctrl() & (1 << 10), 0, 'AVAILABLE drops when the packet is in');
  assert.ok(ctrl() & (1 << 15), 'FULL');
  assert.equal(ctrl() & 0x3ff, 3, 'the length received');
  assert.deepEqual([...mcu.usbDPRAM.subarray(0x180, 0x183)], [7, 8, 9]);
  assert.ok(usb.buffStatus & (1 << 3), 'BUFF_STATUS EP1 OUT');
});

test('a PIO state machine runs at clk_sys / its divider, on the emulated clock', async () => {
  const mcu = t.bareChip();
  t.pioProgram(mcu, 0, [t.JMP_XDEC_0], 125); // 125 MHz / 125 = 1 MHz
  mcu.writeUint32(t.pioInstr(0), t.MOV_X_NOT_NULL);
  const sm = mcu.pio[0].machines[0];
  // The block is brought to the present when something looks at it (a register read does).
  const steps = () => (mcu.pio[0].catchUp(), 0xffffffff - sm.x);
  mcu.writeUint32(t.PIO_CTRL, 1); // SM0 on
  await sleep(30);
  assert.ok(steps() <= 1, `no emulated time, no instructions (${steps()})`);
  mcu.clock.tick(1e6);
  const n = steps();
  assert.ok(n >= 1000 && n <= 1001, `1 ms at 1 MHz: ${n} instructions`);
});

test('a fractional divider and delay cycles count', () => {
  const mcu = t.bareChip();
  t.pioProgram(mcu, 0, [t.JMP_XDEC_0], 2, 128); // 125 MHz / 2.5 = 50 MHz
  mcu.writeUint32(t.pioInstr(0), t.MOV_X_NOT_NULL);
  mcu.writeUint32(t.PIO_CTRL, 1);
  mcu.clock.tick(100e3);
  mcu.pio[0].catchUp();
  const sm = mcu.pio[0].machines[0];
  const n = 0xffffffff - sm.x;
  assert.ok(n >= 5000 && n <= 5001, `100 µs at 50 MHz: ${n}`);

  const m2 = t.bareChip();
  t.pioProgram(m2, 0, [t.JMP_XDEC_0_DELAY3], 125);
  m2.writeUint32(t.pioInstr(0), t.MOV_X_NOT_NULL);
  m2.writeUint32(t.PIO_CTRL, 1);
  m2.clock.tick(1e6);
  m2.pio[0].catchUp();
  const d = 0xffffffff - m2.pio[0].machines[0].x;
  assert.ok(d >= 250 && d <= 251, `1 ms at 1 MHz, 4 clocks each: ${d}`);
});

test('a disabled state machine does not run', () => {
  const mcu = t.bareChip();
  t.pioProgram(mcu, 0, [t.JMP_XDEC_0], 125);
  t.pioProgram(mcu, 1, [t.JMP_XDEC_0], 125);
  mcu.writeUint32(t.pioInstr(0), t.MOV_X_NOT_NULL);
  mcu.writeUint32(t.pioInstr(1), t.MOV_X_NOT_NULL);
  mcu.writeUint32(t.PIO_CTRL, 1); // SM0 only
  mcu.clock.tick(1e6);
  mcu.pio[0].catchUp();
  assert.equal(mcu.pio[0].machines[1].x, 0xffffffff);
  mcu.writeUint32(t.PIO_CTRL, 0); // and SM0 stops with CTRL
  const x = mcu.pio[0].machines[0].x;
  mcu.clock.tick(1e6);
  assert.equal(mcu.pio[0].machines[0].x, x);
});

test('FJOIN_RX gives one state machine an 8-word RX FIFO', () => {
  const mcu = t.bareChip();
  const level = () => (mcu.readUint32(t.PIO_FLEVEL) >> 4) & 0xf;
  for (let i = 0; i < 10; i++) mcu.writeUint32(t.pioInstr(0), t.PUSH_NOBLOCK);
  assert.equal(level(), 4, 'unjoined');
  mcu.writeUint32(t.pioShiftCtrl(0), (1 << 31) | (0b11 << 18));
  assert.equal(level(), 0, 'a change of the join flushes');
  for (let i = 0; i < 10; i++) mcu.writeUint32(t.pioInstr(0), t.PUSH_NOBLOCK);
  assert.equal(level(), 8, 'joined');
});

test('an address NACK raises TX_ABRT and TX_EMPTY, so a blocking write ends', () => {
  const mcu = t.bareChip();
  const i2c = mcu.i2c[0];
  i2c.onConnect = () => i2c.completeConnect(false);
  mcu.writeUint32(t.I2C0 + 0x04, 0x68); // IC_TAR
  mcu.writeUint32(t.I2C0 + 0x6c, 1); // IC_ENABLE
  mcu.writeUint32(t.I2C0 + 0x10, 0x75 | (1 << 9)); // DATA_CMD: a byte, then STOP
  const raw = mcu.readUint32(t.I2C0 + 0x34); // IC_RAW_INTR_STAT
  assert.ok(raw & (1 << 6), 'TX_ABRT');
  assert.ok(raw & (1 << 4), 'TX_EMPTY');
  assert.ok(raw & (1 << 9), 'STOP_DET');
  assert.equal(mcu.readUint32(t.I2C0 + 0x80) & 1, 1, 'ABRT_7B_ADDR_NOACK');
});

test('a watchdog trip calls its handler once and the clock goes on', () => {
  const mcu = t.bareChip();
  const wd = mcu.peripherals[0x40058];
  let trips = 0;
  let at = null;
  wd.onWatchdogTrigger = () => {
    trips++;
    at = mcu.clock.nanos;
  };
  mcu.writeUint32(t.WATCHDOG + 0x04, 2000); // LOAD: 1 ms (two decrements per µs, RP2040-E1)
  mcu.writeUint32(t.WATCHDOG + 0x00, 1 << 30); // CTRL: ENABLE
  mcu.clock.tick(5e6);
  assert.equal(trips, 1);
  assert.ok(Math.abs(at - 1e6) < 1e3, `tripped at ${at} ns`);
  assert.equal(mcu.clock.nanos, 5e6);
});

test('an alarm that re-arms itself at the same instant ends the run with a message', () => {
  const mcu = t.bareChip();
  const a = mcu.clock.createAlarm(() => a.schedule(0));
  a.schedule(1000);
  assert.throws(
    () => mcu.clock.tick(1e6),
    (e) => e instanceof EmulatorHalt && e.message.includes(`${HANG_ALARMS} times at t = 1.0 µs`),
  );
});

test('a waiting loop is skipped, its cycles counted, and a pin change seen at once', () => {
  const mcu = t.bareChip();
  // Waits for GP14 to change, then pushes its new level (the shape of the encoder's program).
  const program = [
    0xa0c3, // 0: mov isr, null
    0x4001, // 1: in pins, 1
    0xa046, // 2: mov y, isr
    0x00a5, // 3: jmp x!=y 5
    0x0000, // 4: jmp 0
    0xa022, // 5: mov x, y
    0x8020, // 6: push block
    0x0000, // 7: jmp 0
  ];
  t.pioProgram(mcu, 0, program, 125); // 1 MHz
  mcu.writeUint32(t.PIO0 + 0xdc, 14 << 15); // PINCTRL: IN_BASE = GP14
  mcu.writeUint32(t.pioShiftCtrl(0), 1 << 19); // IN shifts left: the level is bit 0
  mcu.gpio[14].padValue |= 0x40; // input enabled
  mcu.gpio[14].setInputValue(false);
  mcu.writeUint32(t.PIO_CTRL, 1);
  const sm = mcu.pio[0].machines[0];
  const clock = mcu.pio[0].pioClock;
  mcu.clock.tick(10e6);
  mcu.pio[0].catchUp(); // as a register read would
  assert.ok(sm.cycles >= 10000 && sm.cycles <= 10001, `10 ms at 1 MHz: ${sm.cycles} cycles`);
  assert.ok(clock.skipped > 9900, `${clock.skipped} cycles skipped`);
  const level = () => (mcu.readUint32(t.PIO_FLEVEL) >> 4) & 0xf;
  assert.equal(level(), 0);
  mcu.clock.tick(3700); // an instant inside a loop
  mcu.gpio[14].setInputValue(true);
  mcu.clock.tick(8000); // one loop (5 µs) and the three instructions to the push
  assert.equal(level(), 1, 'pushed within 8 µs of the edge');
  assert.equal(mcu.readUint32(t.PIO0 + 0x20), 1, 'the new level');
  assert.equal(sm.x, 1);
  const before = sm.cycles;
  mcu.clock.tick(10e6);
  mcu.pio[0].catchUp();
  assert.ok(Math.abs(sm.cycles - before - 10000) <= 1, 'and on, exactly counted');
  assert.equal(level(), 0, 'nothing more to push');
});
