"""Fixtures of the Windows suite: one Wine prefix and one copy of tworotor.exe for the session,
and the Linux binary beside it (both release builds, made by scripts/test.sh), and a watchdog
that ends a hung test."""

from __future__ import annotations

import faulthandler
import os
import sys
import threading
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from wine import ROOT, Wine  # noqa: E402

FMU_DIR = ROOT / "target" / "fmu"


# No test here takes more than a couple of minutes; one that hangs (a Wine process or a stream
# that never answers) is stopped with every thread's stack on stderr, and fails the run.
HANG_S = 300


@pytest.fixture(autouse=True)
def hang_watchdog(request):
    capman = request.config.pluginmanager.getplugin("capturemanager")
    done = threading.Event()

    def fire():
        if done.wait(HANG_S):
            return
        with capman.global_and_fixture_disabled():  # past pytest's capture, to the terminal
            sys.stderr.write(f"\n{request.node.nodeid}: no end after {HANG_S} s; its stacks:\n")
            faulthandler.dump_traceback(sys.stderr)
            sys.stderr.flush()
        os._exit(1)

    threading.Thread(target=fire, name="hang-watchdog", daemon=True).start()
    yield
    done.set()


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
