// The UF2 reader: what the boot ROM accepts lands in flash, anything else is refused by name.
import assert from 'node:assert/strict';
import { test } from 'node:test';
import { applyPatches } from '../src/patches.mjs';
import { FLASH_BASE, loadUf2, parseUf2, RP2040_FAMILY } from '../src/uf2.mjs';
import { bareChip } from './support.mjs';

applyPatches();

/** A UF2 of `payloads` (Uint8Array each) at consecutive 256-byte pages from `address`. */
function uf2(payloads, { address = FLASH_BASE, family = RP2040_FAMILY, count } = {}) {
  const out = new Uint8Array(512 * payloads.length);
  const v = new DataView(out.buffer);
  payloads.forEach((p, i) => {
    const o = 512 * i;
    v.setUint32(o, 0x0a324655, true);
    v.setUint32(o + 4, 0x9e5d5157, true);
    v.setUint32(o + 8, 0x2000, true);
    v.setUint32(o + 12, address + 256 * i, true);
    v.setUint32(o + 16, p.length, true);
    v.setUint32(o + 20, i, true);
    v.setUint32(o + 24, count ?? payloads.length, true);
    v.setUint32(o + 28, family, true);
    out.set(p, o + 32);
    v.setUint32(o + 508, 0x0ab16f30, true);
  });
  return out;
}

const page = (b) => new Uint8Array(256).fill(b);

test('blocks land at their flash addresses, the rest erased', () => {
  const mcu = bareChip();
  assert.equal(loadUf2(mcu, uf2([page(0x11), page(0x22)], { address: FLASH_BASE + 0x100 })), 2);
  assert.equal(mcu.flash[0xff], 0xff);
  assert.equal(mcu.flash[0x100], 0x11);
  assert.equal(mcu.flash[0x1ff], 0x11);
  assert.equal(mcu.flash[0x200], 0x22);
  assert.equal(mcu.flash[0x300], 0xff);
  assert.equal(mcu.readUint32(FLASH_BASE + 0x100), 0x11111111);
});

test('what the boot ROM would refuse is refused, naming the block and why', () => {
  const ok = uf2([page(1), page(2)]);
  const cases = [
    [ok.subarray(0, 700), /not a whole number of 512-byte blocks/],
    [uf2([page(1)], { family: 0xe48bff59 }), /block 0: family e48bff59 is not the RP2040's/],
    [uf2([page(1), page(2)], { count: 3 }), /block 0: numbered 0 of 3, expected 0 of 2/],
    [uf2([page(1)], { address: 0x20000000 }), /block 0: address 0x20000000 is outside the flash/],
  ];
  const badMagic = ok.slice();
  badMagic[512 + 508] ^= 1;
  cases.push([badMagic, /block 1: bad magic numbers/]);
  for (const [bytes, says] of cases) assert.throws(() => parseUf2(bytes), says);
});
