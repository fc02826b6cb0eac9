"""Running `tworotor.exe` (the x86_64-pc-windows-gnu build) under Wine, for the Windows tests
(tests/windows) and the Windows loop benchmark (scripts/bench/windows_loop.py).

The same approach as tests/fmu/test_cross_platform.py: Debian's wine64, headless (no DISPLAY),
no debug output, no Mono/Gecko prompts, a prefix under target/ (created by the first start, which
takes a while on a loaded machine), its wineserver shut down at the end. Wine 8 lacks
bcryptprimitives.dll, whose ProcessPrng Rust's standard library imports: the stand-in
tests/fmu/cross/processprng.c is compiled with mingw next to a copy of the executable (on real
Windows the system's own is always loaded first)."""

from __future__ import annotations

import getpass
import json
import os
import re
import select
import shutil
import signal
import subprocess
import time
from pathlib import Path
from typing import Callable, Optional

ROOT = Path(__file__).resolve().parents[2]
WIN_TARGET = "x86_64-pc-windows-gnu"
WIN_EXE = ROOT / "target" / WIN_TARGET / "release" / "tworotor.exe"
LINUX_BIN = ROOT / "target" / "release" / "tworotor"
PRNG_SRC = ROOT / "tests" / "fmu" / "cross" / "processprng.c"
PREFIX = ROOT / "target" / "wine-prefix"
FIRST_START_S = 300  # a first Wine start builds its prefix: minutes on a loaded machine
LISTEN_RE = re.compile(r"listening on (\S+):(\d+)")


def tool(name: str) -> str:
    """A tool on PATH or, for Debian's wine64, under /usr/lib/wine; a missing one fails."""
    for c in (shutil.which(name), f"/usr/lib/wine/{name}"):
        if c and os.access(c, os.X_OK):
            return c
    raise AssertionError(f"{name} is missing (scripts/test.sh installs mingw-w64 and wine64)")


def win_path(p: Path) -> str:
    """A Unix path as the Windows program sees it: Wine maps the Unix root to drive Z:."""
    return "Z:" + str(Path(p).resolve()).replace("/", "\\")


class Wine:
    """tworotor.exe in a Wine prefix: `run` waits for it, `popen` starts it."""

    def __init__(self, workdir: Path):
        assert WIN_EXE.is_file(), (
            f"{WIN_EXE} is missing: cargo build --release --target {WIN_TARGET} -p tworotor "
            "(scripts/test.sh builds it)")
        workdir.mkdir(parents=True, exist_ok=True)
        self.exe = workdir / "tworotor.exe"
        shutil.copy2(WIN_EXE, self.exe)
        p = subprocess.run(
            [tool("x86_64-w64-mingw32-gcc"), "-std=c99", "-O2", "-Wall", "-Werror", "-shared",
             str(PRNG_SRC), "-ladvapi32", "-o", str(workdir / "bcryptprimitives.dll")],
            capture_output=True, text=True, timeout=120)
        assert p.returncode == 0, f"the ProcessPrng stand-in did not compile:\n{p.stderr}"
        self.env = dict(os.environ, WINEPREFIX=str(PREFIX), WINEDEBUG="-all", WINEARCH="win64",
                        WINEDLLOVERRIDES="mscoree,mshtml=")
        self.env.pop("DISPLAY", None)
        self.env.pop("WAYLAND_DISPLAY", None)
        self.wine64 = tool("wine64")
        self.wineserver = tool("wineserver")
        # The first start builds the prefix; a bounded, explicit step so that a hang says so.
        t0 = time.monotonic()
        try:
            p = self.run("--version", timeout=FIRST_START_S)
        except subprocess.TimeoutExpired:
            raise AssertionError(
                f"Wine did not start tworotor.exe --version within {FIRST_START_S} s") from None
        assert p.returncode == 0 and p.stdout.startswith("tworotor "), (
            f"tworotor.exe --version under Wine: exit {p.returncode}\n{p.stdout}\n{p.stderr}")
        self.first_start_s = time.monotonic() - t0

    def cmd(self, *args: str) -> list[str]:
        return [self.wine64, str(self.exe), *args]

    def run(self, *args: str, timeout: float = 120) -> subprocess.CompletedProcess:
        return subprocess.run(self.cmd(*args), capture_output=True, text=True, env=self.env,
                              timeout=timeout, stdin=subprocess.DEVNULL)

    def popen(self, *args: str, **kw) -> subprocess.Popen:
        return subprocess.Popen(self.cmd(*args), env=self.env, stdin=subprocess.DEVNULL, text=True,
                                **kw)

    def temp_dir(self) -> Path:
        """The prefix's %TEMP% (where the FMI importer unpacks FMUs)."""
        home = PREFIX / "drive_c" / "users" / getpass.getuser()
        for d in (home / "Temp", home / "AppData" / "Local" / "Temp"):
            if d.is_dir():
                return d
        raise AssertionError(f"no Temp directory in {home}")

    def map_com_port(self, name: str, device: Path) -> Path:
        """Makes COM port `name` (COM3) of the prefix the Unix `device` (a tty or pty), as
        Wine's dosdevices symlinks do for real serial ports; returns the symlink to remove."""
        link = PREFIX / "dosdevices" / name.lower()
        if link.is_symlink() or link.exists():
            link.unlink()
        link.symlink_to(device)
        return link

    def close(self) -> None:
        subprocess.run([self.wineserver, "-k"], env=self.env, timeout=60, capture_output=True)


def linux_cmd(*args: str) -> list[str]:
    assert LINUX_BIN.is_file(), f"{LINUX_BIN} is missing: cargo build --release -p tworotor"
    return [str(LINUX_BIN), *args]


def read_line(proc: subprocess.Popen, pred: Callable[[str], bool], timeout_s: float,
              what: str) -> str:
    """The first stdout line of `proc` for which `pred` holds, within `timeout_s`; a process
    that ends or stays silent fails naming `what`."""
    end = time.monotonic() + timeout_s
    seen = []
    while time.monotonic() < end:
        r, _, _ = select.select([proc.stdout], [], [], 0.2)
        if r:
            line = proc.stdout.readline()
            if line == "":
                break
            seen.append(line.rstrip())
            if pred(line):
                return line
        elif proc.poll() is not None:
            break
    stop(proc)
    raise AssertionError(f"{what}: no such line within {timeout_s} s (exit {proc.poll()}); "
                         f"stdout so far: {seen}")


def start_server(cmd: list[str], env: Optional[dict] = None, timeout_s: float = 60) -> tuple:
    """Starts `tworotor serve --listen 127.0.0.1:0 ...`; returns the process and its address."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, stdin=subprocess.DEVNULL)
    line = read_line(proc, lambda s: "listening on" in s, timeout_s, f"{cmd[:3]} serve")
    m = LISTEN_RE.search(line)
    return proc, f"{m.group(1)}:{m.group(2)}"


def start_emulator(cmd: list[str], env: Optional[dict] = None, timeout_s: float = 60) -> tuple:
    """Starts `tworotor firmware-emulator --link tcp:127.0.0.1:0 ...`; returns the process and
    the endpoint from its first event ("listening on tcp:127.0.0.1:PORT")."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, stdin=subprocess.DEVNULL)
    line = read_line(proc, lambda s: "listening on tcp:" in s, timeout_s, "firmware-emulator")
    event = json.loads(line)["event"]
    return proc, event.removeprefix("listening on ")


def stop(proc: subprocess.Popen, sig: int = signal.SIGINT, timeout_s: float = 15) -> Optional[int]:
    """Sends `sig` (SIGINT: Wine delivers it as the console's Ctrl-C) and waits; kills the
    process if it does not end in time and returns None then, else its exit code."""
    if proc.poll() is not None:
        return proc.returncode
    proc.send_signal(sig)
    try:
        return proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        return None
