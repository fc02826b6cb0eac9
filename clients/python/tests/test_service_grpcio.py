"""The service as a raw grpcio user meets it (no tworotor_client wrapper): e-stop round trips
on fresh connections, reflection as grpcio-reflection's own client speaks it (v1alpha), and
calls of what the server does not have."""
from __future__ import annotations

import statistics
import time

import grpc
import pytest
from google.protobuf import descriptor_pool
from grpc_reflection.v1alpha.proto_reflection_descriptor_database import ProtoReflectionDescriptorDatabase

from tworotor_client._pb.tworotor.v1 import common_pb2, session_pb2, session_pb2_grpc

TRIES = 60


def estop_round_trips(addr: str, tries: int) -> list[float]:
    """For each try a new channel: GetStatus opens it (grpcio starts its BDP probe with a PING
    on the new connection), then the EmergencyStop, the second call, is timed (ms)."""
    out = []
    for k in range(tries):
        ch = grpc.insecure_channel(addr)
        try:
            s = session_pb2_grpc.SessionStub(ch)
            s.GetStatus(common_pb2.Empty(), timeout=5)
            t0 = time.perf_counter()
            st = s.EmergencyStop(session_pb2.EmergencyStopRequest(reason=f"try {k}"), timeout=5)
            out.append((time.perf_counter() - t0) * 1e3)
            # The first stop stays the latched cause; the later ones are counted and the newest named.
            assert st.estop_latched and st.latched_cause == "emergency stop: try 0", st
            assert (st.later_estops, st.last_estop_reason) == (k, f"try {k}" if k else ""), st
        finally:
            ch.close()
    return out


def test_estop_round_trip_on_fresh_grpcio_channels_has_no_delayed_ack_tail(fresh_server):
    # Without TCP_NODELAY on the accepted socket, the e-stop's reply waited behind the PING ACK
    # for the client's delayed ACK (~40 ms) on most fresh channels.
    rtt = sorted(estop_round_trips(fresh_server.addr, TRIES))
    p50 = statistics.median(rtt)
    p99 = rtt[int(0.99 * (len(rtt) - 1))]
    slow = sum(1 for r in rtt if r > 30.0)
    print(f"e-stop on fresh grpcio channels: p50 {p50:.2f} ms, p99 {p99:.2f} ms, max {rtt[-1]:.2f} ms, >30 ms: {slow}/{len(rtt)}")
    assert p99 < 30.0, f"p99 {p99:.1f} ms (p50 {p50:.1f} ms; {slow} of {len(rtt)} over 30 ms)"


def test_reflection_v1alpha_lists_our_services_and_health(server):
    ch = grpc.insecure_channel(server.addr)
    try:
        db = ProtoReflectionDescriptorDatabase(ch)
        services = set(db.get_services())
        for name in ["tworotor.v1.Session", "tworotor.v1.Telemetry", "grpc.health.v1.Health"]:
            assert name in services, sorted(services)
        pool = descriptor_pool.DescriptorPool(db)
        estop = pool.FindMethodByName("tworotor.v1.Session.EmergencyStop")
        assert estop.input_type.full_name == "tworotor.v1.EmergencyStopRequest"
        check = pool.FindMethodByName("grpc.health.v1.Health.Check")
        assert check.output_type.full_name == "grpc.health.v1.HealthCheckResponse"
        # The canonical file name, which grpcio's own health stubs register too: one pool can
        # hold both without a clash.
        assert check.containing_service.file.name == "grpc/health/v1/health.proto"
        assert "grpc.reflection.v1.ServerReflection" in services, sorted(services)
    finally:
        ch.close()


@pytest.mark.parametrize(
    "path, named",
    [
        ("/tworotor.v1.Session/Nope", "unknown method 'Nope' of service 'tworotor.v1.Session'"),
        ("/tworotor.v9.Session/GetStatus", "unknown service 'tworotor.v9.Session'"),
        ("/grpc.health.v1.Health/Nope", "unknown method 'Nope' of service 'grpc.health.v1.Health'"),
    ],
)
def test_an_unknown_service_or_method_is_unimplemented_and_named(server, path, named):
    ch = grpc.insecure_channel(server.addr)
    try:
        with pytest.raises(grpc.RpcError) as e:
            ch.unary_unary(path)(b"", timeout=5)
        assert e.value.code() == grpc.StatusCode.UNIMPLEMENTED
        assert e.value.details().startswith(named), e.value.details()
    finally:
        ch.close()
