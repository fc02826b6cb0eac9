#!/usr/bin/env bash
# The firmware images (firmware/, docs/firmware.md):
#   bash scripts/firmware.sh build        build every image (installs the rustup targets); the
#                                         RP2040's UF2 is target/firmware-rp2040/.../release/
#                                         tworotor-firmware-rp2040.uf2
#   bash scripts/firmware.sh qemu LINK    run the QEMU image: its link UART on a pty, LINK a
#                                         symlink to it; its console UART on this script's stdin
#                                         and stdout (`stats`, `panic`); runs until killed
# Target dirs stay inside target/ (git-ignored, reused between runs).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
source "$root/scripts/lib/need.sh"

QEMU_ELF="$root/target/firmware-qemu/thumbv7m-none-eabi/release/tworotor-firmware-qemu"
RP2040_ELF="$root/target/firmware-rp2040/thumbv6m-none-eabi/release/tworotor-firmware-rp2040"

build_qemu() {
  need_target thumbv7m-none-eabi
  (cd "$root/firmware/qemu" && CARGO_TARGET_DIR="$root/target/firmware-qemu" cargo build --release --locked)
}

build_rp2040() {
  if [ -d "$root/firmware/rp2040" ]; then
    need_target thumbv6m-none-eabi
    (cd "$root/firmware/rp2040" && CARGO_TARGET_DIR="$root/target/firmware-rp2040" cargo build --release --locked)
    # The UF2 for the Pico's BOOTSEL drive, checked as the boot ROM would take it.
    python3 "$root/scripts/uf2.py" "$RP2040_ELF" "$RP2040_ELF.uf2"
  fi
}

case "${1:-}" in
  build)
    build_qemu
    build_rp2040
    ;;
  qemu)
    link="${2:?usage: firmware.sh qemu LINK}"
    need_apt qemu-system-arm qemu-system-arm
    [ -x "$QEMU_ELF" ] || build_qemu >&2
    if [ -e "$link" ] && [ ! -L "$link" ]; then
      echo "firmware.sh: $link exists and is not a symlink; refusing to replace it" >&2
      exit 2
    fi
    dir="$(mktemp -d)"
    mkfifo "$dir/out"
    # serial0, the link, goes to a pty; serial1, the console, to stdin and stdout. QEMU prints
    # the pty's name on stdout too: the first such line makes the link, the rest passes through.
    qemu-system-arm -machine lm3s6965evb -cpu cortex-m3 -display none -monitor none \
      -serial pty -serial stdio -kernel "$QEMU_ELF" 0<&0 >"$dir/out" &
    qemu=$!
    trap 'kill "$qemu" 2>/dev/null; rm -rf "$dir"; [ -L "$link" ] && rm -f "$link"; exit 0' INT TERM
    trap 'kill "$qemu" 2>/dev/null; rm -rf "$dir"; [ -L "$link" ] && rm -f "$link"' EXIT
    exec 3<"$dir/out"
    while IFS= read -r line <&3; do
      case "$line" in
        *"char device redirected to /dev/pts/"*"(label serial0)"*)
          pty="${line#*redirected to }"
          pty="${pty%% *}"
          # Hold the pty's slave end open in raw mode (never read from it): QEMU polls for a
          # reader once a second and, until it sees one, leaves what a host writes queued (a
          # retried Hello is then answered twice, late). The link appears once QEMU has seen it.
          exec 4<>"$pty"
          stty raw -echo <&4
          sleep 1.2
          ln -sfn "$pty" "$link"
          echo "firmware.sh: linked $link to $pty" >&2
          ;;
        *) printf '%s\n' "$line" ;;
      esac
    done
    wait "$qemu" || true
    ;;
  *)
    echo "usage: firmware.sh build | qemu LINK" >&2
    exit 2
    ;;
esac
