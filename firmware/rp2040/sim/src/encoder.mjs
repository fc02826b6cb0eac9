// The pivot's quadrature encoder on two GPIO inputs (GP14 = A, GP15 = B): a count target from the
// rig, reached one edge at a time on the emulated clock, A leading B when the count grows
// ((A, B): 00 -> 10 -> 11 -> 01 -> 00, firmware/drivers/src/encoder.rs's forward direction).
// Edges are at least MIN_EDGE_NS apart (the PIO program samples every 5 µs, so it sees each one);
// a target further away than one slice allows is reached over the following slices. (Each edge
// brings the PIO blocks to its instant first: src/patches.mjs hooks every GPIO input change.)
export const MIN_EDGE_NS = 20000;

/** (A, B) for a count: the Gray code's state. */
export function quadratureState(count) {
  const phase = ((count % 4) + 4) % 4;
  return [
    [false, false],
    [true, false],
    [true, true],
    [false, true],
  ][phase];
}

export class Encoder {
  /**
   * @param mcu rp2040js RP2040
   * @param pins [a, b] GPIO numbers
   */
  constructor(mcu, pins = [14, 15]) {
    this.mcu = mcu;
    this.pins = pins.map((p) => mcu.gpio[p]);
    this.count = 0;
    this.target = 0;
    this.edges = 0;
    this.alarm = mcu.clock.createAlarm(() => this.edge());
    this.drive();
  }

  drive() {
    const [a, b] = quadratureState(this.count);
    this.pins[0].setInputValue(a);
    this.pins[1].setInputValue(b);
  }

  /** Moves towards `target` counts over the next `sliceNs` of emulated time. */
  moveTo(target, sliceNs) {
    this.target = target;
    const steps = Math.abs(target - this.count);
    if (steps === 0) return;
    this.spacing = Math.max(MIN_EDGE_NS, Math.floor(sliceNs / (steps + 1)));
    if (!this.alarm.scheduled) this.alarm.schedule(this.spacing);
  }

  edge() {
    this.alarm.scheduled = false;
    if (this.count === this.target) return;
    this.count += this.target > this.count ? 1 : -1;
    this.edges++;
    this.drive();
    if (this.count !== this.target) this.alarm.schedule(this.spacing);
  }
}
