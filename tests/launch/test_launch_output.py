"""The launcher's output stream and run-directory files, in-process."""

from __future__ import annotations

import io
import os
from pathlib import Path

from birdie.launch.output import OutputMux
from birdie.launch.rundir import RunDir, process_start_time


class _ClosedStream(io.StringIO):
    def write(self, text: str) -> int:
        raise BrokenPipeError("reader went away")

    def isatty(self) -> bool:
        return False


def test_lines_are_prefixed_and_coloured_only_when_asked(tmp_path: Path) -> None:
    """Each child line becomes one `[name] line`, coloured per node when colour is on, and
    the raw bytes go to the node's log file."""
    plain, coloured = io.StringIO(), io.StringIO()
    read_end, write_end = os.pipe()
    os.write(write_end, b"first\nsecond \xff\n")
    os.close(write_end)
    log = tmp_path / "n.log"
    OutputMux(plain, colour=False).pump("n", os.fdopen(read_end, "rb"), log).join(5)
    assert plain.getvalue() == "[n] first\n[n] second \ufffd\n"
    assert log.read_bytes().endswith(b"first\nsecond \xff\n")
    mux = OutputMux(coloured, colour=True)
    mux.line("a", "x")
    mux.line("b", "y")
    first, second = coloured.getvalue().splitlines()
    assert first.startswith("\x1b[") and first.endswith("[a]\x1b[0m x")
    assert first[:5] != second[:5]


def test_a_broken_stream_does_not_stop_draining(tmp_path: Path) -> None:
    """When the launcher's stdout breaks, children's output is still read to the end (so
    no child blocks on a full pipe) and still logged."""
    read_end, write_end = os.pipe()
    payload = b"".join(b"line %d\n" % i for i in range(20000))
    log = tmp_path / "n.log"
    pump = OutputMux(_ClosedStream()).pump("n", os.fdopen(read_end, "rb"), log)
    with os.fdopen(write_end, "wb") as writer:
        writer.write(payload)
    pump.join(10)
    assert not pump.is_alive()
    assert log.read_bytes().endswith(payload)


def test_a_reused_pid_is_not_taken_for_the_supervisor(tmp_path: Path) -> None:
    """supervisor.pid records the start time; a pid now owned by a different process (other
    start time) reads as no supervisor."""
    run_dir = RunDir(tmp_path)
    run_dir.write_pid(os.getpid())
    assert run_dir.supervisor_pid() == os.getpid()
    started = process_start_time(os.getpid())
    assert started is not None
    run_dir.pid_file.write_text(f"{os.getpid()} {int(started) + 1}\n")
    assert run_dir.supervisor_pid() is None
