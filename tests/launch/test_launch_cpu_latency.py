"""The launch's CPU wake-up latency request (PM QoS through /dev/cpu_dma_latency)."""

from __future__ import annotations

import os
import struct
from pathlib import Path

import pytest

from birdie.launch.cpu_latency import (
    DEVICE,
    check_latency_us,
    cpu_latency_request,
    current_limit_us,
)


def test_the_request_is_written_as_the_kernels_s32_and_held_for_the_block(tmp_path: Path) -> None:
    """The value goes to the device as a native 32-bit integer (what the kernel reads) while
    the block runs, and the report says what the limit is then."""
    device = tmp_path / "cpu_dma_latency"
    device.write_bytes(struct.pack("i", 2_000_000_000))
    with cpu_latency_request(12, device) as granted:
        assert struct.unpack("i", device.read_bytes()[:4]) == (12,)
        assert granted == "12 us (limit 12 us)"


def test_no_request_and_a_refusal_are_reported_not_raised(tmp_path: Path) -> None:
    """None asks for nothing; a device that cannot be opened is a refusal with its reason
    (the launch runs on, as with a refused SCHED_FIFO); a bad value is a clear error."""
    with cpu_latency_request(None, tmp_path / "absent") as granted:
        assert granted == "not requested"
    with cpu_latency_request(0, tmp_path / "absent") as granted:
        assert granted.startswith("refused (") and "No such file or directory" in granted
    for bad in (-1, 2**31, 1.5, True, "0"):
        with pytest.raises(ValueError, match="integer number of µs"):
            check_latency_us(bad)
        with (
            pytest.raises(ValueError, match="integer number of µs"),
            cpu_latency_request(bad, tmp_path / "absent"),  # type: ignore[arg-type]
        ):
            pass


@pytest.mark.skipif(
    not (DEVICE.exists() and os.access(DEVICE, os.R_OK | os.W_OK)),
    reason="needs read and write access to /dev/cpu_dma_latency (root)",
)
def test_the_kernel_honours_the_request_and_drops_it_after_the_block() -> None:
    """On the real device the kernel's aggregate limit is at most the request while it is
    held, and what it was before once the block is left (the file closed)."""
    before = current_limit_us()
    assert before is not None
    wanted = max(0, min(before, 1000) - 1)
    with cpu_latency_request(wanted) as granted:
        limit = current_limit_us()
        assert limit is not None and limit <= wanted
        assert granted == f"{wanted} us (limit {limit} us)"
    assert current_limit_us() == before
