"""``tworotor-client``: the command line of the tworotor control service client."""
from __future__ import annotations

import argparse
import csv
import decimal
import json
import math
import os
import signal
import sys
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from . import _names
from ._cli_common import (
    LEASE_NOTE,
    PROG,
    CliError,
    _die,
    _nonneg,
    _print_obj,
    _progress,
    _progress_end,
    _rig,
    _sleep_holding,
    _status_line,
    cli_details,
)
from ._cli_motors import THRUST_COLUMNS, cmd_pwm, cmd_thrust_test, write_thrust_csv
from ._columns import TELEMETRY_COLUMNS
from .errors import RigError, SequenceIncomplete
from .sequence import overshoot_text, settling_text

__all__ = ["main", "build_parser", "summary_json", "csv_value", "write_thrust_csv", "CliError"]

# ------------------------------------------------------------------------------------ commands


def cmd_status(args) -> int:
    with _rig(args, control=False) as rig:
        _print_obj(rig.status(), args.json)
    return 0


def cmd_whoami(args) -> int:
    with _rig(args, control=False) as rig:
        me = rig.whoami()
    if args.json:
        _print_obj(me, True)
    else:
        # One line a script can split: name, role, credential, peer ("-" for no name).
        print(f"{me['name'] or '-'} {me['role']} {me['credential']} {me['peer']}")
    return 0


def cmd_arm(args) -> int:
    with _rig(args, control=True) as rig:
        rig.arm(wait_settled_s=args.settle_timeout)
        hold = args.hold_s
        print(f"{PROG}: armed; holding the lease {'until Ctrl-C' if hold is None else f'for {hold:g} s'}", file=sys.stderr)
        _sleep_holding(rig, hold, show=lambda: _progress(_status_line(rig)))
        _progress_end()
        rig.disarm()
    print(f"{PROG}: disarmed, lease released", file=sys.stderr)
    return 0


def cmd_disarm(args) -> int:
    # Disarming only makes the rig safer: take the lease over if someone else holds it.
    with _rig(args, control=True, takeover=True) as rig:
        _print_obj(rig.disarm(), args.json)
    return 0


def cmd_estop(args) -> int:
    with _rig(args, control=False) as rig:
        _print_obj(rig.estop(args.reason), args.json)
    return 0


def cmd_clear_estop(args) -> int:
    with _rig(args, control=True) as rig:
        _print_obj(rig.clear_estop(), args.json)
    return 0


def cmd_setpoint(args) -> int:
    with _rig(args, control=True) as rig:
        st = rig.status()
        if st["safety"] != "ARMED":
            rig.arm(wait_settled_s=args.settle_timeout)
        rig.setpoint(args.deg, ttl_ms=args.ttl_ms)
        hold = None if args.keep_armed else args.hold_s
        print(
            f"{PROG}: setpoint {args.deg:g} deg; holding {'until Ctrl-C' if hold is None else f'{hold:g} s'}",
            file=sys.stderr,
        )
        _sleep_holding(rig, hold, show=lambda: _progress(_status_line(rig)))
        _progress_end()
        final = rig.status()
        rig.disarm()
    _print_obj(
        {
            "theta_ref_deg": final["theta_ref_deg"],
            "theta_deg": final["theta_deg"],
            "theta_hat_deg": final["theta_hat_deg"],
            "error_deg": final["theta_ref_deg"] - final["theta_deg"],
            "safety_after": "DISARMED",
        },
        args.json,
    )
    return 0


def read_steps_csv(path: str) -> List[Tuple[float, float]]:
    """Steps from a CSV with columns theta_ref_deg,hold_s (found by name)."""
    try:
        f = open(path, newline="", encoding="utf-8")
    except OSError as e:
        raise CliError("INVALID_ARGUMENT", f"{path}: {e.strerror or e}") from None
    with f:
        rd = csv.reader(f)
        try:
            header = [h.strip() for h in next(rd)]
        except StopIteration:
            raise CliError("INVALID_ARGUMENT", f"{path}: empty file") from None
        try:
            ci, hi = header.index("theta_ref_deg"), header.index("hold_s")
        except ValueError:
            raise CliError("INVALID_ARGUMENT", f"{path}: needs columns theta_ref_deg,hold_s (header: {','.join(header)})") from None
        steps = []
        for n, row in enumerate(rd, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            vals = []
            for col, name in ((ci, "theta_ref_deg"), (hi, "hold_s")):
                try:
                    v = float(row[col])
                except (IndexError, ValueError):
                    raise CliError("INVALID_ARGUMENT", f"{path} line {n}: {name}: not a number") from None
                if not math.isfinite(v):
                    raise CliError("INVALID_ARGUMENT", f"{path} line {n}: {name} = {v}: must be finite")
                vals.append(v)
            steps.append((vals[0], vals[1]))
    if not steps:
        raise CliError("INVALID_ARGUMENT", f"{path}: no steps")
    return steps


def cmd_sequence(args) -> int:
    steps = None if args.which == "paper" else read_steps_csv(args.which)
    with _rig(args, control=True) as rig:
        listed = rig.paper_steps() if steps is None else steps
        n_steps, total = len(listed), sum(h for _, h in listed)
        if rig.status()["safety"] != "ARMED":
            rig.arm(wait_settled_s=args.settle_timeout)
        last = [0.0]

        def show(p: Dict[str, Any]) -> None:
            now = time.monotonic()
            if p["summary"] is not None:
                s = p["summary"]
                _progress(
                    f"step {s['step'] + 1}/{n_steps} {s['from_deg']:+.1f} -> {s['to_deg']:+.1f} deg: "
                    f"overshoot {overshoot_text(s)}, settling {settling_text(s)}, "
                    f"e_ss {s['steady_state_error_deg']:+.2f} deg"
                )
                _progress_end() if sys.stderr.isatty() else None
            elif now - last[0] >= 0.2 and not p["done"]:
                last[0] = now
                _progress(
                    f"step {p['step'] + 1}/{n_steps} t {p['t_s'] - t0[0]:6.2f}/{total:g} s  ref {p['theta_ref_deg']:+6.1f}  "
                    f"theta {p['theta_deg']:+7.2f}  theta_hat {p['theta_hat_deg']:+7.2f} deg"
                )

        t0 = [rig.status()["time_s"]]
        cut: Optional[SequenceIncomplete] = None
        try:
            run = rig.sequence(steps, paper=steps is None, on_progress=show)
        except SequenceIncomplete as e:
            if e.run is None:
                raise
            cut, run = e, e.run
        _progress_end()
        if cut is None:
            rig.disarm()
    # Written also for a cut sequence: every row received up to the cut.
    df = run.frame()
    first = ["t", "theta_ref", "theta", "theta_hat", "u_R", "u_L"]
    out = df[first + [c for c in df.columns if c not in first]]
    out.to_csv(args.out, index=False)
    print(f"{PROG}: wrote {args.out} ({len(out)} rows{', partial' if cut is not None else ''})", file=sys.stderr)
    if args.plot and len(out):
        from .plotting import plot_tracking

        plot_tracking(out, args.plot, title="Step tracking (tworotor serve)")
        print(f"{PROG}: wrote {args.plot}", file=sys.stderr)
    if args.json:
        print(json.dumps([summary_json(s) for s in run.summaries], indent=2))
    else:
        for s in run.summaries:
            print(
                f"step {s['step']}: {s['from_deg']:+.1f} -> {s['to_deg']:+.1f} deg  overshoot {overshoot_text(s, 2)}  "
                f"settling {settling_text(s, 3)}  e_ss {s['steady_state_error_deg']:+.3f} deg  iae {s['iae']:.3f}"
            )
    if cut is not None:
        raise cut
    return 0


def summary_json(s: Dict[str, Any]) -> Dict[str, Any]:
    """A step summary for --json: null where the figure does not exist (overshoot of a step
    under 1 deg, settling time of a step under 0.5 deg or one that did not settle) instead of
    NaN or -1."""
    out = dict(s)
    if overshoot_text(s).startswith("n/a"):
        out["overshoot_pct"] = None
    if settling_text(s) == "not settled" or settling_text(s).startswith("n/a"):
        out["settling_time_s"] = None
    return out


FILTER_FLAGS = (("a_c", "--a-c"), ("q", "--q"), ("r_a", "--r-a"), ("r_g", "--r-g"), ("q_bias", "--q-bias"))


def cmd_filter(args) -> int:
    params = {k: getattr(args, k) for k, _ in FILTER_FLAGS if getattr(args, k) is not None}
    if args.kind is None:
        if params:
            raise CliError("INVALID_ARGUMENT", f"filter parameters need a kind ({', '.join(_names.FILTER_SHORT.values())})")
        with _rig(args, control=False) as rig:
            _print_obj(rig.get_filter(), args.json)
        return 0
    with _rig(args, control=True) as rig:
        _print_obj(rig.set_filter(args.kind, **params), args.json)
    return 0


def cmd_gains(args) -> int:
    if all(getattr(args, k) is None for k in ("kp", "ki", "kd", "structure")):
        with _rig(args, control=False) as rig:
            _print_obj(rig.get_gains(), args.json)
        return 0
    with _rig(args, control=True) as rig:
        _print_obj(rig.set_gains(kp=args.kp, ki=args.ki, kd=args.kd, structure=args.structure), args.json)
    return 0


def cmd_design(args) -> int:
    with _rig(args, control=args.apply) as rig:
        _print_obj(rig.design(args.alpha1, tau=args.tau, apply=args.apply, structure=args.structure,
                              model=args.model), args.json)
    return 0


def csv_value(v: Any) -> str:
    """A telemetry CSV cell, written as `tworotor log export --csv` writes it (crates/tworotor-server/src/
    record.rs): bools ``true``/``false``, floats shortest round-trip without an exponent and
    without a trailing ``.0`` (``0``, ``1.5``, ``0.0000001``; ``NaN``, ``inf``), the rest as is."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "NaN"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        text = format(decimal.Decimal(repr(v)), "f")
        return text[:-2] if text.endswith(".0") else text
    return str(v)


def cmd_telemetry(args) -> int:
    with _rig(args, control=False) as rig:
        f = open(args.out, "w", newline="", encoding="utf-8") if args.out else sys.stdout
        try:
            w = csv.writer(f, lineterminator="\n")
            w.writerow(TELEMETRY_COLUMNS)
            n = 0
            stream = rig.telemetry(args.rate, seconds=args.seconds, max_lag_s=None)  # a record: every sample
            for s in stream:
                w.writerow([csv_value(s[c]) for c in TELEMETRY_COLUMNS])
                n += 1
                if args.out and n % 50 == 0:
                    _progress(f"{n} samples, t {s['t_s']:.2f} s, dropped {s['dropped']}")
            f.flush()
            if stream.missed:
                _progress_end()
                print(f"{PROG}: warning: {stream.missed} samples dropped here: the output was slower than the loop", file=sys.stderr)
        finally:
            if args.out:
                f.close()
        if args.out:
            _progress_end()
            print(f"{PROG}: wrote {args.out} ({n} samples)", file=sys.stderr)
    return 0


def _bar(v: float, lo: float, hi: float, width: int = 30) -> str:
    if not math.isfinite(v):
        return " " * width
    x = int(round((min(max(v, lo), hi) - lo) / (hi - lo) * (width - 1)))
    return "".join("|" if i == x else ("." if i == width // 2 else " ") for i in range(width))


def cmd_watch(args) -> int:
    tty = sys.stdout.isatty()
    with _rig(args, control=False) as rig:
        st = rig.status()
        env = st["envelope_deg"] or 30.0
        lines_drawn = 0
        last = 0.0
        st_t = time.monotonic()
        for s in rig.telemetry(args.rate, seconds=args.seconds):
            now = time.monotonic()
            if now - last < 1.0 / max(args.refresh, 0.1):
                continue
            last = now
            if now - st_t > 1.0:
                st = rig.status()
                st_t = now
            block = [
                f"tworotor @ {args.addr}  t {s['t_s']:9.2f} s  {s['safety']:<10}  filter {s['filter']:<15} holder {st['lease_holder'] or '-'}",
                f"  theta_ref {s['theta_ref_deg']:+7.2f} deg  [{_bar(s['theta_ref_deg'], -env, env)}]",
                f"  theta     {s['theta_deg']:+7.2f} deg  [{_bar(s['theta_deg'], -env, env)}]",
                f"  theta_hat {s['theta_hat_deg']:+7.2f} deg  [{_bar(s['theta_hat_deg'], -env, env)}]",
                f"  u_R       {s['u_r']:7.2f} %    [{_bar(s['u_r'], 0, 100)}]",
                f"  u_L       {s['u_l']:7.2f} %    [{_bar(s['u_l'], 0, 100)}]",
                f"  gyro {s['y_g_dps']:+8.2f} deg/s  bias_hat {s['bias_hat_dps']:+6.2f}  lost {s['dropped']} by the server, {s['missed']} here"
                + (f"  cause: {st['latched_cause']}" if st["latched_cause"] else ""),
            ]
            if tty and lines_drawn:
                sys.stdout.write(f"\x1b[{lines_drawn}F")
            sys.stdout.write("".join(("\x1b[2K" if tty else "") + ln + "\n" for ln in block))
            sys.stdout.flush()
            lines_drawn = len(block)
    return 0


def cmd_sweep(args, extra: Sequence[str] = ()) -> int:
    # Imported only here: the other commands work without the sweep module (and its dask).
    from ._extras import MissingExtra

    try:
        from . import sweep
    except MissingExtra as e:
        raise CliError("FAILED_PRECONDITION", str(e)) from None
    except ImportError as e:
        raise CliError("UNIMPLEMENTED", f"the sweep module is not available ({e})") from None
    p = argparse.ArgumentParser(prog=f"{PROG} sweep", description="Parameter/gain study (tworotor_client.sweep).")
    sweep.add_sweep_arguments(p)
    p.parse_args(list(extra), namespace=args)
    return int(sweep.sweep_main(args) or 0)


# ------------------------------------------------------------------------------------ parser


def add_global_options(ap: argparse.ArgumentParser, defaults: bool = True) -> None:
    """The options every command takes (before or after the command's name)."""

    def d(v: Any) -> Dict[str, Any]:
        return {"default": v} if defaults else {}

    ap.add_argument("--addr", **d(os.environ.get("TWOROTOR_ADDR", "127.0.0.1:50051")), help="server HOST:PORT (default: $TWOROTOR_ADDR or 127.0.0.1:50051)")
    ap.add_argument("--token-file", **d(os.environ.get("TWOROTOR_TOKEN_FILE")), help="file with the bearer token")
    ap.add_argument("--tls", action="store_true", **d(False), help="use TLS with the system's roots")
    ap.add_argument("--tls-ca", **d(None), help="CA certificate (PEM) for the server's certificate (implies TLS)")
    ap.add_argument("--tls-cert", **d(None), help="client certificate (PEM) for mutual TLS")
    ap.add_argument("--tls-key", **d(None), help="client key (PEM) for mutual TLS")
    ap.add_argument("--client-name", **d(None), help="name shown as the lease holder")
    ap.add_argument("--takeover", action="store_true", **d(False), help="take the lease from its current holder")
    ap.add_argument("--timeout", type=float, **d(5.0), help="connect and call deadline (s, default 5)")
    ap.add_argument("--json", action="store_true", **d(False), help="print results as JSON")


def _session_commands(add: Callable[..., argparse.ArgumentParser]) -> None:
    """The lease, arming, e-stop and setpoint commands."""
    fmt = argparse.RawDescriptionHelpFormatter
    p = add("status", help="rig, safety and loop status")
    p.set_defaults(func=cmd_status)

    p = add("whoami", help="the name, role and credential the server sees for these credentials (--json: with the role each method needs)")
    p.set_defaults(func=cmd_whoami)

    p = add("arm", help="arm and hold the rig armed at its angle (until Ctrl-C or --hold-s)", description=LEASE_NOTE, formatter_class=fmt)
    p.add_argument("--hold-s", type=_nonneg, default=None, help="stay armed this long, then disarm (default: until Ctrl-C)")
    p.add_argument("--settle-timeout", type=_nonneg, default=10.0, help="wait this long for the estimator to settle first")
    p.set_defaults(func=cmd_arm)

    p = add("disarm", help="disarm (takes the lease over if another client holds it)")
    p.set_defaults(func=cmd_disarm)

    p = add("estop", help="latch the emergency stop (no lease needed)")
    p.add_argument("reason", nargs="?", default="tworotor-client estop")
    p.set_defaults(func=cmd_estop)

    p = add("clear-estop", help="clear a latched emergency stop (rig disarmed)")
    p.set_defaults(func=cmd_clear_estop)

    p = add("setpoint", help="arm, fly to DEG, hold, disarm", description=LEASE_NOTE, formatter_class=fmt)
    p.add_argument("deg", type=float, help="theta_ref (deg, inside the envelope)")
    p.add_argument("--ttl-ms", type=int, default=0, help="the server returns the setpoint to 0 deg after this (0: none)")
    p.add_argument("--hold-s", type=_nonneg, default=5.0, help="hold the setpoint this long, then disarm (default 5)")
    p.add_argument("--keep-armed", action="store_true", help="hold until Ctrl-C/SIGTERM instead of --hold-s")
    p.add_argument("--settle-timeout", type=_nonneg, default=10.0)
    p.set_defaults(func=cmd_setpoint)


def _control_commands(add: Callable[..., argparse.ArgumentParser]) -> None:
    """The sequence, estimator, gains and design commands."""
    fmt = argparse.RawDescriptionHelpFormatter
    p = add(
        "sequence",
        help="run a step sequence (paper, or a CSV theta_ref_deg,hold_s) and record it",
        description="Arms, runs the sequence, writes one CSV row per loop sample (t, theta_ref, theta, "
        "theta_hat, u_R, u_L, step, tracking_error, u, y_a, y_g, bias_hat; t in rig seconds), disarms.\n\n" + LEASE_NOTE,
        formatter_class=fmt,
    )
    p.add_argument("which", metavar="paper|FILE", help="'paper' (the paper's sequence, as the server runs it) or a CSV with theta_ref_deg,hold_s")
    p.add_argument("--out", required=True, help="CSV to write")
    p.add_argument("--plot", help="also write a figure like the paper's Fig. 13 (PNG/SVG/PDF)")
    p.add_argument("--settle-timeout", type=_nonneg, default=10.0)
    p.set_defaults(func=cmd_sequence)

    p = add("filter", help="show the estimator, or switch it (" + "|".join(_names.FILTER_SHORT.values()) + ")")
    p.add_argument("kind", nargs="?", type=_names.normalize, choices=list(_names.FILTER_NAMES))
    for k, flag in FILTER_FLAGS:
        p.add_argument(flag, dest=k, type=float)
    p.set_defaults(func=cmd_filter)

    p = add("gains", help="show the gains, or set them (those not given keep their values)")
    p.add_argument("--kp", type=float)
    p.add_argument("--ki", type=float)
    p.add_argument("--kd", type=float)
    p.add_argument("--structure", type=_names.normalize, choices=list(_names.STRUCTURE_NAMES))
    p.set_defaults(func=cmd_gains)

    p = add("design", help="CRA design (optionally applied)")
    p.add_argument("--alpha1", type=float, required=True)
    p.add_argument("--tau", type=float, help="impose tau (s) instead of alpha_3")
    p.add_argument("--structure", type=_names.normalize, choices=list(_names.STRUCTURE_NAMES))
    p.add_argument("--apply", action="store_true", help="apply the gains (needs the lease)")
    p.add_argument("--model", metavar="FILE",
                   help="rig-model.toml to design for (tworotor identify --log --out); default the server's")
    p.set_defaults(func=cmd_design)


def _motor_commands(add: Callable[..., argparse.ArgumentParser]) -> None:
    """The motor-test commands."""
    fmt = argparse.RawDescriptionHelpFormatter
    p = add(
        "pwm",
        help="motor test mode and direct PWM (without options: motor state)",
        description="--motor/--value enter test mode if needed, set the PWM target, watch the motor for "
        "--ttl-ms, then exit test mode. --test-mode enter alone holds test mode for --hold-s (or until "
        "Ctrl-C); --test-mode exit leaves it (with --takeover from another holder).\n\n" + LEASE_NOTE,
        formatter_class=fmt,
    )
    p.add_argument("--test-mode", choices=["enter", "exit"])
    p.add_argument("--motor", choices=["right", "left"])
    p.add_argument("--value", type=float, help="PWM target (percent)")
    p.add_argument("--ttl-ms", type=int, default=1000, help="1..10000: back to safe PWM after this (default 1000)")
    p.add_argument("--hold-s", type=_nonneg, default=None)
    p.set_defaults(func=cmd_pwm)

    p = add(
        "thrust-test",
        help="record a thrust test (hold at --base, step one motor) as CSV for `tworotor identify`",
        description="Enters motor test mode if needed, holds both motors at --base for 1 s, steps --motor by "
        "--step for --duration (the bar swings freely: choose a step that keeps it in range), exits test "
        "mode and writes one row per loop sample with the header " + ",".join(THRUST_COLUMNS) + " (t in rig "
        "seconds). Fit it with `tworotor identify --input FILE.csv`.\n\n" + LEASE_NOTE,
        formatter_class=fmt,
    )
    p.add_argument("--motor", choices=["right", "left"], required=True, help="the motor that steps")
    p.add_argument("--base", type=float, required=True, help="PWM of both motors during the hold (percent)")
    p.add_argument("--step", type=float, required=True, help="PWM added to --motor after the hold (percent, may be negative)")
    p.add_argument("--duration", type=_nonneg, required=True, help="seconds of the step (server limit 60)")
    p.add_argument("--out", required=True, help="CSV to write")
    p.set_defaults(func=cmd_thrust_test)


def _telemetry_commands(add: Callable[..., argparse.ArgumentParser]) -> None:
    """The telemetry commands."""
    p = add("telemetry", help="stream telemetry as CSV (stdout or --out)")
    p.add_argument("--rate", type=_nonneg, default=0.0, help="samples per second (0: every loop sample)")
    p.add_argument("--out", help="CSV file (default: stdout)")
    p.add_argument("--seconds", type=_nonneg, help="stop after this long (default: until Ctrl-C)")
    p.set_defaults(func=cmd_telemetry)

    p = add("watch", help="live view of angle, estimate and motor outputs")
    p.add_argument("--seconds", type=_nonneg, help="stop after this long (default: until Ctrl-C)")
    p.add_argument("--rate", type=_nonneg, default=50.0, help="telemetry rate (Hz)")
    p.add_argument("--refresh", type=_nonneg, default=10.0, help="screen refreshes per second")
    p.set_defaults(func=cmd_watch)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog=PROG,
        description="Client for the tworotor gRPC control service (tworotor serve).",
        epilog=LEASE_NOTE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_global_options(ap)
    # The same options after the command too (`setpoint 5 --takeover`): the subcommands share
    # them with defaults suppressed, so a value given before the command is not overwritten.
    common = argparse.ArgumentParser(add_help=False, argument_default=argparse.SUPPRESS)
    add_global_options(common, defaults=False)
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    def add(name: str, **kw: Any) -> argparse.ArgumentParser:
        return sub.add_parser(name, parents=[common], **kw)

    _session_commands(add)
    _control_commands(add)
    _motor_commands(add)
    _telemetry_commands(add)
    # Its options belong to tworotor_client.sweep and are parsed there ("sweep --help").
    p = add("sweep", help="gain/parameter study (tworotor_client.sweep; see sweep --help)", add_help=False)
    p.set_defaults(func=cmd_sweep)
    return ap


def _on_sigterm(signum, frame):  # pragma: no cover - exercised through subprocess tests
    raise KeyboardInterrupt


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = build_parser()
    args, extra = ap.parse_known_args(argv)
    if extra and args.func is not cmd_sweep:
        ap.error(f"unrecognized arguments: {' '.join(extra)}")
    if threading_is_main():
        signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        if args.func is cmd_sweep:
            return cmd_sweep(args, extra)
        return int(args.func(args) or 0)
    except RigError as e:
        _progress_end()
        return _die(e.code.name, cli_details(e))
    except CliError as e:
        return _die(e.code, e.details)
    except KeyboardInterrupt:
        _progress_end()
        print(f"{PROG}: interrupted; disarmed and released", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except OSError as e:
        return _die("INTERNAL", str(e))


def threading_is_main() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


if __name__ == "__main__":
    sys.exit(main())
