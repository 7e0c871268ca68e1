"""Scheduling of a launched process: what the OS granted is read back, not assumed."""

from __future__ import annotations

import os

from birdie.launch.process import NORMAL, Scheduling, granted_scheduling


def test_scheduling_describes_itself() -> None:
    assert NORMAL.describe() == "normal"
    assert Scheduling(20).describe() == "SCHED_FIFO:20"
    assert Scheduling(20, -5).describe() == "SCHED_FIFO:20, nice:-5"
    assert Scheduling(nice=3).describe() == "nice:3"


def test_granted_scheduling_reads_the_process_back() -> None:
    """This (normally scheduled) test process was not given SCHED_FIFO:7 nor nice 19."""
    assert os.sched_getscheduler(0) == os.SCHED_OTHER
    granted, refused = granted_scheduling(os.getpid(), Scheduling(7, 19))
    assert granted == ""
    assert refused == "SCHED_FIFO:7, nice:19"
    current = os.getpriority(os.PRIO_PROCESS, 0)
    if current:
        assert granted_scheduling(os.getpid(), Scheduling(nice=current)) == (f"nice:{current}", "")


def test_granted_scheduling_of_a_process_that_is_gone() -> None:
    """A pid that no longer exists: nothing granted, everything asked for refused."""
    import subprocess

    child = subprocess.Popen(["true"])
    child.wait()
    assert granted_scheduling(child.pid, Scheduling(5)) == ("", "SCHED_FIFO:5")
