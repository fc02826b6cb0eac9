"""Telemetry lag of a slow Python reader: a plain grpcio iterator against the client's
TelemetryStream (drainer thread, max_lag_s = 0.25 s) and a plain iterator on a channel with a
small HTTP/2 window, all reading every loop sample of a
`tworotor serve --time-scale 1` (41 samples/s) and sleeping the same time per sample.

    .venv/bin/python scripts/bench/client_lag.py --out target/bench/client_lag.md [--seconds 10]

The lag of a sample is the server's rig time (GetStatus, asked right after the sample is read)
minus the sample's rig time; at time scale 1 rig seconds are wall-clock seconds.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import grpc

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "clients" / "python" / "tests"))

from conftest import Server  # noqa: E402
from tworotor_client import Rig  # noqa: E402
from tworotor_client._convert import to_dict  # noqa: E402
from tworotor_client._pb.tworotor.v1 import telemetry_pb2, telemetry_pb2_grpc  # noqa: E402


def plain(rig: Rig, seconds: float, small_window: bool = False):
    """A raw grpcio iterator on the Rig's channel, or on its own channel with grpcio's BDP probe
    off and a 2 KiB look-ahead window (what grpcio can buffer past the server is then bounded)."""
    stub = rig._telemetry
    if small_window:
        ch = grpc.insecure_channel(rig.addr, options=[("grpc.http2.bdp_probe", 0), ("grpc.http2.lookahead_bytes", 2048)])
        stub = telemetry_pb2_grpc.TelemetryStub(ch)
    call = stub.Subscribe(telemetry_pb2.SubscribeRequest(rate_hz=0.0), timeout=seconds + 5)
    end = time.monotonic() + seconds
    try:
        for msg in call:
            d = to_dict(msg)
            d["missed"] = 0
            yield d
            if time.monotonic() >= end:
                return
    finally:
        call.cancel()


def follow(rig: Rig, seconds: float):
    """A raw grpcio Follow on the Rig's channel (grpcio's defaults): one credit per sample read."""
    import queue

    grants: "queue.Queue[int]" = queue.Queue()

    def requests():
        yield telemetry_pb2.FollowRequest(subscribe=telemetry_pb2.SubscribeRequest(rate_hz=0.0), credits=1)
        while grants.get():
            yield telemetry_pb2.FollowRequest(credits=1)

    call = rig._telemetry.Follow(requests(), timeout=seconds + 5)
    end = time.monotonic() + seconds
    try:
        for msg in call:
            d = to_dict(msg)
            d["missed"] = 0
            yield d  # the consumer's sleep runs before the next credit is granted
            grants.put(1)
            if time.monotonic() >= end:
                return
    finally:
        grants.put(0)
        call.cancel()


def measure(addr: str, mode: str, sleep_s: float, seconds: float):
    with Rig(addr, control=False) as obs, Rig(addr, control=False) as clock:
        if mode == "stream":
            it = obs.telemetry(0, seconds=seconds, max_lag_s=0.25)
        elif mode == "follow":
            it = follow(obs, seconds)
        else:
            it = plain(obs, seconds, small_window=mode == "small")
        lags, first, last = [], None, None
        for s in it:
            lags.append(clock.status()["time_s"] - s["t_s"])
            first = first or s
            last = s
            time.sleep(sleep_s)
        late = lags[len(lags) // 2 :]
        lost = (last["dropped"] - first["dropped"]) + (last["missed"] - first["missed"])
        return {
            "read": len(lags),
            "median_late": statistics.median(late),
            "max_late": max(late),
            "final": lags[-1],
            "lost": lost,
        }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--seconds", type=float, default=10.0)
    a = ap.parse_args()
    s = Server(time_scale=1.0)
    rows = []
    try:
        for sleep_s in (0.05, 0.01):
            for mode in ("plain", "small", "follow", "stream"):
                r = measure(s.addr, mode, sleep_s, a.seconds)
                rows.append((mode, sleep_s, r))
                print(mode, sleep_s, r, file=sys.stderr)
    finally:
        s.stop()
    name = {
        "plain": "plain grpcio iterator",
        "small": "plain grpcio iterator, BDP probe off, 2 KiB look-ahead",
        "follow": "plain grpcio `Follow`, one credit per sample (grpcio's defaults)",
        "stream": "`Rig.telemetry()` (max_lag_s 0.25)",
    }
    out = [
        f"Command: `.venv/bin/python scripts/bench/client_lag.py --seconds {a.seconds:g}` "
        f"(every loop sample of `serve --time-scale 1`, 41 samples/s, for {a.seconds:g} s each).",
        "",
        "| reader | sleep per sample | samples read | lag, median of the 2nd half | max of the 2nd half | at the end | samples lost (counted) |",
        "|---|---|---|---|---|---|---|",
    ]
    for mode, sleep_s, r in rows:
        out.append(
            f"| {name[mode]} | {sleep_s * 1000:g} ms | {r['read']} | {r['median_late']:.3f} s | {r['max_late']:.3f} s | "
            f"{r['final']:.3f} s | {r['lost']} |"
        )
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text("\n".join(out) + "\n")


if __name__ == "__main__":
    main()
