from tworotor_client._pb.tworotor.v1 import common_pb2 as _common_pb2
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class FilterConfig(_message.Message):
    __slots__ = ("kind", "a_c", "q", "r_a", "r_g", "q_bias")
    KIND_FIELD_NUMBER: _ClassVar[int]
    A_C_FIELD_NUMBER: _ClassVar[int]
    Q_FIELD_NUMBER: _ClassVar[int]
    R_A_FIELD_NUMBER: _ClassVar[int]
    R_G_FIELD_NUMBER: _ClassVar[int]
    Q_BIAS_FIELD_NUMBER: _ClassVar[int]
    kind: _common_pb2.FilterKind
    a_c: float
    q: float
    r_a: float
    r_g: float
    q_bias: float
    def __init__(self, kind: _Optional[_Union[_common_pb2.FilterKind, str]] = ..., a_c: _Optional[float] = ..., q: _Optional[float] = ..., r_a: _Optional[float] = ..., r_g: _Optional[float] = ..., q_bias: _Optional[float] = ...) -> None: ...
