#!/usr/bin/env node
// The RP2040 image flown in rp2040js, an emulator of its own chip (docs/firmware.md):
//
//   node firmware/rp2040/sim/src/main.mjs --uf2 IMAGE.uf2 --link LINK --plant PLANT.wasm
//        [--elf IMAGE] [--tworotor BIN] [--seed N] [--time-scale S]
//
// boots the UF2 that `scripts/firmware.sh build` writes and wires the rig around it: the USB
// CDC-ACM port to a pseudo-terminal (LINK, a symlink to it, which `tworotor calibrate` and
// `tworotor serve --rig serial:LINK` open as a Pico; `tworotor rig-sidecar` holds it), the
// MPU-6050 on I2C0, the encoder on GP14 and GP15, the ESC pulses read back from GP2 and GP3, and
// the plant that turns them into motion: the core's, built for wasm32
// (crates/tworotor-plant-wasm). It runs until SIGINT or SIGTERM.
//
// The ELF beside the UF2 (default: its path without `.uf2`) gives the address of the firmware's
// counters, which `stats` reads out of RAM as a debug probe would.
//
// Events go to stdout as JSON lines (`esc`, `led`, `usb`, `linked`, `stats`, `end`); stdin takes
// commands, one a line: `stats`, `imu missing` (the MPU-6050 stops answering: every transfer is
// NACKed), `imu present`. A run the emulator cannot continue (a watchdog reset, a hang, an
// rp2040js error) ends with an `end` event naming why and exit code 1.
import { readFileSync } from 'node:fs';
import { createInterface } from 'node:readline';
import { setTimeout as sleep } from 'node:timers/promises';
import { Chip, Pacer } from './chip.mjs';
import { Counters } from './counters.mjs';
import { Encoder } from './encoder.mjs';
import { Mpu6050 } from './mpu6050.mjs';
import { PulseMeter, watchLevel } from './pins.mjs';
import { Plant } from './plant.mjs';
import { Sidecar } from './sidecar.mjs';
import { UsbHost } from './usb.mjs';

/** The board's pins (firmware/rp2040/src/main.rs, docs/firmware.md's wiring table). */
const PINS = { escRight: 2, escLeft: 3, encoderA: 14, encoderB: 15, led: 25 };
/** The emulated time between two plant steps (the plant's step, crates/tworotor-plant-wasm). */
const SLICE_NS = 1e6;

function usage(message) {
  process.stderr.write(
    `rp2040-sim: ${message}\nusage: main.mjs --uf2 IMAGE.uf2 --link LINK --plant PLANT.wasm [--elf IMAGE] [--tworotor BIN] [--seed N] [--time-scale S]\n`,
  );
  process.exit(2);
}

function parseArgs(argv) {
  const a = { tworotor: process.env.TWOROTOR ?? 'tworotor', seed: 1, timeScale: 1 };
  for (let i = 0; i < argv.length; i++) {
    const key = argv[i];
    const value = argv[++i];
    if (value === undefined) usage(`${key} needs a value`);
    if (key === '--uf2') a.uf2 = value;
    else if (key === '--link') a.link = value;
    else if (key === '--elf') a.elf = value;
    else if (key === '--plant') a.plant = value;
    else if (key === '--tworotor') a.tworotor = value;
    else if (key === '--seed') {
      a.seed = Number(value);
      if (!Number.isInteger(a.seed) || a.seed < 0) usage(`--seed ${value}: must be an integer >= 0`);
    } else if (key === '--time-scale') {
      a.timeScale = Number(value);
      if (!(a.timeScale > 0 && a.timeScale <= 1)) usage(`--time-scale ${value}: must be in (0, 1]`);
    } else usage(`unknown option ${key}`);
  }
  if (!a.uf2) usage('--uf2 is required');
  if (!a.link) usage('--link is required');
  if (!a.plant) usage('--plant is required');
  a.elf ??= a.uf2.replace(/\.uf2$/, '');
  return a;
}

function emit(event) {
  process.stdout.write(`${JSON.stringify({ unix_ms: Date.now(), ...event })}\n`);
}

class Harness {
  constructor(args) {
    let image;
    try {
      image = readFileSync(args.uf2);
    } catch (e) {
      usage(`cannot read ${args.uf2}: ${e.message}`);
    }
    this.chip = new Chip(image);
    const mcu = this.chip.mcu;
    this.mcu = mcu;
    try {
      this.counters = new Counters(mcu, readFileSync(args.elf));
    } catch (e) {
      usage(`${args.elf}: ${e.message}`);
    }
    this.lastRxNs = -Infinity;
    this.usb = new UsbHost(mcu, {
      onData: (b) => this.sidecar.tx(b),
      onConfigured: () => emit({ event: 'usb', state: 'configured', t_us: this.tUs() }),
    });
    this.imu = new Mpu6050();
    this.imu.attach(mcu.i2c[0]);
    this.encoder = new Encoder(mcu, [PINS.encoderA, PINS.encoderB]);
    this.esc = [new PulseMeter(mcu, PINS.escRight), new PulseMeter(mcu, PINS.escLeft)];
    this.reported = [NaN, NaN];
    watchLevel(mcu, PINS.led, (ns, on) => emit({ event: 'led', t_us: ns / 1e3, on }));
    try {
      this.plant = new Plant(args.plant, args.seed);
    } catch (e) {
      usage(e.message);
    }
    this.sidecar = new Sidecar({
      tworotor: args.tworotor,
      link: args.link,
      onRx: (b) => {
        this.lastRxNs = mcu.clock.nanos;
        this.usb.send(b);
        this.wake?.();
      },
      onExit: (why) => this.chip.halt(why),
    });
    this.timeScale = args.timeScale;
    this.wallStart = performance.now();
    this.busyMs = 0;
  }

  tUs() {
    return this.mcu.clock.nanos / 1e3;
  }

  /**
   * One `esc` event when either pulse width moved by more than 0.5 µs, timed at the end of the
   * pulse that showed it (a slice holds at most one pulse per pin: 2.5 ms apart).
   */
  reportEsc() {
    const w = this.esc.map((m) => m.width);
    // Written so that the first width (beside the NaN of nothing reported yet) counts as moved.
    const moved = w.map((x, i) => !(Math.abs(x - this.reported[i]) <= 0.5));
    if (!moved.some(Boolean)) return;
    this.reported = w;
    const ns = Math.max(...this.esc.map((m, i) => (moved[i] ? m.fallNs : -Infinity)));
    const at = Number.isFinite(ns) ? ns : this.mcu.clock.nanos; // a pin gone quiet: now
    emit({
      event: 'esc',
      t_us: at / 1e3,
      right_us: w[0],
      left_us: w[1],
      // Since the host's last bytes reached the device: the watchdog's deadline runs from there.
      since_rx_us: (at - this.lastRxNs) / 1e3,
    });
  }

  stats() {
    const s = this.chip.stats;
    const emuS = this.mcu.clock.nanos / 1e9;
    const wallS = (performance.now() - this.wallStart) / 1e3;
    return {
      event: 'stats',
      t_us: this.tUs(),
      instructions: s.instructions,
      cycles: s.cycles,
      idle_us: s.idleNs / 1e3,
      // Emulated seconds per second of the harness's own work (execution, plant, I/O; not the
      // waits that pace it to the wall clock): how much faster than real time it could run.
      speed: emuS / (this.busyMs / 1e3),
      wall_s: wallS,
      stalls: this.pacer?.stalls ?? 0,
      // The most the harness lagged the wall clock since the last `stats` (the command resets it).
      max_lag_ms: this.pacer?.takeMaxLag() ?? 0,
      esc_us: this.esc.map((m) => m.width),
      encoder: this.encoder.count,
      encoder_edges: this.encoder.edges,
      imu_present: this.imu.present,
      usb_configured: this.usb.configured,
      counters: this.counters.read(),
    };
  }

  command(line) {
    const cmd = line.trim();
    if (cmd === 'stats') emit(this.stats());
    else if (cmd === 'imu missing' || cmd === 'imu present') {
      this.imu.present = cmd === 'imu present';
      emit({ event: 'imu', t_us: this.tUs(), present: this.imu.present });
    } else if (cmd) emit({ event: 'error', message: `unknown command '${cmd}'` });
  }

  async run() {
    const { slave } = await this.sidecar.ready;
    emit({
      event: 'linked',
      slave,
      dt_us: SLICE_NS / 1e3,
      time_scale: this.timeScale,
      imu_offsets: this.imu.offsets,
    });
    this.chip.boot();
    const clock = this.mcu.clock;
    this.pacer = new Pacer(performance.now(), clock.nanos, { scale: this.timeScale });
    let plant = { encoder: 0, fBar: 0, fNormal: 1, rate: 0 };
    while (!this.chip.halted) {
      const t0 = performance.now();
      this.usb.pump();
      this.imu.setState(plant);
      this.encoder.moveTo(plant.encoder, SLICE_NS);
      this.chip.execute(clock.nanos + SLICE_NS);
      this.reportEsc();
      try {
        plant = this.plant.step(this.esc[0].width, this.esc[1].width);
      } catch (e) {
        this.chip.halt(`the plant failed: ${e.message}`);
      }
      this.busyMs += performance.now() - t0;
      const wait = this.pacer.waitMs(performance.now(), clock.nanos);
      if (wait > 0.2) {
        // Host bytes end the wait early: they are answered at once, as a board would.
        await Promise.race([sleep(wait), new Promise((r) => (this.wake = r))]);
        this.wake = null;
      } else {
        // Behind the wall clock: still let the host's bytes and the commands in.
        await new Promise((r) => setImmediate(r));
      }
    }
    return this.chip.halted;
  }
}

async function main() {
  const args = parseArgs(process.argv.slice(2));
  const h = new Harness(args);
  const stop = (sig) => {
    emit({ ...h.stats(), event: 'end', reason: sig, error: false });
    h.sidecar.close();
    process.exit(0);
  };
  process.on('SIGINT', () => stop('SIGINT'));
  process.on('SIGTERM', () => stop('SIGTERM'));
  createInterface({ input: process.stdin }).on('line', (l) => h.command(l));
  let why;
  try {
    why = await h.run();
  } catch (e) {
    why = e.message;
  }
  process.stderr.write(`rp2040-sim: ${why}\n`);
  emit({ ...h.stats(), event: 'end', reason: why, error: true });
  h.sidecar.close();
  process.exit(1);
}

main();
