// Upstream rp2040js 1.4.3 as it is (no patch applied in this process; node --test runs each file
// in its own): the behaviour each patch of src/patches.mjs stands in for. If upstream fixes one,
// its test here fails, and the patch can go (docs/firmware.md names the upstream behaviours).
import assert from 'node:assert/strict';
import { test } from 'node:test';
import { setTimeout as sleep } from 'node:timers/promises';
import * as t from './support.mjs';

test('upstream clears AVAILABLE when the firmware arms an OUT buffer, before any data', () => {
  const mcu = t.bareChip();
  mcu.usbCtrl.writeUint32(0x40, 1);
  mcu.writeUint32(t.DPRAM + 0x0c, (1 << 31) | 0x180);
  mcu.writeUint32(t.DPRAM + 0x8c, (1 << 10) | 64);
  assert.equal(mcu.readUint32(t.DPRAM + 0x8c) & (1 << 10), 0);
});

test('upstream runs PIO on the host timers, disabled machines too, with no divider', async () => {
  const mcu = t.bareChip();
  t.pioProgram(mcu, 0, [t.JMP_XDEC_0], 125);
  t.pioProgram(mcu, 1, [t.JMP_XDEC_0], 125);
  mcu.writeUint32(t.pioInstr(0), t.MOV_X_NOT_NULL);
  mcu.writeUint32(t.pioInstr(1), t.MOV_X_NOT_NULL);
  mcu.writeUint32(t.PIO_CTRL, 1); // SM0 only
  await sleep(30); // no emulated time passes
  mcu.pio[0].stop();
  assert.ok(0xffffffff - mcu.pio[0].machines[0].x > 1000, 'SM0 ran without emulated time');
  assert.ok(mcu.pio[0].machines[1].x !== 0xffffffff, 'SM1 ran although disabled');
});

test('upstream keeps a 4-word RX FIFO with FJOIN_RX set', () => {
  const mcu = t.bareChip();
  mcu.writeUint32(t.pioShiftCtrl(0), (1 << 31) | (0b11 << 18));
  for (let i = 0; i < 10; i++) mcu.writeUint32(t.pioInstr(0), t.PUSH_NOBLOCK);
  assert.equal((mcu.readUint32(t.PIO_FLEVEL) >> 4) & 0xf, 4);
});

test('upstream leaves TX_EMPTY low after an address NACK', () => {
  const mcu = t.bareChip();
  const i2c = mcu.i2c[0];
  i2c.onConnect = () => i2c.completeConnect(false);
  mcu.writeUint32(t.I2C0 + 0x04, 0x68);
  mcu.writeUint32(t.I2C0 + 0x6c, 1);
  mcu.writeUint32(t.I2C0 + 0x10, 0x75 | (1 << 9));
  const raw = mcu.readUint32(t.I2C0 + 0x34);
  assert.ok(raw & (1 << 6), 'TX_ABRT');
  assert.equal(raw & (1 << 4), 0, 'no TX_EMPTY: embassy-rp waits for it forever');
});

test('upstream fires a tripped watchdog again and again at the same instant', () => {
  const mcu = t.bareChip();
  const wd = mcu.peripherals[0x40058];
  const at = [];
  wd.onWatchdogTrigger = () => {
    at.push(mcu.clock.nanos);
    if (at.length === 5) throw new Error('still firing'); // the hang, cut short
  };
  mcu.writeUint32(t.WATCHDOG + 0x04, 2000);
  mcu.writeUint32(t.WATCHDOG + 0x00, 1 << 30);
  assert.throws(() => mcu.clock.tick(5e6), /still firing/);
  assert.equal(new Set(at).size, 1, `five trips at one instant: ${at}`);
});
