"""Every INVALID_ARGUMENT names the request's own field. For every numeric field of every request
message of the tworotor.v1 services, found by walking the descriptors (so a field added to a
proto is tested the day it is added), a value the server must refuse is sent alone in an
otherwise valid request through raw grpcio, and the refusal must begin with that field's path
in the request (`q`, `steps[0].hold_s`, `subscribe.rate_hz`). A huge value comes back in its
shortest round-trip form (`-1e300`), never as hundreds of digits."""
from __future__ import annotations

import re

import grpc
import pytest
from conftest import Server
from google.protobuf import json_format
from google.protobuf.descriptor import FieldDescriptor as F
from google.protobuf.message_factory import GetMessageClass

from tworotor_client import Rig
from tworotor_client._pb.tworotor.v1 import (
    attitude_pb2,
    controller_pb2,
    estimator_pb2,
    motors_pb2,
    session_pb2,
    telemetry_pb2,
)

MODULES = [session_pb2, attitude_pb2, estimator_pb2, controller_pb2, motors_pb2, telemetry_pb2]

# A valid request of each request message that has numeric fields; each case changes one field.
VALID = {
    "tworotor.v1.CalibrateRequest": {"duration_s": 2.0},
    "tworotor.v1.SetpointRequest": {"theta_ref_deg": 1.0, "ttl_ms": 100},
    "tworotor.v1.SequenceRequest": {"steps": [{"theta_ref_deg": 1.0, "hold_s": 1.0}], "progress_rate_hz": 1.0},
    "tworotor.v1.FilterConfig": {"kind": "COMPLEMENTARY"},
    "tworotor.v1.Gains": {"kd": 0.86, "kp": 0.38, "ki": 0.3, "structure": "PI_D"},
    "tworotor.v1.DesignRequest": {"alpha1": 2.5, "tau": 1.5, "structure": "PI_D"},
    "tworotor.v1.MotorPwmRequest": {"motor": "RIGHT", "pwm": 10.0, "ttl_ms": 100},
    "tworotor.v1.ThrustTestRequest": {"motor": "RIGHT", "base_pwm": 10.0, "step_pwm": 5.0, "duration_s": 1.0},
    "tworotor.v1.SubscribeRequest": {"rate_hz": 1.0, "max_lag_ms": 100},
    "tworotor.v1.FollowRequest": {"subscribe": {"rate_hz": 1.0}, "credits": 1},
}

# Numeric fields that take every value of their type, and why.
ANY_VALUE = {
    "tworotor.v1.FollowRequest.credits": "credits are added up to the 64 a client may hold",
}

NUMERIC = {
    F.TYPE_DOUBLE, F.TYPE_FLOAT, F.TYPE_INT32, F.TYPE_INT64, F.TYPE_UINT32, F.TYPE_UINT64,
    F.TYPE_SINT32, F.TYPE_SINT64, F.TYPE_FIXED32, F.TYPE_FIXED64, F.TYPE_SFIXED32, F.TYPE_SFIXED64,
    F.TYPE_ENUM,
}


def refused_value(field):
    """A value of the field's type that no field of that type accepts."""
    if field.type in (F.TYPE_DOUBLE, F.TYPE_FLOAT):
        return float("nan")
    if field.type == F.TYPE_ENUM:
        return max(v.number for v in field.enum_type.values) + 1
    if field.type in (F.TYPE_UINT32, F.TYPE_FIXED32):
        return 2**32 - 1
    raise AssertionError(f"{field.full_name}: no refused value for type {field.type}; extend refused_value()")


def numeric_fields(desc, prefix=""):
    """(path in the request, keys to reach the field in a dict, descriptor) of every numeric
    field under `desc`, through nested messages (element 0 of a repeated one)."""
    for f in desc.fields:
        if f.type == F.TYPE_MESSAGE:
            index = "[0]" if f.label == F.LABEL_REPEATED else ""
            for path, keys, g in numeric_fields(f.message_type, f"{prefix}{f.name}{index}."):
                yield path, [f.name, *([0] if index else []), *keys], g
        elif f.type in NUMERIC:
            assert f.label != F.LABEL_REPEATED, f"{f.full_name}: repeated numbers; extend numeric_fields()"
            yield f"{prefix}{f.name}", [f.name], f


def methods():
    for mod in MODULES:
        for svc in mod.DESCRIPTOR.services_by_name.values():
            for m in svc.methods:
                yield m


def cases():
    """One case per numeric field of every request message."""
    out = []
    for m in methods():
        for path, keys, f in numeric_fields(m.input_type):
            if f.full_name in ANY_VALUE:
                continue
            out.append(pytest.param(m, path, keys, f, id=f"{m.containing_service.name}.{m.name}:{path}"))
    return out


def with_value(m, keys, value):
    """The valid request of `m` with the field at `keys` set to `value` (bypassing JSON for
    values JSON cannot carry, such as NaN and out-of-range enum numbers)."""
    name = m.input_type.full_name
    assert name in VALID, f"{name} has numeric fields: add a valid request of it to VALID"
    msg = json_format.ParseDict(VALID[name], GetMessageClass(m.input_type)())
    target = msg
    for k in keys[:-1]:
        target = target[k] if isinstance(k, int) else getattr(target, k)
    setattr(target, keys[-1], value)
    return msg


def call(ch, m, msg, metadata):
    """Sends `msg` to method `m` as its kind of call; the first answer (or the error)."""
    path = f"/{m.containing_service.full_name}/{m.name}"
    out_cls = GetMessageClass(m.output_type)
    kw = {"request_serializer": type(msg).SerializeToString, "response_deserializer": out_cls.FromString}
    if m.client_streaming and m.server_streaming:
        return next(iter(ch.stream_stream(path, **kw)(iter([msg]), metadata=metadata, timeout=10)))
    if m.server_streaming:
        return next(iter(ch.unary_stream(path, **kw)(msg, metadata=metadata, timeout=10)))
    assert not m.client_streaming, f"{path}: client streaming; extend call()"
    return ch.unary_unary(path, **kw)(msg, metadata=metadata, timeout=10)


@pytest.fixture(scope="module")
def holder():
    """A server of this module's own, a channel to it and the metadata of the lease holder."""
    srv = Server()
    rig = Rig(srv.addr, client_name="field-table")
    ch = grpc.insecure_channel(srv.addr)
    try:
        rig.acquire()
        yield ch, [("tworotor-lease", rig.lease_id)]
    finally:
        ch.close()
        rig.close()
        srv.stop()


def test_the_table_covers_every_request_message_with_numbers():
    # A request message with numeric fields and no valid base would make its cases fail; this
    # says so up front, and that the exceptions still exist.
    requests = {m.input_type.full_name for m in methods() if any(numeric_fields(m.input_type))}
    assert requests == set(VALID), sorted(requests ^ set(VALID))
    fields = {f.full_name for m in methods() for _, _, f in numeric_fields(m.input_type)}
    assert set(ANY_VALUE) <= fields, sorted(set(ANY_VALUE) - fields)
    assert len(cases()) >= 25


@pytest.mark.parametrize("m, path, keys, field", cases())
def test_a_refused_value_is_invalid_argument_naming_the_field(holder, m, path, keys, field):
    ch, md = holder
    value = refused_value(field)
    with pytest.raises(grpc.RpcError) as e:
        call(ch, m, with_value(m, keys, value), md)
    assert e.value.code() == grpc.StatusCode.INVALID_ARGUMENT, (path, value, e.value.details())
    # The message starts with the field's own path, then " = value" or " must ...".
    assert re.match(re.escape(path) + r" ", e.value.details()), (path, e.value.details())


@pytest.mark.parametrize("m, path, keys, field", [c for c in cases() if c.values[3].type == F.TYPE_DOUBLE])
def test_a_huge_value_is_printed_short(holder, m, path, keys, field):
    ch, md = holder
    with pytest.raises(grpc.RpcError) as e:
        call(ch, m, with_value(m, keys, -1e300), md)
    d = e.value.details()
    assert e.value.code() == grpc.StatusCode.INVALID_ARGUMENT, (path, d)
    assert "-1e300" in d and not re.search(r"\d{18}", d), (path, d)
    assert len(d) < 300, (path, d)
