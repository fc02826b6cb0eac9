"""The end-to-end test's independent gRPC client (grpcio, through tworotor_client): it checks
on the server what the browser did.

    probe.py status ADDR TOKEN_FILE      -> one JSON line: the server's Session.GetStatus
    probe.py watch-safe ADDR TOKEN_FILE  -> "armed" once armed samples flow, then one JSON line:
                                            the first sample that is no longer ARMED
"""
import json
import sys
import time

from tworotor_client import Rig, read_token_file


def main() -> int:
    cmd, addr, token_file = sys.argv[1:4]
    rig = Rig(addr, token=read_token_file(token_file), control=False, client_name="e2e-probe")
    with rig:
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


if __name__ == "__main__":
    sys.exit(main())
