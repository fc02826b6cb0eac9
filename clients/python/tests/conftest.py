"""Fixtures: real `tworotor serve` processes on 127.0.0.1:0 (port parsed from stdout)."""
from __future__ import annotations

import os
import re
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]
SERVER_BIN = Path(os.environ.get("TWOROTOR_BIN", REPO / "target" / "release" / "tworotor"))
LISTEN_RE = re.compile(r"listening on (\S+):(\d+)")


class Server:
    def __init__(self, *extra: str, time_scale: float = 10.0):
        if not SERVER_BIN.exists():
            # The test command builds it first: a missing binary is a failure, not a skip.
            pytest.fail(f"server binary {SERVER_BIN} not built (run `cargo build --release`)")
        cmd = [str(SERVER_BIN), "serve", "--listen", "127.0.0.1:0", "--time-scale", str(time_scale), *extra]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        line = ""
        end = time.monotonic() + 10
        while time.monotonic() < end:
            r, _, _ = select.select([self.proc.stdout], [], [], 0.2)
            if r:
                line = self.proc.stdout.readline()
                break
            if self.proc.poll() is not None:
                break
        m = LISTEN_RE.search(line)
        if not m:
            self.stop()
            raise RuntimeError(f"server did not start: {line!r}")
        self.host, self.port = m.group(1), int(m.group(2))
        self.addr = f"{self.host}:{self.port}"
        self.time_scale = time_scale

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


@pytest.fixture(scope="session")
def server():
    """The shared server (time scale 10). Tests that fly the rig use `fresh_server` instead:
    after a disarm the simulated bar takes a few seconds of rig time to return to rest
    (tworotor_rig::REST_RATE), and the next test's numbers would depend on the previous one."""
    s = Server()
    yield s
    s.stop()


TOKEN = "s3cret-token-for-tests"


@pytest.fixture(scope="session")
def auth_server(tmp_path_factory):
    p = tmp_path_factory.mktemp("auth") / "token.txt"
    p.write_text(TOKEN + "\n")
    s = Server("--token-file", str(p))
    s.token_file = str(p)
    yield s
    s.stop()


@pytest.fixture
def fresh_server():
    """A new server for this test (the bar at rest at 0 deg)."""
    started = []

    def make(*extra: str, time_scale: float = 10.0) -> Server:
        s = Server(*extra, time_scale=time_scale)
        started.append(s)
        return s

    s = make()
    s.make = make
    yield s
    for x in started:
        x.stop()


def python_child(code: str, **kw) -> subprocess.Popen:
    """A child Python process (same interpreter) running `code`."""
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)
