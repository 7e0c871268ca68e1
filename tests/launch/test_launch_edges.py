"""Commands at the edge: an output directory that cannot be written, a node stopped while
it is still importing, a launch file naming a node twice. Each runs the real ``birdie``
command in its own process group and checks for one line of error and nothing lost.

Tests run as root here, for whom permission bits do not make a directory read-only. Two
kinds of unwritable directory are used: a path through a regular file (``NotADirectory``,
always available) and a read-only tmpfs mount (only where ``mount`` is permitted).
"""

from __future__ import annotations

import contextlib
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.conftest import free_tcp_port, run_birdie

BLOCKER_BYTES = b"a file that was here before\n"


@contextlib.contextmanager
def _unwritable_dir(kind: str, tmp_path: Path) -> Iterator[Path]:
    if kind == "under-a-file":
        blocker = tmp_path / "blocker"
        blocker.write_bytes(BLOCKER_BYTES)
        yield blocker / "out"
        assert blocker.read_bytes() == BLOCKER_BYTES
        return
    mount = tmp_path / "ro"
    mount.mkdir()
    made = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(mount)],
        capture_output=True,
        check=False,
    )
    if made.returncode != 0:
        pytest.skip(f"cannot mount a read-only tmpfs here: {made.stderr.decode().strip()}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", str(mount)], check=False)


def _commands(out: Path) -> dict[str, tuple[list[str], str]]:
    """Each command writing into ``out``, and the start of its error line."""
    router = f"tcp/127.0.0.1:{free_tcp_port()}"
    dead = f"tcp/127.0.0.1:{free_tcp_port()}"
    dir_error = f"cannot write to the output directory {out}: "
    return {
        "record": (
            ["record", "-o", str(out / "r.mcap"), "--connect", dead],
            f"birdie record: error: cannot write {out / 'r.mcap'}: ",
        ),
        "rally": (
            ["rally", "--serves", "1", "--router", router, "--out", str(out)],
            f"birdie rally: error: {dir_error}",
        ),
        "learn": (
            ["learn", "--iterations", "1", "--rollouts-per-iteration", "2", "--out", str(out)],
            f"birdie learn: error: {dir_error}",
        ),
        "compare": (
            ["compare", "default", "--serves", "2", "--out", str(out)],
            f"birdie compare: {dir_error}",
        ),
    }


@pytest.mark.parametrize("kind", ["under-a-file", "read-only-mount"])
@pytest.mark.parametrize("command", ["record", "rally", "learn", "compare"])
def test_an_unwritable_output_directory_is_one_line_before_any_work(
    command: str, kind: str, tmp_path: Path
) -> None:
    """``-o``/``--out`` in a directory that cannot be written: the command exits non-zero
    at once with one line naming the path and the reason; what was there is untouched."""
    with _unwritable_dir(kind, tmp_path) as out:
        argv, start = _commands(out)[command]
        result = run_birdie(*argv, timeout=60)
    assert result.returncode != 0, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert lines[0].startswith(start), lines[0]
    reason = "Not a directory" if kind == "under-a-file" else "Read-only file system"
    assert reason in lines[0], lines[0]


def test_a_node_stopped_while_importing_exits_quietly(tmp_path: Path) -> None:
    """The launch stops while the rig node is still starting Python or importing MuJoCo
    (before it is ready): it exits quietly on SIGINT, with no KeyboardInterrupt traceback
    in the launch output, at each of several moments of its start-up."""
    launch = tmp_path / "slow.toml"
    launch.write_text('[launch]\nname = "slow"\n\n[[node]]\nname = "rig"\nbirdie = ["simrig"]\n')
    for delay in ("0.05", "0.3", "0.8"):
        router = f"tcp/127.0.0.1:{free_tcp_port()}"
        result = run_birdie(
            "launch", str(launch), "--router", router, "--duration", delay, timeout=60
        )
        output = result.stdout + result.stderr
        assert result.returncode == 0, output
        assert "rig: stopped" in output and "ready after" not in output, output
        for word in ("Traceback", "KeyboardInterrupt", "Error"):
            assert word not in output, output


def test_a_launch_file_naming_a_node_twice_is_one_line_and_starts_nothing(
    tmp_path: Path,
) -> None:
    """Two [[node]] tables with the same name: ``birdie launch`` exits 1 with one line
    naming the file, the second node and the field, before any process starts."""
    launch = tmp_path / "twice.toml"
    node = '[[node]]\nname = "talker"\nbirdie = ["demo-talker"]\n\n'
    launch.write_text('[launch]\nname = "twice"\n\n' + node + node)
    router = f"tcp/127.0.0.1:{free_tcp_port()}"
    result = run_birdie("launch", str(launch), "--router", router, timeout=30)
    assert result.returncode == 1
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert lines[0].startswith(f"birdie launch: error: {launch}"), lines[0]
    assert "#2 'talker': `name` duplicates the name of an earlier node" in lines[0]
    assert "started pid" not in result.stdout
