"""``birdie camera`` as a real process: a video source's frames reach the bus as mono8
RawImages, pixel for pixel, stamped in order, and the node exits 0 at the end of a file."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

from birdie.bus import keys
from birdie.bus.pubsub import Received, Subscriber
from birdie.bus.session import RouterHost, SessionOptions, open_session
from birdie.drivers.camera.source import frame_from_raw_image
from tests.conftest import free_tcp_port, kill_group

ROOT = Path(__file__).parents[2]
FRAMES = 150


def _frame(index: int) -> np.ndarray:
    image = np.full((48, 64), 20, np.uint8)
    image[8:40, index % 60 : index % 60 + 4] = 250
    image[0, 0] = index
    return image


@pytest.mark.integration
def test_a_file_source_is_published_pixel_for_pixel(tmp_path: Path) -> None:
    """An image sequence played by `birdie camera`: every received image equals the file's
    frame of its index (pixel [0, 0] holds it), indices and stamps increase, at least a
    third of the frames arrive (the first ones may go out before the route exists), and the
    node exits 0 when the file ends."""
    for index in range(FRAMES):
        cv2.imwrite(str(tmp_path / f"frame_{index:03d}.png"), _frame(index))
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    received: list[Received[RawImage]] = []
    lock = threading.Lock()

    def keep(item: Received[RawImage]) -> None:
        with lock:
            received.append(item)

    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        Subscriber(session, keys.camera_image("7"), RawImage, keep)
        time.sleep(0.5)
        params = {"camera_id": "7", "device": str(tmp_path / "frame_%03d.png")}
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "birdie.launch.cli",
                "camera",
                "--params-json",
                json.dumps(params),
            ],
            env={**os.environ, "BIRDIE_ZENOH_ROUTER": endpoint},
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        try:
            _, err = proc.communicate(timeout=60)
        finally:
            kill_group(proc)
        time.sleep(0.3)
    assert proc.returncode == 0, err
    with lock:
        frames = [frame_from_raw_image(r.message, seq=r.seq) for r in received]
    assert len(frames) >= FRAMES // 3
    indices = [int(f.image[0, 0]) for f in frames]
    assert indices == sorted(indices) and len(set(indices)) == len(indices)
    for frame, index in zip(frames, indices, strict=True):
        assert frame.camera_id == "7"
        np.testing.assert_array_equal(frame.image, _frame(index))
    stamps = [f.stamp_ns for f in frames]
    assert stamps == sorted(stamps)
