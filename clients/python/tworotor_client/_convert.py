"""Protobuf messages to plain Python dicts (enum values as their names)."""
from __future__ import annotations

from typing import Any, Dict

from google.protobuf.descriptor import FieldDescriptor

_LABEL_REPEATED = FieldDescriptor.LABEL_REPEATED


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


def _has_presence(field: FieldDescriptor) -> bool:
    hp = getattr(field, "has_presence", None)
    if hp is not None:  # protobuf >= 4.21 exposes it
        return bool(hp)
    return field.type == FieldDescriptor.TYPE_MESSAGE or field.containing_oneof is not None
