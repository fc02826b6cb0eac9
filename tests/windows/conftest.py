"""Fixtures of the Windows suite: one Wine prefix and one copy of tworotor.exe for the session,
and the Linux binary beside it (both release builds, made by scripts/test.sh)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from wine import ROOT, Wine  # noqa: E402

FMU_DIR = ROOT / "target" / "fmu"


@pytest.fixture(scope="session")
def wine(tmp_path_factory):
    w = Wine(tmp_path_factory.mktemp("exe"))
    print(f"\nWine: first tworotor.exe start took {w.first_start_s:.1f} s")
    try:
        yield w
    finally:
        w.close()


@pytest.fixture(scope="session")
def fmus():
    """The FMI 2 and FMI 3 FMUs of `cargo fmu`, which must carry their Windows binaries."""
    import zipfile

    out = {}
    for version, plat in (("fmi2", "win64"), ("fmi3", "x86_64-windows")):
        pair = {}
        for model in ("TwoRotorController", "TwoRotorPlant"):
            p = FMU_DIR / version / f"{model}.fmu"
            assert p.is_file(), f"{p} is missing: cargo fmu --platforms x86_64-linux,x86_64-windows"
            with zipfile.ZipFile(p) as z:
                assert f"binaries/{plat}/{model}.dll" in z.namelist(), (
                    f"{p} has no {plat} binary: cargo fmu --platforms x86_64-linux,x86_64-windows")
            pair[model] = p
        out[version] = pair
    return out
