"""Moving recorded camera messages onto another clock: every stamp they carry, by one offset.

A log recorded from the rig carries the rig's clock (sim time from 0 in lockstep). Played
into a graph that runs on the wall clock, its camera frames must say when they were taken
on that clock, so each stamp (the birdie attachment's publish time and the message's own
``timestamp`` fields) is shifted by the same integer offset [ns]: relative timing is kept
to the nanosecond, and a consumer that works on stamp differences computes the same numbers.
"""

from __future__ import annotations

from collections.abc import Callable

from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from google.protobuf.message import DecodeError, Message
from google.protobuf.timestamp_pb2 import Timestamp

from birdie.bus.errors import ReplayError


def _shift(timestamp: Timestamp, offset_ns: int) -> None:
    timestamp.FromNanoseconds(timestamp.ToNanoseconds() + offset_ns)


def _stamped(message: Message, offset_ns: int) -> None:
    _shift(message.timestamp, offset_ns)


def _transforms(message: FrameTransforms, offset_ns: int) -> None:
    for transform in message.transforms:
        _shift(transform.timestamp, offset_ns)


#: Type name → (message class, what shifts its stamps).
RESTAMPABLE: dict[str, tuple[type[Message], Callable[[Message, int], None]]] = {
    "foxglove.RawImage": (RawImage, _stamped),
    "foxglove.CompressedImage": (CompressedImage, _stamped),
    "foxglove.CameraCalibration": (CameraCalibration, _stamped),
    "foxglove.FrameTransforms": (FrameTransforms, _transforms),
}


def shift_stamps(type_name: str, data: bytes, offset_ns: int) -> bytes:
    """The serialized message ``data`` of protobuf type ``type_name`` with every stamp it
    carries moved by ``offset_ns`` [ns]. Raises ReplayError for a type not in
    :data:`RESTAMPABLE` or a payload that does not decode as that type."""
    entry = RESTAMPABLE.get(type_name)
    if entry is None:
        raise ReplayError(
            f"cannot re-stamp messages of type {type_name!r}; re-stampable: {sorted(RESTAMPABLE)}"
        )
    cls, shift = entry
    message = cls()
    try:
        message.ParseFromString(data)
    except DecodeError as exc:
        raise ReplayError(f"a recorded {type_name} does not decode: {exc}") from exc
    shift(message, offset_ns)
    return message.SerializeToString()
