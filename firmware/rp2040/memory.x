/* RP2040 on the Raspberry Pi Pico: 2 MiB QSPI flash (W25Q16JV), the first 256 bytes the
   second-stage boot loader (embassy-rp's boot2-w25q080), 264 KiB SRAM (256 KiB striped + 2 x 4 KiB). */
MEMORY
{
  BOOT2 : ORIGIN = 0x10000000, LENGTH = 0x100
  FLASH : ORIGIN = 0x10000100, LENGTH = 2048K - 0x100
  RAM   : ORIGIN = 0x20000000, LENGTH = 256K
}
