"""What the supervisor reports: node states, per-node reports, and a launch's outcome."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Any


class NodeState(StrEnum):
    """Where a node is in its life."""

    PENDING = "pending"  # not started yet (waiting for its turn or its dependencies)
    STARTING = "starting"  # spawned, not ready yet
    READY = "ready"  # running and ready
    BACKOFF = "backoff"  # exited, waiting to be restarted
    STOPPING = "stopping"  # being stopped by the launcher
    STOPPED = "stopped"  # stopped by the launcher
    EXITED = "exited"  # finished on its own, successfully
    FAILED = "failed"  # failed for good


FINAL_STATES = (NodeState.STOPPED, NodeState.EXITED, NodeState.FAILED)


@dataclass(frozen=True, kw_only=True)
class NodeReport:
    """A node's state as reported in ``state.json`` and by ``birdie status``.

    pid: the current process, or the last one once it has exited.
    started_at: wall time of the latest start [s since the epoch], None if never started.
    exit_code: the latest exit code (negative: killed by that signal), None while running.
    scheduling: what the OS granted of the node's ``realtime_priority`` / ``nice``
        (``normal``, ``SCHED_FIFO:20``, or what it refused).
    """

    name: str
    program: str
    state: str
    pid: int | None
    restarts: int
    started_at: float | None
    exit_code: int | None
    reason: str
    required: bool
    liveliness: bool
    scheduling: str = "normal"

    def to_json(self) -> dict[str, Any]:
        """The report as a JSON-ready dict."""
        return dict(self.__dict__)


@dataclass(frozen=True, kw_only=True)
class LaunchResult:
    """How a launch ended.

    exit_code: 0, or 1 when a required node failed for good.
    stop_reason: why the graph was stopped.
    failed_required: the required nodes that failed for good.
    start_sequence: node names in the order they were first spawned.
    stop_sequence: node names in the order they were stopped.
    """

    exit_code: int
    stop_reason: str
    failed_required: tuple[str, ...]
    start_sequence: tuple[str, ...]
    stop_sequence: tuple[str, ...]
    nodes: tuple[NodeReport, ...]
