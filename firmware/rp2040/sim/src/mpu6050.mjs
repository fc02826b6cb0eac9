// A simulated MPU-6050 on an rp2040js I2C bus: the part of InvenSense's register map
// (RM-MPU-6000A-00 rev 4.2) that firmware/drivers/src/mpu6050.rs uses. WHO_AM_I reads 0x68; the
// part powers up asleep (PWR_MGMT_1 = 0x40) and reads zeros until woken; GYRO_CONFIG FS_SEL and
// ACCEL_CONFIG AFS_SEL set the scales (131 / 2^FS_SEL counts per deg/s, 16384 / 2^AFS_SEL per g);
// the 14 registers from ACCEL_XOUT_H are latched when a read starts, so a burst is one sample.
// The register pointer increments on every byte, read or written. The physics comes from the rig
// (`setState`): the specific force along the bar and normal to it, and the rate about the pivot,
// with the core's noise already in them. Mounting as the firmware's `AXES` default assumes: X
// along the bar, Z normal to it (up at level), the pivot on Y.
import { I2CMode } from 'rp2040js';

export const REG = {
  CONFIG: 0x1a,
  GYRO_CONFIG: 0x1b,
  ACCEL_CONFIG: 0x1c,
  ACCEL_XOUT_H: 0x3b,
  PWR_MGMT_1: 0x6b,
  WHO_AM_I: 0x75,
};
const BURST = 14;

/**
 * A raw offset per axis (counts), as every real part has (within the datasheet's zero-g and
 * zero-rate tolerances: 24 mg, -37 mg, 2.3 deg/s); the calibration finds them.
 */
export const DEFAULT_OFFSETS = { accel: [400, 0, -600], gyro: [0, 300, 0] };

function i16(v) {
  return Math.max(-32768, Math.min(32767, Math.round(v)));
}

export class Mpu6050 {
  constructor({ address = 0x68, offsets = DEFAULT_OFFSETS, tempC = 25 } = {}) {
    this.address = address;
    this.offsets = offsets;
    this.tempC = tempC;
    /** false: the part does not answer (unplugged): every transfer to it is NACKed. */
    this.present = true;
    this.state = { fBar: 0, fNormal: 1, rate: 0 };
    this.reset();
  }

  reset() {
    this.regs = new Uint8Array(128);
    this.regs[REG.PWR_MGMT_1] = 0x40;
    this.regs[REG.WHO_AM_I] = 0x68;
    this.pointer = 0;
    this.latched = new Uint8Array(BURST);
  }

  /** The rig's state now: specific force (g) along the bar and normal to it, rate (deg/s). */
  setState(s) {
    this.state = s;
  }

  get asleep() {
    return (this.regs[REG.PWR_MGMT_1] & 0x40) !== 0;
  }

  /** The 14 data registers for the state now, at the configured scales. */
  sample() {
    const out = new Uint8Array(BURST);
    if (this.asleep) return out;
    const perG = 16384 >> ((this.regs[REG.ACCEL_CONFIG] >> 3) & 3);
    const perDps = 131 / (1 << ((this.regs[REG.GYRO_CONFIG] >> 3) & 3));
    const { fBar, fNormal, rate } = this.state;
    const a = this.offsets.accel;
    const g = this.offsets.gyro;
    const words = [
      i16(a[0] + fBar * perG),
      i16(a[1]),
      i16(a[2] + fNormal * perG),
      i16((this.tempC - 36.53) * 340),
      i16(g[0]),
      i16(g[1] + rate * perDps),
      i16(g[2]),
    ];
    const view = new DataView(out.buffer);
    words.forEach((w, i) => view.setInt16(2 * i, w, false));
    return out;
  }

  read(reg) {
    if (reg >= REG.ACCEL_XOUT_H && reg < REG.ACCEL_XOUT_H + BURST) {
      return this.latched[reg - REG.ACCEL_XOUT_H];
    }
    return this.regs[reg & 0x7f];
  }

  write(reg, value) {
    if (reg === REG.WHO_AM_I || (reg >= REG.ACCEL_XOUT_H && reg < REG.ACCEL_XOUT_H + BURST)) {
      return; // read-only
    }
    if (reg === REG.PWR_MGMT_1 && value & 0x80) {
      this.reset(); // DEVICE_RESET: every register to its power-up value
      return;
    }
    this.regs[reg & 0x7f] = value;
  }

  /** Answers the transfers on `i2c` (an rp2040js RPI2C) addressed to this part. */
  attach(i2c) {
    let first = false;
    i2c.onStart = () => i2c.completeStart();
    i2c.onConnect = (address, mode) => {
      if (!this.present || address !== this.address) {
        i2c.completeConnect(false);
        return;
      }
      first = mode === I2CMode.Write;
      if (mode === I2CMode.Read) this.latched = this.sample();
      i2c.completeConnect(true);
    };
    i2c.onWriteByte = (value) => {
      if (first) {
        this.pointer = value & 0x7f;
        first = false;
      } else {
        this.write(this.pointer, value);
        this.pointer = (this.pointer + 1) & 0x7f;
      }
      i2c.completeWrite(true);
    };
    i2c.onReadByte = () => {
      const v = this.read(this.pointer);
      this.pointer = (this.pointer + 1) & 0x7f;
      i2c.completeRead(v);
    };
    i2c.onStop = () => i2c.completeStop();
  }
}
