// The rig's physics beside the chip: the core's plant and sensors (crates/tworotor-plant-wasm,
// the model every other rig flies), compiled to wasm32 and called in this process, one step per
// millisecond of emulated time with the two ESC pulse widths the pins carried.
import { readFileSync } from 'node:fs';

export class Plant {
  /** @param wasm the path of tworotor_plant_wasm.wasm */
  constructor(wasm, seed = 1) {
    let bytes;
    try {
      bytes = readFileSync(wasm);
    } catch (e) {
      throw new Error(`cannot read the plant ${wasm}: ${e.message}`);
    }
    const { exports } = new WebAssembly.Instance(new WebAssembly.Module(bytes), {});
    this.x = exports;
    this.handle = exports.plant_new(seed >>> 0);
    if (!this.handle) throw new Error('the plant refused its configuration');
  }

  /**
   * Holds the pulse widths (µs; 0 for a pin without pulses) over one millisecond; returns the
   * state it ends in: `{ t, theta, encoder, fBar, fNormal, rate }` (s, deg, counts, g, g, deg/s).
   */
  step(rightUs, leftUs) {
    const at = this.x.plant_step(this.handle, rightUs, leftUs);
    // A fresh view each time: the wasm memory's buffer changes if it ever grows.
    const [t, theta, encoder, fBar, fNormal, rate] = new Float64Array(this.x.memory.buffer, at, 6);
    return { t, theta, encoder, fBar, fNormal, rate };
  }
}
