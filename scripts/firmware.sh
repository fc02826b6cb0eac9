#!/usr/bin/env bash
# The firmware images (firmware/, docs/firmware.md):
#   bash scripts/firmware.sh build        build every image (installs the rustup targets); the
#                                         RP2040's UF2 is target/firmware-rp2040/.../release/
#                                         tworotor-firmware-rp2040.uf2; and the plant that the
#                                         RP2040's emulator harness loads (the core for wasm32)
#   bash scripts/firmware.sh qemu LINK    run the QEMU image: its link UART on a pty, LINK a
#                                         symlink to it; its console UART on this script's stdin
#                                         and stdout (`stats`, `panic`); runs until killed
#   bash scripts/firmware.sh rp2040-sim LINK [--time-scale S] [--seed N]
#                                         run the RP2040 image in rp2040js, an emulator of its
#                                         chip (firmware/rp2040/sim): its USB port on a pty, LINK
#                                         a symlink to it; events as JSON lines on stdout,
#                                         commands on stdin (`stats`, `imu missing`, `imu present`);
#                                         runs until killed. Needs Node (installed if missing) and
#                                         a `tworotor` binary ($TWOROTOR, else target/release or
#                                         target/debug, else built) for the pty.
# Target dirs stay inside target/ (git-ignored, reused between runs).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
source "$root/scripts/lib/need.sh"

QEMU_ELF="$root/target/firmware-qemu/thumbv7m-none-eabi/release/tworotor-firmware-qemu"
RP2040_ELF="$root/target/firmware-rp2040/thumbv6m-none-eabi/release/tworotor-firmware-rp2040"
PLANT_WASM="$root/target/wasm32-unknown-unknown/release/tworotor_plant_wasm.wasm"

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

# The core's plant and sensors for the RP2040 emulator harness (crates/tworotor-plant-wasm).
build_plant_wasm() {
  need_target wasm32-unknown-unknown
  (cd "$root" && cargo build --release --locked --target wasm32-unknown-unknown -p tworotor-plant-wasm)
}

case "${1:-}" in
  build)
    build_qemu
    build_rp2040
    build_plant_wasm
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
  rp2040-sim)
    link="${2:?usage: firmware.sh rp2040-sim LINK [--time-scale S] [--seed N]}"
    shift 2
    need_apt node nodejs
    [ -f "$RP2040_ELF.uf2" ] || build_rp2040 >&2
    [ -f "$PLANT_WASM" ] || build_plant_wasm >&2
    sim="$root/firmware/rp2040/sim"
    [ -d "$sim/node_modules/rp2040js" ] || (cd "$sim" && npm ci --no-audit --no-fund --loglevel=error) >&2
    tworotor="${TWOROTOR:-}"
    if [ -z "$tworotor" ]; then
      for t in "$root/target/release/tworotor" "$root/target/debug/tworotor"; do
        if [ -x "$t" ]; then
          tworotor="$t"
          break
        fi
      done
    fi
    if [ -z "$tworotor" ]; then
      (cd "$root" && cargo build --release --locked -p tworotor) >&2
      tworotor="$root/target/release/tworotor"
    fi
    exec node "$sim/src/main.mjs" --uf2 "$RP2040_ELF.uf2" --elf "$RP2040_ELF" --link "$link" \
      --plant "$PLANT_WASM" --tworotor "$tworotor" "$@"
    ;;
  *)
    echo "usage: firmware.sh build | qemu LINK | rp2040-sim LINK" >&2
    exit 2
    ;;
esac
