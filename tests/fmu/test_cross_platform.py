"""The FMUs' other platforms, run for real: one C master (tests/fmu/cross/driver.c, on the
official FMI headers shipped with fmpy) compiled natively, with mingw for Windows (run under
Wine) and for aarch64 Linux (run under qemu-user), runs the FMI 2 and FMI 3 closed loop of the
paper's 15 deg step; every foreign trajectory must equal the native one to 1e-9 deg, and the
native one equals `tworotor simulate`. Also: which binaries each FMU and the SSP carry, and that
the Windows DLLs need nothing but system DLLs.

The tools (gcc, mingw-w64, gcc-aarch64-linux-gnu, wine64, qemu-user) are installed by
scripts/test.sh; a missing one fails the test with its name."""

import os
import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest

from conftest import MODELS, PLATFORMS, ROOT, VERSIONS

CROSS = Path(__file__).parent / "cross"
HEADERS = Path(fmpy.__file__).parent / "c-code"
TOL = 1e-9
QUANTUM = 360.0 / 4096.0  # the core's encoder
STEP = 15.0
COLUMNS = ("k", "t", "theta", "theta_dot", "y_a", "y_g", "u", "u_R", "u_L", "theta_hat")
CTRL_VRS = ("theta_ref", "y_a", "y_g", "u", "u_R", "u_L", "theta_hat")
PLANT_VRS = ("u_R", "u_L", "theta", "theta_dot", "y_a", "y_g")
# What a Windows DLL of ours may import: Windows' own DLLs (no MinGW runtime beside it).
SYSTEM_DLLS = {
    "kernel32.dll", "ntdll.dll", "msvcrt.dll", "ucrtbase.dll", "advapi32.dll", "userenv.dll",
    "ws2_32.dll", "bcrypt.dll", "bcryptprimitives.dll", "shell32.dll", "ole32.dll",
}
TIMEOUT = 300  # s, per foreign run: a first Wine start on a loaded machine builds its prefix


def tool(name: str) -> str:
    path = shutil.which(name)
    assert path, f"{name} is missing (scripts/test.sh installs it)"
    return path


def compile_c(cc: str, out: Path, *args: str) -> Path:
    p = subprocess.run([tool(cc), "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", *args,
                        "-o", str(out)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, f"{cc} failed:\n{p.stderr}"
    return out


@pytest.fixture(scope="module")
def drivers(tmp_path_factory):
    """The driver for each host: linux (gcc), windows (mingw, with the ProcessPrng stand-in
    beside it) and aarch64 (cross gcc)."""
    d = tmp_path_factory.mktemp("drivers")
    src = [str(CROSS / "driver.c"), f"-I{HEADERS}"]
    win = d / "windows"
    win.mkdir()
    compile_c("x86_64-w64-mingw32-gcc", win / "bcryptprimitives.dll", "-shared",
              str(CROSS / "processprng.c"), "-ladvapi32")
    return {
        "linux": compile_c("gcc", d / "driver", *src, "-ldl"),
        "windows": compile_c("x86_64-w64-mingw32-gcc", win / "driver.exe", *src),
        "aarch64": compile_c("aarch64-linux-gnu-gcc", d / "driver-aarch64", *src, "-ldl"),
    }


def _wine_binary(name: str) -> str:
    """Debian's wine64 puts wine64 and wineserver under /usr/lib/wine, off PATH."""
    for c in (shutil.which(name), f"/usr/lib/wine/{name}"):
        if c and os.access(c, os.X_OK):
            return c
    raise AssertionError(f"{name} is missing (Debian wine64; scripts/test.sh installs it)")


@pytest.fixture(scope="module")
def wine():
    """Runs a console program under Wine: headless, in a fresh prefix under target/, no debug
    output, no Mono/Gecko install prompts; the prefix's wineserver is shut down at the end."""
    prefix = ROOT / "target" / "wine-prefix"
    shutil.rmtree(prefix, ignore_errors=True)
    env = dict(os.environ, WINEPREFIX=str(prefix), WINEDEBUG="-all", WINEARCH="win64",
               WINEDLLOVERRIDES="mscoree,mshtml=")
    env.pop("DISPLAY", None)
    env.pop("WAYLAND_DISPLAY", None)
    wine64 = _wine_binary("wine64")
    wineserver = _wine_binary("wineserver")

    def run(exe: Path, *args: str) -> subprocess.CompletedProcess:
        return subprocess.run([wine64, str(exe), *args], capture_output=True, text=True,
                              env=env, timeout=TIMEOUT, stdin=subprocess.DEVNULL)

    try:
        yield run
    finally:
        subprocess.run([wineserver, "-k"], env=env, timeout=60, capture_output=True)


def driver_args(unpack, version: str, root_prefix: str = "") -> list[str]:
    c, p = unpack(version, "TwoRotorController"), unpack(version, "TwoRotorPlant")
    vrs = [c.vr(n) for n in CTRL_VRS] + [p.vr(n) for n in PLANT_VRS]
    return [version[-1], str(N), str(STEP), root_prefix + str(c.dir), c.md.guid,
            root_prefix + str(p.dir), p.md.guid, ",".join(map(str, vrs))]


N = 412  # the periods of `tworotor simulate --scenario step:15` (10 s)


def trajectory(p: subprocess.CompletedProcess, what: str) -> np.ndarray:
    assert p.returncode == 0, f"{what}: exit {p.returncode}\n{p.stderr}"
    rows = [line.split() for line in p.stdout.splitlines() if line.strip()]
    data = np.array(rows, dtype=np.float64)
    assert data.shape == (N, len(COLUMNS)), (what, data.shape)
    assert np.array_equal(data[:, 0], np.arange(N)), what
    return data


def col(data: np.ndarray, name: str) -> np.ndarray:
    return data[:, COLUMNS.index(name)]


@pytest.fixture(scope="module")
def linux_runs(drivers, unpack):
    """The native driver's trajectory per FMI version (x86_64-linux / linux64 binaries)."""
    out = {}
    for v in VERSIONS:
        p = subprocess.run([str(drivers["linux"]), *driver_args(unpack, v)],
                           capture_output=True, text=True, timeout=TIMEOUT)
        out[v] = trajectory(p, f"linux driver {v}")
    return out


def assert_same(got: np.ndarray, want: np.ndarray, what: str):
    for name in COLUMNS[1:]:
        err = np.abs(col(got, name) - col(want, name))
        k = int(np.argmax(err))
        assert err[k] <= TOL, f"{what}: {name} differs by {err[k]:.3e} at row {k}"
    # and the run is the step response, not a rest state: the paper's overshoot is there
    assert col(got, "theta").max() > STEP * 1.2, what


@pytest.mark.parametrize("version", VERSIONS)
def test_native_driver_is_the_core_loop(linux_runs, core_run, version):
    core = core_run("--scenario", f"step:{STEP:g}", "--no-noise")
    got = linux_runs[version]
    assert core.size == N
    assert np.allclose(col(got, "t"), core["t"], rtol=0, atol=1e-12)
    for name in ("y_a", "y_g", "u", "u_R", "u_L", "theta_hat"):
        err = np.abs(col(got, name) - core[name])
        assert err.max() <= TOL, f"{name}: {err.max():.3e} at row {int(np.argmax(err))}"
    # the core's theta column is the encoder's reading
    assert np.abs(col(got, "theta") - core["theta"]).max() <= QUANTUM / 2 + 1e-9
    assert col(got, "theta").max() > STEP * 1.2


@pytest.mark.parametrize("version", VERSIONS)
def test_windows_dlls_under_wine_match_linux(drivers, wine, unpack, linux_runs, version):
    # Wine maps the Unix root to drive Z:.
    p = wine(drivers["windows"], *driver_args(unpack, version, "Z:"))
    assert_same(trajectory(p, f"wine {version}"), linux_runs[version], f"win64 {version}")


def test_aarch64_fmi3_under_qemu_matches_linux(drivers, unpack, linux_runs):
    qemu = tool("qemu-aarch64")
    sysroot = Path("/usr/aarch64-linux-gnu")
    assert (sysroot / "lib" / "ld-linux-aarch64.so.1").exists(), \
        f"no aarch64 sysroot at {sysroot} (libc6-dev-arm64-cross)"
    p = subprocess.run([qemu, "-L", str(sysroot), str(drivers["aarch64"]),
                        *driver_args(unpack, "fmi3")],
                       capture_output=True, text=True, timeout=TIMEOUT)
    assert_same(trajectory(p, "qemu-aarch64 fmi3"), linux_runs["fmi3"], "aarch64 fmi3")


@pytest.mark.parametrize("version", VERSIONS)
def test_fmus_carry_every_platform(artifacts, version):
    for model in MODELS:
        with zipfile.ZipFile(artifacts[(version, model)]) as z:
            binaries = {n for n in z.namelist() if n.startswith("binaries/") and not n.endswith("/")}
        want = {f"binaries/{plat}/{model}.{ext}" for plat, ext in PLATFORMS[version]}
        assert binaries == want, (model, sorted(binaries))


@pytest.mark.parametrize("ssp", ["ssp", "ssp_io"])
def test_ssp_carries_the_same_fmus(artifacts, ssp):
    with zipfile.ZipFile(artifacts[ssp]) as z:
        for model in MODELS:
            inside = z.read(f"resources/{model}.fmu")
            assert inside == artifacts[("fmi2", model)].read_bytes(), model


@pytest.mark.parametrize("version", VERSIONS)
def test_windows_dlls_need_only_system_dlls(artifacts, tmp_path, version):
    objdump = tool("x86_64-w64-mingw32-objdump")
    plat = next(p for p, ext in PLATFORMS[version] if ext == "dll")
    for model in MODELS:
        member = f"binaries/{plat}/{model}.dll"
        with zipfile.ZipFile(artifacts[(version, model)]) as z:
            z.extract(member, tmp_path)
        out = subprocess.run([objdump, "-p", str(tmp_path / member)], capture_output=True,
                             text=True, timeout=60, check=True).stdout
        imports = {m.lower() for m in re.findall(r"DLL Name: (\S+)", out)}
        assert "kernel32.dll" in imports, imports  # the parse found the import table
        foreign = {d for d in imports
                   if d not in SYSTEM_DLLS and not d.startswith(("api-ms-win-", "ext-ms-win-"))}
        assert foreign == set(), f"{member} needs non-system DLLs: {sorted(foreign)}"
