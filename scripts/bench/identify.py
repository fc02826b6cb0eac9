"""Benchmark of `tworotor identify --log` (the output-error fit of the rig model) against the same
fit done in Python with scipy's `least_squares` on the same data and the same model.

Flights: `tworotor simulate --model` of a rig 10-40 % off Table 2 with every effect on (sensor
noise on), the paper's steps (50 s each) with different gains. Rows:

- the whole procedure of `tworotor identify` (9 starts, the delay scan, backward elimination,
  standard errors) on 1, 2 and 4 flights, and on 2 flights with the linear terms only, so that
  the table shows how it grows with flights and parameters;
- the peer: ONE bounded fit (scipy.optimize.least_squares, trust-region reflective, bounds on
  every parameter, 2-point Jacobian) of the same model (the same 9 global parameters, the same
  5 s windows with their own initial angle and rate, the same RK4 with the torque exact per
  period, written here in numpy, vectorized across the windows), on the same 2 flights at the
  true delay, from the same Table 2 start; beside it tworotor's own figure per simulation.

Medians of `--repeat` runs (wall clock). With `--baseline BIN`, every tworotor row is timed
with BIN too, each repeat of BIN right before the same repeat of `--cli`, and the table gives the
ratio. Writes a Markdown fragment.
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

DEG = 180.0 / np.pi
TS = 0.0243
COULOMB_EPS = 0.5

TRUTH = """format = 1
ts = { value = 0.0243, unit = "s" }
[linear]
gain = { value = 285.38812785388126, unit = "deg/s^3/%" }
motor_pole = { value = 11.43013698630137, unit = "1/s" }
[effects]
viscous = { value = 0.5, unit = "1/s" }
coulomb = { value = 6.0, unit = "deg/s^2" }
pendulum = { value = 1.2, unit = "1/s^2" }
imbalance = { value = 4.0, unit = "deg/s^2" }
thrust_cubic = { value = 0.003, unit = "1/%^2" }
dead_band = { value = 0.4, unit = "%" }
delay = { value = 1, unit = "periods" }
[sensors]
gyro_bias = { value = 1.5, unit = "deg/s" }
"""
GAINS = ["0.86,0.38,0.3", "0.5,0.9,0.6", "0.7,0.6,0.4", "0.6,0.8,0.5"]


def run(cli, *args) -> str:
    return subprocess.run([cli, *map(str, args)], check=True, capture_output=True, text=True).stdout


def timed(f, repeat):
    ts, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), out


# ---------------------------------------------------------------------------------------------
# The peer: the same windowed output-error model in numpy.

G_NAMES = ["gain", "motor_pole", "viscous", "pendulum", "imbalance", "coulomb", "thrust_cubic", "dead_band"]
T2 = {"gain": 2 * 0.25 * 10 / 0.0219, "motor_pole": 0.3129 / 0.0219}
LO = [T2["gain"] / 20, 0.2, 0.0, -50.0, -500.0, 0.0, -0.01, 0.0]
HI = [T2["gain"] * 20, 20 / TS, 20.0, 50.0, 500.0, 500.0, 0.01, 5.0]


def effective(u, db, c3, u_nom=50.0):
    d = u - u_nom
    d = np.sign(d) * np.maximum(np.abs(d) - db, 0.0)
    return u_nom + d + d * d * (c3 * d)


class Windows:
    def __init__(self, flights, rows=206, delay=1):
        self.delay = delay
        self.flights = flights
        self.win = []
        for i, f in enumerate(flights):
            n = len(f["t"])
            k0 = 0
            while k0 < n:
                k1 = min(k0 + rows, n)
                if n - k1 < rows // 2:
                    k1 = n
                self.win.append((i, k0, k1))
                k0 = k1
        self.L = max(k1 - k0 for _, k0, k1 in self.win)
        self.W = len(self.win)
        self.mask = np.zeros((self.W, self.L), bool)
        self.meas = np.zeros((self.W, self.L))
        for w, (i, k0, k1) in enumerate(self.win):
            self.mask[w, : k1 - k0] = True
            self.meas[w, : k1 - k0] = flights[i]["theta"][k0:k1]

    def residuals(self, x):
        g = dict(zip(G_NAMES, x[:8]))
        p = g["motor_pole"]
        qss_w = np.zeros((self.W, self.L))
        q0_w = np.zeros((self.W, self.L))
        for i, f in enumerate(self.flights):
            ur = np.concatenate([np.full(self.delay, 50.0), f["u_R"][: len(f["u_R"]) - self.delay]])
            ul = np.concatenate([np.full(self.delay, 50.0), f["u_L"][: len(f["u_L"]) - self.delay]])
            qss = g["gain"] / 2 / p * (effective(ur, g["dead_band"], g["thrust_cubic"])
                                       - effective(ul, g["dead_band"], g["thrust_cubic"]))
            phi = np.exp(-p * TS)
            q = np.empty_like(qss)
            qk = 0.0
            for k in range(len(qss)):  # a first-order recursion: numpy has no scan
                q[k] = qk
                qk = qss[k] + (qk - qss[k]) * phi
            for w, (j, k0, k1) in enumerate(self.win):
                if j == i:
                    qss_w[w, : k1 - k0] = qss[k0:k1]
                    q0_w[w, : k1 - k0] = q[k0:k1]
        th = x[8::2].copy()
        om = x[9::2].copy()
        S = 3
        h = TS / S
        r = np.exp(-p * h / 2)
        out = np.empty((self.W, self.L))

        def acc(th, om, q):
            a = q - g["viscous"] * om - g["coulomb"] * np.tanh(om / COULOMB_EPS)
            return a - g["pendulum"] * DEG * np.sin(th / DEG) - g["imbalance"] * np.cos(th / DEG)

        for k in range(self.L):
            out[:, k] = th
            qss = qss_w[:, k]
            dq = q0_w[:, k] - qss
            for _ in range(S):
                q1, q2, q4 = qss + dq, qss + dq * r, qss + dq * r * r
                a1 = acc(th, om, q1)
                a2 = acc(th + h / 2 * om, om + h / 2 * a1, q2)
                a3 = acc(th + h / 2 * (om + h / 2 * a1), om + h / 2 * a2, q2)
                a4 = acc(th + h * (om + h / 2 * a2), om + h * a3, q4)
                th = th + h / 6 * (om + 2 * (om + h / 2 * a1) + 2 * (om + h / 2 * a2) + (om + h * a3))
                om = om + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
                dq = dq * r * r
        return (out - self.meas)[self.mask]


def peer(flights, repeat):
    from scipy.optimize import least_squares

    wins = Windows(flights)
    x0 = [T2["gain"], T2["motor_pole"], 0, 0, 0, 0, 0, 0]
    lo, hi = list(LO), list(HI)
    for _, (i, k0, k1) in enumerate(wins.win):
        th = flights[i]["theta"][k0:k0 + 8]
        x0 += [th[0], float(np.polyfit(np.arange(len(th)) * TS, th, 1)[0])]
        lo += [th[0] - 20, -2000]
        hi += [th[0] + 20, 2000]
    x0 = np.clip(np.array(x0, float), np.array(lo) + 1e-12, np.array(hi) - 1e-12)
    t_sim, _ = timed(lambda: wins.residuals(x0), 3)

    def fit():
        return least_squares(wins.residuals, x0, bounds=(lo, hi), method="trf", jac="2-point",
                             x_scale="jac", ftol=1e-9, xtol=1e-9, max_nfev=400)

    t, r = timed(fit, repeat)
    rms = float(np.sqrt(np.mean(r.fun ** 2)))
    return t, t_sim, r, rms


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cli", default="target/release/tworotor")
    ap.add_argument("--out", required=True)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--baseline", default=None, help="another tworotor binary, timed beside --cli")
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp())
    model = tmp / "truth.toml"
    model.write_text(TRUTH)
    csvs = []
    for i, g in enumerate(GAINS):
        p = tmp / f"f{i}.csv"
        run(a.cli, "simulate", "--model", model, "--gains", g, "--seed", i + 1, "--out", p)
        csvs.append(p)

    rows = []

    base = {}

    def ours(n, *extra):
        args = ["identify", "--json", *extra]
        for p in csvs[:n]:
            args += ["--log", p]
        if a.baseline is None:
            t, out = timed(lambda: json.loads(run(a.cli, *args)), a.repeat)
        else:
            tb, tc = [], []
            for _ in range(a.repeat):
                tb.append(timed(lambda: json.loads(run(a.baseline, *args)), 1)[0])
                t1, out = timed(lambda: json.loads(run(a.cli, *args)), 1)
                tc.append(t1)
            t = statistics.median(tc)
            base.setdefault((n, extra), (statistics.median(tb), [b / c for b, c in zip(tb, tc)]))
        free = sum(1 for p in out["parameters"] if p["status"] == "identified")
        return t, out, free

    keys = []
    for n in (1, 2, 4):
        t, out, free = ours(n)
        keys.append((n, ()))
        rows.append((f"tworotor identify, {n} flight{'s' if n > 1 else ''} of 50 s, every effect",
                     t, out["simulations"], out["windows"], free,
                     max(f["rms"] for f in out["flights"])))
    t, out, free = ours(2, "--effects", "none")
    keys.append((2, ("--effects", "none")))
    rows.append(("tworotor identify, 2 flights, linear terms only (--effects none)", t,
                 out["simulations"], out["windows"], free, max(f["rms"] for f in out["flights"])))
    t2, out2, _ = ours(2)
    per_sim_ours = t2 / out2["simulations"]

    import pandas as pd

    flights = []
    for p in csvs[:2]:
        d = pd.read_csv(p)
        flights.append({c: d[c].to_numpy(float) for c in ("t", "theta", "u_R", "u_L")})
    tp, tp_sim, r, rms = peer(flights, a.repeat)
    gains = dict(zip(G_NAMES, r.x[:8]))
    lines = [
        "| fit | median wall time | model simulations | windows | parameters identified | worst flight RMS (deg) |",
        "|---|---|---|---|---|---|",
    ]
    for name, t, sims, w, free, worst in rows:
        lines.append(f"| {name} | {t:.2f} s | {sims:.0f} | {w} | {free} | {worst:.4f} |")
    lines.append(
        f"| peer: scipy least_squares (trf), 2 flights, one fit of the same model at the true delay | "
        f"{tp:.2f} s | {r.nfev + r.njev * (len(r.x)):.0f} | {Windows(flights).W} | 8 | {rms:.4f} |"
    )
    if base:
        lines += ["", f"Beside the baseline `{a.baseline}` (each of its repeats right before the "
                  f"same repeat of `{a.cli}`):", "",
                  "| fit | baseline median | this median | baseline / this (median; each repeat) |",
                  "|---|---|---|---|"]
        for (name, t, *_), k in zip(rows, keys):
            tb, ratios = base[k]
            lines.append(f"| {name} | {tb:.2f} s | {t:.2f} s | **{statistics.median(ratios):.2f}x** "
                         f"({', '.join(f'{r:.2f}' for r in ratios)}) |")
    lines.append("")
    lines.append(
        f"One simulation of the 2 flights (4,116 rows, 20 windows): tworotor {per_sim_ours * 1e3:.2f} ms "
        f"(the whole procedure's time over its simulations, so an upper bound), the numpy peer "
        f"{tp_sim * 1e3:.1f} ms: {tp_sim / per_sim_ours:.0f} times slower. The peer's fit ended with gain "
        f"{gains['gain']:.2f} and motor_pole {gains['motor_pole']:.3f} (truth 285.39 and 11.430; "
        f"tworotor: {out2['model']['gain']:.2f} and {out2['model']['motor_pole']:.3f}); "
        f"scipy status {r.status}, {r.nfev} evaluations, {r.njev} Jacobians."
    )
    Path(a.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
