"""Sizes of the FMU binaries per platform, of the .fmu files and of the SSP, as `cargo fmu`
wrote them under target/fmu (a Markdown fragment for BENCHMARKS.md)."""

import argparse
import zipfile
from pathlib import Path

PLATFORMS = {  # FMI 3 tuple -> FMI 2 name (tests/fmu/conftest.py has the same table)
    "x86_64-linux": "linux64",
    "x86_64-windows": "win64",
    "aarch64-linux": None,
}
MODELS = ("TwoRotorController", "TwoRotorPlant")


def kib(n: int) -> str:
    return f"{n / 1024:.0f} KiB"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--fmu-dir", default="target/fmu", type=Path)
    ap.add_argument("--out", required=True, type=Path)
    a = ap.parse_args()
    sizes = {}  # (version, platform dir) -> binary size (both models share one binary)
    for version in ("fmi2", "fmi3"):
        for model in MODELS:
            with zipfile.ZipFile(a.fmu_dir / version / f"{model}.fmu") as z:
                for info in z.infolist():
                    parts = info.filename.split("/")
                    if parts[0] == "binaries" and len(parts) == 3:
                        sizes[(version, parts[1])] = info.file_size
    base = sizes[("fmi3", "x86_64-linux")]
    lines = [
        "Command: `cargo fmu --platforms x86_64-linux,x86_64-windows,aarch64-linux`, then "
        "`python3 scripts/bench/fmu_sizes.py` (release, no debug info; one binary serves both "
        "models of a standard).",
        "",
        "| platform | FMI 2 binary | FMI 3 binary | FMI 3 against x86_64-linux |",
        "|---|---|---|---|",
    ]
    for p3, p2 in PLATFORMS.items():
        b2 = kib(sizes[("fmi2", p2)]) + f" (`{p2}`)" if p2 else "none (FMI 2 has no such platform)"
        b3 = sizes[("fmi3", p3)]
        lines.append(f"| `{p3}` | {b2} | {kib(b3)} | {b3 / base:.2f} |")
    lines += ["", "| file | size |", "|---|---|"]
    for version in ("fmi2", "fmi3"):
        for model in MODELS:
            f = a.fmu_dir / version / f"{model}.fmu"
            lines.append(f"| `{version}/{model}.fmu` | {kib(f.stat().st_size)} |")
    ssp = a.fmu_dir / "TwoRotorLoop.ssp"
    lines.append(f"| `TwoRotorLoop.ssp` (the two FMI 2 FMUs, deflated) | {kib(ssp.stat().st_size)} |")
    a.out.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
