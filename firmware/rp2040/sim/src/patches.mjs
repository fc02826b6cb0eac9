// The fixes the RP2040 image needs from rp2040js 1.4.3, each a small patch of one behaviour,
// applied once to the classes (not to one instance) by `applyPatches()`. Each patch says what
// upstream does, why the image cannot run with it, and what the chip does instead; each has a test
// in test/patches.test.mjs that fails on the unpatched emulator, whose behaviour
// test/upstream.test.mjs shows beside it. They were written against exactly
// the pinned version: `applyPatches()` refuses any other, so that a version bump re-checks each one
// against upstream first (docs/firmware.md lists the upstream behaviour each stands in for).
import { readFileSync } from 'node:fs';
import { createRequire } from 'node:module';
import { FIFO, GPIOPin, RP2040, RPI2C, RPPIO, RPUSBController, StateMachine } from 'rp2040js';

export const PINNED = '1.4.3';

/** The installed rp2040js version, from its package.json (which the package does not export). */
export function installedVersion() {
  const entry = createRequire(import.meta.url).resolve('rp2040js'); // dist/cjs/index.js
  return JSON.parse(readFileSync(new URL('../../package.json', `file://${entry}`), 'utf8')).version;
}

// The two classes the package does not export, found through an instance (made before any patch).
const probe = new RP2040();
const SimulationClock = probe.clock.constructor;
const RPWatchdog = probe.peripherals[0x40058].constructor;

/** The emulator stopped making progress, or the chip did something the harness must end on. */
export class EmulatorHalt extends Error {
  constructor(message) {
    super(message);
    this.name = 'EmulatorHalt';
  }
}

let applied = false;

/** Applies every patch (idempotent). Throws on any rp2040js other than the pinned one. */
export function applyPatches() {
  if (applied) return;
  const v = installedVersion();
  if (v !== PINNED) {
    throw new Error(
      `rp2040js ${v} is installed, but the harness's patches were written against ${PINNED}: ` +
        `check each patch in src/patches.mjs against upstream, then pin the new version`,
    );
  }
  patchUsbOutAvailable();
  patchPioClock();
  patchPioFifoJoin();
  patchI2cAbortTxEmpty();
  patchWatchdogTrip();
  patchClockHangGuard();
  applied = true;
}

// --- USB: an OUT buffer stays AVAILABLE until the host's data lands ---------------------------
// Upstream's `DPRAMUpdated` clears AVAILABLE in an OUT buffer's control word the moment the
// firmware arms it, although no data has come. embassy-rp's `read()` waits for AVAILABLE to drop
// and then takes the length and the data, so it returns at once with the previous packet, re-arms
// and reads it again, forever. On the chip the controller clears AVAILABLE when a packet has been
// received into the buffer; so here `finishRead` (the host's data delivered) clears it. Only the
// data endpoints (1..15): EP0's control transfers are upstream's host model's business.
const USB_BUF_CTRL_AVAILABLE = 1 << 10;
const EP0_OUT_BUFFER_CONTROL = 0x84;
const EP15_OUT_BUFFER_CONTROL = 0xfc;

function patchUsbOutAvailable() {
  const dpramUpdated = RPUSBController.prototype.DPRAMUpdated;
  RPUSBController.prototype.DPRAMUpdated = function (offset, value) {
    dpramUpdated.call(this, offset, value);
    const outData =
      !this.hostMode &&
      offset > EP0_OUT_BUFFER_CONTROL &&
      offset <= EP15_OUT_BUFFER_CONTROL &&
      (offset & 4) !== 0;
    if (outData && value & USB_BUF_CTRL_AVAILABLE) {
      const now = this.rp2040.usbDPRAMView.getUint32(offset, true);
      this.rp2040.usbDPRAMView.setUint32(offset, (now | USB_BUF_CTRL_AVAILABLE) >>> 0, true);
    }
  };
  const finishRead = RPUSBController.prototype.finishRead;
  RPUSBController.prototype.finishRead = function (endpoint, buffer) {
    if (endpoint !== 0) {
      const reg = EP0_OUT_BUFFER_CONTROL + endpoint * 8;
      const v = this.rp2040.usbDPRAMView.getUint32(reg, true);
      this.rp2040.usbDPRAMView.setUint32(reg, (v & ~USB_BUF_CTRL_AVAILABLE) >>> 0, true);
    }
    finishRead.call(this, endpoint, buffer);
  };
}

// --- PIO: state machines clocked by the emulated clock at their divider ------------------------
// Upstream steps every state machine, enabled or not, one instruction per `step()`, in batches of
// 1000 on `setTimeout`: PIO time has nothing to do with the chip's time, and the clock divider and
// delay cycles are ignored. The encoder's program samples the pins every 5 µs at a 1 MHz state
// machine clock; under upstream it samples at whatever rate the host's timers give. Here each PIO
// block has one clock alarm that steps only the enabled machines, each at clk_sys / divider
// (INT + FRAC/256, INT 0 meaning 65536), charging an instruction its delay cycles. The alarm fires
// every PIO_BATCH_NS at most (one instruction per alarm would be 10^6 alarms per emulated
// second): the instruction count is exact, and the block is brought to the present instant
// (`catchUp`) before anything it depends on changes: a GPIO input or pad (the harness's encoder
// edges), or a CPU access to the block's registers.
//
// Stepping 10^6 instructions per emulated second costs as much as the CPU itself, and the
// encoder's program spends nearly all of them in a five-instruction loop that waits for a change.
// So a machine that comes back to the same state (pc, scratch and shift registers, FIFO levels,
// stalled or not) with nothing written outside it (no pin, pin direction or IRQ write) is in a
// loop that repeats exactly for as long as nothing outside the block changes; such whole loops
// are skipped up to the present instant, in one step, and their cycles counted. Anything that
// brings the block up to date also ends the skip, so a change is seen at its instant. (Machines
// are stepped one after the other up to the present, not in lockstep: an IRQ from one machine
// to another of the block is seen within PIO_BATCH_NS; the image uses one machine.)
export const PIO_BATCH_NS = 2000;
/** How far ahead the clock alarm goes while every enabled machine is in a known loop. */
export const PIO_IDLE_NS = 1e6;

function smPeriodNs(sm) {
  const div = (sm.clockDivInt === 0 ? 65536 : sm.clockDivInt) + sm.clockDivFrac / 256;
  return (div * 1e9) / sm.rp2040.clkSys;
}

function patchPioClock() {
  RPPIO.prototype.run = function () {
    this.clocked().start();
  };
  RPPIO.prototype.clocked = function () {
    if (!this.pioClock) this.pioClock = new PioClock(this);
    return this.pioClock;
  };
  /** Steps the block to the present instant, then forgets the loops it knows (see above). */
  RPPIO.prototype.catchUp = function () {
    if (this.pioClock && this.pioClock.advance()) this.pioClock.changed();
  };
  const read = RPPIO.prototype.readUint32;
  RPPIO.prototype.readUint32 = function (offset) {
    this.catchUp();
    return read.call(this, offset);
  };
  const write = RPPIO.prototype.writeUint32;
  RPPIO.prototype.writeUint32 = function (offset, value) {
    this.catchUp();
    if (offset !== 0 /* CTRL */) {
      write.call(this, offset, value);
      return;
    }
    const was = this.machines.map((m) => m.enabled);
    write.call(this, offset, value);
    const now = this.rp2040.clock.nanos;
    this.machines.forEach((m, i) => {
      if (m.enabled && !was[i]) m.nextNanos = now;
    });
    if (this.machines.some((m) => m.enabled)) this.clocked().start();
  };
  // What a machine writes outside itself, counted: a loop that wrote anything is not skipped.
  for (const name of ['pinValuesChanged', 'pinDirectionsChanged', 'irqUpdated']) {
    const f = RPPIO.prototype[name];
    RPPIO.prototype[name] = function (...args) {
      this.effects = (this.effects ?? 0) + 1;
      return f.apply(this, args);
    };
  }
  // A GPIO input (or its pad, or its function) about to change: every block sees the old level
  // up to this instant, and the new one from it.
  for (const name of ['setInputValue', 'checkForUpdates']) {
    const f = GPIOPin.prototype[name];
    GPIOPin.prototype[name] = function (...args) {
      for (const pio of this.rp2040.pio) pio.catchUp();
      return f.apply(this, args);
    };
  }
}

/** What a machine's next instruction depends on inside it. */
function snapshot(m) {
  return [
    m.pc,
    m.x,
    m.y,
    m.inputShiftReg,
    m.inputShiftCount,
    m.outputShiftReg,
    m.outputShiftCount,
    m.rxFIFO.itemCount,
    m.txFIFO.itemCount,
    m.waiting,
    m.execValid,
  ];
}

function sameState(a, b) {
  for (let i = 0; i < a.length; i++) if (a[i] !== b[i]) return false;
  return true;
}

class PioClock {
  constructor(pio) {
    this.pio = pio;
    this.clock = pio.rp2040.clock;
    this.alarm = this.clock.createAlarm(() => this.tick());
    this.epoch = 0;
    this.skipped = 0;
  }

  start() {
    if (!this.alarm.scheduled) this.alarm.schedule(0);
  }

  /** Something the machines depend on changed: forget the loops, and step again soon. */
  changed() {
    this.epoch++;
    if (this.alarm.scheduled && this.alarm.nanos - this.clock.nanos > PIO_BATCH_NS) {
      this.alarm.schedule(PIO_BATCH_NS);
    }
  }

  /** Whether the machine repeats a known loop under the present conditions. */
  looping(m) {
    const loop = m.loop;
    return !!loop?.cycles && loop.epoch === this.epoch && loop.effects === (this.pio.effects ?? 0);
  }

  /**
   * Steps every enabled machine through each of its clocks up to the present instant. Re-entered
   * (a pin the block drives changes a GPIO, which asks every block to catch up) it does nothing
   * and says so: the outer call is already bringing the block up to date.
   */
  advance() {
    if (this.busy) return false;
    this.busy = true;
    try {
      this.stepAll();
    } finally {
      this.busy = false;
    }
    return true;
  }

  stepAll() {
    const now = this.clock.nanos;
    for (const m of this.pio.machines) {
      if (!m.enabled) continue;
      if (m.nextNanos === undefined) m.nextNanos = now;
      const period = smPeriodNs(m);
      while (m.nextNanos <= now) {
        const loop = m.loop;
        if (this.looping(m)) {
          const k = Math.floor((now - m.nextNanos) / (loop.cycles * period));
          if (k > 0) {
            m.nextNanos += k * loop.cycles * period;
            m.cycles += k * loop.cycles;
            this.skipped += k * loop.cycles;
            continue;
          }
        }
        const before = m.cycles;
        m.step();
        // A stalled machine (waiting) spends one clock; an instruction 1 + its delay.
        const spent = Math.max(1, m.cycles - before);
        m.cycles = before + spent;
        m.nextNanos += spent * period;
        this.learnLoop(m);
      }
    }
    this.pio.checkChangedPins();
  }

  /** Watches for the machine's state to repeat with no effect outside it in between. */
  learnLoop(m) {
    const effects = this.pio.effects ?? 0;
    const loop = m.loop;
    if (!loop || loop.epoch !== this.epoch || loop.effects !== effects) {
      m.loop = { epoch: this.epoch, effects, at: snapshot(m), start: m.cycles, cycles: 0 };
    } else if (!loop.cycles && m.pc === loop.at[0] && m.cycles > loop.start) {
      if (sameState(snapshot(m), loop.at)) loop.cycles = m.cycles - loop.start;
      else m.loop = { epoch: this.epoch, effects, at: snapshot(m), start: m.cycles, cycles: 0 };
    }
  }

  tick() {
    this.alarm.scheduled = false;
    this.advance();
    let next = Infinity;
    let idle = true;
    for (const m of this.pio.machines) {
      if (!m.enabled) continue;
      next = Math.min(next, m.nextNanos);
      idle &&= this.looping(m);
    }
    if (next === Infinity) return; // all stopped: CTRL starts the clock again
    // Looping machines need no alarm to stay exact (anything that would end the loop catches
    // the block up first); the far alarm only bounds how much is skipped at once.
    const delta = idle ? PIO_IDLE_NS : Math.max(next - this.clock.nanos, PIO_BATCH_NS);
    this.alarm.schedule(delta);
  }
}

// --- PIO: FIFO join ------------------------------------------------------------------------------
// Upstream gives every state machine a 4-word RX and a 4-word TX FIFO whatever SHIFTCTRL says. The
// encoder joins them (FJOIN_RX, bit 31): an 8-word RX FIFO that carries 8 encoder states over the
// firmware's busy times. Here a change of the join bits rebuilds the FIFOs (8 words one way, none
// the other), which also flushes them, as on the chip.
const SM0_CLKDIV = 0x0c8;
const SM0_SHIFTCTRL = 0x0d0;
const FJOIN_RX = 1 << 31;
const FJOIN_TX = 1 << 30;

function patchPioFifoJoin() {
  const write = StateMachine.prototype.writeUint32;
  StateMachine.prototype.writeUint32 = function (offset, value) {
    const before = this.shiftCtrl & (FJOIN_RX | FJOIN_TX);
    write.call(this, offset, value);
    if (offset + SM0_CLKDIV !== SM0_SHIFTCTRL) return;
    const join = this.shiftCtrl & (FJOIN_RX | FJOIN_TX);
    if (join === before) return;
    const rx = join & FJOIN_RX ? 8 : join & FJOIN_TX ? 0 : 4;
    const tx = join & FJOIN_TX ? 8 : join & FJOIN_RX ? 0 : 4;
    this.rxFIFO = new FIFO(rx);
    this.txFIFO = new FIFO(tx);
    this.updateDMARx();
    this.updateDMATx();
  };
}

// --- I2C: an abort leaves the TX FIFO empty, and says so ------------------------------------------
// Upstream's `abort()` flushes the TX FIFO and raises TX_ABRT, but TX_EMPTY stays low, because
// upstream raises it only after taking a command from the FIFO. embassy-rp's blocking write waits
// for TX_EMPTY after each byte and only then reads the abort reason, so an address NACK (no
// MPU-6050 on the bus) hangs the firmware instead of returning `NoAcknowledge`. On the chip
// TX_EMPTY is a level: the FIFO at or below its threshold, which an empty FIFO always is.
const R_TX_EMPTY = 1 << 4;

function patchI2cAbortTxEmpty() {
  const abort = RPI2C.prototype.abort;
  RPI2C.prototype.abort = function (reason) {
    abort.call(this, reason);
    if (this.txFIFO.itemCount <= this.txThreshold) this.setInterrupts(R_TX_EMPTY);
  };
}

// --- Watchdog: a trip is reported once, and ends the run ----------------------------------------
// Upstream's watchdog alarm, having fired, schedules itself again from a counter that is still at
// zero, so it fires again at the same instant, forever: one trip hangs the emulator. On the chip a
// trip resets the chip. The harness does not emulate that reset (the firmware would start over,
// and the flight with it): the trip stops the watchdog and ends the run with a message, through
// the `onWatchdogTrigger` the harness installs (by default, an `EmulatorHalt`).
function patchWatchdogTrip() {
  if (Object.getOwnPropertyDescriptor(RPWatchdog.prototype, 'onWatchdogTrigger')) {
    throw new Error('rp2040js: RPWatchdog.prototype.onWatchdogTrigger exists; re-check the patch');
  }
  // Upstream's constructor assigns its default handler (a warning) to `onWatchdogTrigger`, which
  // lands in this setter; the alarm calls whatever the getter returns.
  Object.defineProperty(RPWatchdog.prototype, 'onWatchdogTrigger', {
    configurable: true,
    set(handler) {
      this.tripHandler = handler;
    },
    get() {
      return () => {
        // Stopped before the handler runs, so that the alarm does not schedule itself again.
        if (this.alarm) this.alarm.enable = false;
        if (this.timer) this.timer.enable = false;
        this.enable = false;
        this.tripHandler?.call(this);
      };
    },
  });
}

// --- A general hang guard ------------------------------------------------------------------------
// The two hangs above have one shape: an alarm that re-arms itself at the instant it fired, so
// that `SimulationClock.tick` never returns. Whatever the alarm, more than HANG_ALARMS firings at
// one instant end the run with a message naming the instant, instead of a stuck process.
export const HANG_ALARMS = 100000;

function patchClockHangGuard() {
  SimulationClock.prototype.tick = function (deltaNanos) {
    const targetNanos = this.nanosCounter + deltaNanos;
    let alarm = this.nextAlarm;
    let same = 0;
    let at = -1;
    while (alarm && alarm.nanos <= targetNanos) {
      if (alarm.nanos === at) {
        if (++same > HANG_ALARMS) {
          throw new EmulatorHalt(
            `emulator hang: an alarm fired ${HANG_ALARMS} times at t = ${(at / 1e3).toFixed(1)} µs`,
          );
        }
      } else {
        same = 0;
        at = alarm.nanos;
      }
      this.nextAlarm = alarm.next;
      this.nanosCounter = alarm.nanos;
      alarm.scheduled = false;
      alarm.callback();
      alarm = this.nextAlarm;
    }
    this.nanosCounter = targetNanos;
  };
}
