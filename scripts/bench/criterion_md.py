"""The core benchmarks' criterion results (target/criterion/*/new/estimates.json) as a Markdown
table: median and criterion's interval, with the targets.

    python3 scripts/bench/criterion_md.py core
"""

import json
import sys
from pathlib import Path

ROWS = [
    ("estimator_update_cf", "`estimator_update/cf` (complementary)", "< 5 ns"),
    ("estimator_update_kf", "`estimator_update/kf` (paper's Kalman, 2 states, 2 measurements, covariance propagated)", ""),
    ("estimator_update_ikf", "`estimator_update/ikf` (indirect Kalman)", ""),
    ("estimator_update_bkf", "`estimator_update/bkf` (bias Kalman, covariance propagated)", "< 20 ns"),
    ("controller_step", "`controller_step` (Fig. 4 with anti-windup)", ""),
    ("closed_loop_step", "`closed_loop_step` (plant ZOH, noisy sensors, CF, controller)", "< 100 ns"),
]


def fmt(ns: float) -> str:
    return f"{ns:.2f} ns" if ns < 1000 else f"{ns / 1000:.2f} us"


def main() -> None:
    base = Path("target/criterion")
    print("Command: `cargo bench --bench core -- --warm-up-time 1 --measurement-time 3` (inputs "
          "pre-generated, so the figures measure the filter, not the input generator).\n")
    print("| benchmark | median | [low, high] of criterion's interval | target |")
    print("|---|---|---|---|")
    for key, label, target in ROWS:
        f = base / key / "new" / "estimates.json"
        if not f.is_file():
            print(f"| {label} | not measured | | {target} |")
            continue
        e = json.loads(f.read_text())["median"]
        ci = e["confidence_interval"]
        print(f"| {label} | {fmt(e['point_estimate'])} | [{fmt(ci['lower_bound'])}, {fmt(ci['upper_bound'])}] | {target} |")


if __name__ == "__main__":
    main()
