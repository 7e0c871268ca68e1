"""The estimator without the bus: BallObservation in, BallEstimate and Intercept out.

`Estimator` joins the tracker and the hitting-plane predictor and speaks protobuf, so the
node (estimation/node.py), the evaluation and tests drive exactly the same code. A LOST
track (briefly unobserved, e.g. occluded by the racket) still gets a prediction from its
last estimate; a tentative one does not.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from birdie.bus.params import build_config
from birdie.bus.schemas import birdie_pb2
from birdie.estimation import compiled
from birdie.estimation.ekf import EkfConfig
from birdie.estimation.errors import ConfigError, EstimationError
from birdie.estimation.flight import FlightModel
from birdie.estimation.intercept import InterceptConfig, InterceptPredictor
from birdie.estimation.noise import ProcessNoise
from birdie.estimation.observation import Observation
from birdie.estimation.track import Association, TrackManager, TrackState
from birdie.estimation.track_config import TrackConfig

#: Fields the estimator fills in itself (from its `noise`): not parameters.
FILLED_IN = ("ekf.process_noise", "intercept.process_noise")


@dataclass(frozen=True, kw_only=True)
class EstimatorConfig:
    """Everything the estimator is configured with.

    flight: the flight model (gravity, prior drag length); noise: process noise shared by
    the EKF and the predictor; ekf, track, intercept: their tuning (their own process_noise
    is replaced by `noise`); observation_std_m: per-axis std [m] for observations that come
    without a covariance (None: such observations are rejected as malformed).
    """

    flight: FlightModel = field(default_factory=FlightModel)
    noise: ProcessNoise = field(default_factory=ProcessNoise)
    ekf: EkfConfig = field(default_factory=EkfConfig)
    track: TrackConfig = field(default_factory=TrackConfig)
    intercept: InterceptConfig = field(default_factory=InterceptConfig)
    observation_std_m: float | None = None

    def __post_init__(self) -> None:
        if self.observation_std_m is not None and not 0.0 < self.observation_std_m < 1.0:
            raise ConfigError(
                f"EstimatorConfig.observation_std_m must be in (0, 1) m or None, got {self.observation_std_m}"
            )
        object.__setattr__(self, "ekf", dataclasses.replace(self.ekf, process_noise=self.noise))
        object.__setattr__(
            self, "intercept", dataclasses.replace(self.intercept, process_noise=self.noise)
        )

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> EstimatorConfig:
        """From nested parameters {"flight": {...}, "noise": {...}, "ekf": {...}, "track":
        {...}, "intercept": {...}, "observation_std_m": x}; unknown names raise ConfigError."""
        return build_config(
            cls,
            params,
            error=ConfigError,
            what="estimator",
            exclude=FILLED_IN,
            convert=PARAM_CONVERSIONS,
        )


def _optional_float(value: Any) -> float | None:
    return None if value is None else float(value)


#: How the estimator's parameters are read before they reach their fields.
PARAM_CONVERSIONS = {"observation_std_m": _optional_float}


class EstimatorOutput(NamedTuple):
    """What one observation (or a time step) produced."""

    association: Association | None  #: None for a time step without observation
    estimate: birdie_pb2.BallEstimate
    intercept: birdie_pb2.Intercept


class Estimator:
    """Track manager + interception predictor on protobuf messages (see the module docstring)."""

    def __init__(self, config: EstimatorConfig) -> None:
        compiled.warm_up()
        self.config = config
        self.tracker = TrackManager(model=config.flight, ekf=config.ekf, config=config.track)
        self.predictor = InterceptPredictor(config.flight, config.intercept)
        self.malformed = 0
        self.last_error = ""
        # A rejected observation leaves the fused estimate as it was: its intercept is reused
        # (a burst of distractors must not cost one prediction each).
        self._predicted_for: tuple[int, TrackState, int] | None = None
        self._prediction = birdie_pb2.Intercept()

    def observe(self, msg: birdie_pb2.BallObservation) -> EstimatorOutput | None:
        """Fuse one observation; None (counted in `malformed`) when it is not usable."""
        try:
            observation = Observation.from_msg(msg, default_std_m=self.config.observation_std_m)
        except EstimationError as error:
            self.malformed += 1
            self.last_error = f"observation at {msg.stamp_ns} ns: {error}"
            return None
        association = self.tracker.observe(observation)
        return _caused_by(
            self._output(association, observation.stamp_ns), observation.source_stamp_ns
        )

    def advance(self, stamp_ns: int) -> EstimatorOutput | None:
        """Apply the time rules (lost, dropped) at stamp_ns [ns]; the new state if they
        changed the track (its id or state), else None."""
        before = self.tracker.current_key()
        self.tracker.advance(stamp_ns)
        if self.tracker.current_key() == before:
            return None
        return _caused_by(self._output(None, stamp_ns), 0)

    def _output(self, association: Association | None, stamp_ns: int) -> EstimatorOutput:
        current = self.tracker.current()
        if current is None:
            estimate = birdie_pb2.BallEstimate(stamp_ns=stamp_ns, state=birdie_pb2.TRACK_NONE)
            intercept = birdie_pb2.Intercept(
                stamp_ns=stamp_ns,
                valid=False,
                x_hit=self.config.intercept.x_hit,
                reason="no track",
            )
            return EstimatorOutput(association, estimate, intercept)
        estimate = current.to_msg()
        key = (current.track_id, current.state, current.n_updates)
        if key == self._predicted_for:
            intercept = self._prediction
        elif current.state in (TrackState.CONFIRMED, TrackState.LOST):
            prediction = self.predictor.predict(
                current.mean, current.covariance, stamp_ns=current.stamp_ns
            )
            intercept = prediction.to_msg(
                track_id=current.track_id, source_stamp_ns=current.source_stamp_ns
            )
            self._predicted_for, self._prediction = key, intercept
        else:
            intercept = birdie_pb2.Intercept(
                stamp_ns=current.stamp_ns,
                track_id=current.track_id,
                valid=False,
                x_hit=self.config.intercept.x_hit,
                source_stamp_ns=current.source_stamp_ns,
                reason=f"track {TrackState(current.state).name.lower()}",
            )
        return EstimatorOutput(association, estimate, intercept)

    def counters(self) -> dict[str, int]:
        """Track-manager counters plus malformed observations."""
        values = self.tracker.counters.as_dict()
        values["malformed_observations"] = self.malformed
        return values


def _caused_by(output: EstimatorOutput, source_stamp_ns: int) -> EstimatorOutput:
    """The output with its intercept's ``source_stamp_ns`` set to the frame arrival that
    caused it (0 for a time step: no frame did). A rejected observation republishes the
    last prediction, and a lost track the one before it; carrying the older frame's stamp
    would count the time since then as latency."""
    if output.intercept.source_stamp_ns == source_stamp_ns:
        return output
    intercept = birdie_pb2.Intercept()
    intercept.CopyFrom(output.intercept)
    intercept.source_stamp_ns = source_stamp_ns
    return output._replace(intercept=intercept)
