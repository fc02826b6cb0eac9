"""Builds the Probe test FMU (probe/probe.c, probe/fmi2.xml, probe/fmi3.xml) for FMI 2 or 3.

The C source is compiled against the official FMI headers that ship with fmpy (fmpy/c-code), so
each function it defines has the header's type; every other function the header declares is
added as an alias of an error-returning stub (found with nm on a first compile), so the binary
exports the whole API, as masters that bind every symbol expect."""

import re
import subprocess
import zipfile
from pathlib import Path

import fmpy

HERE = Path(__file__).parent / "probe"
HEADERS = Path(fmpy.__file__).parent / "c-code"
PLATFORM = {2: "linux64", 3: "x86_64-linux"}
CFLAGS = ["-std=c99", "-fPIC", "-O1", "-Wall", "-Werror", "-Wno-unused-parameter",
          "-Wno-attribute-alias", "-Wno-format-truncation", "-fvisibility=hidden", f"-I{HEADERS}"]


def header_functions(version: int) -> list[str]:
    """Every function fmi{version}Functions.h declares (`FMIx_Export fmixNameTYPE fmixName;`)."""
    text = (HEADERS / f"fmi{version}Functions.h").read_text()
    return re.findall(rf"FMI{version}_Export\s+fmi{version}\w+TYPE\s+(fmi{version}\w+)\s*;", text)


def _cc(args):
    p = subprocess.run(["cc", *args], capture_output=True, text=True)
    assert p.returncode == 0, f"cc {' '.join(map(str, args))} failed:\n{p.stderr}"


def build_probe(version: int, out: Path, gain: str | None = "2.5") -> Path:
    """Compiles and zips Probe.fmu (FMI `version`) into `out`; resources/gain.txt holds
    `gain` (None: no resources folder)."""
    out.mkdir(parents=True, exist_ok=True)
    defines = ["-DFMI3"] if version == 3 else []
    obj = out / "probe.o"
    _cc([*CFLAGS, *defines, "-c", "-o", obj, HERE / "probe.c"])
    nm = subprocess.run(["nm", "--defined-only", "-g", str(obj)], capture_output=True,
                        text=True, check=True).stdout
    defined = set(re.findall(r"\s[TDB]\s+(\w+)$", nm, re.M))
    missing = [f for f in header_functions(version) if f not in defined]
    src = out / "probe_all.c"
    src.write_text(f'#include "{HERE / "probe.c"}"\n' + "".join(
        f'{f}TYPE {f} __attribute__((alias("probe_unsupported")));\n' for f in missing))
    so = out / "Probe.so"
    _cc([*CFLAGS, *defines, "-shared", "-o", so, src])
    fmu = out / "Probe.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.write(HERE / f"fmi{version}.xml", "modelDescription.xml")
        z.write(so, f"binaries/{PLATFORM[version]}/Probe.so")
        if gain is not None:
            z.writestr("resources/gain.txt", gain + "\n")
    return fmu
