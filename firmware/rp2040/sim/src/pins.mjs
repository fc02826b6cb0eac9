// What the harness reads off the chip's output pins: the ESC pulse widths, from each pin's rising
// and falling edges on the emulated clock (as a scope or the ESC sees them), and the LED's level.
import { GPIOPinState } from 'rp2040js';

/** A pulse train on one pin: the width of the last whole pulse, and when it ended. */
export class PulseMeter {
  /** @param staleNs a pin without a rising edge for this long carries no pulses (width 0) */
  constructor(mcu, pin, staleNs = 10e6) {
    this.clock = mcu.clock;
    this.staleNs = staleNs;
    this.widthUs = 0;
    this.rise = null;
    this.lastEdge = -Infinity;
    /** When the last whole pulse ended (ns). */
    this.fallNs = -Infinity;
    this.pulses = 0;
    mcu.gpio[pin].addListener((state) => this.edge(state === GPIOPinState.High));
  }

  edge(high) {
    const now = this.clock.nanos;
    if (high) {
      this.rise = now;
    } else if (this.rise !== null) {
      this.widthUs = (now - this.rise) / 1e3;
      this.rise = null;
      this.fallNs = now;
      this.pulses++;
    }
    this.lastEdge = now;
  }

  /** The width (µs) the ESC holds now: the last pulse's, or 0 once the pin has gone quiet. */
  get width() {
    return this.clock.nanos - this.lastEdge > this.staleNs ? 0 : this.widthUs;
  }
}

/** A pin's level changes, as `(onNs, high)` to a callback. */
export function watchLevel(mcu, pin, onChange) {
  mcu.gpio[pin].addListener((state) => onChange(mcu.clock.nanos, state === GPIOPinState.High));
}
