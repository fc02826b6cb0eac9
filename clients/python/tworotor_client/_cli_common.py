"""What the ``tworotor-client`` commands share: the program's name and its lease note, local
errors and their one-line form, printing results and progress, and the connection from the
global options."""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from typing import Any, Optional

from .errors import LeaseHeld, RigError

PROG = "tworotor-client"

LEASE_NOTE = """\
The control lease lives exactly as long as this process: when a command that holds it ends
(normally, on an error, on Ctrl-C or SIGTERM) the client disarms and releases the lease, and if
the process dies without doing so the server disarms by itself once no heartbeat has arrived
within the lease timeout. So commands that move the rig run in the foreground for as long as the
motion should last:

  arm                 arms and keeps the rig armed at its current angle until Ctrl-C or --hold-s
  setpoint DEG        arms (if needed), flies to DEG and holds it for --hold-s (default 5 s);
                      --keep-armed holds it until Ctrl-C instead; then disarms
  sequence paper|FILE arms, runs the sequence, writes the CSV (and plot), disarms
  pwm ...             motor test mode: sets a motor's PWM and watches it for its TTL, then exits
                      test mode (the server's TTL brings the motor back to safe PWM anyway)
  thrust-test ...     motor test mode: 1 s at --base on both motors, then --step on one for
                      --duration, recorded to a CSV for `tworotor identify`; exits test mode
  disarm              takes the lease over from its holder if needed (it only makes the rig safer)

estop, status, telemetry, watch, design (without --apply) and gains/filter without arguments
need no lease. filter/gains changes persist on the server after the command ends.
"""


class CliError(Exception):
    """A local error, printed as ``<CODE>: <details>`` like a server one."""

    def __init__(self, code: str, details: str):
        super().__init__(details)
        self.code = code
        self.details = details


def cli_details(e: RigError) -> str:
    """The server's message in the command line's words: a lease held by another client (the
    server marks it with a trailer naming the holder) is taken with --takeover here."""
    if isinstance(e, LeaseHeld):
        return f"another client holds the control lease ('{e.holder}'); run again with --takeover to take it"
    return e.details


def _die(code: str, details: str) -> int:
    print(f"{PROG}: error: {code}: {details}", file=sys.stderr)
    return 1


# ------------------------------------------------------------------------------------ output


def _print_obj(d: Any, as_json: bool) -> None:
    if as_json:
        print(json.dumps(d, indent=None if isinstance(d, list) else 2, default=str))
        return
    if isinstance(d, dict):
        w = max((len(k) for k in d), default=0)
        for k, v in d.items():
            if isinstance(v, float):
                v = f"{v:.6g}"
            elif isinstance(v, (list, dict)):
                v = json.dumps(v, default=str)
            print(f"{k:<{w}}  {v}")
    else:
        print(d)


def _progress(msg: str) -> None:
    if sys.stderr.isatty():
        sys.stderr.write("\r\x1b[2K" + msg)
    else:
        sys.stderr.write(msg + "\n")
    sys.stderr.flush()


def _progress_end() -> None:
    if sys.stderr.isatty():
        sys.stderr.write("\n")
        sys.stderr.flush()


# ------------------------------------------------------------------------------------ rig


def _rig(args: argparse.Namespace, control: bool, takeover: Optional[bool] = None):
    from .connection import read_token_file
    from .rig import Rig

    token = None
    if args.token_file:
        try:
            token = read_token_file(args.token_file)
        except OSError as e:
            raise CliError("INVALID_ARGUMENT", f"--token-file {args.token_file}: {e.strerror or e}") from None
    tls: Any = None
    if args.tls_ca or args.tls_cert:
        tls = {"ca": args.tls_ca, "cert": args.tls_cert, "key": args.tls_key}
    elif args.tls:
        tls = True
    return Rig(
        args.addr,
        token=token,
        tls=tls,
        client_name=args.client_name,
        control=control,
        takeover=args.takeover if takeover is None else takeover,
        timeout_s=args.timeout,
        connect_timeout_s=args.timeout,
    )


def _sleep_holding(rig, seconds: Optional[float], show=None, every: float = 0.2) -> None:
    """Sleeps (the heartbeat keeps the lease), showing a status line; None: until Ctrl-C."""
    end = None if seconds is None else time.monotonic() + seconds
    while end is None or time.monotonic() < end:
        if rig.lease_lost:
            from .errors import LeaseLost

            raise LeaseLost(f"the control lease was lost: {rig.lease_lost}")
        if show is not None:
            show()
        left = every if end is None else min(every, end - time.monotonic())
        if left > 0:
            time.sleep(left)


def _status_line(rig) -> str:
    s = rig.status()
    return (
        f"{s['safety']:<10} ref {s['theta_ref_deg']:+7.2f}  theta {s['theta_deg']:+7.2f}  "
        f"theta_hat {s['theta_hat_deg']:+7.2f} deg"
    )


def _nonneg(s: str) -> float:
    v = float(s)
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"{s}: must be a finite number >= 0")
    return v
