"""Message types on the wire: Zenoh encoding ⇄ protobuf class, and the stamp/seq attachment.

Every put carries the encoding ``application/protobuf;<full message name>`` and a 16-byte
attachment ``<int64 stamp_ns, uint64 seq>`` (little-endian), so Foxglove messages stay
plain Foxglove messages and a recorder can map them to MCAP ``publish_time`` and
``sequence`` without decoding them.
"""

from __future__ import annotations

import struct
from typing import NamedTuple, TypeVar

from foxglove_schemas_protobuf import (
    CameraCalibration_pb2,
    CompressedImage_pb2,
    FrameTransforms_pb2,
    JointStates_pb2,
    Log_pb2,
    RawImage_pb2,
    SceneUpdate_pb2,
)
from google.protobuf import descriptor_pb2
from google.protobuf.descriptor import FileDescriptor
from google.protobuf.message import DecodeError as ProtobufDecodeError
from google.protobuf.message import Message

from birdie.bus.errors import DecodeError
from birdie.bus.schemas import birdie_pb2

PROTOBUF_ENCODING = "application/protobuf"
ATTACHMENT = struct.Struct("<qQ")

M = TypeVar("M", bound=Message)


def _register(*modules: object) -> dict[str, type[Message]]:
    types: dict[str, type[Message]] = {}
    for module in modules:
        for descriptor in module.DESCRIPTOR.message_types_by_name.values():
            types[descriptor.full_name] = getattr(module, descriptor.name)
    return types


#: Every message type the bus knows, by full protobuf name.
MESSAGE_TYPES: dict[str, type[Message]] = _register(
    birdie_pb2,
    JointStates_pb2,
    RawImage_pb2,
    CompressedImage_pb2,
    CameraCalibration_pb2,
    FrameTransforms_pb2,
    SceneUpdate_pb2,
    Log_pb2,
)


def type_name(message_type: type[Message]) -> str:
    """The full protobuf name of a message class, e.g. ``foxglove.JointStates``."""
    return message_type.DESCRIPTOR.full_name


def encoding_for(message_type: type[Message]) -> str:
    """The Zenoh encoding string of a message class."""
    return f"{PROTOBUF_ENCODING};{type_name(message_type)}"


def type_from_encoding(encoding: str) -> type[Message] | None:
    """The message class an encoding names, or None when it is not a known protobuf type."""
    prefix, sep, name = encoding.partition(";")
    if prefix != PROTOBUF_ENCODING or not sep:
        return None
    return MESSAGE_TYPES.get(name)


def decode(key: str, encoding: str, payload: bytes, expected: type[M]) -> M:
    """Decode a payload whose key declares ``expected``; raise :class:`DecodeError` if it is not.

    The encoding must name the expected type (a wrong type is refused, not coerced), and
    the bytes must parse.
    """
    want = encoding_for(expected)
    if encoding != want:
        raise wrong_type(key, encoding, want)
    message = expected()
    try:
        message.ParseFromString(payload)
    except ProtobufDecodeError as exc:
        raise malformed(key, payload, want, exc) from exc
    return message


def wrong_type(key: str, encoding: str, want: str) -> DecodeError:
    """The error for a payload on ``key`` whose encoding is not the expected ``want``."""
    return DecodeError(key, "wrong type", f"encoding {encoding!r}, expected {want!r}")


def malformed(key: str, payload: bytes, want: str, cause: Exception) -> DecodeError:
    """The error for a payload on ``key`` that does not parse as ``want``."""
    return DecodeError(key, "malformed", f"{len(payload)} bytes do not parse as {want}: {cause}")


class Stamp(NamedTuple):
    """What the attachment carries: publisher stamp [ns] and per-key sequence number."""

    stamp_ns: int
    seq: int


def pack_attachment(stamp_ns: int, seq: int) -> bytes:
    """The 16-byte attachment of a put."""
    return ATTACHMENT.pack(stamp_ns, seq)


def unpack_attachment(data: bytes | None) -> Stamp | None:
    """The stamp and sequence of an attachment, or None when it is absent or not birdie's."""
    if data is None or len(data) != ATTACHMENT.size:
        return None
    return Stamp(*ATTACHMENT.unpack(data))


def file_descriptor_set(message_type: type[Message]) -> bytes:
    """Serialized FileDescriptorSet of a type and everything it imports (for MCAP schemas)."""
    files = descriptor_pb2.FileDescriptorSet()
    seen: set[str] = set()

    def add(fd: FileDescriptor) -> None:
        if fd.name in seen:
            return
        seen.add(fd.name)
        for dep in fd.dependencies:
            add(dep)
        proto = descriptor_pb2.FileDescriptorProto()
        fd.CopyToProto(proto)
        files.file.append(proto)

    add(message_type.DESCRIPTOR.file)
    return files.SerializeToString()
