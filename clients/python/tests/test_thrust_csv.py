"""The thrust-test CSV writer and the thrust-test command line (no server needed)."""
from __future__ import annotations

import csv
import io

from tworotor_client import cli


def test_thrust_csv_has_the_identify_header_and_round_trips(tmp_path):
    samples = [
        {"t_s": 412 * 0.0243, "pwm_r": 50.0, "pwm_l": 50.0, "theta_deg": 0.0, "y_g_dps": -0.3, "extra": 1},
        {"t_s": 413 * 0.0243, "pwm_r": 54, "pwm_l": 50.0, "theta_deg": -0.087890625, "y_g_dps": 1.0 / 3.0},
    ]
    path = tmp_path / "tt.csv"
    with open(path, "w", newline="", encoding="utf-8") as f:
        assert cli.write_thrust_csv(f, samples) == 2
    text = path.read_text(encoding="utf-8")
    lines = text.splitlines()
    assert lines[0] == "t_s,pwm_r,pwm_l,theta_deg,y_g_dps"
    assert "\r" not in text and len(lines) == 3
    rows = list(csv.DictReader(io.StringIO(text)))
    for row, s in zip(rows, samples):
        assert set(row) == set(cli.THRUST_COLUMNS)
        for c in cli.THRUST_COLUMNS:
            assert float(row[c]) == float(s[c])  # shortest round-trip repr: no digits lost
    assert rows[1]["pwm_r"] == "54.0"


def test_thrust_test_arguments():
    a = cli.build_parser().parse_args(
        ["thrust-test", "--motor", "left", "--base", "50", "--step", "-3", "--duration", "2", "--out", "x.csv"]
    )
    assert a.func is cli.cmd_thrust_test
    assert (a.motor, a.base, a.step, a.duration, a.out) == ("left", 50.0, -3.0, 2.0, "x.csv")
