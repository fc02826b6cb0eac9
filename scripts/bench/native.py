"""The tworotor Python module against its peers, written as a Markdown fragment for BENCHMARKS.md.

Usage (from the repository root, in .venv-bench with the module: pip install ./clients/python-native):

    .venv-bench/bin/python scripts/bench/native.py --cli target/release/tworotor --out FRAGMENT.md \
        [--rows 1000000] [--runs 5]

Estimation from Python on the whole log of `tworotor dataset --seed 1` (10^6 samples at Ts):
`tworotor.estimate(y_a, y_g, KIND)` on the numpy columns, against the peers of estimate.py (the
same single-axis setup, imported from it) that finish 10^6 samples in seconds: imufusion's Ahrs
(x-io Fusion's C core, one Python call per sample) and ahrs' Complementary (its batch
constructor). Times are the whole call on the arrays, median of --runs runs, in ns per sample;
P = sum (estimate - theta)^2 over the whole log, for every row.
"""

from __future__ import annotations

import argparse
import os
import shlex
import subprocess
import sys
import tempfile
import time

import numpy as np
import pandas as pd

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import estimate as peers  # noqa: E402  (the peers' setup lives there, once)

import tworotor  # noqa: E402

KINDS = {
    "cf": {"a_c": peers.A_C},
    "ikf": {},
    "kf": {"q": peers.Q_KF},
    "bkf": {},
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cli", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--rows", type=int, default=1_000_000)
    ap.add_argument("--runs", type=int, default=5)
    a = ap.parse_args()
    invocation = " ".join(shlex.quote(x) for x in [os.path.relpath(sys.executable), *sys.argv])
    with tempfile.TemporaryDirectory() as tmp:
        log = os.path.join(tmp, "log.csv")
        duration = f"{a.rows * peers.TS:.6f}".rstrip("0").rstrip(".")
        subprocess.run([a.cli, "dataset", "--seed", "1", "--duration", duration, "--out", log],
                       check=True, stdout=subprocess.DEVNULL)
        df = pd.read_csv(log)
    ya, yg, theta = (df[c].to_numpy() for c in ("y_a", "y_g", "theta"))
    n = len(theta)
    rows = []
    for kind, params in KINDS.items():
        ts = []
        for _ in range(a.runs):
            t0 = time.perf_counter_ns()
            est = tworotor.estimate(ya, yg, kind, peers.TS, **params)
            ts.append(time.perf_counter_ns() - t0)
        rows.append(("tworotor (module)", f"estimate(..., \"{kind}\")", kind,
                     float(np.median(ts)) / n, float(np.sum((est - theta) ** 2))))
    for name in ("imufusion", "ahrs-complementary"):
        tool, label, kind, f = peers.PEERS[name]
        ts = []
        for _ in range(a.runs):
            t0 = time.perf_counter_ns()
            est, _ = f(ya, yg)
            ts.append(time.perf_counter_ns() - t0)
        rows.append((tool, label, kind, float(np.median(ts)) / n, float(np.sum((est - theta) ** 2))))
    base = {r[2]: r[3] for r in rows if r[0].startswith("tworotor")}
    versions = ", ".join(f"{d} {peers.version(d)}" for d in ("imufusion", "ahrs", "numpy"))
    out = [
        f"Command: `{invocation}`: {n:,} samples of `tworotor dataset --seed 1 --duration "
        f"{duration}`, each tool's whole call from the y_a and y_g columns (the peers' calls include "
        f"building their 3-axis inputs, as in estimate.py), "
        f"median of {a.runs} runs; {versions}.",
        "",
        "| tool | call | ns/sample (median) | ratio to the module's filter of the same kind | P (deg^2) |",
        "|---|---|---|---|---|",
    ]
    for tool, label, kind, ns, p in rows:
        ratio = "1 (reference)" if tool.startswith("tworotor") else \
            f"{peers.fmt_ratio(ns / base[kind])} tworotor {kind}"
        out.append(f"| {tool} | {label} | {peers.fmt_ns(ns)} | {ratio} | {p:,.1f} |")
    with open(a.out, "w") as f:
        f.write("\n".join(out) + "\n")
    print("\n".join(out))


if __name__ == "__main__":
    main()
