"""One output stream for a whole graph: each child's lines, prefixed with its node name.

Each child's stdout and stderr share one pipe, read by one thread that prints line by line as
``[name] text`` (the name coloured when the stream is a terminal) and, when a run directory is
in use, copies the raw bytes to the node's log file. Lines of different nodes never interleave
mid-line: every write holds one lock.
"""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path
from typing import BinaryIO, TextIO

LAUNCHER_PREFIX = "launch"
_COLOURS = ("36", "33", "32", "35", "34", "91", "96", "93", "92", "95")


class OutputMux:
    """Prints the lines of many children on one stream with ``[name] `` prefixes.

    stream: where lines go (default ``sys.stdout``).
    colour: colour the prefixes; None means "when the stream is a terminal".
    """

    def __init__(self, stream: TextIO | None = None, *, colour: bool | None = None) -> None:
        self.stream = stream or sys.stdout
        self.colour = self.stream.isatty() if colour is None else colour
        self._lock = threading.Lock()
        self._colours: dict[str, str] = {}
        self._broken = False

    def _prefix(self, name: str) -> str:
        if not self.colour:
            return f"[{name}] "
        code = self._colours.setdefault(name, _COLOURS[len(self._colours) % len(_COLOURS)])
        return f"\x1b[{code}m[{name}]\x1b[0m "

    def line(self, name: str, text: str) -> None:
        """Print one line of node ``name``.

        A stream that cannot be written any more (a closed pipe) is dropped, so the
        children's pipes are still drained and their log files still written.
        """
        with self._lock:
            if self._broken:
                return
            try:
                self.stream.write(self._prefix(name) + text.rstrip("\r\n") + "\n")
                self.stream.flush()
            except (OSError, ValueError):
                self._broken = True

    def launcher(self, text: str) -> None:
        """Print one line of the launcher itself."""
        self.line(LAUNCHER_PREFIX, text)

    def pump(self, name: str, pipe: BinaryIO, log_path: Path | None) -> threading.Thread:
        """Start a daemon thread copying ``pipe`` to the stream (and ``log_path``) until EOF."""
        thread = threading.Thread(
            target=self._copy, args=(name, pipe, log_path), name=f"output-{name}", daemon=True
        )
        thread.start()
        return thread

    def _copy(self, name: str, pipe: BinaryIO, log_path: Path | None) -> None:
        log = open(log_path, "ab") if log_path is not None else None  # noqa: SIM115
        try:
            if log is not None:
                stamp = time.strftime("%Y-%m-%dT%H:%M:%S%z")
                log.write(f"--- {name} output from {stamp} ---\n".encode())
                log.flush()
            for raw in iter(pipe.readline, b""):
                self.line(name, raw.decode("utf-8", errors="replace"))
                if log is not None:
                    log.write(raw)
                    log.flush()
        finally:
            pipe.close()
            if log is not None:
                log.close()
