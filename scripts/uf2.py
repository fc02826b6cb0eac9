#!/usr/bin/env python3
"""ELF to UF2 for the RP2040 (the Pico's BOOTSEL drive takes the .uf2), and a check of the result.

    python3 scripts/uf2.py ELF UF2     write UF2 from the ELF's loadable segments, then check it

UF2 (Microsoft's USB Flashing Format): 512-byte blocks, each carrying 256 bytes for one
256-byte-aligned flash address, with the RP2040's family ID (0xE48BFF56). The check reads the UF2
back, independently of how it was written, and refuses one the boot ROM would not boot: blocks
not numbered 0..n-1, addresses outside the 2 MiB flash or repeated, a second-stage boot loader at
0x10000000 whose last 4 bytes are not the CRC-32/MPEG-2 of its first 252 (the boot ROM's rule), or
a vector table at 0x10000100 whose stack pointer is not in SRAM or whose reset vector is not a
Thumb address in flash.
"""
import struct
import sys

MAGIC0, MAGIC1, MAGIC_END = 0x0A324655, 0x9E5D5157, 0x0AB16F30
FLAG_FAMILY = 0x00002000
RP2040 = 0xE48BFF56
FLASH, FLASH_END = 0x10000000, 0x10000000 + 2 * 1024 * 1024
SRAM, SRAM_END = 0x20000000, 0x20042000
PAGE = 256


def segments(elf):
    """(physical address, bytes) of every PT_LOAD segment with file data (32-bit LE ELF)."""
    if elf[:4] != b"\x7fELF" or elf[4] != 1 or elf[5] != 1:
        raise SystemExit("uf2: not a 32-bit little-endian ELF")
    (phoff,) = struct.unpack_from("<I", elf, 28)
    phentsize, phnum = struct.unpack_from("<HH", elf, 42)
    out = []
    for i in range(phnum):
        p_type, p_offset, _vaddr, p_paddr, p_filesz = struct.unpack_from(
            "<IIIII", elf, phoff + i * phentsize
        )
        if p_type == 1 and p_filesz > 0:
            out.append((p_paddr, elf[p_offset : p_offset + p_filesz]))
    return out


def pages(segs):
    """The flash image as {page address: 256 bytes}, gaps inside a page zero-filled."""
    img = {}
    for addr, data in segs:
        if addr < FLASH or addr + len(data) > FLASH_END:
            raise SystemExit(f"uf2: segment at {addr:#010x} (+{len(data)}) is outside the flash")
        for i, b in enumerate(data):
            a = addr + i
            page = img.setdefault(a - a % PAGE, bytearray(PAGE))
            page[a % PAGE] = b
    return img


def to_uf2(img):
    n = len(img)
    blocks = []
    for no, addr in enumerate(sorted(img)):
        head = struct.pack("<IIIIIIII", MAGIC0, MAGIC1, FLAG_FAMILY, addr, PAGE, no, n, RP2040)
        blocks.append(head + bytes(img[addr]) + bytes(476 - PAGE) + struct.pack("<I", MAGIC_END))
    return b"".join(blocks)


def crc32_mpeg2(data):
    crc = 0xFFFFFFFF
    for b in data:
        crc ^= b << 24
        for _ in range(8):
            crc = ((crc << 1) ^ 0x04C11DB7) if crc & 0x80000000 else crc << 1
            crc &= 0xFFFFFFFF
    return crc


def check(uf2):
    """Reads the UF2 back; returns the flash bytes by address, or exits naming the problem."""
    if len(uf2) == 0 or len(uf2) % 512:
        raise SystemExit(f"uf2: {len(uf2)} bytes is not a whole number of 512-byte blocks")
    n = len(uf2) // 512
    flash = {}
    for i in range(n):
        b = uf2[i * 512 : (i + 1) * 512]
        m0, m1, flags, addr, size, no, total, family = struct.unpack_from("<IIIIIIII", b)
        (end,) = struct.unpack_from("<I", b, 508)
        if (m0, m1, end) != (MAGIC0, MAGIC1, MAGIC_END):
            raise SystemExit(f"uf2: block {i}: bad magic")
        if flags != FLAG_FAMILY or family != RP2040:
            raise SystemExit(f"uf2: block {i}: not an RP2040 block (flags {flags:#x}, family {family:#x})")
        if (no, total, size) != (i, n, PAGE):
            raise SystemExit(f"uf2: block {i}: numbered {no}/{total}, {size} bytes")
        if addr % PAGE or not FLASH <= addr < FLASH_END or addr in flash:
            raise SystemExit(f"uf2: block {i}: address {addr:#010x} misaligned, outside flash or repeated")
        flash[addr] = b[32 : 32 + PAGE]
    boot2 = flash.get(FLASH)
    if boot2 is None:
        raise SystemExit("uf2: no second-stage boot loader at 0x10000000")
    (crc,) = struct.unpack_from("<I", boot2, 252)
    if crc != crc32_mpeg2(boot2[:252]):
        raise SystemExit(f"uf2: boot2 CRC {crc:#010x} != {crc32_mpeg2(boot2[:252]):#010x}: the boot ROM would not boot it")
    vt = flash.get(FLASH + 0x100)
    if vt is None:
        raise SystemExit("uf2: no vector table at 0x10000100")
    sp, reset = struct.unpack_from("<II", vt, 0)
    if not SRAM < sp <= SRAM_END:
        raise SystemExit(f"uf2: initial stack pointer {sp:#010x} is not in SRAM")
    if not (reset & 1 and FLASH < reset < FLASH_END):
        raise SystemExit(f"uf2: reset vector {reset:#010x} is not a Thumb address in flash")
    return n, sp, reset


def main(argv):
    if len(argv) != 3:
        raise SystemExit("usage: uf2.py ELF UF2")
    with open(argv[1], "rb") as f:
        elf = f.read()
    uf2 = to_uf2(pages(segments(elf)))
    with open(argv[2], "wb") as f:
        f.write(uf2)
    n, sp, reset = check(uf2)
    print(f"uf2: {argv[2]}: {n} blocks ({n * PAGE} bytes of flash), boot2 CRC ok, SP {sp:#010x}, reset {reset:#010x}")


if __name__ == "__main__":
    main(sys.argv)
