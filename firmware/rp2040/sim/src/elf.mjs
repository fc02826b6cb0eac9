// A symbol's address in the image's ELF (32-bit little-endian, the thumbv6m build beside the
// UF2), as a debug probe looks it up: the section headers, the symbol table, its string table.
const SHT_SYMTAB = 2;

/** `{ address, size }` of the symbol `name`, or null. Throws on a file that is not such an ELF. */
export function findSymbol(bytes, name) {
  const v = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  const magic = v.getUint32(0, false);
  if (bytes.length < 52 || magic !== 0x7f454c46 || bytes[4] !== 1 || bytes[5] !== 1) {
    throw new Error('not a 32-bit little-endian ELF file');
  }
  const shoff = v.getUint32(32, true);
  const shentsize = v.getUint16(46, true);
  const shnum = v.getUint16(48, true);
  const section = (i) => {
    const o = shoff + i * shentsize;
    return {
      type: v.getUint32(o + 4, true),
      offset: v.getUint32(o + 16, true),
      size: v.getUint32(o + 20, true),
      link: v.getUint32(o + 24, true),
      entsize: v.getUint32(o + 36, true),
    };
  };
  const want = new TextEncoder().encode(name);
  for (let i = 0; i < shnum; i++) {
    const s = section(i);
    if (s.type !== SHT_SYMTAB) continue;
    const strtab = section(s.link);
    for (let o = s.offset; o + 16 <= s.offset + s.size; o += s.entsize || 16) {
      const at = strtab.offset + v.getUint32(o, true);
      if (bytes[at + want.length] !== 0) continue;
      if (want.every((c, k) => bytes[at + k] === c)) {
        return { address: v.getUint32(o + 4, true), size: v.getUint32(o + 8, true) };
      }
    }
  }
  return null;
}
