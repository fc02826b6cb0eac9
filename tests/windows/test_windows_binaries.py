"""What the Windows builds ship, read from their PE import tables: tworotor.exe and the Python
module's abi3 wheel need only Windows' own DLLs (the C runtime is linked statically), and the
wheel's extension links the stable ABI's python3.dll, so it loads in any CPython 3.9 or later.
(No Windows Python runs here: the wheel is built and inspected, not imported.)"""

from __future__ import annotations

import re
import subprocess
import zipfile
from pathlib import Path

from wine import ROOT, WIN_EXE, tool

WHEELS = ROOT / "target" / "wheels-windows"
# Windows' own DLLs (every Windows 10 and later has them; api-ms-win-* are its API sets).
SYSTEM_DLLS = {
    "kernel32.dll", "ntdll.dll", "msvcrt.dll", "advapi32.dll", "userenv.dll", "ws2_32.dll",
    "bcrypt.dll", "bcryptprimitives.dll", "oleaut32.dll", "winmm.dll", "setupapi.dll",
    "cfgmgr32.dll",
}


def pe_info(path: Path) -> tuple[set[str], str]:
    """The DLLs a PE file imports (lower case) and objdump's full report."""
    out = subprocess.run([tool("x86_64-w64-mingw32-objdump"), "-p", str(path)],
                         capture_output=True, text=True, timeout=120, check=True).stdout
    return {m.lower() for m in re.findall(r"DLL Name: (\S+)", out)}, out


def foreign(imports: set[str]) -> set[str]:
    return {d for d in imports
            if d not in SYSTEM_DLLS and not d.startswith(("api-ms-win-", "ext-ms-win-"))}


def test_the_exe_needs_only_system_dlls():
    assert WIN_EXE.is_file(), f"{WIN_EXE} is missing"
    imports, out = pe_info(WIN_EXE)
    assert "kernel32.dll" in imports, imports  # the parse found the import table
    assert "winmm.dll" in imports, imports  # timeBeginPeriod: the loop's 1 ms timer
    assert foreign(imports) == set(), f"tworotor.exe needs non-system DLLs: {sorted(foreign(imports))}"
    assert "x86-64" in out or "pei-x86-64" in out


def test_the_wheel_is_abi3_and_its_module_links_only_python3_dll(tmp_path):
    wheels = sorted(WHEELS.glob("tworotor-*-cp39-abi3-win_amd64.whl"))
    assert wheels, (f"no Windows wheel in {WHEELS}: maturin build --release --target "
                    "x86_64-pc-windows-gnu -m clients/python-native/Cargo.toml --out target/wheels-windows")
    with zipfile.ZipFile(wheels[-1]) as z:
        names = set(z.namelist())
        assert {"tworotor/__init__.py", "tworotor/_native.pyd"} <= names, sorted(names)
        wheel_meta = z.read(next(n for n in names if n.endswith(".dist-info/WHEEL"))).decode()
        z.extract("tworotor/_native.pyd", tmp_path)
    assert "Tag: cp39-abi3-win_amd64" in wheel_meta, wheel_meta
    imports, out = pe_info(tmp_path / "tworotor" / "_native.pyd")
    # The stable ABI's python3.dll, never a versioned python3X.dll.
    assert "python3.dll" in imports, imports
    assert foreign(imports) == {"python3.dll"}, sorted(foreign(imports))
    # The module's one export is the initializer CPython looks up for tworotor._native.
    exports = re.findall(r"^\s*\[\s*\d+\]\s+(\S+)$", out, re.M)
    assert exports == ["PyInit__native"], exports
