"""Real-time hygiene for a control loop thread, each item where the OS permits it.

``gc.freeze()`` + ``gc.disable()``: no collector pass can start inside a cycle. Reference
counting still frees all acyclic garbage at once; only reference cycles would stay, so the
driver collects the young generations itself between cycles (see
:mod:`birdie.drivers.wam.node`). ``mlockall(MCL_CURRENT | MCL_FUTURE)``: no page of the
process is swapped out or faulted in lazily from disk. ``SCHED_FIFO``: the loop's thread
preempts ordinary threads. Linux applies it to the calling thread only, so Zenoh's threads
keep the process's class: start the driver with the launch file's ``realtime_priority``
(below this one) so that they do not hold the GIL the loop waits for while other
processes run (the full graph's ``rally.toml`` does).
"""

from __future__ import annotations

import ctypes
import gc
import os
from typing import NamedTuple

_MCL_CURRENT, _MCL_FUTURE = 1, 2


class Hygiene(NamedTuple):
    """What was granted (e.g. ``gc_frozen``, ``mlockall``, ``SCHED_FIFO:40``) and what was
    denied, with the OS's reason."""

    granted: list[str]
    denied: list[str]


def apply_realtime_hygiene(priority: int, lock_memory: bool) -> Hygiene:
    """Freeze and disable the GC, lock memory, ask for SCHED_FIFO (the calling thread).

    priority: SCHED_FIFO priority, 1–99 (0: do not ask). lock_memory: ask for mlockall.
    Returns what was granted and what was denied (with the OS's reason); never raises.
    """
    granted, denied = [], []
    gc.freeze()
    gc.disable()
    granted.append("gc_frozen")
    if lock_memory:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) == 0:
            granted.append("mlockall")
        else:
            denied.append(f"mlockall: {os.strerror(ctypes.get_errno())}")
    if priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            granted.append(f"SCHED_FIFO:{priority}")
        except (OSError, AttributeError) as exc:
            denied.append(f"SCHED_FIFO:{priority}: {exc}")
    return Hygiene(granted, denied)


def release_gc() -> None:
    """Undo the GC part of :func:`apply_realtime_hygiene` (unfreeze, enable)."""
    gc.unfreeze()
    gc.enable()
