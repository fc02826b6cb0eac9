// The simulated MPU-6050, driven through the emulated I2C controller's registers as the firmware's
// driver drives it: WHO_AM_I, the init writes, the 14-byte burst at the configured scales, NACKs.
import assert from 'node:assert/strict';
import { test } from 'node:test';
import { Mpu6050, REG } from '../src/mpu6050.mjs';
import { applyPatches } from '../src/patches.mjs';
import { I2C0, bareChip } from './support.mjs';

applyPatches();

const DATA_CMD = I2C0 + 0x10;
const READ = 1 << 8;
const STOP = 1 << 9;
const RESTART = 1 << 10;

function bus(imu) {
  const mcu = bareChip();
  imu.attach(mcu.i2c[0]);
  mcu.writeUint32(I2C0 + 0x04, 0x68);
  mcu.writeUint32(I2C0 + 0x6c, 1);
  const write = (reg, ...bytes) => {
    const all = [reg, ...bytes];
    all.forEach((b, i) => mcu.writeUint32(DATA_CMD, b | (i === all.length - 1 ? STOP : 0)));
  };
  const read = (reg, n) => {
    mcu.writeUint32(DATA_CMD, reg);
    const out = [];
    for (let i = 0; i < n; i++) {
      mcu.writeUint32(DATA_CMD, READ | (i === 0 ? RESTART : 0) | (i === n - 1 ? STOP : 0));
      out.push(mcu.readUint32(DATA_CMD) & 0xff);
    }
    return out;
  };
  const abort = () => mcu.readUint32(I2C0 + 0x80);
  return { write, read, abort };
}

const words = (b) => Array.from({ length: b.length / 2 }, (_, i) => ((b[2 * i] << 8) | b[2 * i + 1]) << 16 >> 16);

test('WHO_AM_I, asleep until woken, then the burst at ±2 g and ±250 deg/s', () => {
  const imu = new Mpu6050({ offsets: { accel: [150, 0, -300], gyro: [0, 45, 0] }, tempC: 25 });
  const b = bus(imu);
  assert.deepEqual(b.read(REG.WHO_AM_I, 1), [0x68]);
  const theta = (10 * Math.PI) / 180;
  imu.setState({ fBar: Math.sin(theta), fNormal: Math.cos(theta), rate: 5 });
  assert.deepEqual(words(b.read(REG.ACCEL_XOUT_H, 14)), [0, 0, 0, 0, 0, 0, 0], 'asleep');
  b.write(REG.PWR_MGMT_1, 0x01);
  b.write(REG.CONFIG, 3, 0, 0); // CONFIG, GYRO_CONFIG, ACCEL_CONFIG in one write
  const [ax, ay, az, temp, gx, gy, gz] = words(b.read(REG.ACCEL_XOUT_H, 14));
  assert.equal(ax, Math.round(150 + 16384 * Math.sin(theta)));
  assert.equal(ay, 0);
  assert.equal(az, Math.round(-300 + 16384 * Math.cos(theta)));
  assert.equal(temp, Math.round((25 - 36.53) * 340));
  assert.deepEqual([gx, gy, gz], [0, 45 + 5 * 131, 0]);
  assert.deepEqual(b.read(REG.CONFIG, 3), [3, 0, 0], 'the configuration reads back');
});

test('the ranges follow FS_SEL and AFS_SEL, and the readings saturate', () => {
  const imu = new Mpu6050({ offsets: { accel: [0, 0, 0], gyro: [0, 0, 0] } });
  const b = bus(imu);
  b.write(REG.PWR_MGMT_1, 0x01);
  b.write(REG.GYRO_CONFIG, 1 << 3, 2 << 3); // ±500 deg/s, ±8 g
  imu.setState({ fBar: 0.5, fNormal: -1, rate: -100 });
  const [ax, , az, , , gy] = words(b.read(REG.ACCEL_XOUT_H, 14));
  assert.deepEqual([ax, az, gy], [2048, -4096, -6550]);
  imu.setState({ fBar: 40, fNormal: 0, rate: 1e4 });
  const [sx, , , , , sg] = words(b.read(REG.ACCEL_XOUT_H, 14));
  assert.deepEqual([sx, sg], [32767, 32767]);
});

test('a missing part NACKs its address', () => {
  const imu = new Mpu6050();
  imu.present = false;
  const b = bus(imu);
  b.write(REG.PWR_MGMT_1, 0x01);
  assert.equal(b.abort() & 1, 1, 'ABRT_7B_ADDR_NOACK');
});
