#!/usr/bin/env python3
"""The RP2040 image in rp2040js (`bash scripts/firmware.sh rp2040-sim LINK`) against the QEMU board
(`firmware.sh qemu LINK`), in one run: the reply latency over each link (a raw host writes a Pwm
frame and waits for the Sensor frame that answers it: 400 of them, 24.3 ms apart, p50 and p99),
and, for the RP2040, the image's instructions and cycles per control period with and without
the host's frames, and the emulator's speed, from the harness's `stats` (executed instructions
and their cycles as rp2040js counts them: no flash wait states, no XIP cache misses).
Run from the repository root after `bash scripts/firmware.sh build` and a `cargo build -p
tworotor` (the harness's pty sidecar): python3 scripts/bench/firmware_rp2040.py"""
import json, os, select, subprocess, tempfile, threading, time, tty, zlib

TS = 0.0243
N = 400
ROOT = os.getcwd()


def cobs(b):
    out = bytearray()
    blk = bytearray()
    for x in b:
        if x == 0:
            out.append(len(blk) + 1)
            out += blk
            blk = bytearray()
        else:
            blk.append(x)
            if len(blk) == 254:
                out.append(255)
                out += blk
                blk = bytearray()
    out.append(len(blk) + 1)
    out += blk
    return bytes(out)


def varint(n):
    o = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        if n:
            o.append(b | 0x80)
        else:
            o.append(b)
            return bytes(o)


def frame(seq, payload):
    """docs/hardware-protocol.md: seq (u16 LE), postcard payload, CRC-32, COBS, 0."""
    raw = seq.to_bytes(2, "little") + payload
    return cobs(raw + zlib.crc32(raw).to_bytes(4, "little")) + b"\0"


HELLO = lambda: frame(0, b"\x00" + varint(1))
PWM_OFF = lambda seq: frame(seq, b"\x03" + varint(0) + varint(0) + varint(100))


def frames_until(fd, count, timeout):
    """Reads until `count` frame delimiters arrived; returns when the last came (or None)."""
    seen = 0
    t_end = time.monotonic() + timeout
    while seen < count:
        left = t_end - time.monotonic()
        if left <= 0 or not select.select([fd], [], [], left)[0]:
            return None
        seen += os.read(fd, 4096).count(0)
    return time.monotonic()


def latencies(link):
    """Hello, then N Pwm frames (motors off), each answered by one Sensor frame: the reply times."""
    fd = os.open(link, os.O_RDWR | os.O_NOCTTY)
    tty.setraw(fd)
    for _ in range(50):  # QEMU notices a new reader on its pty within a second
        os.write(fd, b"\0\0" + HELLO())
        if frames_until(fd, 2, 0.3):  # the Hello answer and one Sensor frame
            break
    else:
        raise SystemExit(f"{link}: no answer to Hello")
    frames_until(fd, 1 << 30, 0.5)  # late answers to retried Hellos, before the count starts
    out = []
    for seq in range(1, N + 1):
        t0 = time.monotonic()
        os.write(fd, PWM_OFF(seq))
        t1 = frames_until(fd, 1, 1.0)
        if t1 is None:
            raise SystemExit(f"{link}: no answer to Pwm {seq}")
        out.append((t1 - t0) * 1e6)
        time.sleep(max(0.0, TS - (time.monotonic() - t0)))
    os.close(fd)
    return sorted(out)


def pct(xs, q):
    return xs[min(len(xs) - 1, int(q * len(xs)))]


def rp2040(d):
    link = os.path.join(d, "ttyPICO")
    env = dict(os.environ, TWOROTOR=os.environ.get("TWOROTOR", f"{ROOT}/target/debug/tworotor"))
    p = subprocess.Popen(["bash", "scripts/firmware.sh", "rp2040-sim", link], stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=env, text=True)
    stats = []
    lock = threading.Condition()

    def read():
        for line in p.stdout:
            ev = json.loads(line)
            if ev["event"] == "stats":
                with lock:
                    stats.append(ev)
                    lock.notify_all()

    threading.Thread(target=read, daemon=True).start()

    def snap():
        with lock:
            n = len(stats)
            p.stdin.write("stats\n")
            p.stdin.flush()
            lock.wait_for(lambda: len(stats) > n, timeout=10)
            return stats[-1]

    while not os.path.islink(link):
        time.sleep(0.1)
    time.sleep(3)  # boot and enumerate; the JIT warms up
    idle0 = snap()
    time.sleep(N * TS)
    idle1 = snap()
    lat = latencies(link)
    busy1 = snap()
    p.terminate()
    p.wait(timeout=10)
    per = lambda a, b, k: (b[k] - a[k]) / ((b["t_us"] - a["t_us"]) / (TS * 1e6))
    return lat, {
        "idle_instr": per(idle0, idle1, "instructions"),
        "idle_cycles": per(idle0, idle1, "cycles"),
        "busy_instr": per(idle1, busy1, "instructions"),
        "busy_cycles": per(idle1, busy1, "cycles"),
        "speed": busy1["speed"],
        "stalls": busy1["stalls"],
    }


def qemu(d):
    link = os.path.join(d, "ttyQEMU")
    p = subprocess.Popen(["bash", "scripts/firmware.sh", "qemu", link], stdin=subprocess.PIPE,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    while not os.path.islink(link):
        time.sleep(0.1)
    lat = latencies(link)
    p.terminate()
    p.wait(timeout=10)
    return lat


with tempfile.TemporaryDirectory() as d:
    r_lat, r = rp2040(d)
    q_lat = qemu(d)
print(f"reply latency over {N} Pwm frames, 24.3 ms apart (write to the answer's last byte):")
for name, lat in [("RP2040 image in rp2040js, USB CDC to a pty", r_lat), ("QEMU board, UART to a pty", q_lat)]:
    print(f"  {name}: p50 {pct(lat, 0.5):.0f} us, p99 {pct(lat, 0.99):.0f} us, max {lat[-1]:.0f} us")
print(f"RP2040 image per control period: {r['idle_instr']:.0f} instructions, {r['idle_cycles']:.0f} cycles idle (the 1 ms tick); "
      f"{r['busy_instr']:.0f} instructions, {r['busy_cycles']:.0f} cycles with a Pwm frame each "
      f"({(r['busy_cycles'] / (TS * 125e6)) * 100:.2f} % of the 125 MHz core)")
print(f"rp2040js speed: {r['speed']:.2f}x real time ({r['stalls']} stalls)")
