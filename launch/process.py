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
"""

from __future__ import annotations

import ctypes
import functools
import os
import signal
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence

PR_SET_PDEATHSIG = 1
_LIBC = ctypes.CDLL(None, use_errno=True) if sys.platform.startswith("linux") else None


def _die_with_parent(parent_pid: int) -> None:
    """Runs in the child between fork and exec (so: no locks, no allocation-heavy work)."""
    if _LIBC is not None:
        _LIBC.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        # The launcher may have died between fork and prctl: then nobody would kill us.
        if os.getppid() != parent_pid:
            os.kill(os.getpid(), signal.SIGKILL)


class NodeProcess:
    """A running child: started in its own process group, signalled as a group.

    argv: the command line; env: its complete environment.
    Output (stdout and stderr together) is readable from :attr:`output`.
    """

    def __init__(self, argv: Sequence[str], env: Mapping[str, str]) -> None:
        self.started_at = time.time()
        self.started_monotonic = time.monotonic()
        self.popen = subprocess.Popen(
            list(argv),
            env=dict(env),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            preexec_fn=functools.partial(_die_with_parent, os.getpid()),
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
