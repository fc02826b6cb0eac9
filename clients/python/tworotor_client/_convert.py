"""Conversions between Python values and the protobuf messages: messages to plain dicts (enums
as names), enum names to numbers, step lists, and the two grpc.health.v1 messages."""
from __future__ import annotations

from typing import Any, Dict, Iterable, List, Tuple, Union

from google.protobuf.descriptor import FieldDescriptor

from . import _names
from ._pb.tworotor.v1 import attitude_pb2, common_pb2, motors_pb2
from .errors import InvalidArgument

_LABEL_REPEATED = FieldDescriptor.LABEL_REPEATED

# ------------------------------------------------------------------------ messages to dicts


def _is_repeated(field: FieldDescriptor) -> bool:
    r = getattr(field, "is_repeated", None)  # protobuf >= 6.31 (label is deprecated there)
    if r is not None:
        return bool(r() if callable(r) else r)
    return field.label == _LABEL_REPEATED


def _value(field: FieldDescriptor, v: Any) -> Any:
    if field.type == FieldDescriptor.TYPE_MESSAGE:
        return to_dict(v)
    if field.type == FieldDescriptor.TYPE_ENUM:
        ev = field.enum_type.values_by_number.get(v)
        return ev.name if ev is not None else int(v)
    return v


def to_dict(msg: Any) -> Dict[str, Any]:
    """Every field of ``msg`` by its proto name: enums as names, unset optional fields and
    unset sub-messages as None, repeated fields as lists."""
    out: Dict[str, Any] = {}
    for field in msg.DESCRIPTOR.fields:
        v = getattr(msg, field.name)
        if _is_repeated(field):
            out[field.name] = [_value(field, x) for x in v]
        elif _has_presence(field) and not msg.HasField(field.name):
            out[field.name] = None
        else:
            out[field.name] = _value(field, v)
    return out


def identity(msg: Any) -> Dict[str, Any]:
    """Session.WhoAmI's answer: ``name`` (the authenticated user, the lease holder's name
    everywhere), ``role`` ('OBSERVER', 'OPERATOR' or 'ADMIN'), ``credential`` ('token',
    'certificate' or 'none'), ``peer`` (the client's address as the server sees it) and
    ``methods``: the role each RPC needs, by full method name (the server's one table, so a
    client can tell what it may do without trying)."""
    d = to_dict(msg)
    d["methods"] = {m["method"]: m["role"] for m in d["methods"]}
    return d


def _has_presence(field: FieldDescriptor) -> bool:
    hp = getattr(field, "has_presence", None)
    if hp is not None:  # protobuf >= 4.21 exposes it
        return bool(hp)
    return field.type == FieldDescriptor.TYPE_MESSAGE or field.containing_oneof is not None


# ------------------------------------------------------------------------ enum names

def _proto_name(name: str) -> str:
    """The proto enum value of a canonical name: ``indirect-kalman`` is ``INDIRECT_KALMAN``."""
    return name.upper().replace("-", "_")


#: Every filter name of the server's table (``_names``) -> the FilterKind value.
FILTER_KINDS = {k: common_pb2.FilterKind.Value(_proto_name(v)) for k, v in _names.FILTER_NAMES.items()}
#: FilterKind value -> short name (``cf``, ``kf``, ``ikf``, ``bkf``).
FILTER_SHORT = {common_pb2.FilterKind.Value(_proto_name(k)): v for k, v in _names.FILTER_SHORT.items()}
FILTER_PARAMS = ("a_c", "q", "r_a", "r_g", "q_bias")
#: Every structure name -> the Structure value.
STRUCTURES = {k: common_pb2.Structure.Value(_proto_name(v)) for k, v in _names.STRUCTURE_NAMES.items()}
MOTORS = {"right": motors_pb2.RIGHT, "r": motors_pb2.RIGHT, "left": motors_pb2.LEFT, "l": motors_pb2.LEFT}


def _enum(value: Any, table: Dict[str, int], what: str) -> int:
    """An enum value from a name of ``table`` (read as the server reads names:
    ``_names.normalize``), or the number."""
    if isinstance(value, bool):
        raise InvalidArgument(f"{what} = {value!r}: not a valid value")
    if isinstance(value, int):
        return value
    v = table.get(_names.normalize(str(value)))
    if v is None:
        raise InvalidArgument(f"{what} = {value!r}: must be one of {', '.join(table)}")
    return v


def filter_kind(value: Any) -> int:
    return _enum(value, FILTER_KINDS, "filter kind")


def structure_value(value: Any) -> int:
    return _enum(value, STRUCTURES, "structure")


def motor_value(value: Any) -> int:
    return _enum(value, MOTORS, "motor")


# ------------------------------------------------------------------------ sequence steps

StepLike = Union[Tuple[float, float], Dict[str, float], "attitude_pb2.SequenceStep"]


def steps(items: Iterable[StepLike]) -> List[attitude_pb2.SequenceStep]:
    """SequenceStep messages from (theta_ref_deg, hold_s) pairs, dicts with those keys, or
    SequenceStep messages."""
    out = []
    for s in items:
        if isinstance(s, attitude_pb2.SequenceStep):
            out.append(s)
        elif isinstance(s, dict):
            out.append(attitude_pb2.SequenceStep(theta_ref_deg=float(s["theta_ref_deg"]), hold_s=float(s["hold_s"])))
        else:
            deg, hold = s
            out.append(attitude_pb2.SequenceStep(theta_ref_deg=float(deg), hold_s=float(hold)))
    return out


# ------------------------------------------------------------------------ grpc.health.v1

# By hand (two tiny messages, no extra dependency or descriptor registration):
# HealthCheckRequest { string service = 1; }  HealthCheckResponse { ServingStatus status = 1; }
_HEALTH = {0: "UNKNOWN", 1: "SERVING", 2: "NOT_SERVING", 3: "SERVICE_UNKNOWN"}


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        if n:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def health_request(service: str) -> bytes:
    b = service.encode("utf-8")
    return (b"\x0a" + _varint(len(b)) + b) if b else b""


def health_response(data: bytes) -> str:
    i, status = 0, 0
    while i < len(data):
        key = data[i]
        i += 1
        if key == 0x08:  # field 1, varint
            v, shift = 0, 0
            while True:
                c = data[i]
                i += 1
                v |= (c & 0x7F) << shift
                shift += 7
                if not c & 0x80:
                    break
            status = v
        else:
            break  # unknown field: stop (the status comes first)
    return _HEALTH.get(status, str(status))
