"""``birdie view`` against a real bus: a publisher subprocess hosts the router and publishes
on the stack's keys, ``birdie view`` joins it, and a WebSocket client speaking the Foxglove
protocol (subprotocol ``foxglove.sdk.v1``) subscribes, receives, and decodes what it gets
with the schemas the server advertised (a descriptor pool of its own, not birdie's classes)."""

from __future__ import annotations

import asyncio
import base64
import json
import struct
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
import websockets
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

from birdie.drivers.wam import kinematics as kin
from tests.conftest import free_tcp_port, kill_group
from tests.launch import view_publisher

pytestmark = pytest.mark.integration
ROOT = Path(__file__).resolve().parents[2]
SUBPROTOCOL = "foxglove.sdk.v1"
WINDOW_S = 3.0


def _start(argv: list[str]) -> subprocess.Popen:
    return subprocess.Popen(
        argv,
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


@pytest.fixture
def graph():
    """The publisher (router host) and ``birdie view`` joined to it; yields the view's port
    and both processes, and always stops both process groups."""
    router = f"tcp/127.0.0.1:{free_tcp_port()}"
    port = free_tcp_port()
    publisher = _start([sys.executable, "-m", "tests.launch.view_publisher", router])
    view = None
    try:
        assert publisher.stdout.readline().strip() == "ready"
        command = ["view", "--port", str(port), "--connect", router]
        view = _start([sys.executable, "-m", "birdie.launch.cli", *command])
        yield port, publisher, view
    finally:
        if view is not None:
            kill_group(view)
        kill_group(publisher)


class Decoders:
    """Message classes built from advertised FileDescriptorSets, per channel id."""

    def __init__(self) -> None:
        self.channels: dict[int, dict] = {}
        self._classes: dict[int, type] = {}

    def advertise(self, channels: list[dict]) -> None:
        for channel in channels:
            assert channel["encoding"] == "protobuf", channel
            assert channel["schemaEncoding"] == "protobuf", channel
            pool = descriptor_pool.DescriptorPool()
            files = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
            for file in files.file:
                pool.Add(file)
            descriptor = pool.FindMessageTypeByName(channel["schemaName"])
            self._classes[channel["id"]] = message_factory.GetMessageClass(descriptor)
            self.channels[channel["id"]] = channel

    def by_topic(self, topic: str) -> int | None:
        return next((i for i, c in self.channels.items() if c["topic"] == topic), None)

    def decode(self, channel_id: int, payload: bytes):
        return self._classes[channel_id].FromString(payload)


WANTED = ("birdie/wam/state", "birdie/camera/a/image", "view/scene", "view/tf")


async def _client(port: int, window_s: float, *, rogue: bool) -> dict[str, list]:
    """Subscribe to every advertised channel; collect decoded messages per topic for
    ``window_s`` once the wanted channels are advertised. With ``rogue``, a second client
    subscribes to a channel id that does not exist and drops its TCP connection mid-stream."""
    url = f"ws://127.0.0.1:{port}"
    deadline = time.monotonic() + 30.0
    while True:
        try:
            ws = await websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None)
            break
        except OSError:
            assert time.monotonic() < deadline, "birdie view never accepted a connection"
            await asyncio.sleep(0.2)
    decoders = Decoders()
    received: dict[str, list] = defaultdict(list)
    subscriptions: dict[int, int] = {}
    async with ws:
        assert ws.subprotocol == SUBPROTOCOL
        info = json.loads(await ws.recv())
        assert info["op"] == "serverInfo"
        start = None
        while start is None or time.monotonic() - start < window_s:
            assert time.monotonic() < deadline, f"channels advertised: {decoders.channels}"
            message = await asyncio.wait_for(ws.recv(), timeout=10.0)
            if isinstance(message, str):
                body = json.loads(message)
                if body["op"] == "advertise":
                    decoders.advertise(body["channels"])
                    new = [c for c in body["channels"] if c["id"] not in subscriptions.values()]
                    for channel in new:
                        subscriptions[len(subscriptions) + 1] = channel["id"]
                    await ws.send(
                        json.dumps(
                            {
                                "op": "subscribe",
                                "subscriptions": [
                                    {"id": s, "channelId": c}
                                    for s, c in subscriptions.items()
                                    if c in {n["id"] for n in new}
                                ],
                            }
                        )
                    )
                if start is None and all(decoders.by_topic(t) is not None for t in WANTED):
                    start = time.monotonic()
                    if rogue:
                        await _rogue(url)
                continue
            opcode, subscription, log_time = struct.unpack_from("<BIQ", message)
            assert opcode == 1
            channel_id = subscriptions[subscription]
            topic = decoders.channels[channel_id]["topic"]
            received[topic].append((log_time, decoders.decode(channel_id, message[13:])))
    return received


async def _rogue(url: str) -> None:
    ws = await websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None)
    await ws.recv()
    await ws.send(
        json.dumps({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": 987654}]})
    )
    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 2, "channelId": 1}]}))
    await asyncio.sleep(0.2)
    ws.transport.abort()


def test_view_serves_the_bus_and_the_scene_to_a_foxglove_client(graph) -> None:
    """A client gets ≥ 95 % of the joint states published while it listens, camera images
    thinned to ≈ 10 Hz, and a scene whose string bed sits where the kinematics put it —
    while a second client subscribes to a channel that does not exist and vanishes."""
    port, publisher, view = graph
    received = asyncio.run(_client(port, WINDOW_S, rogue=True))

    states = received["birdie/wam/state"]
    indices = {int(m.joints[0].effort) for _, m in states}
    span = max(indices) - min(indices) + 1
    assert span >= 0.8 * 500 * WINDOW_S, f"only {span} states published while listening"
    assert len(indices) >= 0.95 * span, f"{len(indices)} of {span} joint states received"
    assert [j.position for j in states[-1][1].joints] == pytest.approx(view_publisher.Q)

    images = received["birdie/camera/a/image"]
    assert 0.5 * 10 * WINDOW_S <= len(images) <= 10 * WINDOW_S + 3, len(images)
    frame = images[-1][1]
    assert (frame.width, frame.height, frame.encoding) == (64, 48, "mono8")
    assert len(frame.data) == 64 * 48

    updates = [m for _, m in received["view/scene"]]
    entities = {e.id: e for m in updates for e in m.entities}
    for wanted in ("arm", "string_bed", "shuttle_estimate", "shuttle_truth", "intercept"):
        assert wanted in entities, sorted(entities)
    for wanted in ("hitting_plane", "keepout", "frustum_a"):
        assert wanted in entities, sorted(entities)
    bed = entities["string_bed"].cylinders[0].pose.position
    expected = kin.racket_pose(kin.joint_frames(np.array(view_publisher.Q))).centre
    assert [bed.x, bed.y, bed.z] == pytest.approx(expected, abs=1e-9)
    assert "truth" in [t.text for t in entities["shuttle_truth"].texts]
    tf = received["view/tf"][-1][1]
    tool = next(t for t in tf.transforms if t.child_frame_id == "wam_tool_plate")
    plate = kin.joint_frames(np.array(view_publisher.Q))[7][:3, 3]
    assert [tool.translation.x, tool.translation.y, tool.translation.z] == pytest.approx(
        plate, abs=1e-9
    )

    kill_group(view)
    _, err = view.communicate(timeout=10)
    assert view.returncode == 0, err
    summary = json.loads(err.strip().splitlines()[-1].removeprefix("view: "))
    assert summary["served"]["birdie/wam/state"] >= len(states)
    assert summary["dropped"] == 0
    assert publisher.poll() is None, "the publisher died"
