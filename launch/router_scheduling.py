"""Real-time scheduling for the Zenoh router a launcher hosts in its own process.

Every message of a graph on one machine passes through the router the launcher hosts
(:class:`~birdie.bus.session.RouterHost`): camera frames on their way to the tracker
included. Its threads are Zenoh's (Rust, outside the GIL), started when the router opens,
and they keep the launcher's class: on a loaded machine a normally scheduled router holds
every frame back behind the machine's other work, however the nodes are scheduled.
:func:`schedule_router_threads` puts the threads that exist when it is called, all but the
calling one, under ``SCHED_FIFO`` at a priority: call it from the thread that spawns the
nodes, right after the router has opened, so that thread (and the children it forks, which
inherit its class) stays as it was.
"""

from __future__ import annotations

import os
import threading

from birdie.launch.process import Scheduling, set_scheduling


def schedule_router_threads(priority: int) -> str:
    """SCHED_FIFO at ``priority`` (1–99) for every thread of this process but the calling
    one; returns what was granted (``SCHED_FIFO:25 on 12 threads``) or refused, never raises."""
    own = threading.get_native_id()
    tids = [int(t) for t in os.listdir("/proc/self/task") if int(t) != own]
    answers = [set_scheduling(tid, Scheduling(realtime_priority=priority)) for tid in tids]
    refused = sorted({r for _, r in answers if r})
    granted = sum(1 for g, _ in answers if g)
    text = f"SCHED_FIFO:{priority} on {granted} of {len(tids)} threads"
    return text + (f" (refused {', '.join(refused)})" if refused else "")
