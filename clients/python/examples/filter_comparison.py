#!/usr/bin/env python3
"""Live filter comparison: hover at a setpoint, switch the estimator every few (wall) seconds
(cf, kf, ikf, bkf; bumpless while armed) and plot the encoder angle theta against the
estimate theta_hat for each filter, with the RMS difference.

    tworotor serve --time-scale 5 &
    python examples/filter_comparison.py --addr 127.0.0.1:50051 --seconds 3 --out filters.png
"""
import argparse
import sys
import time

import numpy as np

from tworotor_client import Rig, RigError, read_token_file
from tworotor_client.plotting import save

FILTERS = ["cf", "kf", "ikf", "bkf"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--addr", default="127.0.0.1:50051")
    ap.add_argument("--token-file")
    ap.add_argument("--seconds", type=float, default=4.0, help="wall-clock seconds per filter")
    ap.add_argument("--setpoint", type=float, default=10.0)
    ap.add_argument("--out", default="filters.png")
    a = ap.parse_args()
    token = read_token_file(a.token_file) if a.token_file else None
    segments = {}
    try:
        with Rig(a.addr, token=token, client_name="filter_comparison.py") as rig:
            rig.arm()
            rig.setpoint(a.setpoint)
            with rig.record_telemetry(rate_hz=0) as rec:
                for kind in FILTERS:
                    rig.set_filter(kind)
                    start = len(rec.samples)
                    time.sleep(a.seconds)
                    segments[kind] = list(rec.samples[start:])
                    # alternate the setpoint so that each filter sees a step, too
                    rig.setpoint(-a.setpoint if len(segments) % 2 else a.setpoint)
            rig.set_filter("cf")
    except RigError as e:
        print(f"filter_comparison: error: {e}", file=sys.stderr)
        return 1

    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 2.3 * len(FILTERS)), constrained_layout=True)
    axs = fig.subplots(len(FILTERS), 1)
    for ax, kind in zip(axs, FILTERS):
        seg = segments[kind]
        t = np.array([s["t_s"] for s in seg])
        th = np.array([s["theta_deg"] for s in seg])
        est = np.array([s["theta_hat_deg"] for s in seg])
        ref = np.array([s["theta_ref_deg"] for s in seg])
        rms = float(np.sqrt(np.mean((th - est) ** 2))) if len(seg) else float("nan")
        t = t - t[0] if len(t) else t
        ax.plot(t, ref, "k--", lw=1, label=r"$\theta_{ref}$")
        ax.plot(t, th, "C0", lw=1.2, label=r"$\theta$ (encoder)")
        ax.plot(t, est, "C1", lw=1, label=r"$\hat\theta$")
        ax.set_title(f"{kind}: RMS(theta - theta_hat) = {rms:.2f} deg", loc="left", fontsize=9)
        ax.set_ylabel("deg")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
        print(f"{kind}: {len(seg)} samples, RMS(theta - theta_hat) {rms:.3f} deg")
    axs[-1].set_xlabel("t (s, rig time, from each switch)")
    save(fig, a.out)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
