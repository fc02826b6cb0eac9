"""Estimation against Python peers, written as a Markdown fragment for BENCHMARKS.md.

Usage (from the repository root, with a venv that has numpy, pandas, imufusion, ahrs, filterpy):

    python3 -m venv .venv-bench && .venv-bench/bin/pip install numpy pandas imufusion ahrs filterpy
    .venv-bench/bin/python scripts/bench/estimate.py --cli target/release/tworotor --out FRAGMENT.md \
        [--rows 1000000] [--runs 5] [--per-sample-n 20000]

The job, the same for every tool: estimate theta (deg) from the accelerometer inclination y_a (deg)
and the gyro rate y_g (deg/s) of a `tworotor dataset` log sampled at Ts = 0.0243 s, and score it
with P = sum (estimate - theta)^2 against the encoder column theta.

1. Per-sample cost on the first N rows of the log: each Python peer's update loop alone (filters
   built and inputs converted beforehand), median of --runs repetitions, in ns per sample; the
   tworotor figures are criterion's medians from `cargo bench --bench core`, if present. P on the
   slice for every peer and for `tworotor estimate --input slice.csv --filter KIND --json`.
2. Whole process on the full log: `tworotor estimate --input log.csv --filter cf --json` against
   the fastest Python peer of step 1 run as its own process (`--whole-process PEER`: pandas read,
   the loop, P), median of --runs runs each.

How the peers are set up to do the single-axis job (theta is the roll about x):
- complementary filter: tworotor's is theta_k = phi (theta_{k-1} + Ts y_g) + (1 - phi) y_a with
  phi = exp(-a_c Ts) (crates/tworotor-core/src/estimator.rs, ARCHITECTURE.md "How we read the paper").
  * ahrs `Complementary` computes W_k = gain (W_{k-1} + Ts w_k) + (1 - gain) tilt_k, the same
    recursion, so gain = phi = exp(-5.3 * 0.0243) = 0.8792 exactly. ahrs 0.4.0's Complementary
    has no per-sample update: it runs its own Python loop over the samples when built with the
    data, so its row times that constructor (a vectorized tilt, then the library's loop).
  * ahrs `Mahony.updateIMU` and imufusion `Ahrs` (x-io Fusion) correct the rate by
    gain x (tilt error) and integrate by Euler, so the accelerometer weight per step is gain Ts;
    gain = (1 - phi) / Ts = 4.972 rad/s gives the same weight 1 - phi. Mahony's k_I is set to 0
    after construction (its constructor refuses 0; tworotor's cf has no bias integrator).
    Fusion is also run at gain 0.5, as the earlier imufusion peer script did.
- Kalman filter: filterpy `KalmanFilter` with exactly the tworotor `kf` model: x = [theta,
  theta'], F = [[1, Ts], [0, 1]], Qd = q [[Ts^3/3, Ts^2/2], [Ts^2/2, Ts]] with q = 50000, H = I,
  R = diag(3.42, 1.22), P0 = diag(R_a, R_g); predict then update.
- ahrs `EKF` (quaternion state, gyro as the process input, gravity as the measurement) is the
  structure of tworotor's indirect Kalman filter `ikf` (gyro-driven random walk with per-sample
  variance R_g Ts^2, accelerometer variance R_a): noises var_gyr = R_g, var_acc = R_a, both
  converted to radians (a small tilt error of e rad moves the unit gravity vector by e).
- Every peer starts from the first sample's reading, as tworotor's `run_log` does.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import math
import os
import shlex
import subprocess
import sys
import tempfile
import time

import numpy as np
import pandas as pd

TS = 0.0243
A_C = 5.3
Q_KF = 50_000.0
R_A = 3.42
R_G = 1.22
PHI = math.exp(-A_C * TS)
EULER_GAIN = (1.0 - PHI) / TS
DEG = math.pi / 180.0


# --- the peers: each takes y_a (deg) and y_g (deg/s) and returns (estimate in deg, loop ns) ----


def _tilt_inputs(ya: np.ndarray, yg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The 3-axis inputs: gravity rebuilt from y_a (roll about x), gyro on x, both in rad."""
    r = ya * DEG
    acc = np.stack([np.zeros_like(r), np.sin(r), np.cos(r)], axis=1)
    gyr = np.stack([yg * DEG, np.zeros_like(r), np.zeros_like(r)], axis=1)
    return np.ascontiguousarray(acc), np.ascontiguousarray(gyr)


def _roll_deg(q: np.ndarray) -> np.ndarray:
    """Roll of w, x, y, z quaternions, in degrees."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.degrees(np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)))


def _q_roll(roll_deg: float) -> np.ndarray:
    h = 0.5 * roll_deg * DEG
    return np.array([math.cos(h), math.sin(h), 0.0, 0.0])


def imufusion_peer(gain: float):
    def run(ya: np.ndarray, yg: np.ndarray):
        import imufusion

        acc, gyr = _tilt_inputs(ya, yg)
        # imufusion expects the gyro in deg/s and the accelerometer in g.
        gyr = np.ascontiguousarray(gyr / DEG)
        ahrs = imufusion.Ahrs()
        settings = imufusion.AhrsSettings()
        settings.sample_rate = 1.0 / TS
        settings.gain = gain
        ahrs.set_settings(settings)
        # Start from the first reading, without Fusion's start-up ramp of high gain.
        ahrs.skip_startup()
        ahrs.set_quaternion(imufusion_quaternion(imufusion, _q_roll(ya[0])))
        n = len(ya)
        est = np.empty(n)
        to_euler = imufusion.quaternion_to_euler
        update = ahrs.update_no_magnetometer
        get_q = ahrs.get_quaternion
        t0 = time.perf_counter_ns()
        for i in range(n):
            update(gyr[i], acc[i])
            est[i] = to_euler(get_q())[0]
        t1 = time.perf_counter_ns()
        return est, t1 - t0

    return run


def imufusion_quaternion(imufusion, wxyz: np.ndarray):
    """imufusion.Quaternion if the module has it, else the plain w, x, y, z array."""
    cls = getattr(imufusion, "Quaternion", None)
    return cls(wxyz) if cls is not None else wxyz


def ahrs_complementary(ya: np.ndarray, yg: np.ndarray):
    from ahrs.filters import Complementary

    acc, gyr = _tilt_inputs(ya, yg)
    # Batch only in ahrs 0.4.0: the constructor runs the per-sample loop. W[0] is the tilt of
    # the first sample, like tworotor's start.
    t0 = time.perf_counter_ns()
    f = Complementary(gyr=gyr, acc=acc, frequency=1.0 / TS, gain=PHI)
    t1 = time.perf_counter_ns()
    return np.degrees(f.W[:, 0]), t1 - t0


def ahrs_mahony(ya: np.ndarray, yg: np.ndarray):
    from ahrs.filters import Mahony

    acc, gyr = _tilt_inputs(ya, yg)
    f = Mahony(frequency=1.0 / TS, k_P=EULER_GAIN)
    f.k_I = 0.0
    n = len(ya)
    qs = np.empty((n, 4))
    q = _q_roll(ya[0])
    update = f.updateIMU
    t0 = time.perf_counter_ns()
    for i in range(n):
        q = update(q, gyr[i], acc[i])
        qs[i] = q
    t1 = time.perf_counter_ns()
    return _roll_deg(qs), t1 - t0


def ahrs_ekf(ya: np.ndarray, yg: np.ndarray):
    from ahrs.filters import EKF

    acc, gyr = _tilt_inputs(ya, yg)
    f = EKF(frequency=1.0 / TS, noises=[R_G * DEG**2, R_A * DEG**2, 1.0])
    # Initial covariance of the quaternion: the accelerometer's variance on the roll half-angle.
    f.P = np.identity(4) * (0.25 * R_A * DEG**2)
    n = len(ya)
    qs = np.empty((n, 4))
    q = _q_roll(ya[0])
    update = f.update
    t0 = time.perf_counter_ns()
    for i in range(n):
        q = update(q, gyr[i], acc[i])
        qs[i] = q
    t1 = time.perf_counter_ns()
    return _roll_deg(qs), t1 - t0


def filterpy_kf(ya: np.ndarray, yg: np.ndarray):
    from filterpy.kalman import KalmanFilter

    kf = KalmanFilter(dim_x=2, dim_z=2)
    kf.F = np.array([[1.0, TS], [0.0, 1.0]])
    kf.H = np.identity(2)
    kf.Q = Q_KF * np.array([[TS**3 / 3.0, TS**2 / 2.0], [TS**2 / 2.0, TS]])
    kf.R = np.diag([R_A, R_G])
    kf.P = np.diag([R_A, R_G])
    kf.x = np.array([[ya[0]], [yg[0]]])
    z = np.ascontiguousarray(np.stack([ya, yg], axis=1)[:, :, None])
    n = len(ya)
    est = np.empty(n)
    predict, update = kf.predict, kf.update
    t0 = time.perf_counter_ns()
    for i in range(n):
        predict()
        update(z[i])
        est[i] = kf.x[0, 0]
    t1 = time.perf_counter_ns()
    return est, t1 - t0


# name -> (tool, filter label, tworotor kind it is compared with, function)
PEERS = {
    "imufusion": ("imufusion", f"Ahrs (Fusion), gain {EULER_GAIN:.3f}", "cf", imufusion_peer(EULER_GAIN)),
    "imufusion-0.5": ("imufusion", "Ahrs (Fusion), gain 0.5", "cf", imufusion_peer(0.5)),
    "ahrs-complementary": ("ahrs", f"Complementary, gain {PHI:.4f} (batch)", "cf", ahrs_complementary),
    "ahrs-mahony": ("ahrs", f"Mahony.updateIMU, k_P {EULER_GAIN:.3f}, k_I 0", "cf", ahrs_mahony),
    "ahrs-ekf": ("ahrs", "EKF (quaternion)", "ikf", ahrs_ekf),
    "filterpy-kf": ("filterpy", "KalmanFilter [theta, theta']", "kf", filterpy_kf),
}

RUST_FILTERS = {
    "cf": "cf (complementary, a_c 5.3)",
    "ikf": "ikf (indirect Kalman)",
    "kf": "kf (paper's Kalman)",
    "bkf": "bkf (bias Kalman)",
}


def whole_process(peer: str, path: str) -> None:
    """The peer as a whole process: read the CSV with pandas, filter, print P as JSON."""
    df = pd.read_csv(path)
    theta = df["theta"].to_numpy()
    est, _ = PEERS[peer][3](df["y_a"].to_numpy(), df["y_g"].to_numpy())
    p = float(np.sum((est - theta) ** 2))
    print(json.dumps({"P": p, "n": len(theta), "peer": peer}))


# --- measuring ---------------------------------------------------------------------------------


def median(xs: list[float]) -> float:
    return float(np.median(np.asarray(xs)))


def wall(cmd: list[str]) -> tuple[float, str]:
    t0 = time.perf_counter()
    out = subprocess.run(cmd, check=True, stdout=subprocess.PIPE, text=True).stdout
    return time.perf_counter() - t0, out


REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def criterion_ns(root: str, kind: str) -> float | None:
    # criterion turns the "/" of a benchmark id into "_" in its directory names; take either.
    for d in (f"estimator_update/{kind}", f"estimator_update_{kind}"):
        p = os.path.join(root, d, "new", "estimates.json")
        if os.path.exists(p):
            with open(p) as f:
                return float(json.load(f)["median"]["point_estimate"])
    return None


def version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def fmt_ns(x: float) -> str:
    return f"{x:.2f}" if x < 100 else f"{x:,.0f}"


def fmt_ratio(x: float) -> str:
    return f"{x:.2f}x" if x < 10 else f"{x:,.0f}x"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cli", help="tworotor binary (release)")
    ap.add_argument("--out", help="Markdown fragment to write")
    ap.add_argument("--rows", type=int, default=1_000_000)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--per-sample-n", type=int, default=20_000)
    ap.add_argument(
        "--criterion-dir", default=os.path.join(REPO, "target", "criterion"),
        help="criterion's output directory (default: target/criterion of this repository)",
    )
    ap.add_argument("--whole-process", choices=sorted(PEERS), help=argparse.SUPPRESS)
    ap.add_argument("--input", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.whole_process:
        whole_process(a.whole_process, a.input)
        return
    if not a.cli or not a.out:
        ap.error("--cli and --out are required")
    if not 2 <= a.per_sample_n <= a.rows:
        ap.error("--per-sample-n must be in [2, --rows]")
    cli = os.path.abspath(a.cli)
    invocation = " ".join(shlex.quote(x) for x in [os.path.relpath(sys.executable), *sys.argv])
    versions = ", ".join(
        f"{d} {version(d)}" for d in ("imufusion", "ahrs", "filterpy", "numpy", "pandas")
    )

    with tempfile.TemporaryDirectory() as tmp:
        log = os.path.join(tmp, "log.csv")
        duration = f"{a.rows * TS:.6f}".rstrip("0").rstrip(".")
        subprocess.run(
            [cli, "dataset", "--seed", "1", "--duration", duration, "--out", log],
            check=True, stdout=subprocess.DEVNULL,
        )
        df = pd.read_csv(log)
        rows = len(df)
        n = a.per_sample_n
        sl = df.iloc[:n]
        slice_csv = os.path.join(tmp, "slice.csv")
        # Write the slice as the log's own text lines, so both sides read identical numbers.
        with open(log) as src, open(slice_csv, "w") as dst:
            for _ in range(n + 1):
                dst.write(src.readline())
        ya, yg, theta = (sl[c].to_numpy() for c in ("y_a", "y_g", "theta"))

        # 1. Per-sample cost and P on the slice.
        peer_rows = []
        for name, (tool, label, kind, fn) in PEERS.items():
            times, est = [], None
            for _ in range(a.runs):
                est, ns = fn(ya, yg)
                times.append(ns / n)
            p = float(np.sum((est - theta) ** 2))
            peer_rows.append((name, tool, label, kind, median(times), p))
            print(f"{name}: {median(times):.0f} ns/sample, P {p:.1f}", file=sys.stderr)
        rust = {}
        for kind in RUST_FILTERS:
            out = subprocess.run(
                [cli, "estimate", "--input", slice_csv, "--filter", kind, "--json"],
                check=True, stdout=subprocess.PIPE, text=True,
            ).stdout
            rust[kind] = (criterion_ns(a.criterion_dir, kind), float(json.loads(out)["P"]))

        # 2. Whole process on the full log against the fastest Python peer.
        # imufusion at gain 0.5 is the same library and loop as at the matched gain: not a
        # separate candidate.
        best = min((r for r in peer_rows if r[0] != "imufusion-0.5"), key=lambda r: r[4])
        rust_cmd = [cli, "estimate", "--input", log, "--filter", "cf", "--json"]
        peer_cmd = [sys.executable, os.path.abspath(__file__), "--whole-process", best[0], "--input", log]
        t_rust, t_peer = [], []
        for _ in range(a.runs):
            t_rust.append(wall(rust_cmd)[0])
            t_peer.append(wall(peer_cmd)[0])
        t_rust_m, t_peer_m = median(t_rust), median(t_peer)

    na = "n/a (run cargo bench --bench core first)"
    lines = [
        f"Per-sample cost: `{invocation}` on the first N = {n:,} rows of "
        f"`tworotor dataset --seed 1 --duration {duration}`; Python peers: the update loop alone, "
        f"median of {a.runs} runs; tworotor: criterion's median of `cargo bench --bench core`, "
        f"P from `tworotor estimate --input slice.csv --filter KIND --json`; {versions}.",
        "",
        "| tool | filter | ns/sample (median) | ratio to tworotor's filter of the same kind | P on the slice (deg^2) |",
        "|---|---|---|---|---|",
    ]
    compared = {r[3] for r in peer_rows}
    for kind, label in RUST_FILTERS.items():
        ns, p = rust[kind]
        ref = "1 (reference)" if kind in compared else "no peer"
        lines.append(
            f"| tworotor | {label} | {na if ns is None else fmt_ns(ns)} | "
            f"{'n/a' if ns is None else ref} | {p:,.1f} |"
        )
    for _, tool, label, kind, ns, p in peer_rows:
        ref = rust[kind][0]
        ratio = "n/a" if ref is None else f"{fmt_ratio(ns / ref)} tworotor {kind}"
        lines.append(f"| {tool} | {label} | {fmt_ns(ns)} | {ratio} | {p:,.1f} |")
    lines += [
        "",
        f"Whole process: `{invocation}`: `tworotor estimate --input log.csv --filter cf --json` "
        f"against the fastest Python peer above ({best[1]} {best[2]}: pandas read, loop, P) on "
        f"all {rows:,} rows, median of {a.runs} runs each; {versions}.",
        "",
        "| tool | median wall time (s) | ratio |",
        "|---|---|---|",
        f"| `tworotor estimate --filter cf --json` | {t_rust_m:.3f} | 1 |",
        f"| Python + pandas + {best[1]} {best[2]} | {t_peer_m:.3f} | "
        f"{fmt_ratio(t_peer_m / t_rust_m)} tworotor's time |",
    ]
    fragment = "\n".join(lines) + "\n"
    with open(a.out, "w") as f:
        f.write(fragment)
    sys.stdout.write(fragment)


if __name__ == "__main__":
    main()
