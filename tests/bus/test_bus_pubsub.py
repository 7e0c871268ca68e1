"""Typed pub/sub over real Zenoh sessions: encoding, attachment, counters, bad payloads."""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest
import zenoh
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from birdie.bus import codec
from birdie.bus.errors import BusError
from birdie.bus.joint_states import from_joint_states, to_joint_states
from birdie.bus.pubsub import Publisher, Subscriber
from birdie.bus.schemas.birdie_pb2 import Clock
from birdie.bus.session import RouterHost, SessionOptions, open_session

KEY = "birdie/test/joint_states"


@pytest.fixture(scope="module")
def sessions() -> Iterator[tuple[zenoh.Session, zenoh.Session]]:
    from tests.conftest import free_tcp_port

    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with RouterHost(endpoint):
        a = open_session(SessionOptions(connect=(endpoint,)))
        b = open_session(SessionOptions(connect=(endpoint,)))
        try:
            yield a, b
        finally:
            a.close()
            b.close()


def _wait(predicate, timeout: float = 3.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return predicate()


def test_typed_round_trip_with_stamp_and_seq(sessions) -> None:
    """Messages arrive decoded, with the publisher's stamp and consecutive sequence numbers."""
    a, b = sessions
    sub = Subscriber(b, KEY, JointStates, queue_size=100)
    pub = Publisher(a, KEY, JointStates)
    time.sleep(0.3)
    for i in range(5):
        pub.put(to_joint_states(1000 + i, [0.1 * i] * 7, [0.0] * 7), stamp_ns=1000 + i)
    assert _wait(lambda: sub.total("received") == 5)
    got = sub.drain()
    assert [r.seq for r in got] == [0, 1, 2, 3, 4]
    assert [r.stamp_ns for r in got] == [1000, 1001, 1002, 1003, 1004]
    assert from_joint_states(got[3].message).position[0] == pytest.approx(0.3)
    assert sub.counters()[KEY].seq_gaps == 0
    sub.close()
    pub.close()


def test_wildcard_subscription_reports_each_key(sessions) -> None:
    """A subscription with a wildcard delivers each sample under its own key, with counters
    and sequence numbers per key (one subscribed without wildcard uses its key as is)."""
    a, b = sessions
    sub = Subscriber(b, "birdie/test/cam/*/joints", JointStates, queue_size=100)
    pubs = [Publisher(a, f"birdie/test/cam/{i}/joints", JointStates) for i in range(2)]
    time.sleep(0.3)
    for k in range(3):
        for pub in pubs:
            pub.put(to_joint_states(k, [0.0] * 7, [0.0] * 7))
    assert _wait(lambda: sub.total("received") == 6)
    got = sub.drain()
    assert sorted((r.key, r.seq) for r in got) == [
        (f"birdie/test/cam/{i}/joints", k) for i in range(2) for k in range(3)
    ]
    assert set(sub.counters()) == {"birdie/test/cam/0/joints", "birdie/test/cam/1/joints"}
    assert all(c.delivered == 3 and c.seq_gaps == 0 for c in sub.counters().values())
    sub.close()
    for pub in pubs:
        pub.close()


def test_wrong_type_and_malformed_are_counted_and_dropped(sessions, caplog) -> None:
    """A wrong type or unparsable bytes are counted per reason, logged once, and dropped."""
    a, b = sessions
    got = []
    sub = Subscriber(b, KEY, JointStates, got.append)
    time.sleep(0.3)
    for _ in range(3):
        a.put(
            KEY,
            Clock(tick=1).SerializeToString(),
            encoding=zenoh.Encoding(codec.encoding_for(Clock)),
        )
        a.put(KEY, b"\xff\xff\xff\xff", encoding=zenoh.Encoding(codec.encoding_for(JointStates)))
    valid = to_joint_states(1, [0] * 7, [0] * 7).SerializeToString()
    encoding = zenoh.Encoding(codec.encoding_for(JointStates))
    a.put(KEY, valid, encoding=encoding)
    a.put(KEY, valid, encoding=encoding, attachment=codec.pack_attachment(1, 0))
    assert _wait(lambda: sub.total("received") == 8)
    counters = sub.counters()[KEY]
    assert (counters.wrong_type, counters.malformed, counters.delivered) == (3, 3, 1)
    assert counters.no_attachment == 1
    assert len(got) == 1
    assert sum("dropping message" in r.message for r in caplog.records) == 3
    sub.close()


def test_queue_drops_oldest_and_counts(sessions) -> None:
    """A full queue drops the oldest sample and counts the drop; the newest survive."""
    a, b = sessions
    sub = Subscriber(b, KEY, JointStates, queue_size=3)
    pub = Publisher(a, KEY, JointStates)
    time.sleep(0.3)
    for i in range(10):
        pub.put(to_joint_states(i, [0] * 7, [0] * 7), stamp_ns=i)
    assert _wait(lambda: sub.total("received") == 10)
    assert sub.total("queue_drops") == 7
    assert [r.stamp_ns for r in sub.drain()] == [7, 8, 9]
    assert sub.recv(timeout=0.05) is None
    sub.close()
    pub.close()


def test_sequence_gaps_are_counted() -> None:
    """Missing sequence numbers on a key add up in seq_gaps; a restart is a regression."""
    from birdie.bus.pubsub import KeyCounters

    counters = KeyCounters()
    for seq in (0, 1, 4, 5, 9, 0):
        counters.note_seq(seq)
    assert counters.seq_gaps == 5
    assert counters.seq_regressions == 1


def test_subscriber_counts_gaps_restarts_and_refuses_bad_attachments(sessions) -> None:
    """The subscriber's own sequence accounting agrees with KeyCounters.note_seq (a restart
    at 0 is a regression, accepted); an attachment that is absent or not 16 bytes, a
    sequence number that jumps past MAX_SEQ_STEP, and a (stamp, sequence) pair sent again
    are each counted and dropped."""
    from birdie.bus.pubsub import MAX_SEQ_STEP, KeyCounters

    a, b = sessions
    key = "birdie/test/seq"
    sub = Subscriber(b, key, JointStates, queue_size=64)
    time.sleep(0.3)
    payload = to_joint_states(1, [0.0] * 7, [0.0] * 7).SerializeToString()
    encoding = zenoh.Encoding(codec.encoding_for(JointStates))
    seqs = (0, 1, 4, 5, 9, 0, 3, 3 + MAX_SEQ_STEP)
    for i, seq in enumerate(seqs):
        a.put(key, payload, encoding=encoding, attachment=codec.pack_attachment(-i, seq))
    a.put(key, payload, encoding=encoding, attachment=codec.pack_attachment(-1, 1))  # again
    a.put(key, payload, encoding=encoding, attachment=codec.pack_attachment(-9, 2**64 - 1))
    a.put(key, payload, encoding=encoding, attachment=b"short")
    a.put(key, payload, encoding=encoding)
    assert _wait(lambda: sub.total("received") == len(seqs) + 4)
    got = sub.drain()
    assert [r.seq for r in got] == list(seqs)
    assert [r.stamp_ns for r in got] == [-i for i in range(len(seqs))]
    expected = KeyCounters()
    for seq in seqs:
        expected.note_seq(seq)
    counters = sub.counters()[key]
    assert (counters.seq_gaps, counters.seq_regressions, counters.last_seq) == (
        expected.seq_gaps,
        expected.seq_regressions,
        expected.last_seq,
    )
    assert counters.no_attachment == 2 and counters.invalid == 2
    assert counters.delivered == len(seqs)
    sub.close()


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(payload=st.binary(max_size=256))
def test_random_bytes_never_break_a_subscriber(sessions, payload: bytes) -> None:
    """Random bytes on a typed key, with a birdie attachment, are delivered only as a valid
    message, else counted malformed or invalid: nothing raises or vanishes."""
    a, b = sessions
    key = "birdie/test/fuzz"
    sub = Subscriber(b, key, JointStates, queue_size=8)
    try:
        time.sleep(0.05)
        a.put(
            key,
            payload,
            encoding=zenoh.Encoding(codec.encoding_for(JointStates)),
            attachment=codec.pack_attachment(0, 0),
        )
        assert _wait(lambda: sub.total("received") == 1, timeout=2.0)
        delivered = sub.drain()
        c = sub.counters()[key]
        assert c.delivered + c.malformed + c.invalid == 1
        for received in delivered:
            assert len(received.message.joints) == 7
    finally:
        sub.close()


def test_ring_queue_polls_without_python_on_arrival(sessions) -> None:
    """A ring-channel subscriber delivers in order on poll and shows overflow as sequence gaps."""
    a, b = sessions
    sub = Subscriber(b, KEY, JointStates, queue_size=4, ring=True)
    pub = Publisher(a, KEY, JointStates)
    time.sleep(0.3)
    for i in range(3):
        pub.put(to_joint_states(i, [0] * 7, [0] * 7), stamp_ns=i)
    first = sub.recv(timeout=3.0)
    assert first is not None and first.stamp_ns == 0
    time.sleep(0.3)
    assert [r.stamp_ns for r in sub.drain()] == [1, 2]
    for i in range(3, 13):
        pub.put(to_joint_states(i, [0] * 7, [0] * 7), stamp_ns=i)
    time.sleep(0.5)
    got = [r.stamp_ns for r in sub.drain()]
    assert got == [9, 10, 11, 12]
    assert sub.counters()[KEY].seq_gaps == 6
    sub.close()
    pub.close()


def test_direct_callback_receives(sessions) -> None:
    """A direct (network-thread) callback gets every message in order."""
    a, b = sessions
    got = []
    sub = Subscriber(b, KEY, JointStates, got.append, direct=True)
    pub = Publisher(a, KEY, JointStates)
    time.sleep(0.3)
    for i in range(20):
        pub.put(to_joint_states(i, [0] * 7, [0] * 7), stamp_ns=i)
    assert _wait(lambda: len(got) == 20)
    assert [r.seq for r in got] == list(range(20))
    sub.close()
    pub.close()


def test_history_subscriber_gets_a_cached_publishers_last_samples_once_and_in_order(
    sessions,
) -> None:
    """A subscriber with history that starts after a cached publisher has put 6 messages
    gets the last 4 (the cache's size) with their stamps and sequence numbers, then the
    live ones, each once and in the publisher's order; a plain subscriber started at the
    same time gets only the live ones; a negative cache or history is refused."""
    a, b = sessions
    key = "birdie/test/cached"
    pub = Publisher(a, key, Clock, cache=4)
    for i in range(6):
        pub.put(Clock(tick=i, period_ns=1), stamp_ns=100 + i)
    history: list = []
    live: list = []
    with_history = Subscriber(b, key, Clock, history.append, history=16)
    plain = Subscriber(b, key, Clock, live.append)
    assert _wait(lambda: len(history) == 4)
    time.sleep(0.3)
    for i in range(6, 9):
        pub.put(Clock(tick=i, period_ns=1), stamp_ns=100 + i)
    assert _wait(lambda: len(history) == 7 and len(live) == 3)
    time.sleep(0.3)
    assert [r.message.tick for r in history] == [2, 3, 4, 5, 6, 7, 8]
    assert [(r.seq, r.stamp_ns) for r in history[:2]] == [(2, 102), (3, 103)]
    assert [r.message.tick for r in live] == [6, 7, 8]
    with pytest.raises(BusError, match="cannot tell"):
        _ = pub.has_subscribers
    with pytest.raises(BusError, match="`cache`"):
        Publisher(a, key, Clock, cache=-1)
    with pytest.raises(BusError, match="`history`"):
        Subscriber(b, key, Clock, history=-1)
    for item in (with_history, plain, pub):
        item.close()
