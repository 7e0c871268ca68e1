"""Who puts and who reads each key under ``birdie/``: the bus, declared once.

:mod:`birdie.bus.keys` spells the keys; this module says, for each of them, the message
type, the producing and consuming nodes, the rate and the quality of service the code
sets. ``docs/messages.md`` is generated from it::

    python -m birdie.bus.registry --write docs/messages.md   # regenerate
    python -m birdie.bus.registry --check docs/messages.md   # exit 1 when stale

A per-id key (one camera, one node, one lockstep participant) is declared once as its
wildcard, e.g. ``birdie/camera/*/image``. :func:`publishers` and :func:`subscribers` take
any key expression and return the names of the processes that may put on it or read it,
which is what an access-control generator needs. Names are the default node names
(``tracker``, ``wam``, ...; a launch file may rename a node) and the tools in
:data:`TOOLS`.

Every publisher of :class:`~birdie.bus.pubsub.Publisher` is reliable; the ``qos`` column
says what else it sets: ``express`` and real-time priority on control paths, congestion
control DROP (``drop in real time``) where only the newest value matters and the rig runs
against the wall clock, a publisher cache for late subscribers.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable
from dataclasses import dataclass

import zenoh
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from google.protobuf.message import Message

from birdie.bus import keys
from birdie.bus.generated import write_or_check
from birdie.bus.schemas import birdie_pb2 as pb

# --- the processes (default node names) ---
SIMRIG = "simrig"
TRACKER = "tracker"
ESTIMATOR = "estimator"
CONTROLLER = "controller"
WAM = "wam"
LEARNER = "learner"
RECORDER = "recorder"
REPLAY = "replay"
TALKER = "talker"
LISTENER = "listener"
#: The processes that run the node runtime (:mod:`birdie.bus.node`).
NODES = (SIMRIG, TRACKER, ESTIMATOR, CONTROLLER, WAM, LEARNER, RECORDER, REPLAY, TALKER, LISTENER)

# --- tools: processes with a Zenoh session that are not nodes ---
LAUNCHER = "launcher"  # `birdie launch` / `birdie status`: readiness and liveness
RALLY = "rally"  # `birdie rally`: watches outcomes, re-homes the arm
INSPECT = "inspect"  # `birdie topic` and `birdie nodes`
OPERATOR = "operator"  # a person or a lab tool (e-stop button, reset)
FOXGLOVE = "foxglove"  # a Foxglove viewer on the bus
BENCH = "bench"  # `birdie bench` processes
TOOLS = (LAUNCHER, RALLY, INSPECT, OPERATOR, FOXGLOVE, BENCH)

PUT = "put"
LIVELINESS = "liveliness"

_CONTROL = "express, real-time priority"
_FAST_DROP = "express, real-time priority; drop in real time"


@dataclass(frozen=True, kw_only=True)
class KeyInfo:
    """One key (or per-id wildcard) of the bus.

    key: the Zenoh key expression, ``*`` standing for one id.
    message: the protobuf class of its payload; None when any payload will do (the put
        itself is the signal) or when there is none (liveliness tokens).
    producers: names of the processes that put on it (or declare the token).
    consumers: names of the processes that subscribe it (the recorder, which may record
        every key, is listed where a launch records it by default).
    rate: how often it is put: ``"500 Hz"``, ``"per serve"``, ``"on change"``, ...
    qos: what the publisher sets beyond reliable delivery ("" for the defaults).
    kind: ``"put"`` (samples) or ``"liveliness"`` (a token).
    summary: one line on what it carries.
    """

    key: str
    message: type[Message] | None
    producers: frozenset[str]
    consumers: frozenset[str]
    rate: str
    qos: str = ""
    kind: str = PUT
    summary: str = ""

    @property
    def message_name(self) -> str:
        """The full protobuf name of :attr:`message`, or a word for none."""
        if self.message is None:
            return "any payload" if self.kind == PUT else "(token)"
        return self.message.DESCRIPTOR.full_name


def _k(key: str, message: type[Message] | None, producers: Iterable[str],
       consumers: Iterable[str], rate: str, qos: str = "", summary: str = "",
       kind: str = PUT) -> KeyInfo:  # fmt: skip
    return KeyInfo(key=key, message=message, producers=frozenset(producers),
                   consumers=frozenset(consumers), rate=rate, qos=qos, kind=kind,
                   summary=summary)  # fmt: skip


_TRUTH_READERS = (CONTROLLER, RECORDER)  # the rig referee, inside the controller
_SECTIONS: tuple[tuple[str, tuple[KeyInfo, ...]], ...] = (
    ("Cameras and tracker", (
        _k(keys.CAMERA_IMAGES, RawImage, [SIMRIG], [TRACKER], "200 Hz per camera",
           "drop in real time", "mono8 frames of one camera, stamped at mid-exposure"),
        _k(keys.CAMERA_CALIBRATIONS, CameraCalibration, [SIMRIG], [TRACKER, RECORDER, FOXGLOVE],
           "1 Hz (latched)", "", "intrinsics and distortion of one camera"),
        _k(keys.TF, FrameTransforms, [SIMRIG], [TRACKER, RECORDER, FOXGLOVE], "1 Hz (latched)",
           "", "world → camera extrinsics"),
        _k(keys.TRACKER_DETECTIONS, pb.BallDetections, [TRACKER], [RECORDER],
           "per camera frame", "", "marker blobs found in one camera's frame"),
        _k(keys.TRACKER_BALL, pb.BallObservation, [TRACKER], [ESTIMATOR, CONTROLLER, RECORDER],
           "per triangulated frame", _CONTROL,
           "triangulated shuttle position, world frame (the lab referee reads it too)"),
        _k(keys.TRACKER_STATUS, pb.DriverStatus, [TRACKER], [RECORDER], "2 Hz",
           "", "tracker health and counters"),
    )),
    ("Estimator", (
        _k(keys.ESTIMATOR_BALL, pb.BallEstimate, [ESTIMATOR], [RECORDER], "per observation",
           _CONTROL, "EKF state and covariance of the shuttle"),
        _k(keys.ESTIMATOR_INTERCEPT, pb.Intercept, [ESTIMATOR], [CONTROLLER, RALLY, RECORDER],
           "per observation", _CONTROL, "predicted hitting-plane crossing (or why none)"),
        _k(keys.ESTIMATOR_STATUS, pb.DriverStatus, [ESTIMATOR], [RECORDER], "2 Hz", "",
           "estimator health and counters"),
    )),
    ("WAM driver", (
        _k(keys.WAM_COMMAND, pb.JointCommand, [CONTROLLER], [WAM, RALLY, RECORDER], "500 Hz",
           _CONTROL, "joint setpoints for the safety filter"),
        _k(keys.WAM_STATE, JointStates, [WAM], [CONTROLLER, RECORDER], "500 Hz", _FAST_DROP,
           "the backend's joint readings"),
        _k(keys.WAM_SENT, pb.JointCommand, [WAM], [RECORDER], "500 Hz", _FAST_DROP,
           "the setpoint actually sent to the arm (after the filter)"),
        _k(keys.WAM_STATUS, pb.DriverStatus, [WAM], [RALLY, RECORDER, BENCH],
           "20 Hz and on change", "", "driver state (homing, running, fault) and counters"),
        _k(keys.WAM_ESTOP, None, [OPERATOR], [WAM], "on demand", "",
           "any put latches an e-stop"),
        _k(keys.WAM_RESET, pb.WamReset, [OPERATOR, RALLY], [WAM], "on demand", "",
           "a valid WamReset clears an e-stop or fault at a standstill"),
        _k(keys.WAM_LIMITS, pb.WamLimits, [WAM], [RECORDER], "at start, 1 Hz (latched)", "",
           "the joint limits, watchdog and keep-out zones the driver enforces (for the audit)"),
    )),
    ("Controller and learner", (
        _k(keys.CONTROLLER_STATUS, pb.DriverStatus, [CONTROLLER], [RECORDER], "2 Hz", "",
           "controller health, stroke and policy counters"),
        _k(keys.EPISODE, pb.Episode, [CONTROLLER], [LEARNER, RALLY, RECORDER], "per serve",
           "publisher cache (1024)", "context, θ, reward, outcome and policy version"),
        _k(keys.POLICY, pb.Policy, [LEARNER], [CONTROLLER, RECORDER],
           "at start and per update", "publisher cache (1)", "the versioned search distribution"),
        _k(keys.LEARNER_STATUS, pb.DriverStatus, [LEARNER], [RECORDER],
           "2 Hz and per update", "", "learner counters"),
    )),
    ("Sim rig", (
        _k(keys.SIMRIG_CLOCK, pb.Clock, [SIMRIG], [TRACKER, ESTIMATOR, CONTROLLER, WAM, RECORDER],
           "500 Hz (per tick)", "",
           "the rig's tick, after everything stamped up to it (sim clock; lockstep)"),
        _k(keys.SIMRIG_WAM_COMMAND, pb.JointCommand, [WAM], [SIMRIG], "500 Hz", _FAST_DROP,
           "the rig backend's setpoint to the simulated arm"),
        _k(keys.SIMRIG_WAM_STATE, JointStates, [SIMRIG], [WAM, RECORDER], "500 Hz", _FAST_DROP,
           "raw joint readings of the simulated arm"),
        _k(keys.SIMRIG_STATUS, pb.DriverStatus, [SIMRIG], [RECORDER], "2 Hz and on fault", "",
           "rig health, serve and command counters"),
        _k(keys.SIMRIG_SCENE, SceneUpdate, [SIMRIG], [RECORDER, FOXGLOVE],
           "50 Hz, static scene 1 Hz", "", "3D scene for Foxglove"),
        _k(keys.SIMRIG_TRUTH_SHUTTLE, pb.ShuttleTruth, [SIMRIG], _TRUTH_READERS, "200 Hz", "",
           "ground-truth shuttle state"),
        _k(keys.SIMRIG_TRUTH_RACKET, pb.RacketTruth, [SIMRIG], _TRUTH_READERS, "200 Hz", "",
           "ground-truth racket pose"),
        _k(keys.SIMRIG_TRUTH_HIT, pb.HitEvent, [SIMRIG], [RECORDER], "per hit", "",
           "racket-shuttle contact"),
        _k(keys.SIMRIG_TRUTH_SERVE, pb.ServeStart, [SIMRIG], _TRUTH_READERS, "per serve", "",
           "a serve's launch"),
        _k(keys.SIMRIG_TRUTH_OUTCOME, pb.ServeOutcome, [SIMRIG], [*_TRUTH_READERS, RALLY],
           "per serve", "", "where a serve ended"),
    )),
    ("Lockstep and node health", (
        _k(keys.LOCKSTEP_ACKS, pb.LockstepAck, [TRACKER, ESTIMATOR, CONTROLLER, WAM],
           [SIMRIG, ESTIMATOR, CONTROLLER, RECORDER], "per tick (lockstep only)", _CONTROL,
           "one participant has consumed everything up to a tick; the next stage reads "
           "its upstream's"),
        _k(keys.NODES_LIVELINESS, None, NODES, [LAUNCHER, INSPECT], "while the node is up",
           "", "a node's liveliness token: it is configured and running",
           kind=LIVELINESS),
        _k(keys.HEARTBEATS, pb.Heartbeat, NODES, [INSPECT, RECORDER], "2 Hz", "",
           "a node's state and counters"),
        _k(keys.LOG, Log, [], [RECORDER, FOXGLOVE], "not published", "",
           "reserved for node logs"),
    )),
    ("Demos and benchmarks", (
        _k(f"{keys.ROOT}/demo/joint_states", JointStates, [TALKER], [LISTENER], "500 Hz", "",
           "the bus demo's sine-wave joint states"),
        _k(f"{keys.ROOT}/bench/**", None, [BENCH], [BENCH], "per benchmark", "",
           "benchmark traffic (latency pings, recorder load)"),
    )),
)  # fmt: skip

#: Every key of the bus, in the order of the document.
REGISTRY: tuple[KeyInfo, ...] = tuple(info for _, section in _SECTIONS for info in section)

#: Patterns that are subscribed but cover keys declared above (they carry no type).
SUBSCRIPTIONS: dict[str, frozenset[str]] = {
    keys.ALL: frozenset({RECORDER, INSPECT}),
    keys.SIMRIG_TRUTH: frozenset({CONTROLLER}),
}


def _intersecting(key: str) -> list[KeyInfo]:
    try:
        expr = zenoh.KeyExpr(key)
    except zenoh.ZError as exc:
        raise ValueError(f"{key!r} is not a valid key expression: {exc}") from exc
    return [info for info in REGISTRY if zenoh.KeyExpr(info.key).intersects(expr)]


def lookup(key: str) -> KeyInfo:
    """The entry that declares ``key`` (a concrete key or the entry's own wildcard).

    Raises KeyError naming the key when no entry includes it.
    """
    expr = zenoh.KeyExpr(key)
    for info in REGISTRY:
        if zenoh.KeyExpr(info.key).includes(expr):
            return info
    raise KeyError(f"{key!r} is not declared in birdie.bus.registry")


def publishers(key: str) -> set[str]:
    """Names of the processes that put on any key ``key`` intersects."""
    return {name for info in _intersecting(key) for name in info.producers}


def subscribers(key: str) -> set[str]:
    """Names of the processes that read any key ``key`` intersects."""
    return {name for info in _intersecting(key) for name in info.consumers}


def render() -> str:
    """``docs/messages.md``: every key, its type, producers, consumers, rate and QoS."""

    def names(values: frozenset[str]) -> str:
        return ", ".join(sorted(values)) or "—"

    lines = [
        "# Messages",
        "",
        "<!-- generated by `python -m birdie.bus.registry --write docs/messages.md`; "
        "edit birdie/bus/registry.py instead -->",
        "",
        "Every key under `birdie/`, from `birdie.bus.registry`. `*` stands for one id "
        "(a camera, a node, a lockstep participant). Every publisher is reliable; *QoS* "
        "says what else it sets (*drop in real time*: congestion control DROP unless the "
        "graph runs in lockstep). Rates are the defaults. Names are default node names "
        f"and the tools {', '.join(f'`{t}`' for t in TOOLS)}.",
        "",
    ]
    for title, section in _SECTIONS:
        lines += [f"## {title}", ""]
        lines += ["| key | message | producers | consumers | rate | QoS | what |"]
        lines += ["|---|---|---|---|---|---|---|"]
        for info in section:
            message = f"`{info.message_name}`" if info.message else info.message_name
            lines.append(
                f"| `{info.key}` | {message} | {names(info.producers)} | "
                f"{names(info.consumers)} | {info.rate} | {info.qos or '—'} | {info.summary} |"
            )
        lines.append("")
    lines += ["## Subscriptions that span keys", ""]
    lines += ["| pattern | subscribers |", "|---|---|"]
    lines += [f"| `{pattern}` | {names(who)} |" for pattern, who in SUBSCRIPTIONS.items()]
    lines += [
        "",
        "`birdie replay` (node `replay`) republishes a recording on its original keys, so "
        "in a replay it is the producer of whatever the recording holds.",
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Write or check the generated document; return the exit code."""
    return write_or_check("birdie.bus.registry", render, argv, what="document")


if __name__ == "__main__":
    sys.exit(main())
