"""One child process of the launcher: its own process group, tied to the launcher's life.

Each child starts with ``start_new_session=True`` (its own session and process group, so a
terminal's Ctrl-C reaches only the launcher, which stops the graph in order, and a signal
to the group also reaches the child's own children) and, on Linux, with
``prctl(PR_SET_PDEATHSIG, SIGKILL)`` set between fork and exec: if the launcher dies, even
by SIGKILL, the kernel kills the child. Two Linux facts shape the code:

- the death signal fires when the *thread* that forked the child exits, so children must be
  spawned from a thread that lives as long as the launcher (the supervisor's main loop);
- the setting is not inherited by grandchildren. They are killed with the child's group
  whenever the launcher sees the child exit or stops it, but a SIGKILLed launcher cannot do
  that, so a grandchild survives it unless the child itself arranges otherwise.

On other systems the death signal is skipped (process groups still apply).

A ``birdie`` subcommand starts with SIGINT blocked (``hold_sigint``): a stop requested
while Python is still starting or importing stays pending until :func:`birdie.launch.cli.main`
has a handler in place that exits quietly, instead of raising KeyboardInterrupt in whatever
module is loading (a traceback in the launch output, or a C extension's "initialization
failed").

A child may also start with a scheduling class (:class:`Scheduling`: ``SCHED_FIFO`` at a
priority, or a nice value), set in the same place between fork and exec as ``chrt`` and
``nice`` would: every thread the program starts inherits it — Zenoh's network threads
included, which matters for Python, where a real-time loop thread waits for the GIL held by
whichever thread ran last. Whether the OS granted it is checked from the launcher
(:func:`granted_scheduling`), since the child cannot report a refusal before exec.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import os
import signal
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from typing import NamedTuple

PR_SET_PDEATHSIG = 1
_LIBC = ctypes.CDLL(None, use_errno=True) if sys.platform.startswith("linux") else None


class Scheduling(NamedTuple):
    """How a child is scheduled: realtime_priority 1–99 asks for ``SCHED_FIFO`` at that
    priority (0: the normal class); nice −20–19 (0: unchanged; below 0 needs privileges)."""

    realtime_priority: int = 0
    nice: int = 0

    def describe(self) -> str:
        """``SCHED_FIFO:20``, ``nice:-5``, both joined by ``, `` or ``normal``."""
        parts = [f"SCHED_FIFO:{self.realtime_priority}"] if self.realtime_priority else []
        parts += [f"nice:{self.nice}"] if self.nice else []
        return ", ".join(parts) or "normal"


#: The normal scheduling class.
NORMAL = Scheduling()


def _prepare_child(
    parent_pid: int, scheduling: Scheduling, fifo: object, hold_sigint: bool
) -> None:
    """Runs in the child between fork and exec (so: no locks, no allocation-heavy work).

    A refused scheduling request is ignored here (an exception would abort the start); the
    launcher sees it in :func:`granted_scheduling`."""
    if _LIBC is not None:
        _LIBC.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        # The launcher may have died between fork and prctl: then nobody would kill us.
        if os.getppid() != parent_pid:
            os.kill(os.getpid(), signal.SIGKILL)
    if scheduling.nice:
        with contextlib.suppress(OSError):
            os.setpriority(os.PRIO_PROCESS, 0, scheduling.nice)
    if fifo is not None:
        with contextlib.suppress(OSError):
            os.sched_setscheduler(0, os.SCHED_FIFO, fifo)
    if hold_sigint:
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})


def set_scheduling(pid: int, scheduling: Scheduling) -> tuple[str, str]:
    """Ask for ``scheduling`` for the running process ``pid`` (as ``chrt -p``: its main
    thread; threads it starts afterwards inherit it); returns (granted, refused) as
    :func:`granted_scheduling` does. For a child, prefer :class:`NodeProcess`, which sets it
    before the program runs."""
    if scheduling.nice:
        with contextlib.suppress(OSError):
            os.setpriority(os.PRIO_PROCESS, pid, scheduling.nice)
    if scheduling.realtime_priority and hasattr(os, "sched_setscheduler"):
        with contextlib.suppress(OSError):
            os.sched_setscheduler(pid, os.SCHED_FIFO, os.sched_param(scheduling.realtime_priority))
    return granted_scheduling(pid, scheduling)


def granted_scheduling(pid: int, wanted: Scheduling) -> tuple[str, str]:
    """What the OS gave process ``pid`` of ``wanted``: (granted, refused), each described
    as by :meth:`Scheduling.describe` ("" for nothing)."""
    granted, refused = [], []
    try:
        if wanted.realtime_priority:
            fifo = (
                os.sched_getscheduler(pid) == os.SCHED_FIFO
                and os.sched_getparam(pid).sched_priority == wanted.realtime_priority
            )
            (granted if fifo else refused).append(f"SCHED_FIFO:{wanted.realtime_priority}")
        if wanted.nice:
            nice = os.getpriority(os.PRIO_PROCESS, pid) == wanted.nice
            (granted if nice else refused).append(f"nice:{wanted.nice}")
    except (OSError, AttributeError):
        return "", wanted.describe() if wanted != NORMAL else ""
    return ", ".join(granted), ", ".join(refused)


class NodeProcess:
    """A running child: started in its own process group, signalled as a group.

    argv: the command line; env: its complete environment; scheduling: its scheduling
    class (see :class:`Scheduling`); hold_sigint: start it with SIGINT blocked (only for
    programs that unblock it, as ``birdie`` subcommands do; see the module docstring).
    Output (stdout and stderr together) is readable from :attr:`output`.
    """

    def __init__(
        self,
        argv: Sequence[str],
        env: Mapping[str, str],
        scheduling: Scheduling = NORMAL,
        *,
        hold_sigint: bool = False,
    ) -> None:
        self.started_at = time.time()
        self.started_monotonic = time.monotonic()
        fifo = None
        if scheduling.realtime_priority and hasattr(os, "sched_setscheduler"):
            fifo = os.sched_param(scheduling.realtime_priority)
        self.popen = subprocess.Popen(
            list(argv),
            env=dict(env),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            preexec_fn=functools.partial(
                _prepare_child, os.getpid(), scheduling, fifo, hold_sigint
            ),
        )
        assert self.popen.stdout is not None
        self.output = self.popen.stdout

    @property
    def pid(self) -> int:
        """The child's pid, which is also its process group id."""
        return self.popen.pid

    def poll(self) -> int | None:
        """The exit code once the child has exited (negative: killed by that signal).

        When the child is seen to exit, whatever it left in its process group is killed, so
        no grandchild outlives it.
        """
        code = self.popen.poll()
        if code is not None:
            self.signal_group(signal.SIGKILL)
        return code

    def signal_group(self, signum: int) -> bool:
        """Send ``signum`` to the child's whole process group; False if the group is gone."""
        try:
            os.killpg(self.pid, signum)
        except (ProcessLookupError, PermissionError):
            return False
        return True


def describe_exit(code: int) -> str:
    """A human reading of an exit code (``exit 1``, ``killed by SIGKILL``)."""
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit {code}"
