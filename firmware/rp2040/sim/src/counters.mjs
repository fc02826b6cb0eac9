// The firmware's own counters, read out of the emulated RAM as a debug probe reads them: the
// `TWOROTOR_STATS` block of firmware/rp2040/src/stats.rs, found by its symbol in the ELF. The block
// names its words itself (a pointer to the comma-separated names in flash), so nothing here
// repeats the firmware's layout.
import { findSymbol } from './elf.mjs';

export const SYMBOL = 'TWOROTOR_STATS';
const MAGIC = 0x54575253;

export class Counters {
  /** @param elf the image's ELF (bytes) */
  constructor(mcu, elf) {
    this.mcu = mcu;
    const sym = findSymbol(elf, SYMBOL);
    if (!sym) throw new Error(`the ELF has no ${SYMBOL} symbol (an image older than the harness?)`);
    this.address = sym.address;
  }

  /** `{ name: value }`, or null before the firmware's first write. */
  read() {
    const m = this.mcu;
    const word = (i) => m.readUint32(this.address + 4 * i);
    if (word(0) !== MAGIC) return null;
    const [at, len] = [word(1), word(2)];
    let names = '';
    for (let k = 0; k < len; k++) names += String.fromCharCode(m.readUint8(at + k));
    return Object.fromEntries(names.split(',').map((n, i) => [n, word(3 + i)]));
  }
}
