"""Where a sweep's FMUs are: the two files of an FMU directory, and their bytes, which a Dask
sweep sends to its workers so that no worker needs them at the client's path."""

from __future__ import annotations

import atexit
import hashlib
import os
import shutil
import tempfile
import threading
from dataclasses import dataclass

CONTROLLER_FILE = "TwoRotorController.fmu"
PLANT_FILE = "TwoRotorPlant.fmu"


def fmu_paths(fmu_dir: str) -> tuple[str, str]:
    """The controller and plant FMUs of ``fmu_dir`` (or of its ``fmi2/`` subdirectory)."""
    for d in (fmu_dir, os.path.join(fmu_dir, "fmi2")):
        c, p = os.path.join(d, CONTROLLER_FILE), os.path.join(d, PLANT_FILE)
        if os.path.isfile(c) and os.path.isfile(p):
            return os.path.abspath(c), os.path.abspath(p)
    raise FileNotFoundError(
        f"{fmu_dir}: expected {CONTROLLER_FILE} and {PLANT_FILE} (FMI 2.0) in it or in its fmi2/"
    )


@dataclass(frozen=True)
class FmuFiles:
    """The bytes of the two FMUs and their SHA-256, as Dask ships them to a worker."""

    controller: bytes
    plant: bytes
    digest: str

    @classmethod
    def read(cls, paths: tuple[str, str]) -> FmuFiles:
        with open(paths[0], "rb") as f:
            c = f.read()
        with open(paths[1], "rb") as f:
            p = f.read()
        h = hashlib.sha256(c)
        h.update(hashlib.sha256(p).digest())
        return cls(c, p, h.hexdigest())


_WRITTEN: dict[str, tuple[str, str]] = {}
_LOCK = threading.Lock()
_DIR: list[str] = []  # this process's directory of received FMUs, made on first use


def _dir() -> str:
    if not _DIR:
        _DIR.append(tempfile.mkdtemp(prefix="tworotor-sweep-fmus-"))
        atexit.register(shutil.rmtree, _DIR[0], True)
    return _DIR[0]


def local_paths(fmus: FmuFiles | tuple[str, str]) -> tuple[str, str]:
    """Paths of the FMUs here: given paths as they are; received bytes written once per process
    (by digest) into a temporary directory that is removed at exit."""
    if not isinstance(fmus, FmuFiles):
        return fmus
    with _LOCK:
        paths = _WRITTEN.get(fmus.digest)
        if paths is None:
            d = os.path.join(_dir(), fmus.digest[:16])
            os.makedirs(d, exist_ok=True)
            paths = (os.path.join(d, CONTROLLER_FILE), os.path.join(d, PLANT_FILE))
            for path, data in zip(paths, (fmus.controller, fmus.plant)):
                with open(path, "wb") as f:
                    f.write(data)
            _WRITTEN[fmus.digest] = paths
        return paths
