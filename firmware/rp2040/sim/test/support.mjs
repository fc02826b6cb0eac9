// Shared helpers of the harness's tests: a bare chip (no image) and its registers.
import { RP2040 } from 'rp2040js';

export const PIO0 = 0x50200000;
export const I2C0 = 0x40044000;
export const WATCHDOG = 0x40058000;
export const DPRAM = 0x50100000;

/** An RP2040 with nothing in flash, its logger silent (a test sees what it asks for). */
export function bareChip() {
  const mcu = new RP2040();
  mcu.logger = { debug() {}, info() {}, warn() {}, error(c, m) { throw new Error(`${c}: ${m}`); } };
  return mcu;
}

/** Loads PIO0 state machine `sm` with `program` at 0 and a clock divider (int, frac/256). */
export function pioProgram(mcu, sm, program, divInt, divFrac = 0) {
  program.forEach((w, i) => mcu.writeUint32(PIO0 + 0x48 + 4 * i, w));
  const base = PIO0 + 0xc8 + 0x18 * sm;
  mcu.writeUint32(base, ((divInt << 16) | (divFrac << 8)) >>> 0); // CLKDIV
  mcu.writeUint32(base + 0x04, (31 << 12) | (0 << 7)); // EXECCTRL: wrap 31 -> 0
}

export const PIO_CTRL = PIO0;
export const PIO_FLEVEL = PIO0 + 0x0c;
/** SMn_INSTR: runs one instruction at once. */
export const pioInstr = (sm) => PIO0 + 0xd8 + 0x18 * sm;
/** SMn_SHIFTCTRL. */
export const pioShiftCtrl = (sm) => PIO0 + 0xd0 + 0x18 * sm;

// PIO words (RP2040 datasheet §3.4): what the tests run.
export const MOV_X_NOT_NULL = 0xa02b; // mov x, ~null: X = 0xffffffff
export const JMP_XDEC_0 = 0x0040; // jmp x-- 0: X decrements once per execution
export const JMP_XDEC_0_DELAY3 = 0x0340; // the same with 3 delay cycles: 4 clocks each
export const PUSH_NOBLOCK = 0x8000;
