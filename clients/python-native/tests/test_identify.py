"""`tworotor.identify` and `simulate(model=)`/`design(model=)`: flights simulated from a model
with known values, identified from DataFrames and from the CLI's CSVs, against the truth and
against `tworotor identify --log --json` on the same files; bad flights are ValueErrors naming
the row.

Needs the module installed and the release binary (target/release/tworotor or TWOROTOR_BIN),
as test_native.py.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import tworotor

REPO = Path(__file__).resolve().parents[3]
BIN = Path(os.environ.get("TWOROTOR_BIN", REPO / "target" / "release" / "tworotor"))

TRUTH = {
    "gain": 260.0, "motor_pole": 11.0, "j": 0.0219, "l": 0.25, "u_nom": 50.0,
    "viscous": 0.6, "coulomb": 0.0, "pendulum": 2.5, "imbalance": 0.0,
    "thrust_quadratic": 0.0, "thrust_cubic": 0.0, "dead_band": 0.0, "saturation": False,
    "pwm_min": 0.0, "pwm_max": 100.0, "delay": 1, "ts": 0.0243, "gyro_bias": 1.0,
}


def cli(*args) -> str:
    return subprocess.run([str(BIN), *map(str, args)], check=True, capture_output=True,
                          text=True).stdout


@pytest.fixture(scope="module")
def flights():
    a = tworotor.simulate("paper-steps", gains=(0.86, 0.38, 0.3), model=TRUTH, seed=1)
    b = tworotor.simulate("paper-steps", gains=(0.5, 0.9, 0.6), model=TRUTH, seed=2)
    a.attrs["name"], b.attrs["name"] = "a", "b"
    return a, b


def test_identify_from_dataframes_finds_the_truth(flights):
    r = tworotor.identify(list(flights))
    p = r["parameters"].set_index("name")
    assert isinstance(r["parameters"], pd.DataFrame) and isinstance(r["flights"], pd.DataFrame)
    for name in ("gain", "motor_pole", "viscous", "pendulum", "gyro_bias"):
        row = p.loc[name]
        assert row["status"] == "identified", (name, row["reason"])
        assert abs(row["value"] - TRUTH[name]) <= 3 * row["se"], (name, row["value"], row["se"])
    for name in ("coulomb", "imbalance", "thrust_cubic", "dead_band"):
        assert p.loc[name, "status"] == "dropped" and p.loc[name, "value"] == 0.0, name
    assert r["model"]["delay"] == 1
    assert list(r["flights"]["name"]) == ["a", "b"]
    # The traces are the flights' measured angle and the tables' RMS recomputed from them.
    for _, f in r["flights"].iterrows():
        tr = r["traces"][f["name"]]
        assert np.array_equal(tr["theta"], flights[0 if f["name"] == "a" else 1]["theta"])
        assert np.sqrt(np.mean((tr["fitted"] - tr["theta"]) ** 2)) == pytest.approx(f["rms"], abs=1e-12)
    assert r["toml"].startswith("# tworotor rig model") and "format = 1" in r["toml"]


def test_the_module_and_the_cli_fit_the_same(flights, tmp_path):
    paths = []
    for f in flights:
        p = tmp_path / f"{f.attrs['name']}.csv"
        f.to_csv(p, index=False, float_format="%.17g")
        paths.append(p)
    out = json.loads(cli("identify", "--log", paths[0], "--log", paths[1], "--json"))
    r = tworotor.identify(paths)
    assert r["model"]["gain"] == out["model"]["gain"]
    assert r["model"]["motor_pole"] == out["model"]["motor_pole"]


def test_the_identified_model_simulates_and_designs(flights):
    r = tworotor.identify(list(flights))
    df = tworotor.simulate("paper-steps", gains=(0.7, 0.6, 0.4), model=r["model"], noise=False)
    truth = tworotor.simulate("paper-steps", gains=(0.7, 0.6, 0.4), model=TRUTH, noise=False)
    assert float(np.sqrt(np.mean((df["theta"] - truth["theta"]) ** 2))) < 0.1
    d = tworotor.design(2.6, model=r["model"])
    plain = tworotor.design(2.6)
    assert d["kd"] != plain["kd"] and {s["structure"] for s in d["nonlinear"]} == {"pi-d", "i-pd"}
    assert "nonlinear" not in plain


def test_bad_flights_are_value_errors(flights):
    f = flights[0].copy()
    f.loc[200, "u_R"] = np.nan
    with pytest.raises(ValueError, match=r"row|:201: column 'u_R' is NaN"):
        tworotor.identify([f])
    with pytest.raises(ValueError, match="too short"):
        tworotor.identify([flights[0].iloc[:100]])
    with pytest.raises(ValueError, match="no column 'u_L'"):
        tworotor.identify([flights[0].drop(columns=["u_L"])])
    with pytest.raises(ValueError, match="model: "):
        tworotor.simulate("step:15", model={**TRUTH, "motor_pole": -1.0})
