"""Lockstep bookkeeping: acknowledgements carry what was published, watermarks match it."""

from __future__ import annotations

import threading
import time

from birdie.bus.clock import LockstepParticipant, SeqWatermark
from birdie.bus.pubsub import Publisher, Received, Subscriber
from birdie.bus.schemas.birdie_pb2 import Clock, LockstepAck
from birdie.bus.session import RouterHost, SessionOptions, open_session
from tests.conftest import free_tcp_port


def test_watermark_covers_only_what_was_consumed() -> None:
    """A tick's counts are covered once every sequence number below them was consumed, in
    any order; keys absent from the counts do not matter; an empty count is covered."""
    mark = SeqWatermark(["a", "b"])
    assert mark.covers({})
    assert not mark.covers({"a": 1})
    mark.note("a", 2)  # out of order: seq 2 before 0 and 1 still covers "a" < 3
    assert mark.covers({"a": 3}) and not mark.covers({"a": 4})
    assert mark.missing({"a": 5, "b": 1, "other": 9}) == {"a": 2, "b": 1}
    assert mark.covers({"other": 9})  # a key this consumer does not subscribe
    mark.note("a", 0)  # an older number never lowers the mark
    assert mark.covers({"a": 3})
    mark.seed({"a": 10, "b": 7})  # only unseen keys are seeded
    assert mark.covers({"b": 7}) and not mark.covers({"a": 4})


def test_ack_carries_the_published_counts() -> None:
    """Each acknowledgement says how many messages each output publisher had sent; a
    downstream consumer that waits for them has the tick's data whatever arrives first."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with (
        RouterHost(endpoint),
        open_session(SessionOptions(connect=(endpoint,))) as a,
        open_session(SessionOptions(connect=(endpoint,))) as b,
    ):
        data = Publisher(a, "birdie/test/lockstep/data", Clock)
        participant = LockstepParticipant(a, "upstream", outputs=[data])
        mark = SeqWatermark([data.key])
        acks: list[LockstepAck] = []
        done = threading.Event()

        def on_data(received: Received[Clock]) -> None:
            mark.note(received.key, received.seq)

        def on_ack(received: Received[LockstepAck]) -> None:
            acks.append(received.message)
            if received.message.tick == 2:
                done.set()

        subs = [
            Subscriber(b, data.key, Clock, on_data),
            Subscriber(b, "birdie/lockstep/ack/upstream", LockstepAck, on_ack),
        ]
        time.sleep(0.3)
        for tick in range(3):
            for _ in range(tick + 1):
                data.put(Clock(tick=tick, period_ns=2_000_000))
            participant.ack(tick)
        participant.ack(1)  # an older tick is not acknowledged again
        assert done.wait(5.0)
        assert [(m.tick, dict(m.published)) for m in acks] == [
            (0, {data.key: 1}),
            (1, {data.key: 3}),
            (2, {data.key: 6}),
        ]
        deadline = time.monotonic() + 5.0
        while not mark.covers(acks[-1].published) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert mark.covers(acks[-1].published)
        for sub in subs:
            sub.close()
        participant.close()
        data.close()
