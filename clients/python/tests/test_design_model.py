"""DesignGains on a rig model over gRPC: the model file's text from the client (Rig.design(model=),
`tworotor-client design --model`), and the server's own `serve --model`, against the CLI's
`tworotor design --model --json` on the same file; a bad model is INVALID_ARGUMENT naming the
key; without a model the design is Table 2's as before."""
from __future__ import annotations

import json
import math
import subprocess

import pytest
from conftest import SERVER_BIN, Server

from tworotor_client import Rig
from tworotor_client.cli import main as client_main
from tworotor_client.errors import InvalidArgument

MODEL = """format = 1
source = "test rig"
[linear]
gain = { value = 280.0, unit = "deg/s^3/%" }
motor_pole = { value = 11.5, unit = "1/s" }
[effects]
viscous = { value = 0.5, unit = "1/s" }
coulomb = { value = 6.0, unit = "deg/s^2" }
pendulum = { value = 2.0, unit = "1/s^2" }
"""


def cli_design(*args: str) -> dict:
    out = subprocess.run([str(SERVER_BIN), "design", "--json", *args], check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out)


def test_design_takes_a_model_over_grpc(server, tmp_path):
    path = tmp_path / "rig-model.toml"
    path.write_text(MODEL)
    want = cli_design("--model", str(path), "--alpha1", "2.6")
    plain = cli_design("--alpha1", "2.6")
    with Rig(server.addr, control=False) as rig:
        d = rig.design(2.6, model=path)
        t2 = rig.design(2.6)
    g = d["gains"]
    assert (g["kd"], g["kp"], g["ki"]) == (want["kd"], want["kp"], want["ki"])
    assert (g["kd"], g["kp"], g["ki"]) != (plain["kd"], plain["kp"], plain["ki"])
    assert d["model_source"] == "test rig"
    pid = next(s for s in want["nonlinear"] if s["structure"] == "pi-d")
    assert d["overshoot_model_pct"] == pytest.approx(pid["model_pct"], abs=1e-9)
    assert d["overshoot_linear_pct"] == pytest.approx(pid["linear_pct"], abs=1e-9)
    # Without a model: Table 2 exactly as before, and no nonlinear figures.
    g2 = t2["gains"]
    assert (g2["kd"], g2["kp"], g2["ki"]) == (plain["kd"], plain["kp"], plain["ki"])
    assert t2["model_source"] == "Table 2" and math.isnan(t2["overshoot_model_pct"])


def test_a_bad_model_is_invalid_argument_naming_the_key(server, tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(MODEL.replace('viscous = { value = 0.5, unit = "1/s" }',
                                  'viscous = { value = 0.5, unit = "1/min" }'))
    with Rig(server.addr, control=False) as rig:
        with pytest.raises(InvalidArgument) as e:
            rig.design(2.6, model=path)
    assert "effects.viscous" in str(e.value) and "1/min" in str(e.value)


def test_serve_model_is_the_default_of_design(tmp_path, capsys):
    path = tmp_path / "rig-model.toml"
    path.write_text(MODEL)
    want = cli_design("--model", str(path), "--alpha1", "2.6")
    s = Server("--model", str(path))
    try:
        rc = client_main(["--addr", s.addr, "--json", "design", "--alpha1", "2.6"])
        assert rc == 0
        d = json.loads(capsys.readouterr().out)
    finally:
        s.stop()
    assert (d["gains"]["kd"], d["gains"]["kp"]) == (want["kd"], want["kp"])
    assert d["model_source"] == "test rig"
