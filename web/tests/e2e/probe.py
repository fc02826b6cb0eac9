"""The end-to-end test's independent gRPC client (grpcio, through tworotor_client): it checks
on the server what the browser did.

    probe.py status ADDR TOKEN_FILE      -> one JSON line: the server's Session.GetStatus
    probe.py watch-safe ADDR TOKEN_FILE  -> "armed" once armed samples flow, then one JSON line:
                                            the first sample that is no longer ARMED
    probe.py hold-configured ADDR TOKEN_FILE
                                         -> takes the lease, arms, flies to 10 deg with the
                                            Kalman filter (q 40000), prints one JSON line: the
                                            status, gains and filter the server then has; on a
                                            line on stdin (or after 60 s) restores the filter,
                                            flies back to 0, disarms and releases; prints "done"
"""
import json
import select
import sys
import time

from tworotor_client import Rig, read_token_file


def main() -> int:
    cmd, addr, token_file = sys.argv[1:4]
    control = cmd == "hold-configured"
    rig = Rig(addr, token=read_token_file(token_file), control=control, client_name="e2e-probe")
    with rig:
        if cmd == "hold-configured":
            return hold_configured(rig)
        if cmd == "status":
            print(json.dumps(rig.status()), flush=True)
            return 0
        if cmd == "watch-safe":
            deadline = time.monotonic() + 30.0
            armed = 0
            for s in rig.telemetry(0.0, seconds=30.0, reconnect=False):
                if s["safety"] == "ARMED":
                    armed += 1
                    if armed == 20:
                        print("armed", flush=True)
                    continue
                if armed >= 20:
                    print(json.dumps({k: s[k] for k in ("wall_time_unix_ns", "u_r", "u_l", "u", "safety", "seq")}), flush=True)
                    return 0
                if time.monotonic() > deadline:
                    break
            print(json.dumps({"error": f"no disarm seen (armed samples: {armed})"}), flush=True)
            return 1
    print(f"unknown command {cmd}", file=sys.stderr)
    return 2


def hold_configured(rig: Rig) -> int:
    """What the page must read back after Connect: a setpoint, gains and a filter that differ
    from the page's initial fields, set by another client."""
    rig.arm()
    rig.set_filter("kf", q=40000.0)
    rig.setpoint(10.0)
    status = rig.wait_until(lambda s: s["theta_ref_deg"] == 10.0, 5.0)
    print(json.dumps({"status": status, "gains": rig.get_gains(), "filter": rig.get_filter()}), flush=True)
    select.select([sys.stdin], [], [], 60.0)
    try:
        rig.set_filter("cf")
        rig.setpoint(0.0)
        rig.wait_until(lambda s: abs(s["theta_hat_deg"]) < 1.0, 10.0)
    finally:
        rig.release(disarm=True)
    print("done", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
