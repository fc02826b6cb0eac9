"""Users and roles from the outside: a real `tworotor serve --users` whose users `tworotor user
add` made, called by raw grpcio clients of each role on every RPC that reflection lists (the
allowed set checked exactly against the issue's table, typed again here), `tworotor-client
whoami` and the client's typed refusal, the recording's /audit channel read back with the `mcap`
package, and grpc.health.v1 watched with grpcio-health-checking's client while the firmware
emulator injects `disconnect`."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import grpc
import pytest
from conftest import SERVER_BIN, Server
from google.protobuf import descriptor_pool
from grpc_health.v1 import health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha.proto_reflection_descriptor_database import ProtoReflectionDescriptorDatabase
from mcap.reader import make_reader

from tworotor_client import Rig, RoleDenied, Unauthenticated

# What each role may call beyond the roles before it (the table; GetPaperSteps and
# WhoAmI, which came after it, are reads).
OBSERVER = {
    "tworotor.v1.Session/GetStatus",
    "tworotor.v1.Session/EmergencyStop",
    "tworotor.v1.Session/WhoAmI",
    "tworotor.v1.Attitude/GetPaperSteps",
    "tworotor.v1.Estimator/GetFilter",
    "tworotor.v1.Controller/GetGains",
    # The empty request has no `apply`: a design alone changes nothing.
    "tworotor.v1.Controller/DesignGains",
    "tworotor.v1.Motors/GetMotorState",
    "tworotor.v1.Telemetry/Subscribe",
    "tworotor.v1.Telemetry/Follow",
}
OPERATOR = OBSERVER | {
    "tworotor.v1.Session/AcquireControl",
    "tworotor.v1.Session/ReleaseControl",
    "tworotor.v1.Session/Heartbeat",
    "tworotor.v1.Session/Arm",
    "tworotor.v1.Session/Disarm",
    "tworotor.v1.Attitude/SetSetpoint",
    "tworotor.v1.Attitude/RunSequence",
    "tworotor.v1.Attitude/CancelSequence",
    "tworotor.v1.Estimator/SetFilter",
    "tworotor.v1.Controller/SetGains",
}
ADMIN = OPERATOR | {
    "tworotor.v1.Session/ClearEmergencyStop",
    "tworotor.v1.Session/Calibrate",
    "tworotor.v1.Motors/EnterTestMode",
    "tworotor.v1.Motors/ExitTestMode",
    "tworotor.v1.Motors/SetMotorPwm",
    "tworotor.v1.Motors/RunThrustTest",
}
USERS = {"olga": "observer", "oscar": "operator", "ada": "admin"}


def add_user(users: Path, name: str, role: str) -> str:
    """`tworotor user add`; the token is the last line of its stdout."""
    r = subprocess.run([str(SERVER_BIN), "user", "add", "--users", str(users), "--role", role, name], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stderr
    token = r.stdout.strip().splitlines()[-1]
    assert len(token) >= 43, token  # at least 256 bits in base64url or hex
    assert token not in users.read_text(), "the file keeps only the token's hash"
    return token


@pytest.fixture(scope="module")
def users(tmp_path_factory):
    d = tmp_path_factory.mktemp("users")
    f = d / "users.toml"
    tokens = {name: add_user(f, name, role) for name, role in USERS.items()}
    files = {}
    for name, t in tokens.items():
        p = d / f"{name}.token"
        p.write_text(t + "\n")
        files[name] = str(p)
    return f, tokens, files


@pytest.fixture(scope="module")
def users_server(users):
    s = Server("--users", str(users[0]))
    yield s
    s.stop()


class _Bearer(grpc.UnaryUnaryClientInterceptor, grpc.UnaryStreamClientInterceptor, grpc.StreamUnaryClientInterceptor, grpc.StreamStreamClientInterceptor):
    """Adds `authorization: Bearer TOKEN` to every call (reflection's client takes no metadata)."""

    def __init__(self, token: str):
        self.md = [("authorization", f"Bearer {token}")]

    def _details(self, d):
        return d._replace(metadata=list(d.metadata or []) + self.md)

    def intercept_unary_unary(self, cont, d, req):
        return cont(self._details(d), req)

    def intercept_unary_stream(self, cont, d, req):
        return cont(self._details(d), req)

    def intercept_stream_unary(self, cont, d, reqs):
        return cont(self._details(d), reqs)

    def intercept_stream_stream(self, cont, d, reqs):
        return cont(self._details(d), reqs)


def channel(addr: str, token):
    ch = grpc.insecure_channel(addr)
    return grpc.intercept_channel(ch, _Bearer(token)) if token else ch, ch


def listed_methods(ch) -> list:
    """Every method of the tworotor services, as reflection lists them: (path, client
    streaming, server streaming)."""
    db = ProtoReflectionDescriptorDatabase(ch)
    pool = descriptor_pool.DescriptorPool(db)
    out = []
    for svc in db.get_services():
        if not svc.startswith("tworotor."):
            continue
        for m in pool.FindServiceByName(svc).methods:
            out.append((f"{svc}/{m.name}", m.client_streaming, m.server_streaming))
    return out


def call(ch, path: str, client_streaming: bool, server_streaming: bool):
    """Calls `path` with an empty request; None when the server accepted it (its first
    answer, or any refusal but a role's), else the RpcError."""
    full = "/" + path
    try:
        if server_streaming:
            fn = ch.stream_stream(full) if client_streaming else ch.unary_stream(full)
            it = fn(iter([b""]) if client_streaming else b"", timeout=3)
            try:
                next(it)
            finally:
                it.cancel()
        elif client_streaming:
            ch.stream_unary(full)(iter([b""]), timeout=3)
        else:
            ch.unary_unary(full)(b"", timeout=3)
    except grpc.RpcError as e:
        if e.code() == grpc.StatusCode.CANCELLED:
            return None
        return e
    except StopIteration:
        pass
    return None


def refused_for_role(e) -> bool:
    return e is not None and e.code() == grpc.StatusCode.PERMISSION_DENIED and "role" in (e.details() or "")


def test_each_role_may_call_exactly_its_methods_of_every_listed_rpc(users_server, users):
    _, tokens, _ = users
    expect = {"olga": OBSERVER, "oscar": OPERATOR, "ada": ADMIN}
    for user, allowed in expect.items():
        ch, raw = channel(users_server.addr, tokens[user])
        try:
            methods = listed_methods(ch)
            paths = {p for p, _, _ in methods}
            # Reflection lists the table's methods, no more, no fewer.
            assert paths == ADMIN, sorted(paths ^ ADMIN)
            got = set()
            for path, cs, ss in methods:
                e = call(ch, path, cs, ss)
                if refused_for_role(e):
                    role = USERS[user]
                    need = "observer" if path in OBSERVER else "operator" if path in OPERATOR else "admin"
                    assert f"needs the role {need}" in e.details() and f"your role is {role}" in e.details(), e.details()
                else:
                    got.add(path)
            assert got == allowed, f"{user}: allowed but should not be {sorted(got - allowed)}, refused but should not be {sorted(allowed - got)}"
        finally:
            raw.close()


def test_without_a_token_every_rpc_is_unauthenticated_and_health_is_open(users_server, users):
    _, tokens, _ = users
    ch, raw = channel(users_server.addr, tokens["olga"])
    try:
        methods = listed_methods(ch)
    finally:
        raw.close()
    for token in [None, "not-a-token-" + "x" * 40]:
        ch, raw = channel(users_server.addr, token)
        try:
            for path, cs, ss in methods:
                e = call(ch, path, cs, ss)
                assert e is not None and e.code() == grpc.StatusCode.UNAUTHENTICATED, (path, e)
            # Health answers anyone (a load balancer has no token), and tells the truth: the
            # e-stop the role test latched makes the rig NOT_SERVING.
            r = health_pb2_grpc.HealthStub(ch).Check(health_pb2.HealthCheckRequest(service=""), timeout=5)
            with Rig(users_server.addr, token=tokens["olga"], control=False) as rig:
                latched = rig.status()["estop_latched"]
            want = health_pb2.HealthCheckResponse.NOT_SERVING if latched else health_pb2.HealthCheckResponse.SERVING
            assert r.status == want, (r, latched)
        finally:
            raw.close()


def _cli(*args: str, timeout: float = 30) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tworotor_client.cli", *args], capture_output=True, text=True, timeout=timeout)


def test_whoami_prints_the_name_and_role_the_server_sees(users_server, users):
    _, tokens, files = users
    for user, role in USERS.items():
        r = _cli("--addr", users_server.addr, "--token-file", files[user], "whoami")
        assert r.returncode == 0, r.stderr
        name, shown, credential, peer = r.stdout.split()
        assert (name, shown, credential) == (user, role.upper(), "token")
        assert peer.startswith("127.0.0.1:")
    r = _cli("--addr", users_server.addr, "--token-file", files["oscar"], "--json", "whoami")
    me = json.loads(r.stdout)
    # The server's table, as the console and a client read it.
    assert me["methods"]["/tworotor.v1.Session/Arm"] == "OPERATOR"
    assert me["methods"]["/tworotor.v1.Session/EmergencyStop"] == "OBSERVER"
    assert me["methods"]["/tworotor.v1.Motors/EnterTestMode"] == "ADMIN"
    r = _cli("--addr", users_server.addr, "whoami")
    assert r.returncode != 0 and "UNAUTHENTICATED" in r.stderr, r.stderr


def test_the_client_tells_a_role_refusal_from_a_lease_one_and_holds_the_lease_by_name(users_server, users):
    _, tokens, _ = users
    with Rig(users_server.addr, token=tokens["olga"], control=False) as rig:
        assert rig.whoami()["name"] == "olga"
        with pytest.raises(RoleDenied) as ei:
            rig.acquire()
        assert (ei.value.needed, ei.value.role) == ("operator", "observer")
        st = rig.estop("olga saw it")
        assert st["estop_latched"]
    # The lease holder is the authenticated name, whatever client_name says.
    with Rig(users_server.addr, token=tokens["oscar"], client_name="someone-else") as rig:
        assert rig.status()["lease_holder"] == "oscar"
    with pytest.raises(Unauthenticated):
        with Rig(users_server.addr, token="wrong-" + "y" * 40, control=False) as rig:
            rig.status()
    # Clear the e-stop for the other tests (admin only).
    with Rig(users_server.addr, token=tokens["ada"]) as rig:
        rig.clear_estop()


def test_the_audit_channel_reads_back_with_the_mcap_package(users, tmp_path):
    f, tokens, _ = users
    rec = tmp_path / "rec"
    s = Server("--users", str(f), "--record", str(rec))
    try:
        with Rig(s.addr, token=tokens["olga"], control=False) as rig:
            rig.estop("audit check")
            with pytest.raises(RoleDenied):
                rig.acquire()
        bad, raw = channel(s.addr, "forged-" + "z" * 40)
        try:
            assert call(bad, "tworotor.v1.Session/GetStatus", False, False).code() == grpc.StatusCode.UNAUTHENTICATED
        finally:
            raw.close()
    finally:
        s.stop()
    files = sorted(rec.glob("*.mcap"))
    assert len(files) == 1, files
    records = []
    with open(files[0], "rb") as fh:
        reader = make_reader(fh)
        topics = {c.topic: c.message_encoding for c in reader.get_summary().channels.values()}
        assert topics.get("/audit") == "json" and topics.get("/telemetry") == "protobuf", topics
        for _, _, message in reader.iter_messages(topics=["/audit"]):
            r = json.loads(message.data)
            assert message.log_time == r["wall_time_unix_ns"]
            records.append(r)
    by = {(r["user"], r["method"], r["result"]): r for r in records}
    stop = by[("olga", "/tworotor.v1.Session/EmergencyStop", "OK")]
    assert stop["role"] == "observer" and stop["request"] == {"reason": "audit check"}
    assert stop["peer"].startswith("127.0.0.1:")
    refused = by[("olga", "/tworotor.v1.Session/AcquireControl", "PERMISSION_DENIED")]
    assert "needs the role operator" in refused["message"]
    failed = [r for r in records if r["result"] == "UNAUTHENTICATED"]
    assert len(failed) == 1 and failed[0]["method"] == "/tworotor.v1.Session/GetStatus", failed
    # Reads are not mutating calls: no record of GetStatus by olga.
    assert not any(r["method"].endswith("/GetStatus") and r["user"] == "olga" for r in records)
    t = [r["wall_time_unix_ns"] for r in records]
    assert t == sorted(t) and abs(t[0] / 1e9 - time.time()) < 120


# ------------------------------------------------------------------------- health, emulator


class Emulator:
    """`tworotor firmware-emulator` on a pty, with its fault control file."""

    def __init__(self, d: Path):
        self.link = d / "ttyRIG"
        self.control = d / "faults.txt"
        self.control.write_text("")
        cmd = [str(SERVER_BIN), "firmware-emulator", "--link", str(self.link), "--control", str(self.control)]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        end = time.monotonic() + 5
        while not os.path.lexists(self.link):
            assert time.monotonic() < end, "the emulator never created its link"
            time.sleep(0.01)

    def inject(self, cmd: str) -> None:
        with open(self.control, "a") as f:
            f.write(cmd + "\n")

    def stop(self) -> None:
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def test_health_watch_follows_the_serial_link_through_a_disconnect(users, tmp_path):
    f, tokens, _ = users
    emu = Emulator(tmp_path)
    srv = None
    try:
        # More room on the link than the defaults, so that a loaded machine does not fake a fault.
        link = ["--watchdog-ms", "400", "--reply-timeout-ms", "200", "--lease-timeout-ms", "1000"]
        srv = Server("--users", str(f), "--rig", f"serial:{emu.link}", *link, time_scale=1.0)
        ch = grpc.insecure_channel(srv.addr)
        health = health_pb2_grpc.HealthStub(ch)
        SERVING, NOT_SERVING = health_pb2.HealthCheckResponse.SERVING, health_pb2.HealthCheckResponse.NOT_SERVING
        names = ["", "tworotor.v1.Session", "tworotor.v1.Attitude", "tworotor.v1.Motors"]
        end = time.monotonic() + 5
        while health.Check(health_pb2.HealthCheckRequest(service=""), timeout=5).status != SERVING:
            assert time.monotonic() < end, "never SERVING on a healthy link"
            time.sleep(0.05)
        watch = health.Watch(health_pb2.HealthCheckRequest(service=""), timeout=20)
        assert next(watch).status == SERVING
        t0 = time.monotonic()
        emu.inject("disconnect 1500")
        # The watch streams the change by itself (no polling).
        assert next(watch).status == NOT_SERVING
        took = time.monotonic() - t0
        assert took < 2.0, took
        for n in names:
            assert health.Check(health_pb2.HealthCheckRequest(service=n), timeout=5).status == NOT_SERVING, n
        # One can still watch a faulted rig.
        assert health.Check(health_pb2.HealthCheckRequest(service="tworotor.v1.Telemetry"), timeout=5).status == SERVING
        with pytest.raises(grpc.RpcError) as ei:
            health.Check(health_pb2.HealthCheckRequest(service="no.such.Service"), timeout=5)
        assert ei.value.code() == grpc.StatusCode.NOT_FOUND
        # The link comes back; the fault stays latched (NOT_SERVING) until an operator arms
        # again, which clears it: then SERVING, streamed.
        with Rig(srv.addr, token=tokens["oscar"]) as rig:
            rig.wait_until(lambda s: s["link"]["connected"] and s["rig_healthy"], timeout_s=8)
            assert health.Check(health_pb2.HealthCheckRequest(service=""), timeout=5).status == NOT_SERVING
            rig.arm()
            assert next(watch).status == SERVING
            rig.disarm()
        watch.cancel()
        ch.close()
    finally:
        if srv is not None:
            srv.stop()
        emu.stop()
