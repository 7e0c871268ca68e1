"""Recorder throughput with zero loss: small messages and 640x480 noisy mono8 images.

A source process publishes COUNT messages as fast as the reliable, blocking bus lets it;
the real ``birdie record`` process writes them (lz4 chunks; chunks of image messages are
stored uncompressed, :mod:`birdie.bus.mcap_chunks`); in the same run a raw
zenoh-python subscriber process that only counts is the peer. The recorder's rate is
measured from its own receive times (MCAP log times), loss as sent − written.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from birdie.bus.info import summarize
from birdie.bus.session import free_loopback_port

NAME = "recorder"


def _spawn(*argv: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def _kill(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def _one(kind: str, count: int, sink: str, out: Path) -> dict:
    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    source = _spawn("-m", "birdie.benchmarks._recorder_source", kind, str(count), endpoint)
    if source.stdout.readline().strip() != "listening":
        raise RuntimeError(f"recorder benchmark source failed: {source.stderr.read()}")
    if sink == "record":
        consumer = _spawn(
            "-m",
            "birdie.launch.cli",
            "record",
            "-o",
            str(out),
            "birdie/bench/recorder",
            "--connect",
            endpoint,
            "--name",
            f"bench-rec-{kind}",
        )
    else:
        consumer = _spawn("-m", "birdie.benchmarks._raw_counter", endpoint)
    try:
        if source.stdout.readline().strip() != "ready":
            raise RuntimeError(f"recorder benchmark source failed: {source.stderr.read()}")
        publish_s = float(source.stdout.readline())
        source.wait(timeout=120)
        if sink == "record":
            time.sleep(1.5)
            consumer.send_signal(signal.SIGINT)
            _, err = consumer.communicate(timeout=60)
            summary = summarize(str(out))
            channel = next(c for c in summary.channels if c.key == "birdie/bench/recorder")
            span = (channel.last_ns - channel.first_ns) / 1e9
            return {
                "sent": count,
                "written": channel.count,
                "lost": count - channel.count,
                "msgs_per_s": round((channel.count - 1) / span, 1),
                "publish_s": round(publish_s, 3),
                "file_mb": round(out.stat().st_size / 1e6, 1),
                "report": err.strip().splitlines()[-1],
            }
        line, _ = consumer.communicate(timeout=60)
        received, rate = line.split()
        return {
            "sent": count,
            "received": int(received),
            "lost": count - int(received),
            "msgs_per_s": float(rate),
            "publish_s": round(publish_s, 3),
        }
    finally:
        _kill(source)
        _kill(consumer)


def run(*, quick: bool = False) -> dict:
    """Sustained rate and loss for the recorder and the raw peer, small and image messages."""
    small, images = (50_000, 1_000) if quick else (300_000, 4_000)
    with tempfile.TemporaryDirectory() as tmp:
        result = {
            "small_recorder": _one("small", small, "record", Path(tmp) / "small.mcap"),
            "small_raw_zenoh": _one("small", small, "raw", Path(tmp) / "unused"),
            "image_recorder": _one("image", images, "record", Path(tmp) / "images.mcap"),
            "image_raw_zenoh": _one("image", images, "raw", Path(tmp) / "unused"),
        }
    result["compression"] = "lz4; chunks mostly of images stored uncompressed"
    result["goal"] = ">= 100000 small msg/s and >= 800 images/s with nothing lost"
    return result
