"""The install: pip check is clean, every requirement of the dev and sweep extras is met, and
without the sweep extra the sweep says which extra to install."""
from __future__ import annotations

import json
import subprocess
import sys
from importlib import metadata
from pathlib import Path

from packaging.requirements import Requirement


def test_pip_check_is_clean():
    r = subprocess.run([sys.executable, "-m", "pip", "check"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


def test_the_sweep_extra_installs_the_tworotor_module():
    """One install for the default engine: the [sweep] extra names the tworotor module by its
    directory in this repository, and the module installed here came from that directory."""
    native = (Path(__file__).resolve().parents[2] / "python-native").as_uri()
    reqs = [Requirement(r) for r in metadata.requires("tworotor-client") or []]
    mod = [r for r in reqs if r.name == "tworotor"]
    assert len(mod) == 1 and mod[0].url == native, mod
    assert mod[0].marker is not None and mod[0].marker.evaluate({"extra": "sweep"})
    assert not mod[0].marker.evaluate({"extra": "dev"})
    installed = json.loads(metadata.distribution("tworotor").read_text("direct_url.json") or "{}")
    assert installed.get("url") == native, installed


def test_the_dev_and_sweep_extras_are_satisfied():
    bad = []
    for line in metadata.requires("tworotor-client") or []:
        req = Requirement(line)
        if req.marker is not None and not any(req.marker.evaluate({"extra": e}) for e in ("dev", "sweep")):
            continue
        try:
            have = metadata.version(req.name)
        except metadata.PackageNotFoundError:
            bad.append(f"{req}: not installed")
            continue
        if not req.specifier.contains(have, prereleases=True):
            bad.append(f"{req}: {have} installed")
    assert not bad, bad


BLOCK = """
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {"dask", "fmpy", "distributed"}:
            raise ModuleNotFoundError(f"No module named {name!r}")
sys.meta_path.insert(0, Block())
"""


def test_without_the_sweep_extra_the_sweep_names_it():
    code = BLOCK + "import tworotor_client.sweep\n"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode != 0
    assert "MissingExtra" in r.stderr and "[sweep]" in r.stderr and "dask" in r.stderr, r.stderr
    code = BLOCK + "from tworotor_client import cli\nsys.exit(cli.main(['sweep', '--help']))\n"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and "[sweep]" in r.stderr and "pip install" in r.stderr, r.stderr
    # The rest of the client works without it.
    code = BLOCK + "import tworotor_client, tworotor_client.cli\nprint(tworotor_client.Rig.__name__)\n"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == "Rig", r.stderr


def test_without_the_tworotor_module_the_sweep_names_it():
    code = BLOCK.replace('{"dask", "fmpy", "distributed"}', '{"tworotor"}') + "import tworotor_client.sweep\n"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode != 0
    assert "MissingExtra" in r.stderr and "missing: tworotor" in r.stderr and "[sweep]" in r.stderr, r.stderr
