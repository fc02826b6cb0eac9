"""Fixtures of the FMU test suite.

The repository root is two levels above this file. On a fresh clone the FMUs and the SSP do not
exist yet: the session fixture `artifacts` runs `cargo fmu` once (and `cargo build --release`
if the CLI is missing). Set TWOROTOR_FMU_NO_BUILD=1 to fail instead of building.
"""

import functools
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from fmuhelpers import Unpacked

ROOT = Path(__file__).resolve().parents[2]
FMU_DIR = ROOT / "target" / "fmu"
MODELS = ("TwoRotorController", "TwoRotorPlant")
VERSIONS = ("fmi2", "fmi3")
# The binaries every FMU carries, as (platform directory, extension), per FMI version
# (`cargo fmu` with every cross toolchain present, as scripts/test.sh installs them).
PLATFORMS = {
    "fmi2": (("linux64", "so"), ("win64", "dll")),
    "fmi3": (("x86_64-linux", "so"), ("x86_64-windows", "dll"), ("aarch64-linux", "so")),
}
SSP = FMU_DIR / "TwoRotorLoop.ssp"
SSP_IO = FMU_DIR / "TwoRotorLoopIO.ssp"  # the same loop with system-level input and outputs
CLI = ROOT / "target" / "release" / "tworotor"
TS = 0.0243


def fmu_path(version: str, model: str) -> Path:
    return FMU_DIR / version / f"{model}.fmu"


ALL_FMUS = [fmu_path(v, m) for v in VERSIONS for m in MODELS]


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT


@pytest.fixture(scope="session")
def artifacts() -> dict:
    """Builds whatever is missing, once per session; returns the artifact paths."""
    missing = [p for p in ALL_FMUS + [SSP, SSP_IO] if not p.is_file()]
    no_build = os.environ.get("TWOROTOR_FMU_NO_BUILD") == "1"
    if missing:
        if no_build:
            pytest.fail(f"missing {', '.join(str(p) for p in missing)} (TWOROTOR_FMU_NO_BUILD=1)")
        subprocess.run(["cargo", "fmu"], cwd=ROOT, check=True)
    if not CLI.is_file():
        if no_build:
            pytest.fail(f"missing {CLI} (TWOROTOR_FMU_NO_BUILD=1)")
        subprocess.run(["cargo", "build", "--release", "-q"], cwd=ROOT, check=True)
    still = [p for p in ALL_FMUS + [SSP, SSP_IO, CLI] if not p.is_file()]
    assert not still, f"still missing after the build: {still}"
    paths = {(v, m): fmu_path(v, m) for v in VERSIONS for m in MODELS}
    paths["ssp"] = SSP
    paths["ssp_io"] = SSP_IO
    paths["cli"] = CLI
    return paths


@pytest.fixture(scope="session")
def unpack(artifacts):
    """unpack(version, model) -> Unpacked, extracted once per session and removed at its end."""
    cache = {}

    def get(version: str, model: str) -> Unpacked:
        key = (version, model)
        if key not in cache:
            cache[key] = Unpacked(artifacts[key])
        return cache[key]

    yield get
    for u in cache.values():
        shutil.rmtree(u.dir, ignore_errors=True)


@pytest.fixture(scope="session")
def tworotor(artifacts):
    """tworotor(*args) -> stdout of the CLI; fails the test with stderr on a non-zero exit."""

    def run(*args: str) -> str:
        p = subprocess.run([str(CLI), *args], capture_output=True, text=True, timeout=120)
        assert p.returncode == 0, f"tworotor {' '.join(args)} failed: {p.stderr}"
        return p.stdout

    return run


@pytest.fixture(scope="session")
def core_run(tworotor, tmp_path_factory):
    """core_run(*args) -> the CSV of `tworotor simulate *args` as a structured array (cached)."""
    out_dir = tmp_path_factory.mktemp("core_runs")

    @functools.lru_cache(maxsize=None)
    def run(*args: str) -> np.ndarray:
        out = out_dir / f"run{run.cache_info().currsize}_{abs(hash(args))}.csv"
        tworotor("simulate", *args, "--out", str(out))
        data = np.genfromtxt(out, delimiter=",", names=True, dtype=np.float64)
        assert data.dtype.names == (
            "t", "theta_ref", "theta", "theta_hat", "y_a", "y_g", "u", "u_R", "u_L",
        ), data.dtype.names
        assert data.size > 100 and np.all(np.isfinite(data.view((np.float64, 9))))
        return data

    return run
