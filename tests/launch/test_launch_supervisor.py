"""The supervisor against real processes: ordered start with liveliness readiness, restarts
with back-off, ordered stop with escalation, no orphans, exit codes.

Each test runs ``birdie launch`` as a real process in its own group, hosting its router on a
fresh loopback port, with ``fake_node.py`` children that log their life events (start,
token, signals, exit) with pids and wall-clock times to a shared file.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest

from birdie.launch.cpu_latency import current_limit_us
from tests.conftest import kill_group
from tests.launch.launch_testkit import (
    birdie_argv,
    fake_node,
    find,
    launch_text,
    output_of,
    pid_gone,
    read_events,
    router_endpoint,
    running_launcher,
    wait_for,
)

pytestmark = pytest.mark.integration


def _write(tmp_path: Path, nodes: list[dict], **launch: object) -> Path:
    path = tmp_path / "graph.toml"
    path.write_text(launch_text(nodes, name="t", router=router_endpoint(), **launch))
    return path


def test_start_waits_for_readiness_and_stop_is_reverse_order_with_escalation(
    tmp_path: Path,
) -> None:
    """Nodes start in topological order, each only after the nodes it names in `after` hold
    their liveliness token; every node's output reaches the launcher's stream prefixed with
    its name; at the end nodes are stopped one by one in reverse start order, a node
    ignoring SIGINT gets SIGTERM and one ignoring both gets SIGKILL, and the launch exits 0."""
    ev = tmp_path / "events"
    nodes = [
        fake_node("c", ev, after=["b"]),
        fake_node("b", ev, "--ready-delay", "0.4", after=["a"]),
        fake_node("a", ev, "--ready-delay", "1.0"),
        fake_node("deaf", ev, "--ignore-sigint", stop_signal_timeout_s=0.5),
        fake_node("stone", ev, "--ignore-sigint", "--ignore-sigterm", stop_signal_timeout_s=0.5),
    ]
    path = _write(tmp_path, nodes)
    with running_launcher(path, events=ev) as proc:
        wait_for(lambda: "all nodes started" in output_of(path), 30, "every node ready")
        os.kill(proc.pid, signal.SIGINT)
        assert proc.wait(timeout=30) == 0, output_of(path)
    events = read_events(ev)
    text = output_of(path)
    spawned = re.findall(r"\[launch\] (\w+): started pid", text)
    assert spawned == ["a", "b", "c", "deaf", "stone"], spawned
    (a_token,) = find(events, "a", "token")
    (b_start,) = find(events, "b", "start")
    (b_token,) = find(events, "b", "token")
    (c_start,) = find(events, "c", "start")
    assert b_start.t_ns > a_token.t_ns
    assert c_start.t_ns > b_token.t_ns
    assert find(events, "deaf", "signal-SIGTERM") and not find(events, "deaf", "signal-SIGINT")
    assert not [e for e in events if e.name == "stone" and e.what.startswith("signal")]
    stops = [e.name for e in events if e.what.startswith("signal")]
    assert stops == ["deaf", "c", "b", "a"], stops
    assert "[a] fake node a up" in text and "[c] fake node c up" in text
    assert "stone: still running; sending SIGKILL" in text
    assert "stopped in order stone, deaf, c, b, a" in text
    assert all(pid_gone(e.pid) for e in events)


def test_failing_node_is_restarted_with_backoff_until_max_restarts(tmp_path: Path) -> None:
    """An on-failure node exiting 1 is restarted after min(initial * 2**(k-1), max) seconds,
    exactly max_restarts times, then marked failed; not being required, the launch goes on
    and exits 0."""
    ev = tmp_path / "events"
    nodes = [
        fake_node("steady", ev),
        fake_node(
            "crashy",
            ev,
            "--exit-after",
            "0.2",
            restart="on-failure",
            max_restarts=2,
            backoff_initial_s=0.4,
            backoff_max_s=0.6,
            required=False,
        ),
    ]
    path = _write(tmp_path, nodes)
    with running_launcher(path, events=ev) as proc:
        wait_for(lambda: "no restarts left" in output_of(path), 30, "the last failure")
        os.kill(proc.pid, signal.SIGINT)
        assert proc.wait(timeout=30) == 0, output_of(path)
    events = read_events(ev)
    starts = find(events, "crashy", "start")
    exits = find(events, "crashy", "exit-1")
    assert len(starts) == 3 and len(exits) == 3, events
    for restart, expected in ((1, 0.4), (2, 0.6)):
        gap = (starts[restart].t_ns - exits[restart - 1].t_ns) / 1e9
        assert expected <= gap < expected + 2.0, (restart, gap)
    text = output_of(path)
    assert "crashy: restart 1/2 in 0.40 s" in text and "crashy: restart 2/2 in 0.60 s" in text
    assert "no restarts left (max_restarts = 2)" in text
    assert len(find(events, "steady", "start")) == 1


def test_sigkilled_node_is_restarted_and_sigint_leaves_no_process(tmp_path: Path) -> None:
    """A SIGKILLed on-failure node is started again (new pid, token again); SIGINT to the
    launcher then stops the graph, exit 0, and no node, restarted or not, and no grandchild
    is left running."""
    ev = tmp_path / "events"
    grandchild_file = tmp_path / "grandchild.pid"
    nodes = [
        fake_node("victim", ev, restart="on-failure", backoff_initial_s=0.2),
        fake_node("parent", ev, "--grandchild-pid-file", str(grandchild_file)),
    ]
    path = _write(tmp_path, nodes)
    with running_launcher(path, events=ev) as proc:
        wait_for(
            lambda: "victim: ready" in output_of(path) and "parent: ready" in output_of(path),
            20,
            "both nodes ready",
        )
        (first,) = find(read_events(ev), "victim", "start")
        os.kill(first.pid, signal.SIGKILL)
        tokens = wait_for(
            lambda: len(find(read_events(ev), "victim", "token")) == 2, 20, "victim's new token"
        )
        assert tokens
        second = find(read_events(ev), "victim", "start")[1]
        assert second.pid != first.pid
        grandchild = int(grandchild_file.read_text())
        os.kill(proc.pid, signal.SIGINT)
        assert proc.wait(timeout=20) == 0, output_of(path)
    pids = {e.pid for e in read_events(ev)} | {grandchild}
    assert wait_for(lambda: all(pid_gone(p) for p in pids), 3, "every process gone")
    assert "victim: killed by SIGKILL" in output_of(path)
    assert "victim: restart 1/3 in 0.20 s" in output_of(path)


def test_sigkilled_launcher_leaves_no_orphan(tmp_path: Path) -> None:
    """When the launcher itself is SIGKILLed, its children die too (PR_SET_PDEATHSIG) within
    a few seconds."""
    ev = tmp_path / "events"
    path = _write(tmp_path, [fake_node("one", ev), fake_node("two", ev)])
    with running_launcher(path, events=ev) as proc:
        wait_for(lambda: "all nodes started" in output_of(path), 20, "both nodes up")
        pids = [e.pid for e in read_events(ev) if e.what == "start"]
        assert len(pids) == 2 and not any(pid_gone(p) for p in pids)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=5)
        assert wait_for(lambda: all(pid_gone(p) for p in pids), 3, "children gone")


def test_required_node_failure_stops_the_graph_with_exit_1(tmp_path: Path) -> None:
    """A required node that exits non-zero with restart="never" stops the whole graph (the
    other node gets SIGINT) and the launch exits 1 before its duration."""
    ev = tmp_path / "events"
    nodes = [
        fake_node("other", ev),
        fake_node("fragile", ev, "--exit-after", "0.3", "--exit-code", "3"),
    ]
    path = _write(tmp_path, nodes)
    with running_launcher(path, "--duration", "60", events=ev) as proc:
        assert proc.wait(timeout=20) == 1, output_of(path)
    assert find(read_events(ev), "other", "signal-SIGINT")
    assert "fragile: failed for good (required): exit 3" in output_of(path)


def test_readiness_timeout_fails_the_node_and_its_dependents(tmp_path: Path) -> None:
    """A node that never declares its liveliness token is stopped after readiness_timeout_s
    and fails; a required node waiting on it in `after` is never started, and the launch
    exits 1."""
    ev = tmp_path / "events"
    nodes = [
        fake_node("mute", ev, "--no-token", readiness_timeout_s=1.0, required=False),
        fake_node("dependent", ev, after=["mute"]),
    ]
    path = _write(tmp_path, nodes)
    with running_launcher(path, "--duration", "60", events=ev) as proc:
        assert proc.wait(timeout=20) == 1, output_of(path)
    events = read_events(ev)
    assert find(events, "mute", "signal-SIGINT")
    assert not find(events, "dependent", "start")
    text = output_of(path)
    assert "mute: not ready after 1 s" in text
    assert "dependent: failed for good (required): dependency mute failed" in text


def test_started_readiness_for_a_plain_program(tmp_path: Path) -> None:
    """A non-birdie program with ready="started" needs no token; it gets its name, the
    router, its params as JSON, unbuffered Python and its own env; its output (stdout and
    stderr) is prefixed; its successful exit leaves it "exited" without failing the launch."""
    script = (
        'echo "$BIRDIE_NODE_NAME|$BIRDIE_ZENOH_ROUTER|$BIRDIE_NODE_PARAMS|'
        '$PYTHONUNBUFFERED|$GREETING"; echo oops >&2'
    )
    node = {
        "name": "hello",
        "command": ["sh", "-c", script.replace("$", "$$")],
        "ready": "started",
        "env": {"GREETING": "hi"},
        "params": {"gain": 2.5},
    }
    path = tmp_path / "graph.toml"
    endpoint = router_endpoint()
    path.write_text(launch_text([node], name="t", router=endpoint))
    with running_launcher(path, "--duration", "20") as proc:
        assert proc.wait(timeout=20) == 0, output_of(path)
    text = output_of(path)
    assert f'[hello] hello|{endpoint}|{{"gain": 2.5}}|1|hi' in text
    assert "[hello] oops" in text
    assert "stopping (every node finished)" in text


def test_second_stop_request_skips_to_sigkill(tmp_path: Path) -> None:
    """While the launcher waits out a 10 s SIGINT timeout on a node that ignores SIGINT and
    SIGTERM, a second SIGINT makes it send SIGKILL at once: the launch ends within seconds."""
    ev = tmp_path / "events"
    nodes = [
        fake_node("stone", ev, "--ignore-sigint", "--ignore-sigterm", stop_signal_timeout_s=10.0)
    ]
    path = _write(tmp_path, nodes)
    with running_launcher(path, events=ev) as proc:
        wait_for(lambda: find(read_events(ev), "stone", "token"), 20, "stone's token")
        os.kill(proc.pid, signal.SIGINT)
        wait_for(lambda: "stopping (SIGINT received)" in output_of(path), 5, "the stop")
        began = time.monotonic()
        os.kill(proc.pid, signal.SIGINT)
        assert proc.wait(timeout=8) == 0, output_of(path)
        assert time.monotonic() - began < 3.0
    assert "stone: still running; sending SIGKILL" in output_of(path)
    assert all(pid_gone(e.pid) for e in read_events(ev))


def test_external_router_is_used_not_hosted(tmp_path: Path) -> None:
    """With host_router = false the launcher connects to the router already on `router`
    (here `birdie router`, which holds the port, so hosting there would fail), readiness
    works through it, and --duration ends the launch with exit 0."""
    ev = tmp_path / "events"
    endpoint = router_endpoint()
    path = tmp_path / "graph.toml"
    path.write_text(launch_text([fake_node("n", ev)], name="t", router=endpoint, host_router=False))
    router = subprocess.Popen(
        birdie_argv("router", "--listen", endpoint),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        with running_launcher(path, "--duration", "4", events=ev) as proc:
            assert proc.wait(timeout=30) == 0, output_of(path)
        assert f"router {endpoint} (external)" in output_of(path)
        assert "n: ready after" in output_of(path)
    finally:
        kill_group(router)


def _fifo_allowed() -> bool:
    """Whether this machine lets us put a child under SCHED_FIFO (root or an rtprio limit)."""
    probe = subprocess.Popen(["sleep", "5"], start_new_session=True)
    try:
        os.sched_setscheduler(probe.pid, os.SCHED_FIFO, os.sched_param(1))
        return True
    except OSError:
        return False
    finally:
        kill_group(probe)


_SCHEDULING_PROBE = """
import os, threading
seen = {}
def later():
    seen["thread"] = os.sched_getscheduler(0)
thread = threading.Thread(target=later)
thread.start()
thread.join()
print("sched", os.sched_getscheduler(0), os.sched_getparam(0).sched_priority,
      os.getpriority(os.PRIO_PROCESS, 0), seen["thread"], flush=True)
"""


def test_realtime_priority_and_nice_apply_to_the_whole_process(tmp_path: Path) -> None:
    """`realtime_priority` and `nice` are set before the program runs, so a thread it starts
    inherits them; the launcher says what was granted, or that the OS refused."""
    node = {
        "name": "rt",
        "command": ["${PYTHON}", "-c", _SCHEDULING_PROBE],
        "ready": "started",
        "realtime_priority": 3,
        "nice": 4,
    }
    path = _write(tmp_path, [node])
    with running_launcher(path, "--duration", "20") as proc:
        assert proc.wait(timeout=20) == 0, output_of(path)
    text = output_of(path)
    if _fifo_allowed():
        assert "[launch] rt: scheduled SCHED_FIFO:3, nice:4" in text, text
        assert f"[rt] sched {os.SCHED_FIFO} 3 4 {os.SCHED_FIFO}" in text, text
    else:
        assert "[launch] rt: the OS refused SCHED_FIFO:3 (granted: nice:4)" in text, text
        assert f"[rt] sched {os.SCHED_OTHER} 0 4 {os.SCHED_OTHER}" in text, text


_LATENCY_PROBE = """
import struct
try:
    with open("/dev/cpu_dma_latency", "rb") as device:
        print("limit", struct.unpack("i", device.read(4))[0], flush=True)
except OSError as exc:
    print("unreadable", exc.strerror, flush=True)
"""


def test_cpu_wake_up_latency_request_is_held_while_the_graph_runs(tmp_path: Path) -> None:
    """`cpu_dma_latency_us` is requested before the first node starts and withdrawn when
    the launch ends; the launcher says what was granted, or that the kernel refused."""
    node = {"name": "probe", "command": ["${PYTHON}", "-c", _LATENCY_PROBE], "ready": "started"}
    path = _write(tmp_path, [node], cpu_dma_latency_us=3)
    before = current_limit_us()
    with running_launcher(path, "--duration", "20") as proc:
        assert proc.wait(timeout=20) == 0, output_of(path)
    text = output_of(path)
    if before is None:
        assert "[launch] cpu wake-up latency request: refused (" in text, text
        return
    match = re.search(r"\[launch\] cpu wake-up latency request: 3 us \(limit (\d+) us\)", text)
    assert match is not None and int(match.group(1)) <= 3, text
    seen = re.search(r"\[probe\] limit (\d+)", text)
    assert seen is not None and int(seen.group(1)) <= 3, text
    assert current_limit_us() == before
