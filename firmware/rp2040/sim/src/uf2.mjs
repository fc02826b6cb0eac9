// The UF2 that `scripts/firmware.sh build` writes, read as the RP2040's boot ROM takes it off its
// USB drive (Microsoft's UF2 format: 512-byte blocks, each a 256-byte payload for a flash
// address), into the emulator's flash. scripts/uf2.py writes and checks the same layout.
export const UF2_MAGIC_START0 = 0x0a324655;
export const UF2_MAGIC_START1 = 0x9e5d5157;
export const UF2_MAGIC_END = 0x0ab16f30;
export const FLAG_FAMILY_ID = 0x2000;
export const RP2040_FAMILY = 0xe48bff56;
export const FLASH_BASE = 0x10000000;

/**
 * The blocks of a UF2 image as `{ address, data }`, checked: magic numbers, the RP2040 family,
 * block numbering, payloads inside the flash. Throws an Error naming the block and the problem.
 */
export function parseUf2(bytes, flashSize = 16 * 1024 * 1024) {
  if (bytes.length === 0 || bytes.length % 512 !== 0) {
    throw new Error(`UF2: ${bytes.length} bytes is not a whole number of 512-byte blocks`);
  }
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  const blocks = [];
  const count = bytes.length / 512;
  for (let i = 0; i < count; i++) {
    const o = i * 512;
    const word = (k) => view.getUint32(o + k, true);
    if (word(0) !== UF2_MAGIC_START0 || word(4) !== UF2_MAGIC_START1 || word(508) !== UF2_MAGIC_END) {
      throw new Error(`UF2 block ${i}: bad magic numbers (not a UF2 file?)`);
    }
    const flags = word(8);
    const address = word(12);
    const size = word(16);
    const blockNo = word(20);
    const numBlocks = word(24);
    const family = word(28);
    if (!(flags & FLAG_FAMILY_ID) || family !== RP2040_FAMILY) {
      throw new Error(
        `UF2 block ${i}: family ${family.toString(16)} is not the RP2040's (${RP2040_FAMILY.toString(16)})`,
      );
    }
    if (blockNo !== i || numBlocks !== count) {
      throw new Error(`UF2 block ${i}: numbered ${blockNo} of ${numBlocks}, expected ${i} of ${count}`);
    }
    if (size === 0 || size > 476) {
      throw new Error(`UF2 block ${i}: payload of ${size} bytes (at most 476)`);
    }
    if (address < FLASH_BASE || address + size > FLASH_BASE + flashSize) {
      throw new Error(`UF2 block ${i}: address 0x${address.toString(16)} is outside the flash`);
    }
    blocks.push({ address, data: bytes.subarray(o + 32, o + 32 + size) });
  }
  return blocks;
}

/** Writes the image into `mcu.flash` (erased first, as the boot ROM erases what it writes). */
export function loadUf2(mcu, bytes) {
  const blocks = parseUf2(bytes, mcu.flash.length);
  mcu.flash.fill(0xff);
  for (const b of blocks) mcu.flash.set(b.data, b.address - FLASH_BASE);
  return blocks.length;
}
