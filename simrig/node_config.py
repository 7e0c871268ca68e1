"""Configuration of the rig node: what ``birdie simrig`` reads from its parameters and flags.

:class:`SimRigNodeConfig` is a frozen dataclass checked at construction (every message names
the field and the allowed range); :meth:`SimRigNodeConfig.from_params` builds it from the
launch file's ``params`` table (or ``--params-json``), including the nested physics
(``rig``: any :class:`~birdie.simrig.config.RigConfig` field, with ``arm``, ``shuttle`` and
``serve`` sub-tables), the camera set (``camera``: keyword arguments of
:func:`~birdie.simrig.camera_config.default_camera_set`) and per-camera overrides
(``camera_overrides``: one table of :class:`~birdie.simrig.camera_config.CameraConfig`
fields per camera, in order). The cameras are built here, so a camera that does not see the
court fails at start, before any process waits on the rig.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from birdie.bus import keys
from birdie.bus.params import build_config, merged_params
from birdie.simrig.camera_config import (
    CameraSetConfig,
    DistractorConfig,
    default_camera_set,
)
from birdie.simrig.camera_defects import apply_profile
from birdie.simrig.config import SERVE_MODES, RigConfig
from birdie.simrig.errors import SimRigConfigError

#: Camera-set keyword arguments accepted in the ``camera`` parameter table.
CAMERA_SET_PARAMS = (
    "count",
    "width",
    "height",
    "exposure_s",
    "noise_sigma",
    "drop_probability",
    "profile",
)

#: Parameters that make the camera set (the ``cameras`` field) rather than set a field.
CAMERA_PARAMS = ("camera_rate_hz", "cameras_enabled", "camera", "camera_overrides")


@dataclass(frozen=True, kw_only=True)
class SimRigNodeConfig:
    """Settings of the rig node.

    rig: the physics (its ``seed`` and ``serve.mode`` are the node's ``--seed`` and
        ``--serve-mode``). cameras: the camera set, or None to run physics and truth only.
    lockstep: advance a tick only when every participant acknowledged it (else real time).
    participants: lockstep participant names (key-safe, distinct), e.g. tracker, estimator, wam.
    command_participant: the participant that commands the arm (the WAM driver's rig
        backend). When it is a participant, each tick k needs its command stamped with
        Clock(k).stamp_ns before tick k+1 is stepped (see :mod:`birdie.simrig.lockstep`).
    serves: number of serves before the node exits 0 (0: serve forever).
    serve_interval_s: sim time between serve launches [s], > 0 (a serve still in flight
        delays the next until it lands). first_serve_s: sim time of the first launch [s], >= 0.
    truth_hz: ShuttleTruth / RacketTruth rate [Hz], > 0 (default: the camera rate).
    scene_hz: SceneUpdate rate [Hz], >= 0 (0: none).
    status_hz: DriverStatus rate [Hz], > 0 (wall clock).
    latch_period_s: calibrations, transforms and the static scene are re-sent this often
        [s of sim time], > 0, so late joiners and recorders get them.
    ack_timeout_s: a participant silent this long on a tick [s] is a fault, > 0.
    start_timeout_s: how long tick 0 waits for every participant to join [s], > 0.
    stop_on_missed_ack: a missed acknowledgement ends the run with exit status 3 (else the
        rig reports it and keeps waiting for the same tick: a tick is never skipped).
    max_lag_s: in real time, a lag behind the wall clock beyond this [s] (> 0) is reported
        as a fault and the sim clock is re-anchored (stamps jump forward by the lag).
    max_catchup_ticks: ticks run back to back in one wake-up to catch up, >= 1.
    spin_s: busy-wait margin before each real-time deadline [s], >= 0 (0 saves CPU).
    fault_hold_s: a fault stays in the status this long after it last happened [s], > 0.
    """

    rig: RigConfig = field(default_factory=RigConfig)
    cameras: CameraSetConfig | None = None
    lockstep: bool = False
    participants: tuple[str, ...] = ()
    command_participant: str = "wam"
    serves: int = 0
    serve_interval_s: float = 4.0
    first_serve_s: float = 1.0
    truth_hz: float = 200.0
    scene_hz: float = 50.0
    status_hz: float = 2.0
    latch_period_s: float = 1.0
    ack_timeout_s: float = 2.0
    start_timeout_s: float = 30.0
    stop_on_missed_ack: bool = True
    max_lag_s: float = 0.25
    max_catchup_ticks: int = 25
    spin_s: float = 0.0
    fault_hold_s: float = 2.0

    def __post_init__(self) -> None:
        if not isinstance(self.rig, RigConfig):
            raise SimRigConfigError(f"`rig` must be a RigConfig, got {type(self.rig).__name__}")
        if self.cameras is not None and not isinstance(self.cameras, CameraSetConfig):
            raise SimRigConfigError("`cameras` must be a CameraSetConfig or None")
        if not isinstance(self.serves, int) or isinstance(self.serves, bool) or self.serves < 0:
            raise SimRigConfigError(f"`serves` must be an integer >= 0, got {self.serves!r}")
        if len(set(self.participants)) != len(self.participants):
            raise SimRigConfigError(
                f"`participants` must be distinct, got {list(self.participants)}"
            )
        for name in self.participants:
            try:
                keys.lockstep_ack(name)
            except (ValueError, TypeError) as exc:
                raise SimRigConfigError(f"`participants`: {exc}") from exc
        if self.lockstep and not self.participants:
            raise SimRigConfigError(
                "`participants` must name at least one participant in lockstep mode "
                "(e.g. tracker,estimator,wam)"
            )
        positive = (
            "serve_interval_s", "truth_hz", "status_hz", "latch_period_s", "ack_timeout_s",
            "start_timeout_s", "max_lag_s", "fault_hold_s",
        )  # fmt: skip
        for name in positive:
            _check(name, getattr(self, name), "> 0", lambda v: v > 0)
        for name in ("first_serve_s", "scene_hz", "spin_s"):
            _check(name, getattr(self, name), ">= 0", lambda v: v >= 0)
        if not isinstance(self.max_catchup_ticks, int) or self.max_catchup_ticks < 1:
            raise SimRigConfigError(
                f"`max_catchup_ticks` must be an integer >= 1, got {self.max_catchup_ticks!r}"
            )

    @property
    def period_ns(self) -> int:
        """The control tick [ns]: one Clock message, one JointStates, one command applied."""
        return round(self.rig.control_period * 1e9)

    @classmethod
    def from_params(
        cls, params: Mapping[str, Any], overrides: Mapping[str, Any] | None = None
    ) -> SimRigNodeConfig:
        """Settings from node parameters, then ``overrides`` (the command-line flags).

        Flat parameters: every field above except ``rig`` and ``cameras``, plus ``seed``,
        ``serve_mode`` ("random" | "fixed"), ``camera_rate_hz`` [Hz], ``cameras_enabled``.
        Tables: ``rig``, ``camera``, ``camera_overrides`` (see the module docstring).
        Unknown names raise :class:`SimRigConfigError` listing the known ones.
        """
        merged = merged_params(params, overrides)
        rate = merged.get("camera_rate_hz", 200.0)
        _check("camera_rate_hz", rate, "> 0", lambda v: v > 0)
        config = build_config(
            cls,
            {"truth_hz": float(rate), **merged},
            error=SimRigConfigError,
            what="simrig",
            flat={"seed": "rig.seed", "serve_mode": "rig.serve.mode"},
            exclude=("cameras",),
            convert={"participants": participant_names, "serve_mode": _serve_mode},
            others=CAMERA_PARAMS,
        )
        if not merged.get("cameras_enabled", True):
            return config
        cameras = camera_set(rate, merged.get("camera", {}), merged.get("camera_overrides", ()))
        return dataclasses.replace(config, cameras=cameras)


def _serve_mode(mode: Any) -> str:
    if mode not in SERVE_MODES:
        raise SimRigConfigError(f"`serve_mode` must be one of {SERVE_MODES}, got {mode!r}")
    return mode


def participant_names(value: str | Sequence[str]) -> tuple[str, ...]:
    """Participant names from "a,b,c" or a list; empty entries are ignored."""
    items = value.split(",") if isinstance(value, str) else list(value)
    return tuple(str(item).strip() for item in items if str(item).strip())


def camera_set(
    rate_hz: float, options: Mapping[str, Any], overrides: Sequence[Mapping[str, Any]]
) -> CameraSetConfig:
    """The default camera set at ``rate_hz`` [Hz] with ``options`` (``profile``: "ideal",
    the default, or "realistic", see :mod:`birdie.simrig.camera_defects`) and per-camera
    ``overrides`` (applied after the profile).

    Raises :class:`SimRigConfigError` (a CameraConfigError) naming the field, including a
    camera that does not see the watch volume between the hitting plane and the net.
    """
    unknown = sorted(set(options) - set(CAMERA_SET_PARAMS))
    if unknown:
        raise SimRigConfigError(
            f"unknown `camera` parameter(s) {unknown}; known: {list(CAMERA_SET_PARAMS)}"
        )
    options = dict(options)
    profile = options.pop("profile", "ideal")
    base = apply_profile(default_camera_set(rate_hz=float(rate_hz), **options), profile)
    if not overrides:
        return base
    if not isinstance(overrides, Sequence) or len(overrides) > len(base.cameras):
        raise SimRigConfigError(
            f"`camera_overrides` must be a list of at most {len(base.cameras)} tables (one per camera)"
        )
    cameras = list(base.cameras)
    for index, table in enumerate(overrides):
        where = f"camera_overrides[{index}]"
        cameras[index] = build_config(
            type(cameras[index]),
            table,
            error=SimRigConfigError,
            what=where,
            convert={"distractor": functools.partial(_distractor, where=f"{where}.distractor")},
            base=cameras[index],
        )
    return dataclasses.replace(base, cameras=tuple(cameras))


def _distractor(value: Any, where: str) -> Any:
    """A distractor table built from DistractorConfig's defaults (None stays None)."""
    if not isinstance(value, Mapping):
        return value
    return build_config(DistractorConfig, value, error=SimRigConfigError, what=where)


def _check(name: str, value: Any, allowed: str, ok: Any) -> None:
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = math.nan
    if isinstance(value, bool) or not (math.isfinite(number) and ok(number)):
        raise SimRigConfigError(f"`{name}` must be finite and {allowed}, got {value!r}")
