"""E-stop round trip with users on, idle and under load: a `tworotor serve` (release build) with
`--users` against the same server with the single `--token-file` (the baseline, in the same
run), each idle and under 64 telemetry streams (every loop sample) plus 16 clients polling
GetStatus back to back (four load processes, so that the pollers are not held by one GIL).

    .venv/bin/python scripts/bench/estop_load.py --out target/bench/estop_load.md [--tries 100]

Each try opens a new grpcio channel, calls GetStatus (which opens the connection), then times
the EmergencyStop, the second call; "new client" times the whole of it, channel to reply. The
loop's late periods and its period count come from GetStatus before and after the tries.
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import grpc

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "clients" / "python" / "tests"))

from conftest import SERVER_BIN, Server  # noqa: E402
from tworotor_client._pb.tworotor.v1 import (  # noqa: E402
    common_pb2,
    session_pb2,
    session_pb2_grpc,
    telemetry_pb2,
    telemetry_pb2_grpc,
)

STREAMS, POLLERS, PROCS = 64, 16, 4


def md(token: str):
    return [("authorization", f"Bearer {token}")]


def load_worker(addr: str, token: str, streams: int, pollers: int, stop, counts) -> None:
    """One load process: `streams` telemetry readers and `pollers` GetStatus loops, each on its
    own channel, until `stop` is set; adds what they did to `counts` (samples, polls, errors)."""
    done = {"samples": 0, "polls": 0, "errors": 0}
    lock = threading.Lock()

    def add(k: str, n: int = 1) -> None:
        with lock:
            done[k] += n

    def stream() -> None:
        ch = grpc.insecure_channel(addr)
        n = 0
        try:
            call = telemetry_pb2_grpc.TelemetryStub(ch).Subscribe(telemetry_pb2.SubscribeRequest(rate_hz=0.0), metadata=md(token), timeout=120)
            for _ in call:
                n += 1
                if stop.is_set():
                    call.cancel()
                    break
        except grpc.RpcError as e:
            if e.code() != grpc.StatusCode.CANCELLED:
                add("errors")
        finally:
            add("samples", n)
            ch.close()

    def poll() -> None:
        ch = grpc.insecure_channel(addr)
        s = session_pb2_grpc.SessionStub(ch)
        n = 0
        try:
            while not stop.is_set():
                s.GetStatus(common_pb2.Empty(), metadata=md(token), timeout=5)
                n += 1
        except grpc.RpcError:
            add("errors")
        finally:
            add("polls", n)
            ch.close()

    ts = [threading.Thread(target=stream) for _ in range(streams)] + [threading.Thread(target=poll) for _ in range(pollers)]
    for t in ts:
        t.start()
    for t in ts:
        t.join(timeout=30)
    with counts.get_lock():
        counts[0] += done["samples"]
        counts[1] += done["polls"]
        counts[2] += done["errors"]


def status(addr: str, token: str):
    ch = grpc.insecure_channel(addr)
    try:
        return session_pb2_grpc.SessionStub(ch).GetStatus(common_pb2.Empty(), metadata=md(token), timeout=5)
    finally:
        ch.close()


def estops(addr: str, token: str, tries: int):
    """(e-stop ms, new client ms) for each try."""
    rtt, whole = [], []
    for k in range(tries):
        t00 = time.perf_counter()
        ch = grpc.insecure_channel(addr)
        try:
            s = session_pb2_grpc.SessionStub(ch)
            s.GetStatus(common_pb2.Empty(), metadata=md(token), timeout=5)
            t0 = time.perf_counter()
            st = s.EmergencyStop(session_pb2.EmergencyStopRequest(reason=f"bench {k}"), metadata=md(token), timeout=5)
            t1 = time.perf_counter()
            # The first e-stop's cause stays latched (later ones are counted in the status).
            assert st.estop_latched, st
            rtt.append((t1 - t0) * 1e3)
            whole.append((t1 - t00) * 1e3)
        finally:
            ch.close()
        time.sleep(0.02)
    return rtt, whole


def pct(v, q: float) -> float:
    v = sorted(v)
    return v[min(len(v) - 1, round(q * (len(v) - 1)))]


def run(access, token: str, loaded: bool, tries: int) -> dict:
    srv = Server(*access, time_scale=1.0)
    try:
        stop = mp.Event()
        counts = mp.Array("q", 3)
        procs = []
        if loaded:
            for _ in range(PROCS):
                p = mp.Process(target=load_worker, args=(srv.addr, token, STREAMS // PROCS, POLLERS // PROCS, stop, counts))
                p.start()
                procs.append(p)
            time.sleep(2.0)  # every stream subscribed, the pollers at full speed
        s0 = status(srv.addr, token)
        rtt, whole = estops(srv.addr, token, tries)
        s1 = status(srv.addr, token)
        stop.set()
        for p in procs:
            p.join(timeout=60)
        return {
            "rtt": rtt,
            "whole": whole,
            "late": s1.late_periods - s0.late_periods,
            "periods": s1.seq - s0.seq,
            "samples": counts[0],
            "polls": counts[1],
            "errors": counts[2],
        }
    finally:
        srv.stop()


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--tries", type=int, default=100)
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        users = Path(d) / "users.toml"
        r = subprocess.run([str(SERVER_BIN), "user", "add", "--users", str(users), "--role", "observer", "olga"], capture_output=True, text=True, check=True)
        olga = r.stdout.strip().splitlines()[-1]
        one = Path(d) / "token"
        one.write_text("bench-single-token\n")
        cases = [
            ("--token-file (one admin), idle", ["--token-file", str(one)], "bench-single-token", False),
            ("--users (observer), idle", ["--users", str(users)], olga, False),
            ("--token-file (one admin), 64 streams + 16 pollers", ["--token-file", str(one)], "bench-single-token", True),
            ("--users (observer), 64 streams + 16 pollers", ["--users", str(users)], olga, True),
        ]
        rows = []
        for name, access, token, loaded in cases:
            print(f"estop_load: {name}", file=sys.stderr)
            x = run(access, token, loaded, a.tries)
            rows.append((name, x))
    base = {loaded: statistics.median(x["rtt"]) for (name, x), (_, _, _, loaded) in zip(rows, cases) if name.startswith("--token-file")}
    out = [
        (f"Command: `.venv/bin/python scripts/bench/estop_load.py --tries {a.tries}` (release `tworotor serve --time-scale 1`, Ts 24.3 ms; "
        f"{a.tries} tries per row, each a new grpcio channel: GetStatus opens it, the EmergencyStop is timed; load: {STREAMS} Subscribe "
         f"streams of every sample and {POLLERS} GetStatus loops back to back, in {PROCS} processes)."),
        "",
        "| server, load | e-stop p50 / p99 / max | ratio p50 to --token-file, same load | new client (channel to reply) p50 / p99 | late periods | load done (samples, polls, errors) |",
        "|---|---|---|---|---|---|",
    ]
    for (name, x), (_, _, _, loaded) in zip(rows, cases):
        r, w = x["rtt"], x["whole"]
        out.append(
            f"| {name} | {statistics.median(r):.2f} / {pct(r, 0.99):.2f} / {max(r):.2f} ms | {statistics.median(r) / base[loaded]:.2f} | "
            f"{statistics.median(w):.2f} / {pct(w, 0.99):.2f} ms | {x['late']} of {x['periods']} | "
            + (f"{x['samples']}, {x['polls']}, {x['errors']}" if loaded else "idle")
            + " |"
        )
    text = "\n".join(out) + "\n"
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
