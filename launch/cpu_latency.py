"""The CPU wake-up latency request of a launch: Linux PM QoS through ``/dev/cpu_dma_latency``.

While a process keeps ``/dev/cpu_dma_latency`` open with a 32-bit value N written to it, no
CPU enters an idle state whose exit latency exceeds N µs; closing the file (or exiting)
withdraws the request. ``cyclictest`` holds 0 by default and tuned's
``latency-performance`` profile does the same through ``force_latency``: a CPU that
halts when idle comes back slowly and with cold caches. On this project's 2-vCPU KVM
machine (``haltpoll`` cpuidle), 0 makes idle CPUs poll instead of halting. Measured
there, the estimator's per-observation work after 4.5 ms asleep drops from ≈ 500 to
≈ 300 µs (warm: 250 µs).

The cost is power: an idle CPU spins instead of sleeping. A launch therefore asks for it
(``[launch] cpu_dma_latency_us``) only when it runs in real time; ``birdie rally
--lockstep`` drops the request with the real-time scheduling. Writing needs root
(``/dev/cpu_dma_latency`` is ``crw------- root``); a refusal is reported and the launch runs
on, as a refused ``SCHED_FIFO`` does.
"""

from __future__ import annotations

import contextlib
import os
import struct
from collections.abc import Iterator
from pathlib import Path

DEVICE = Path("/dev/cpu_dma_latency")
#: The largest value the kernel takes (s32); anything above asks for nothing.
MAX_US = 2**31 - 1


def check_latency_us(value: object) -> int:
    """``value`` as a request in µs (an integer in [0, MAX_US]), or ValueError saying why."""
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_US:
        raise ValueError(f"must be an integer number of µs in [0, {MAX_US}], got {value!r}")
    return value


def current_limit_us(device: Path = DEVICE) -> int | None:
    """The kernel's current aggregate CPU latency limit [µs] (None when it cannot be read)."""
    try:
        with open(device, "rb") as handle:
            return struct.unpack("i", handle.read(4))[0]
    except (OSError, struct.error):
        return None


@contextlib.contextmanager
def cpu_latency_request(latency_us: int | None, device: Path = DEVICE) -> Iterator[str]:
    """Hold a PM QoS request of ``latency_us`` [µs] for the block (None: no request).

    Yields what happened, for the launch's report: ``"not requested"``, ``"0 us (limit
    0 us)"`` (the kernel's aggregate limit after the request), or ``"refused (...)"`` with
    the reason; a refusal is never an error.
    """
    if latency_us is None:
        yield "not requested"
        return
    check_latency_us(latency_us)
    try:
        fd = os.open(device, os.O_WRONLY | os.O_CLOEXEC)
    except OSError as exc:
        yield f"refused ({device}: {exc.strerror})"
        return
    try:
        try:
            os.write(fd, struct.pack("i", latency_us))
        except OSError as exc:
            yield f"refused ({device}: {exc.strerror})"
            return
        limit = current_limit_us(device)
        yield f"{latency_us} us" + (f" (limit {limit} us)" if limit is not None else "")
    finally:
        os.close(fd)
