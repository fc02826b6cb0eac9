#!/usr/bin/env python3
"""The paper's step sequence (0, -15, 0, 15, 0 deg, 10 s each) on a running `tworotor serve`,
with a figure like the paper's Fig. 13 (encoder angle, filter angle, their difference, motors).

    tworotor serve --time-scale 10 &           # 50 s of rig time in 5 s
    python examples/paper_sequence.py --addr 127.0.0.1:50051 --out fig13.png --csv run.csv
"""
import argparse
import sys

from tworotor_client import Rig, RigError, read_token_file
from tworotor_client.plotting import plot_tracking


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--addr", default="127.0.0.1:50051")
    ap.add_argument("--token-file")
    ap.add_argument("--filter", default="cf", choices=["cf", "kf", "ikf", "bkf"])
    ap.add_argument("--structure", default="pi-d", choices=["pi-d", "i-pd"])
    ap.add_argument("--out", default="fig13.png")
    ap.add_argument("--csv")
    a = ap.parse_args()
    token = read_token_file(a.token_file) if a.token_file else None
    try:
        with Rig(a.addr, token=token, client_name="paper_sequence.py") as rig:
            rig.set_filter(a.filter)
            rig.set_gains(structure=a.structure)
            rig.arm()

            def progress(p):
                if p["summary"]:
                    s = p["summary"]
                    print(f"step {s['step']}: {s['from_deg']:+.0f} -> {s['to_deg']:+.0f} deg  overshoot "
                          f"{s['overshoot_pct']:5.1f} %  settling {s['settling_time_s']:.2f} s", file=sys.stderr)

            run = rig.sequence(paper=True, on_progress=progress)
        # leaving the with block disarmed the rig and released the lease
    except RigError as e:
        print(f"paper_sequence: error: {e}", file=sys.stderr)
        return 1
    df = run.frame()
    if a.csv:
        df.to_csv(a.csv, index=False)
    plot_tracking(df, a.out, title=f"Paper sequence ({a.filter}, {a.structure})")
    print(f"wrote {a.out}" + (f" and {a.csv}" if a.csv else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
