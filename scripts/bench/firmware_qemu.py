#!/usr/bin/env python3
"""The QEMU firmware image's work per control period, in instructions: runs it under
`qemu-system-arm -icount shift=0` (one instruction = 1 ns of virtual time, so the 12.5 MHz SysTick
of QEMU's lm3s6965evb at reset counts one tick per 80 instructions), says Hello, arms, sends 200 Pwm frames and prints the console's
`stats` line, whose worst_period_cycles is the longest handling of one received byte in SysTick
ticks (the byte that ends a Pwm frame: decode, apply, plant step, sample, encode, send), and
worst_link_cycles the same without the simulated plant's step (the work of a board with a real
rig, less its sensor bus).
Run from the repository root after `bash scripts/firmware.sh build`."""
import os, re, subprocess, time, tty, zlib
elf="target/firmware-qemu/thumbv7m-none-eabi/release/tworotor-firmware-qemu"
p=subprocess.Popen(["qemu-system-arm","-machine","lm3s6965evb","-cpu","cortex-m3","-display","none","-monitor","none","-icount","shift=0","-serial","pty","-serial","stdio","-kernel",elf],stdin=subprocess.PIPE,stdout=subprocess.PIPE,stderr=subprocess.DEVNULL)
line=p.stdout.readline().decode()
pty=re.search(r"(/dev/pts/\d+)",line).group(1)
fd=os.open(pty, os.O_RDWR|os.O_NOCTTY); tty.setraw(fd)
def cobs(b):
    out=bytearray(); blk=bytearray()
    for x in b:
        if x==0: out.append(len(blk)+1); out+=blk; blk=bytearray()
        else:
            blk.append(x)
            if len(blk)==254: out.append(255); out+=blk; blk=bytearray()
    out.append(len(blk)+1); out+=blk; return bytes(out)
def varint(n):
    o=bytearray()
    while True:
        b=n&0x7f; n>>=7
        if n: o.append(b|0x80)
        else: o.append(b); return bytes(o)
def frame(seq,payload):
    raw=seq.to_bytes(2,"little")+payload
    return cobs(raw+zlib.crc32(raw).to_bytes(4,"little"))+b"\0"
time.sleep(1.5)
os.write(fd,b"\0\0"+frame(0,b"\x00"+varint(1)))
time.sleep(0.3)
os.write(fd,frame(1,b"\x01"))
seq=2
for i in range(200):
    os.write(fd,frame(seq,b"\x03"+varint(30000+i)+varint(31000)+varint(100))); seq+=1
    time.sleep(0.01)
time.sleep(0.3)
p.stdin.write(b"stats\n"); p.stdin.flush(); time.sleep(0.5)
p.terminate(); out,_=p.communicate(timeout=5)
print(out.decode())
m = re.search(r"worst_period_cycles=(\d+)", out.decode())
if m:
    ticks = int(m.group(1))
    print(f"worst period: {ticks} SysTick ticks = {ticks / 12.5:.1f} us virtual = {ticks * 80} instructions")
m = re.search(r"worst_link_cycles=(\d+)", out.decode())
if m:
    ticks = int(m.group(1))
    print(f"worst period without the plant: {ticks} SysTick ticks = {ticks * 80} instructions")
