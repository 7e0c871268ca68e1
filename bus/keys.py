"""Every Zenoh key expression birdie uses, all under the root ``birdie/``.

Code never spells a key as a string literal elsewhere: it calls these functions or
uses these constants, so a grep of this module is the full map of the bus.
"""

from __future__ import annotations

import re

ROOT = "birdie"
ALL = f"{ROOT}/**"

_NAME = re.compile(r"^[A-Za-z0-9_\-]+$")


def _part(kind: str, value: str) -> str:
    if not _NAME.match(value):
        raise ValueError(
            f"{kind} {value!r} is not a valid key part: use letters, digits, '_' or '-'"
        )
    return value


# --- cameras and tracker ---
def camera_image(camera_id: str) -> str:
    """RawImage frames of one camera (mono8), stamped at mid-exposure."""
    return f"{ROOT}/camera/{_part('camera id', camera_id)}/image"


def camera_calibration(camera_id: str) -> str:
    """Foxglove CameraCalibration (intrinsics and distortion) of one camera."""
    return f"{ROOT}/camera/{_part('camera id', camera_id)}/calibration"


CAMERA_IMAGES = f"{ROOT}/camera/*/image"
CAMERA_CALIBRATIONS = f"{ROOT}/camera/*/calibration"
TF = f"{ROOT}/tf"  # FrameTransforms: world -> camera extrinsics, and other static frames


def tracker_detections(camera_id: str) -> str:
    """BallDetections found in one camera's frames."""
    return f"{ROOT}/tracker/{_part('camera id', camera_id)}/detections"


TRACKER_DETECTIONS = f"{ROOT}/tracker/*/detections"
TRACKER_BALL = f"{ROOT}/tracker/ball"  # BallObservation (triangulated, world frame)
TRACKER_STATUS = f"{ROOT}/tracker/status"

# --- estimator ---
ESTIMATOR_BALL = f"{ROOT}/estimator/ball"  # BallEstimate
ESTIMATOR_INTERCEPT = f"{ROOT}/estimator/intercept"  # Intercept
ESTIMATOR_STATUS = f"{ROOT}/estimator/status"

# --- WAM driver (what every consumer uses, whatever the backend) ---
WAM_COMMAND = f"{ROOT}/wam/command"  # JointCommand in
WAM_STATE = f"{ROOT}/wam/state"  # foxglove.JointStates out
WAM_SENT = f"{ROOT}/wam/sent"  # JointCommand actually sent to the arm (after the filter)
WAM_STATUS = f"{ROOT}/wam/status"  # DriverStatus
WAM_ESTOP = f"{ROOT}/wam/estop"  # any put here latches an e-stop
WAM_RESET = f"{ROOT}/wam/reset"  # WamReset: clears an e-stop or fault (at a standstill)
WAM_LIMITS = f"{ROOT}/wam/limits"  # WamLimits: what the driver enforces (at start, 1 Hz)

# --- controller, learner ---
CONTROLLER_STATUS = f"{ROOT}/controller/status"
EPISODE = f"{ROOT}/episode"  # Episode
POLICY = f"{ROOT}/policy"  # Policy
LEARNER_STATUS = f"{ROOT}/learner/status"  # DriverStatus of the learner node

# --- sim rig (the rig's own keys: only the rig backend and the referee use them) ---
SIMRIG_CLOCK = f"{ROOT}/simrig/clock"  # Clock
SIMRIG_WAM_COMMAND = f"{ROOT}/simrig/wam/command"  # JointCommand to the simulated arm
SIMRIG_WAM_STATE = f"{ROOT}/simrig/wam/state"  # raw foxglove.JointStates of the simulated arm
SIMRIG_STATUS = f"{ROOT}/simrig/status"
SIMRIG_SCENE = f"{ROOT}/simrig/scene"  # foxglove.SceneUpdate for Foxglove's 3D panel
SIMRIG_TRUTH = f"{ROOT}/simrig/truth/**"
SIMRIG_TRUTH_SHUTTLE = f"{ROOT}/simrig/truth/shuttle"  # ShuttleTruth
SIMRIG_TRUTH_RACKET = f"{ROOT}/simrig/truth/racket"  # RacketTruth
SIMRIG_TRUTH_HIT = f"{ROOT}/simrig/truth/hit"  # HitEvent
SIMRIG_TRUTH_SERVE = f"{ROOT}/simrig/truth/serve"  # ServeStart
SIMRIG_TRUTH_OUTCOME = f"{ROOT}/simrig/truth/outcome"  # ServeOutcome


# --- lockstep barrier ---
def lockstep_ack(participant: str) -> str:
    """LockstepAck of one participant of the rig's barrier."""
    return f"{ROOT}/lockstep/ack/{_part('participant', participant)}"


LOCKSTEP_ACKS = f"{ROOT}/lockstep/ack/*"


def check_participants(*, participant: str, upstream: str = "") -> None:
    """Validate a lockstep participant name and its optional upstream ("" = none).

    Raises ValueError naming the field (`participant` or `upstream`) that is not a key part.
    """
    for field, value in (("participant", participant), ("upstream", upstream)):
        if value or field == "participant":
            try:
                lockstep_ack(value)
            except ValueError as exc:
                raise ValueError(f"`{field}`: {exc}") from exc


# --- node health ---
def node_liveliness(node: str) -> str:
    """Liveliness token key of a node (declared while its process is up)."""
    return f"{ROOT}/node/{_part('node name', node)}"


def node_heartbeat(node: str) -> str:
    """Heartbeat messages of a node."""
    return f"{ROOT}/heartbeat/{_part('node name', node)}"


NODES_LIVELINESS = f"{ROOT}/node/*"
HEARTBEATS = f"{ROOT}/heartbeat/*"
LOG = f"{ROOT}/log"  # foxglove.Log


def node_name_from_liveliness(key: str) -> str:
    """The node name of a liveliness key (inverse of :func:`node_liveliness`)."""
    prefix = f"{ROOT}/node/"
    if not key.startswith(prefix):
        raise ValueError(f"{key!r} is not a node liveliness key ({prefix}<name>)")
    return key[len(prefix) :]
