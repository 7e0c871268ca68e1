"""Codec: encodings, attachment, round trips, descriptor sets, and the generated-code check."""

from __future__ import annotations

import pytest
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

from birdie.bus import codec
from birdie.bus.errors import DecodeError
from birdie.bus.schemas import birdie_pb2
from birdie.bus.schemas.generate import stale_files


def test_generated_code_is_current() -> None:
    """The checked-in birdie_pb2 files equal a fresh generation with the pinned protoc."""
    assert stale_files() == []


def test_encoding_names_the_full_type() -> None:
    """Encodings are application/protobuf;<full name> and map back to the class."""
    assert codec.encoding_for(JointStates) == "application/protobuf;foxglove.JointStates"
    assert codec.encoding_for(birdie_pb2.Intercept) == "application/protobuf;birdie.Intercept"
    assert codec.type_from_encoding("application/protobuf;birdie.Intercept") is birdie_pb2.Intercept
    assert codec.type_from_encoding("application/protobuf;nope.Nope") is None
    assert codec.type_from_encoding("text/plain") is None


@pytest.mark.parametrize("name", sorted(codec.MESSAGE_TYPES))
def test_every_registered_type_round_trips(name: str) -> None:
    """Every registered type serializes and decodes back to an equal message."""
    cls = codec.MESSAGE_TYPES[name]
    msg = cls()
    if name == "birdie.Intercept":
        msg.time_to_plane_s = 0.3
        msg.covariance.extend([1.0] * 36)
    payload = msg.SerializeToString()
    assert codec.decode("birdie/x", codec.encoding_for(cls), payload, cls) == msg


def test_wrong_type_and_malformed_are_decode_errors() -> None:
    """A payload of another type, or bytes that do not parse, raise DecodeError with a reason."""
    payload = birdie_pb2.Clock(tick=3).SerializeToString()
    with pytest.raises(DecodeError) as wrong:
        codec.decode("birdie/k", codec.encoding_for(birdie_pb2.Clock), payload, JointStates)
    assert wrong.value.reason == "wrong type"
    with pytest.raises(DecodeError) as bad:
        codec.decode("birdie/k", codec.encoding_for(JointStates), b"\xff\xff\xff", JointStates)
    assert bad.value.reason == "malformed"


def test_attachment_round_trip() -> None:
    """stamp and seq survive the 16-byte attachment; foreign attachments give None."""
    data = codec.pack_attachment(-5, 2**63)
    assert len(data) == 16
    assert codec.unpack_attachment(data) == codec.Stamp(-5, 2**63)
    assert codec.unpack_attachment(b"abc") is None
    assert codec.unpack_attachment(None) is None


def test_file_descriptor_set_rebuilds_the_type() -> None:
    """A FileDescriptorSet from the codec is enough for a stranger to decode the message."""
    fds = descriptor_pb2.FileDescriptorSet.FromString(codec.file_descriptor_set(JointStates))
    pool = descriptor_pool.DescriptorPool()
    for file in fds.file:
        pool.Add(file)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName("foxglove.JointStates"))
    original = JointStates()
    original.joints.add(name="j1", position=0.25)
    assert cls.FromString(original.SerializeToString()).joints[0].position == 0.25
