"""The supervisor: starts a launch's nodes in order, watches them, restarts them, stops them.

Start: nodes are spawned one after another in the launch's start order (topological in
``after``, stable on file order); a node is spawned once every node it names in ``after``
is ready (or has finished successfully). Ready means its liveliness token appeared after it
was spawned (``ready = "liveliness"``) or simply that it was spawned (``"started"``); a
start that is not ready within ``readiness_timeout_s`` is stopped and counts as a failure.

Watch: an exit is a failure when its code is non-zero or a signal killed it. The restart
policy decides what follows: ``never``; ``on-failure``; ``always`` (any exit) — at most
``max_restarts`` restarts over the launch, the k-th after ``min(backoff_initial_s *
2**(k-1), backoff_max_s)`` seconds. A node that fails for good is ``failed``; if it is
``required``, the whole graph is stopped and the launch exits 1. Nodes that wait on a
failed node are failed too. Restarting a node does not restart its dependents.

Stop (a signal to the launcher, ``--duration``, a required failure, or every node done):
nodes are stopped one at a time in reverse start order, each with SIGINT, then SIGTERM,
then SIGKILL to its process group, waiting ``stop_signal_timeout_s`` after each. A stop
request arriving while the graph is already stopping skips straight to SIGKILL.

Every child is spawned from the thread that calls :meth:`Supervisor.run` (see
:mod:`birdie.launch.process` for why that matters to the death signal).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import threading
import time

import zenoh

from birdie.bus.node import NAME_ENV, PARAMS_ENV
from birdie.bus.session import ROUTER_ENV
from birdie.launch.cpu_latency import cpu_latency_request
from birdie.launch.liveliness import LivelinessWatch
from birdie.launch.output import OutputMux
from birdie.launch.process import NORMAL, NodeProcess, describe_exit, granted_scheduling
from birdie.launch.rundir import RunDir
from birdie.launch.spec import LaunchSpec, NodeSpec
from birdie.launch.states import FINAL_STATES, LaunchResult, NodeReport, NodeState

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGKILL)
EXIT_OK = 0
EXIT_REQUIRED_FAILED = 1


class _Node:
    """The supervisor's mutable record of one node."""

    def __init__(self, spec: NodeSpec) -> None:
        self.spec = spec
        self.state = NodeState.PENDING
        self.process: NodeProcess | None = None
        self.pid: int | None = None
        self.started_at: float | None = None
        self.restarts = 0
        self.exit_code: int | None = None
        self.reason = ""
        self.restart_at = 0.0
        self.ready_deadline = 0.0
        self.stop_phase = 0
        self.stop_deadline = 0.0
        self.stop_is_failure = False
        self.token_seen = False
        self.scheduling = "normal"


class Supervisor:
    """Runs one launch in the calling thread until it is stopped.

    spec: the validated launch.
    session: the Zenoh session the readiness check watches liveliness tokens through.
    router: the endpoint nodes connect to (their ``$BIRDIE_ZENOH_ROUTER``).
    output: where the prefixed output of the graph goes.
    run_dir: when given, ``supervisor.pid``, ``state.json`` and ``logs/`` are kept there.
    duration_s: stop the graph after this long [s]; None runs until stopped.
    poll_s: the supervision loop's period [s].
    """

    def __init__(
        self,
        spec: LaunchSpec,
        *,
        session: zenoh.Session,
        router: str,
        output: OutputMux | None = None,
        run_dir: RunDir | None = None,
        duration_s: float | None = None,
        poll_s: float = 0.02,
    ) -> None:
        self.spec = spec
        self.session = session
        self.router = router
        self.output = output or OutputMux()
        self.run_dir = run_dir
        self.duration_s = duration_s
        self.poll_s = poll_s
        self._nodes = {n.name: _Node(n) for n in spec.nodes}
        self._order = [self._nodes[n.name] for n in spec.nodes]
        self._next = 0
        self._start_sequence: list[str] = []
        self._stop_sequence: list[str] = []
        self._pumps: list[threading.Thread] = []
        self._stop_requests: list[str] = []
        self._failed_required: list[str] = []
        self._phase = "starting"
        self._stopping = False
        self._requests_before_shutdown = 0
        self._watch: LivelinessWatch | None = None
        self._last_state_write = 0.0
        self._dirty = False
        self.cpu_latency = "not requested"

    def request_stop(self, reason: str = "stop requested") -> None:
        """Ask the graph to stop in order; a request while it is stopping hurries to SIGKILL.

        Safe to call from a signal handler or another thread.
        """
        self._stop_requests.append(reason)

    def run(self) -> LaunchResult:
        """Start the graph, supervise it until it must stop, stop it; return the outcome."""
        began = time.monotonic()
        if self.run_dir is not None:
            self.run_dir.write_pid(os.getpid())
        with (
            cpu_latency_request(self.spec.cpu_dma_latency_us) as self.cpu_latency,
            LivelinessWatch(self.session) as watch,
        ):
            if self.spec.cpu_dma_latency_us is not None:
                self.output.launcher(f"cpu wake-up latency request: {self.cpu_latency}")
            self._watch = watch
            self._write_state(force=True)
            try:
                reason = self._supervise(began)
                self.output.launcher(f"stopping ({reason})")
                self._shutdown()
            except BaseException:
                self._kill_everything()
                raise
            self._phase = "stopped"
            result = self._result(reason)
            self._write_state(force=True, exit_code=result.exit_code)
        for pump in self._pumps:
            pump.join(timeout=2.0)
        self.output.launcher(
            f"stopped in order {', '.join(result.stop_sequence) or '-'}; exit {result.exit_code}"
        )
        return result

    def reports(self) -> tuple[NodeReport, ...]:
        """Every node's current state, in start order."""
        return tuple(self._report(node) for node in self._order)

    def _supervise(self, began: float) -> str:
        while True:
            now = time.monotonic()
            if self._stop_requests:
                return self._stop_requests[0]
            if self.duration_s is not None and now - began >= self.duration_s:
                return f"duration {self.duration_s:g} s elapsed"
            for node in self._order:
                self._reap(node, now)
                self._check_readiness(node, now)
                self._advance_stop(node, now)
                if node.state == NodeState.BACKOFF and now >= node.restart_at:
                    self._spawn(node, now)
            self._spawn_pending(now)
            if self._failed_required:
                return f"required node {self._failed_required[0]} failed"
            if self._next == len(self._order) and all(n.state in FINAL_STATES for n in self._order):
                return "every node finished"
            if (
                self._phase == "starting"
                and self._next == len(self._order)
                and not any(n.state == NodeState.STARTING for n in self._order)
            ):
                self._phase = "running"
                self.output.launcher("all nodes started")
                self._write_state(force=True)
            self._write_state()
            time.sleep(self.poll_s)

    def _spawn_pending(self, now: float) -> None:
        while self._next < len(self._order):
            node = self._order[self._next]
            deps = [self._nodes[name] for name in node.spec.after]
            broken = [d for d in deps if d.state in (NodeState.FAILED, NodeState.STOPPED)]
            if broken:
                self._next += 1
                self._finish(node, failed=True, reason=f"dependency {broken[0].spec.name} failed")
                continue
            if not all(d.state in (NodeState.READY, NodeState.EXITED) for d in deps):
                return
            self._next += 1
            self._spawn(node, now)

    def _spawn(self, node: _Node, now: float) -> None:
        spec = node.spec
        env = {
            **os.environ,
            **spec.env,
            NAME_ENV: spec.name,
            ROUTER_ENV: self.router,
            PARAMS_ENV: spec.params_json(),
            "PYTHONUNBUFFERED": "1",
        }
        if self.spec.security is not None:
            env.update(self.spec.security.security(spec.secure_identity).env())
        try:
            process = NodeProcess(spec.argv, env, spec.scheduling, hold_sigint=spec.runs_birdie_cli)
        except OSError as exc:
            self.output.launcher(f"{spec.name}: cannot start {spec.argv[0]}: {exc}")
            self._after_exit(node, failed=True, reason=f"cannot start: {exc.strerror}", now=now)
            return
        if spec.name not in self._start_sequence:
            self._start_sequence.append(spec.name)
        node.process, node.pid, node.started_at = process, process.pid, process.started_at
        node.exit_code, node.reason, node.token_seen = None, "", False
        self.output.launcher(f"{spec.name}: started pid {process.pid}: {spec.program}")
        if spec.scheduling != NORMAL:
            self._report_scheduling(node, process.pid)
        log = self.run_dir.node_log(spec.name) if self.run_dir is not None else None
        self._pumps.append(self.output.pump(spec.name, process.output, log))
        if spec.ready == "started":
            node.state = NodeState.READY
        else:
            node.state = NodeState.STARTING
            node.ready_deadline = now + spec.readiness_timeout_s
        self._dirty = True

    def _check_readiness(self, node: _Node, now: float) -> None:
        if node.process is None or self._watch is None or node.spec.ready != "liveliness":
            return
        alive = self._watch.appeared_since(node.spec.name, node.process.started_monotonic)
        if node.state == NodeState.STARTING:
            if alive:
                node.state, node.token_seen = NodeState.READY, True
                took = now - node.process.started_monotonic
                self.output.launcher(f"{node.spec.name}: ready after {took:.2f} s")
            elif now > node.ready_deadline:
                self.output.launcher(
                    f"{node.spec.name}: not ready after {node.spec.readiness_timeout_s:g} s "
                    f"(no liveliness token birdie/node/{node.spec.name}); stopping it"
                )
                self._begin_stop(node, now, failure="readiness timeout")
        elif node.state == NodeState.READY and alive != node.token_seen:
            node.token_seen = alive
            change = "regained" if alive else "lost"
            self.output.launcher(f"{node.spec.name}: {change} its liveliness token")

    def _begin_stop(self, node: _Node, now: float, *, failure: str | None = None) -> None:
        if node.process is None:
            return
        node.state = NodeState.STOPPING
        node.stop_is_failure = failure is not None
        node.reason = failure or ""
        node.stop_phase = 0
        node.process.signal_group(STOP_SIGNALS[0])
        node.stop_deadline = now + node.spec.stop_signal_timeout_s

    def _advance_stop(self, node: _Node, now: float) -> None:
        if node.state != NodeState.STOPPING or node.process is None:
            return
        hurry = (
            self._stopping
            and len(self._stop_requests) > self._requests_before_shutdown
            and node.stop_phase < len(STOP_SIGNALS) - 1
        )
        if now < node.stop_deadline and not hurry:
            return
        node.stop_phase = len(STOP_SIGNALS) - 1 if hurry else node.stop_phase + 1
        if node.stop_phase < len(STOP_SIGNALS):
            signum = STOP_SIGNALS[node.stop_phase]
            self.output.launcher(f"{node.spec.name}: still running; sending {signum.name}")
            node.process.signal_group(signum)
            node.stop_deadline = now + node.spec.stop_signal_timeout_s
            return
        # Not even SIGKILL worked (a process in uninterruptible sleep): nothing more to do.
        reason = f"pid {node.pid} survives SIGKILL (uninterruptible sleep?); abandoned"
        self.output.launcher(f"{node.spec.name}: {reason}")
        node.process = None
        self._finish(node, failed=False, reason=reason, state=NodeState.STOPPED)

    def _reap(self, node: _Node, now: float) -> None:
        if node.process is None:
            return
        code = node.process.poll()
        if code is None:
            return
        node.process, node.exit_code = None, code
        how = describe_exit(code)
        if node.state == NodeState.STOPPING and not node.stop_is_failure:
            node.state, node.reason = NodeState.STOPPED, f"stopped ({how})"
            signals = ", ".join(s.name for s in STOP_SIGNALS[: node.stop_phase + 1])
            self.output.launcher(f"{node.spec.name}: stopped ({how}) after {signals}")
            self._dirty = True
            return
        if node.stop_is_failure:
            failed, reason = True, f"{node.reason} ({how})"
        elif node.state == NodeState.STARTING:
            failed, reason = True, f"exited before it was ready ({how})"
        else:
            failed, reason = code != 0, how
        self.output.launcher(f"{node.spec.name}: {reason}")
        self._after_exit(node, failed=failed, reason=reason, now=now)

    def _report_scheduling(self, node: _Node, pid: int) -> None:
        """Say what the OS granted of the node's scheduling request, and keep it for status."""
        name, granted, refused = node.spec.name, *granted_scheduling(pid, node.spec.scheduling)
        if refused:
            node.scheduling = f"{granted or 'normal'} (refused {refused})"
            self.output.launcher(
                f"{name}: the OS refused {refused} (granted: {granted or 'nothing'}); "
                "it runs with normal scheduling there (SCHED_FIFO and negative nice values "
                "need root, CAP_SYS_NICE or an rtprio limit)"
            )
        else:
            node.scheduling = granted
            self.output.launcher(f"{name}: scheduled {granted}")

    def _after_exit(self, node: _Node, *, failed: bool, reason: str, now: float) -> None:
        spec = node.spec
        wants = spec.restart == "always" or (spec.restart == "on-failure" and failed)
        if self._stopping:
            self._finish(node, failed=False, reason=reason, state=NodeState.STOPPED)
        elif wants and node.restarts < spec.max_restarts:
            node.restarts += 1
            delay = spec.backoff_s(node.restarts)
            node.state, node.reason, node.restart_at = NodeState.BACKOFF, reason, now + delay
            self.output.launcher(
                f"{spec.name}: restart {node.restarts}/{spec.max_restarts} in {delay:.2f} s"
            )
            self._dirty = True
        else:
            if wants:
                reason += f"; no restarts left (max_restarts = {spec.max_restarts})"
            self._finish(node, failed=failed, reason=reason)

    def _finish(
        self, node: _Node, *, failed: bool, reason: str, state: NodeState | None = None
    ) -> None:
        node.state = state or (NodeState.FAILED if failed else NodeState.EXITED)
        node.reason = reason
        self._dirty = True
        if node.state == NodeState.FAILED:
            required = " (required)" if node.spec.required else ""
            self.output.launcher(f"{node.spec.name}: failed for good{required}: {reason}")
            if node.spec.required:
                self._failed_required.append(node.spec.name)

    def _shutdown(self) -> None:
        self._stopping = True
        self._requests_before_shutdown = len(self._stop_requests)
        self._phase = "stopping"
        self._write_state(force=True)
        for name in reversed(self._start_sequence):
            node = self._nodes[name]
            if node.state == NodeState.BACKOFF:
                self._finish(node, failed=False, reason=node.reason, state=NodeState.STOPPED)
                continue
            if node.process is None:
                continue
            self._stop_sequence.append(name)
            if node.state != NodeState.STOPPING:
                self._begin_stop(node, time.monotonic())
            while node.process is not None:
                now = time.monotonic()
                for other in self._order:
                    self._reap(other, now)
                self._advance_stop(node, now)
                self._write_state()
                time.sleep(self.poll_s)
        for node in self._order:
            if node.state == NodeState.PENDING:
                self._finish(node, failed=False, reason="never started", state=NodeState.STOPPED)

    def _kill_everything(self) -> None:
        """Last resort when the supervisor itself fails: SIGKILL every node's group."""
        for node in self._order:
            if node.process is not None:
                node.process.signal_group(signal.SIGKILL)
                with contextlib.suppress(subprocess.TimeoutExpired):
                    node.process.popen.wait(timeout=2.0)
                node.process = None

    def _report(self, node: _Node) -> NodeReport:
        alive = self._watch is not None and self._watch.alive(node.spec.name)
        return NodeReport(
            name=node.spec.name,
            program=node.spec.program,
            state=str(node.state),
            pid=node.pid,
            restarts=node.restarts,
            started_at=node.started_at,
            exit_code=node.exit_code,
            reason=node.reason,
            required=node.spec.required,
            liveliness=alive,
            scheduling=node.scheduling,
        )

    def _result(self, reason: str) -> LaunchResult:
        failed = tuple(self._failed_required)
        return LaunchResult(
            exit_code=EXIT_REQUIRED_FAILED if failed else EXIT_OK,
            stop_reason=reason,
            failed_required=failed,
            start_sequence=tuple(self._start_sequence),
            stop_sequence=tuple(self._stop_sequence),
            nodes=self.reports(),
        )

    def _write_state(self, *, force: bool = False, exit_code: int | None = None) -> None:
        if self.run_dir is None:
            return
        now = time.monotonic()
        if not (force or self._dirty or now - self._last_state_write > 1.0):
            return
        self._dirty, self._last_state_write = False, now
        self.run_dir.write_state(
            {
                "launch": self.spec.name,
                "file": self.spec.source,
                "router": self.router,
                "cpu_dma_latency": self.cpu_latency,
                "supervisor_pid": os.getpid(),
                "phase": self._phase,
                "exit_code": exit_code,
                "updated_at": time.time(),
                "start_order": list(self.spec.start_order),
                "start_sequence": list(self._start_sequence),
                "stop_sequence": list(self._stop_sequence),
                "stop_timeout_s": sum(
                    n.stop_signal_timeout_s * len(STOP_SIGNALS) for n in self.spec.nodes
                ),
                "nodes": [report.to_json() for report in self.reports()],
            }
        )
