"""The motor-test commands of ``tworotor-client``: ``pwm`` (direct PWM in motor test mode) and
``thrust-test`` (a recorded thrust test for ``tworotor identify``)."""
from __future__ import annotations

import csv
import os
import sys
from typing import Any, Dict, List, Sequence

from ._cli_common import PROG, CliError, _print_obj, _progress, _progress_end, _rig, _sleep_holding


def cmd_pwm(args) -> int:
    if args.test_mode is None and args.motor is None:
        with _rig(args, control=False) as rig:
            _print_obj(rig.motor_state(), args.json)
        return 0
    if args.motor is not None and args.value is None:
        raise CliError("INVALID_ARGUMENT", "--motor needs --value PWM")
    with _rig(args, control=True) as rig:
        if args.test_mode == "enter" or (args.motor is not None and rig.status()["safety"] != "MOTOR_TEST"):
            rig.enter_test_mode()
        if args.motor is not None:
            st = rig.set_pwm(args.motor, args.value, args.ttl_ms)

            def show() -> None:
                m = rig.motor_state()
                parts = [f"{x['motor'].lower()} {x['pwm_command']:6.2f} (target {x['pwm_target']:6.2f})" for x in m["motors"]]
                _progress(f"{m['safety']:<10} " + "  ".join(parts))

            _sleep_holding(rig, args.ttl_ms / 1000.0, show=show, every=0.1)
            _progress_end()
            st = rig.motor_state()
        else:
            st = rig.motor_state()
        if args.test_mode == "exit":
            st = rig.exit_test_mode()  # explicit: the server says if the rig is not in test mode
        elif args.motor is not None:
            if rig.status()["safety"] == "MOTOR_TEST":
                st = rig.exit_test_mode()
        elif args.test_mode == "enter":
            # Only entering: hold test mode (safe PWM) until Ctrl-C or --hold-s.
            _sleep_holding(rig, args.hold_s)
            st = rig.exit_test_mode()
        _print_obj(st, args.json)
    return 0


# The thrust-test record `tworotor identify --input` reads (ThrustSample's fields, in order).
THRUST_COLUMNS = ["t_s", "pwm_r", "pwm_l", "theta_deg", "y_g_dps"]

# The server's hold phase at base PWM before the step (THRUST_PRE_S in its control loop).
THRUST_HOLD_S = 1.0


def write_thrust_csv(f, samples: Sequence[Dict[str, Any]]) -> int:
    """Writes thrust-test samples (dicts with the THRUST_COLUMNS keys) to the text file ``f``
    as CSV: the header line, then one row per sample, numbers as their shortest round-trip
    repr. Returns the number of rows."""
    w = csv.writer(f, lineterminator="\n")
    w.writerow(THRUST_COLUMNS)
    for s in samples:
        w.writerow([repr(float(s[c])) for c in THRUST_COLUMNS])
    return len(samples)


def cmd_thrust_test(args) -> int:
    # Open the output first: a path that cannot be written fails before any motor moves.
    try:
        f = open(args.out, "w", newline="", encoding="utf-8")
    except OSError as e:
        raise CliError("INVALID_ARGUMENT", f"--out {args.out}: {e.strerror or e}") from None
    ok = False
    try:
        with f, _rig(args, control=True) as rig:
            if rig.status()["safety"] != "MOTOR_TEST":
                rig.enter_test_mode()
            total = THRUST_HOLD_S + args.duration
            samples: List[Dict[str, Any]] = []
            for s in rig.iter_thrust_test(args.motor, args.base, args.step, args.duration):
                samples.append(s)
                if len(samples) % 10 == 1:
                    _progress(
                        f"thrust test {args.motor}: t {s['t_s'] - samples[0]['t_s']:5.2f}/{total:g} s  "
                        f"pwm_r {s['pwm_r']:6.2f}  pwm_l {s['pwm_l']:6.2f}  theta {s['theta_deg']:+7.2f} deg"
                    )
            _progress_end()
            if rig.status()["safety"] == "MOTOR_TEST":
                rig.exit_test_mode()
            n = write_thrust_csv(f, samples)
        ok = True
    finally:
        if not ok:
            try:
                os.remove(args.out)  # no half-written record for identify to trip over
            except OSError:
                pass
    print(f"{PROG}: wrote {args.out} ({n} rows); fit it with: tworotor identify --input {args.out}", file=sys.stderr)
    _print_obj(
        {
            "out": args.out,
            "rows": n,
            "motor": args.motor,
            "base_pwm": args.base,
            "step_pwm": args.step,
            "duration_s": args.duration,
            "max_abs_theta_deg": max((abs(s["theta_deg"]) for s in samples), default=0.0),
        },
        args.json,
    )
    return 0
