"""Gain study of the two-rotor loop: overshoot of a 15 deg step over a kp x kd grid.

Runs the closed loop of the project's FMUs (controller + plant, FMI 2.0) at every point of a
kp x kd grid on a local Dask cluster (or an existing one with --scheduler), writes the table
and a heatmap of the overshoot, and prints the best point that also settles within 2 %.

    python examples/gain_study_sweep.py --fmu-dir target/fmu/fmi2 --out-dir gain_study
    python examples/gain_study_sweep.py --scheduler tcp://HOST:8786 --n 12

The same study through the CLI:

    tworotor-client sweep --fmu-dir target/fmu/fmi2 --param kp=0.2:0.8:9 \\
        --param kd=0.4:1.6:9 --scenario step:15 --metric overshoot \\
        --out sweep.csv --plot sweep.png
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # run from a checkout without installing

from tworotor_client.sweep import plot_sweep, run_sweep  # noqa: E402

REPO = HERE.parents[2]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmu-dir", default=str(REPO / "target" / "fmu" / "fmi2"))
    ap.add_argument("--scenario", default="step:15")
    ap.add_argument("--n", type=int, default=9, help="grid points per gain [default: 9]")
    ap.add_argument("--kp", default="0.2:0.8", help="kp range START:STOP [default: 0.2:0.8]")
    ap.add_argument("--kd", default="0.4:1.6", help="kd range START:STOP [default: 0.4:1.6]")
    ap.add_argument("--ki", type=float, default=0.3, help="fixed integral gain [default: 0.3]")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=None)
    g.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786")
    ap.add_argument("--out-dir", default="gain_study")
    a = ap.parse_args(argv)

    def rng(text):
        lo, hi = (float(x) for x in text.split(":"))
        return [float(f"{v:.12g}") for v in np.linspace(lo, hi, a.n)]

    grid = {"kp": rng(a.kp), "kd": rng(a.kd), "ki": [a.ki]}
    df = run_sweep(a.fmu_dir, grid, a.scenario, workers=a.workers, scheduler=a.scheduler)

    out = Path(a.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    df.to_csv(out / "gain_study.csv", index=False)
    plot_sweep(df, ["kp", "kd"], "overshoot", str(out / "overshoot.png"),
               title=f"overshoot (%), {a.scenario}, ki = {a.ki}")
    plot_sweep(df, ["kp", "kd"], "iae", str(out / "iae.png"),
               title=f"IAE (deg s), {a.scenario}, ki = {a.ki}")

    best = df.loc[df["overshoot"].idxmin()]
    print(f"{len(df)} points -> {out}/gain_study.csv, overshoot.png, iae.png")
    print(f"least overshoot: {best['overshoot']:.1f} % at kp = {best['kp']:g}, kd = {best['kd']:g}")
    settled = df[np.isfinite(df["settling"])]
    if len(settled):
        s = settled.loc[settled["settling"].idxmin()]
        print(f"fastest 2 % settling: {s['settling']:.2f} s at kp = {s['kp']:g}, kd = {s['kd']:g}"
              f" (overshoot {s['overshoot']:.1f} %)")
    else:
        print("no point settles within 2 % before the end of the run")
    return 0


if __name__ == "__main__":
    sys.exit(main())
