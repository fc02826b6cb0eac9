// The emulated RP2040 with the image in its flash, and the loop that runs it: the CPU instruction
// by instruction on the emulated clock (idle time skipped to the next alarm), in slices that the
// harness paces to the wall clock, so that the host sees the firmware's timing as on a board.
// Emulated time runs ahead of wall time whenever the core sleeps (WFE/WFI jumps to the next
// alarm); a run loop that did not wait would answer the host's frames from the future and trip
// the firmware's watchdog between two frames that were 24.3 ms apart on the host's clock.
import { RP2040 } from 'rp2040js';
import { applyPatches, EmulatorHalt } from './patches.mjs';
import { loadUf2 } from './uf2.mjs';

/** Where the boot ROM enters the second-stage boot loader, and the stack it gives it. */
export const BOOT2_ENTRY = 0x10000000;
export const BOOT_STACK = 0x20042000;

/**
 * rp2040js's default logger throws on `error` and prints every debug line. This one drops debug
 * and info, prints each distinct warning and error once (with a count kept), and hands errors to
 * `onError`: rp2040js says `error` for what it cannot emulate, and a run past that is not a run of
 * the image.
 */
export class QuietLogger {
  constructor(onError = () => {}) {
    this.onError = onError;
    this.counts = new Map();
  }

  note(level, component, message) {
    const key = `${level} [${component}] ${message}`;
    const n = (this.counts.get(key) ?? 0) + 1;
    this.counts.set(key, n);
    if (n === 1) process.stderr.write(`rp2040js ${key}\n`);
  }

  debug() {}
  info() {}
  warn(component, message) {
    this.note('warning', component, message);
  }
  error(component, message) {
    this.note('error', component, message);
    this.onError(`rp2040js error [${component}] ${message}`);
  }
}

export class Chip {
  constructor(uf2Bytes) {
    applyPatches();
    this.halted = null;
    this.mcu = new RP2040();
    this.mcu.logger = new QuietLogger((m) => this.halt(m));
    this.blocks = loadUf2(this.mcu, uf2Bytes);
    this.watchdog = this.mcu.peripherals[0x40058];
    this.watchdog.onWatchdogTrigger = () =>
      this.halt(
        `the RP2040 watchdog reset the chip at t = ${(this.mcu.clock.nanos / 1e6).toFixed(3)} ms ` +
          '(the firmware stopped feeding it: an executor that hangs)',
      );
    this.stats = { instructions: 0, cycles: 0, idleNs: 0 };
  }

  /** Enters boot2 as the boot ROM does once it has found a valid one in flash. */
  boot() {
    const core = this.mcu.core;
    core.SP = BOOT_STACK;
    core.LR = 0; // boot2 then jumps to the vector table at 0x10000100 instead of returning
    core.PC = BOOT2_ENTRY;
  }

  /** Ends the run: the loop stops at the next instruction. */
  halt(message) {
    if (!this.halted) this.halted = message;
  }

  /** Runs the CPU until the emulated clock reaches `untilNs` (or the run is halted). */
  execute(untilNs) {
    const { core, clock } = this.mcu;
    const s = this.stats;
    try {
      while (clock.nanos < untilNs && !this.halted) {
        if (core.waiting) {
          const next = clock.nextAlarm;
          const to = next ? Math.min(next.nanos, untilNs) : untilNs;
          const dt = Math.max(0, to - clock.nanos);
          s.idleNs += dt;
          clock.tick(dt);
        } else {
          const cycles = core.executeInstruction();
          s.instructions++;
          s.cycles += cycles;
          clock.tick((cycles * 1e9) / this.mcu.clkSys);
        }
      }
    } catch (e) {
      if (e instanceof EmulatorHalt) this.halt(e.message);
      else this.halt(`emulator error at t = ${(clock.nanos / 1e6).toFixed(3)} ms: ${e.stack ?? e}`);
    }
  }
}

/**
 * Keeps emulated time at wall time (times `scale`: emulated seconds per wall second, 1 for real
 * time): after each slice, how long to wait (ms) before the next. A harness that fell behind
 * catches up at full speed, so that the plant beside the chip still moves through as many seconds
 * as the host's clock; a lag of more than `stallMs` is counted as a stall. Only a lag beyond
 * `rebaseMs` (the process was stopped, a debugger) is given up: counting starts again from where
 * it is.
 */
export class Pacer {
  constructor(nowMs, emuNs, { scale = 1, stallMs = 50, rebaseMs = 1000 } = {}) {
    this.wall0 = nowMs;
    this.emu0 = emuNs;
    this.scale = scale;
    this.stallMs = stallMs;
    this.rebaseMs = rebaseMs;
    this.stalls = 0;
    this.behind = false;
    this.maxLagMs = 0;
  }

  /** The largest lag (ms) since the last call. */
  takeMaxLag() {
    const m = this.maxLagMs;
    this.maxLagMs = 0;
    return m;
  }

  waitMs(nowMs, emuNs) {
    const lead = (emuNs - this.emu0) / 1e6 / this.scale - (nowMs - this.wall0);
    this.maxLagMs = Math.max(this.maxLagMs, -lead);
    const behind = lead < -this.stallMs;
    if (behind && !this.behind) this.stalls++;
    this.behind = behind;
    if (lead < -this.rebaseMs) {
      this.wall0 = nowMs;
      this.emu0 = emuNs;
      return 0;
    }
    return Math.max(0, lead);
  }
}
