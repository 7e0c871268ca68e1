from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class TrackState(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    TRACK_NONE: _ClassVar[TrackState]
    TRACK_TENTATIVE: _ClassVar[TrackState]
    TRACK_CONFIRMED: _ClassVar[TrackState]
    TRACK_LOST: _ClassVar[TrackState]

class DriverState(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    DRIVER_DISABLED: _ClassVar[DriverState]
    DRIVER_HOMING: _ClassVar[DriverState]
    DRIVER_READY: _ClassVar[DriverState]
    DRIVER_STREAMING: _ClassVar[DriverState]
    DRIVER_HOLD: _ClassVar[DriverState]
    DRIVER_FAULT: _ClassVar[DriverState]
    DRIVER_RUNNING: _ClassVar[DriverState]

class Outcome(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    OUTCOME_UNKNOWN: _ClassVar[Outcome]
    OUTCOME_MISSED: _ClassVar[Outcome]
    OUTCOME_HIT_NOT_RETURNED: _ClassVar[Outcome]
    OUTCOME_RETURNED: _ClassVar[Outcome]
    OUTCOME_IN_TARGET: _ClassVar[Outcome]
TRACK_NONE: TrackState
TRACK_TENTATIVE: TrackState
TRACK_CONFIRMED: TrackState
TRACK_LOST: TrackState
DRIVER_DISABLED: DriverState
DRIVER_HOMING: DriverState
DRIVER_READY: DriverState
DRIVER_STREAMING: DriverState
DRIVER_HOLD: DriverState
DRIVER_FAULT: DriverState
DRIVER_RUNNING: DriverState
OUTCOME_UNKNOWN: Outcome
OUTCOME_MISSED: Outcome
OUTCOME_HIT_NOT_RETURNED: Outcome
OUTCOME_RETURNED: Outcome
OUTCOME_IN_TARGET: Outcome

class Vec3(_message.Message):
    __slots__ = ("x", "y", "z")
    X_FIELD_NUMBER: _ClassVar[int]
    Y_FIELD_NUMBER: _ClassVar[int]
    Z_FIELD_NUMBER: _ClassVar[int]
    x: float
    y: float
    z: float
    def __init__(self, x: _Optional[float] = ..., y: _Optional[float] = ..., z: _Optional[float] = ...) -> None: ...

class Detection2D(_message.Message):
    __slots__ = ("u", "v", "area_px", "circularity", "score")
    U_FIELD_NUMBER: _ClassVar[int]
    V_FIELD_NUMBER: _ClassVar[int]
    AREA_PX_FIELD_NUMBER: _ClassVar[int]
    CIRCULARITY_FIELD_NUMBER: _ClassVar[int]
    SCORE_FIELD_NUMBER: _ClassVar[int]
    u: float
    v: float
    area_px: float
    circularity: float
    score: float
    def __init__(self, u: _Optional[float] = ..., v: _Optional[float] = ..., area_px: _Optional[float] = ..., circularity: _Optional[float] = ..., score: _Optional[float] = ...) -> None: ...

class BallDetections(_message.Message):
    __slots__ = ("camera_id", "stamp_ns", "frame_seq", "detections", "processing_ns")
    CAMERA_ID_FIELD_NUMBER: _ClassVar[int]
    STAMP_NS_FIELD_NUMBER: _ClassVar[int]
    FRAME_SEQ_FIELD_NUMBER: _ClassVar[int]
    DETECTIONS_FIELD_NUMBER: _ClassVar[int]
    PROCESSING_NS_FIELD_NUMBER: _ClassVar[int]
    camera_id: str
    stamp_ns: int
    frame_seq: int
    detections: _containers.RepeatedCompositeFieldContainer[Detection2D]
    processing_ns: float
    def __init__(self, camera_id: _Optional[str] = ..., stamp_ns: _Optional[int] = ..., frame_seq: _Optional[int] = ..., detections: _Optional[_Iterable[_Union[Detection2D, _Mapping]]] = ..., processing_ns: _Optional[float] = ...) -> None: ...

class BallObservation(_message.Message):
    __slots__ = ("stamp_ns", "position", "covariance", "reprojection_error_px", "camera_ids", "source_stamp_ns")
    STAMP_NS_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    COVARIANCE_FIELD_NUMBER: _ClassVar[int]
    REPROJECTION_ERROR_PX_FIELD_NUMBER: _ClassVar[int]
    CAMERA_IDS_FIELD_NUMBER: _ClassVar[int]
    SOURCE_STAMP_NS_FIELD_NUMBER: _ClassVar[int]
    stamp_ns: int
    position: Vec3
    covariance: _containers.RepeatedScalarFieldContainer[float]
    reprojection_error_px: float
    camera_ids: _containers.RepeatedScalarFieldContainer[str]
    source_stamp_ns: int
    def __init__(self, stamp_ns: _Optional[int] = ..., position: _Optional[_Union[Vec3, _Mapping]] = ..., covariance: _Optional[_Iterable[float]] = ..., reprojection_error_px: _Optional[float] = ..., camera_ids: _Optional[_Iterable[str]] = ..., source_stamp_ns: _Optional[int] = ...) -> None: ...

class BallEstimate(_message.Message):
    __slots__ = ("stamp_ns", "track_id", "state", "mean", "covariance", "n_updates", "n_rejected")
    STAMP_NS_FIELD_NUMBER: _ClassVar[int]
    TRACK_ID_FIELD_NUMBER: _ClassVar[int]
    STATE_FIELD_NUMBER: _ClassVar[int]
    MEAN_FIELD_NUMBER: _ClassVar[int]
    COVARIANCE_FIELD_NUMBER: _ClassVar[int]
    N_UPDATES_FIELD_NUMBER: _ClassVar[int]
    N_REJECTED_FIELD_NUMBER: _ClassVar[int]
    stamp_ns: int
    track_id: int
    state: TrackState
    mean: _containers.RepeatedScalarFieldContainer[float]
    covariance: _containers.RepeatedScalarFieldContainer[float]
    n_updates: int
    n_rejected: int
    def __init__(self, stamp_ns: _Optional[int] = ..., track_id: _Optional[int] = ..., state: _Optional[_Union[TrackState, str]] = ..., mean: _Optional[_Iterable[float]] = ..., covariance: _Optional[_Iterable[float]] = ..., n_updates: _Optional[int] = ..., n_rejected: _Optional[int] = ...) -> None: ...

class Intercept(_message.Message):
    __slots__ = ("stamp_ns", "track_id", "valid", "x_hit", "time_to_plane_s", "hit_stamp_ns", "position", "velocity", "covariance", "time_variance_s2", "source_stamp_ns", "reason")
    STAMP_NS_FIELD_NUMBER: _ClassVar[int]
    TRACK_ID_FIELD_NUMBER: _ClassVar[int]
    VALID_FIELD_NUMBER: _ClassVar[int]
    X_HIT_FIELD_NUMBER: _ClassVar[int]
    TIME_TO_PLANE_S_FIELD_NUMBER: _ClassVar[int]
    HIT_STAMP_NS_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_FIELD_NUMBER: _ClassVar[int]
    COVARIANCE_FIELD_NUMBER: _ClassVar[int]
    TIME_VARIANCE_S2_FIELD_NUMBER: _ClassVar[int]
    SOURCE_STAMP_NS_FIELD_NUMBER: _ClassVar[int]
    REASON_FIELD_NUMBER: _ClassVar[int]
    stamp_ns: int
    track_id: int
    valid: bool
    x_hit: float
    time_to_plane_s: float
    hit_stamp_ns: int
    position: Vec3
    velocity: Vec3
    covariance: _containers.RepeatedScalarFieldContainer[float]
    time_variance_s2: float
    source_stamp_ns: int
    reason: str
    def __init__(self, stamp_ns: _Optional[int] = ..., track_id: _Optional[int] = ..., valid: _Optional[bool] = ..., x_hit: _Optional[float] = ..., time_to_plane_s: _Optional[float] = ..., hit_stamp_ns: _Optional[int] = ..., position: _Optional[_Union[Vec3, _Mapping]] = ..., velocity: _Optional[_Union[Vec3, _Mapping]] = ..., covariance: _Optional[_Iterable[float]] = ..., time_variance_s2: _Optional[float] = ..., source_stamp_ns: _Optional[int] = ..., reason: _Optional[str] = ...) -> None: ...

class JointCommand(_message.Message):
    __slots__ = ("stamp_ns", "seq", "position", "velocity", "acceleration", "source_stamp_ns")
    STAMP_NS_FIELD_NUMBER: _ClassVar[int]
    SEQ_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_FIELD_NUMBER: _ClassVar[int]
    ACCELERATION_FIELD_NUMBER: _ClassVar[int]
    SOURCE_STAMP_NS_FIELD_NUMBER: _ClassVar[int]
    stamp_ns: int
    seq: int
    position: _containers.RepeatedScalarFieldContainer[float]
    velocity: _containers.RepeatedScalarFieldContainer[float]
    acceleration: _containers.RepeatedScalarFieldContainer[float]
    source_stamp_ns: int
    def __init__(self, stamp_ns: _Optional[int] = ..., seq: _Optional[int] = ..., position: _Optional[_Iterable[float]] = ..., velocity: _Optional[_Iterable[float]] = ..., acceleration: _Optional[_Iterable[float]] = ..., source_stamp_ns: _Optional[int] = ...) -> None: ...

class Counter(_message.Message):
    __slots__ = ("name", "value")
    NAME_FIELD_NUMBER: _ClassVar[int]
    VALUE_FIELD_NUMBER: _ClassVar[int]
    name: str
    value: int
    def __init__(self, name: _Optional[str] = ..., value: _Optional[int] = ...) -> None: ...

class DriverStatus(_message.Message):
    __slots__ = ("stamp_ns", "node", "state", "faults", "counters", "last_rejection_reason", "message", "realtime_granted", "realtime_denied")
    STAMP_NS_FIELD_NUMBER: _ClassVar[int]
    NODE_FIELD_NUMBER: _ClassVar[int]
    STATE_FIELD_NUMBER: _ClassVar[int]
    FAULTS_FIELD_NUMBER: _ClassVar[int]
    COUNTERS_FIELD_NUMBER: _ClassVar[int]
    LAST_REJECTION_REASON_FIELD_NUMBER: _ClassVar[int]
    MESSAGE_FIELD_NUMBER: _ClassVar[int]
    REALTIME_GRANTED_FIELD_NUMBER: _ClassVar[int]
    REALTIME_DENIED_FIELD_NUMBER: _ClassVar[int]
    stamp_ns: int
    node: str
    state: DriverState
    faults: _containers.RepeatedScalarFieldContainer[str]
    counters: _containers.RepeatedCompositeFieldContainer[Counter]
    last_rejection_reason: str
    message: str
    realtime_granted: _containers.RepeatedScalarFieldContainer[str]
    realtime_denied: _containers.RepeatedScalarFieldContainer[str]
    def __init__(self, stamp_ns: _Optional[int] = ..., node: _Optional[str] = ..., state: _Optional[_Union[DriverState, str]] = ..., faults: _Optional[_Iterable[str]] = ..., counters: _Optional[_Iterable[_Union[Counter, _Mapping]]] = ..., last_rejection_reason: _Optional[str] = ..., message: _Optional[str] = ..., realtime_granted: _Optional[_Iterable[str]] = ..., realtime_denied: _Optional[_Iterable[str]] = ...) -> None: ...

class Episode(_message.Message):
    __slots__ = ("stamp_ns", "episode_id", "serve_id", "policy_version", "context", "theta", "reward", "outcome", "min_distance_m", "racket_speed_at_hit", "landing_point", "evaluation", "hit_time_s")
    STAMP_NS_FIELD_NUMBER: _ClassVar[int]
    EPISODE_ID_FIELD_NUMBER: _ClassVar[int]
    SERVE_ID_FIELD_NUMBER: _ClassVar[int]
    POLICY_VERSION_FIELD_NUMBER: _ClassVar[int]
    CONTEXT_FIELD_NUMBER: _ClassVar[int]
    THETA_FIELD_NUMBER: _ClassVar[int]
    REWARD_FIELD_NUMBER: _ClassVar[int]
    OUTCOME_FIELD_NUMBER: _ClassVar[int]
    MIN_DISTANCE_M_FIELD_NUMBER: _ClassVar[int]
    RACKET_SPEED_AT_HIT_FIELD_NUMBER: _ClassVar[int]
    LANDING_POINT_FIELD_NUMBER: _ClassVar[int]
    EVALUATION_FIELD_NUMBER: _ClassVar[int]
    HIT_TIME_S_FIELD_NUMBER: _ClassVar[int]
    stamp_ns: int
    episode_id: int
    serve_id: int
    policy_version: int
    context: _containers.RepeatedScalarFieldContainer[float]
    theta: _containers.RepeatedScalarFieldContainer[float]
    reward: float
    outcome: Outcome
    min_distance_m: float
    racket_speed_at_hit: float
    landing_point: Vec3
    evaluation: bool
    hit_time_s: float
    def __init__(self, stamp_ns: _Optional[int] = ..., episode_id: _Optional[int] = ..., serve_id: _Optional[int] = ..., policy_version: _Optional[int] = ..., context: _Optional[_Iterable[float]] = ..., theta: _Optional[_Iterable[float]] = ..., reward: _Optional[float] = ..., outcome: _Optional[_Union[Outcome, str]] = ..., min_distance_m: _Optional[float] = ..., racket_speed_at_hit: _Optional[float] = ..., landing_point: _Optional[_Union[Vec3, _Mapping]] = ..., evaluation: _Optional[bool] = ..., hit_time_s: _Optional[float] = ...) -> None: ...

class FeatureMap(_message.Message):
    __slots__ = ("input_dim", "n_features", "weights", "phases", "offset", "scale", "bandwidth", "append_bias")
    INPUT_DIM_FIELD_NUMBER: _ClassVar[int]
    N_FEATURES_FIELD_NUMBER: _ClassVar[int]
    WEIGHTS_FIELD_NUMBER: _ClassVar[int]
    PHASES_FIELD_NUMBER: _ClassVar[int]
    OFFSET_FIELD_NUMBER: _ClassVar[int]
    SCALE_FIELD_NUMBER: _ClassVar[int]
    BANDWIDTH_FIELD_NUMBER: _ClassVar[int]
    APPEND_BIAS_FIELD_NUMBER: _ClassVar[int]
    input_dim: int
    n_features: int
    weights: _containers.RepeatedScalarFieldContainer[float]
    phases: _containers.RepeatedScalarFieldContainer[float]
    offset: _containers.RepeatedScalarFieldContainer[float]
    scale: _containers.RepeatedScalarFieldContainer[float]
    bandwidth: float
    append_bias: bool
    def __init__(self, input_dim: _Optional[int] = ..., n_features: _Optional[int] = ..., weights: _Optional[_Iterable[float]] = ..., phases: _Optional[_Iterable[float]] = ..., offset: _Optional[_Iterable[float]] = ..., scale: _Optional[_Iterable[float]] = ..., bandwidth: _Optional[float] = ..., append_bias: _Optional[bool] = ...) -> None: ...

class Policy(_message.Message):
    __slots__ = ("stamp_ns", "version", "name", "theta_dim", "features", "mean_weights", "covariance_cholesky", "theta_offset", "gamma", "algorithm", "iteration", "last_episode_id")
    STAMP_NS_FIELD_NUMBER: _ClassVar[int]
    VERSION_FIELD_NUMBER: _ClassVar[int]
    NAME_FIELD_NUMBER: _ClassVar[int]
    THETA_DIM_FIELD_NUMBER: _ClassVar[int]
    FEATURES_FIELD_NUMBER: _ClassVar[int]
    MEAN_WEIGHTS_FIELD_NUMBER: _ClassVar[int]
    COVARIANCE_CHOLESKY_FIELD_NUMBER: _ClassVar[int]
    THETA_OFFSET_FIELD_NUMBER: _ClassVar[int]
    GAMMA_FIELD_NUMBER: _ClassVar[int]
    ALGORITHM_FIELD_NUMBER: _ClassVar[int]
    ITERATION_FIELD_NUMBER: _ClassVar[int]
    LAST_EPISODE_ID_FIELD_NUMBER: _ClassVar[int]
    stamp_ns: int
    version: int
    name: str
    theta_dim: int
    features: FeatureMap
    mean_weights: _containers.RepeatedScalarFieldContainer[float]
    covariance_cholesky: _containers.RepeatedScalarFieldContainer[float]
    theta_offset: _containers.RepeatedScalarFieldContainer[float]
    gamma: float
    algorithm: str
    iteration: int
    last_episode_id: int
    def __init__(self, stamp_ns: _Optional[int] = ..., version: _Optional[int] = ..., name: _Optional[str] = ..., theta_dim: _Optional[int] = ..., features: _Optional[_Union[FeatureMap, _Mapping]] = ..., mean_weights: _Optional[_Iterable[float]] = ..., covariance_cholesky: _Optional[_Iterable[float]] = ..., theta_offset: _Optional[_Iterable[float]] = ..., gamma: _Optional[float] = ..., algorithm: _Optional[str] = ..., iteration: _Optional[int] = ..., last_episode_id: _Optional[int] = ...) -> None: ...

class Clock(_message.Message):
    __slots__ = ("tick", "stamp_ns", "period_ns", "lockstep", "published")
    class PublishedEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: int
        def __init__(self, key: _Optional[str] = ..., value: _Optional[int] = ...) -> None: ...
    TICK_FIELD_NUMBER: _ClassVar[int]
    STAMP_NS_FIELD_NUMBER: _ClassVar[int]
    PERIOD_NS_FIELD_NUMBER: _ClassVar[int]
    LOCKSTEP_FIELD_NUMBER: _ClassVar[int]
    PUBLISHED_FIELD_NUMBER: _ClassVar[int]
    tick: int
    stamp_ns: int
    period_ns: int
    lockstep: bool
    published: _containers.ScalarMap[str, int]
    def __init__(self, tick: _Optional[int] = ..., stamp_ns: _Optional[int] = ..., period_ns: _Optional[int] = ..., lockstep: _Optional[bool] = ..., published: _Optional[_Mapping[str, int]] = ...) -> None: ...

class LockstepAck(_message.Message):
    __slots__ = ("participant", "tick", "published")
    class PublishedEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: int
        def __init__(self, key: _Optional[str] = ..., value: _Optional[int] = ...) -> None: ...
    PARTICIPANT_FIELD_NUMBER: _ClassVar[int]
    TICK_FIELD_NUMBER: _ClassVar[int]
    PUBLISHED_FIELD_NUMBER: _ClassVar[int]
    participant: str
    tick: int
    published: _containers.ScalarMap[str, int]
    def __init__(self, participant: _Optional[str] = ..., tick: _Optional[int] = ..., published: _Optional[_Mapping[str, int]] = ...) -> None: ...

class Heartbeat(_message.Message):
    __slots__ = ("node", "stamp_ns", "pid", "state", "uptime_s", "counters", "loop_iterations", "missed_deadlines")
    NODE_FIELD_NUMBER: _ClassVar[int]
    STAMP_NS_FIELD_NUMBER: _ClassVar[int]
    PID_FIELD_NUMBER: _ClassVar[int]
    STATE_FIELD_NUMBER: _ClassVar[int]
    UPTIME_S_FIELD_NUMBER: _ClassVar[int]
    COUNTERS_FIELD_NUMBER: _ClassVar[int]
    LOOP_ITERATIONS_FIELD_NUMBER: _ClassVar[int]
    MISSED_DEADLINES_FIELD_NUMBER: _ClassVar[int]
    node: str
    stamp_ns: int
    pid: int
    state: str
    uptime_s: float
    counters: _containers.RepeatedCompositeFieldContainer[Counter]
    loop_iterations: int
    missed_deadlines: int
    def __init__(self, node: _Optional[str] = ..., stamp_ns: _Optional[int] = ..., pid: _Optional[int] = ..., state: _Optional[str] = ..., uptime_s: _Optional[float] = ..., counters: _Optional[_Iterable[_Union[Counter, _Mapping]]] = ..., loop_iterations: _Optional[int] = ..., missed_deadlines: _Optional[int] = ...) -> None: ...

class ShuttleTruth(_message.Message):
    __slots__ = ("stamp_ns", "serve_id", "position", "velocity", "in_flight")
    STAMP_NS_FIELD_NUMBER: _ClassVar[int]
    SERVE_ID_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_FIELD_NUMBER: _ClassVar[int]
    IN_FLIGHT_FIELD_NUMBER: _ClassVar[int]
    stamp_ns: int
    serve_id: int
    position: Vec3
    velocity: Vec3
    in_flight: bool
    def __init__(self, stamp_ns: _Optional[int] = ..., serve_id: _Optional[int] = ..., position: _Optional[_Union[Vec3, _Mapping]] = ..., velocity: _Optional[_Union[Vec3, _Mapping]] = ..., in_flight: _Optional[bool] = ...) -> None: ...

class RacketTruth(_message.Message):
    __slots__ = ("stamp_ns", "position", "rotation", "velocity")
    STAMP_NS_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    ROTATION_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_FIELD_NUMBER: _ClassVar[int]
    stamp_ns: int
    position: Vec3
    rotation: _containers.RepeatedScalarFieldContainer[float]
    velocity: Vec3
    def __init__(self, stamp_ns: _Optional[int] = ..., position: _Optional[_Union[Vec3, _Mapping]] = ..., rotation: _Optional[_Iterable[float]] = ..., velocity: _Optional[_Union[Vec3, _Mapping]] = ...) -> None: ...

class HitEvent(_message.Message):
    __slots__ = ("stamp_ns", "serve_id", "position", "velocity_in", "velocity_out", "racket_velocity")
    STAMP_NS_FIELD_NUMBER: _ClassVar[int]
    SERVE_ID_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_IN_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_OUT_FIELD_NUMBER: _ClassVar[int]
    RACKET_VELOCITY_FIELD_NUMBER: _ClassVar[int]
    stamp_ns: int
    serve_id: int
    position: Vec3
    velocity_in: Vec3
    velocity_out: Vec3
    racket_velocity: Vec3
    def __init__(self, stamp_ns: _Optional[int] = ..., serve_id: _Optional[int] = ..., position: _Optional[_Union[Vec3, _Mapping]] = ..., velocity_in: _Optional[_Union[Vec3, _Mapping]] = ..., velocity_out: _Optional[_Union[Vec3, _Mapping]] = ..., racket_velocity: _Optional[_Union[Vec3, _Mapping]] = ...) -> None: ...

class ServeOutcome(_message.Message):
    __slots__ = ("stamp_ns", "serve_id", "outcome", "landing_point", "min_distance_m", "plane_crossing", "plane_crossing_stamp_ns", "racket_speed_at_hit")
    STAMP_NS_FIELD_NUMBER: _ClassVar[int]
    SERVE_ID_FIELD_NUMBER: _ClassVar[int]
    OUTCOME_FIELD_NUMBER: _ClassVar[int]
    LANDING_POINT_FIELD_NUMBER: _ClassVar[int]
    MIN_DISTANCE_M_FIELD_NUMBER: _ClassVar[int]
    PLANE_CROSSING_FIELD_NUMBER: _ClassVar[int]
    PLANE_CROSSING_STAMP_NS_FIELD_NUMBER: _ClassVar[int]
    RACKET_SPEED_AT_HIT_FIELD_NUMBER: _ClassVar[int]
    stamp_ns: int
    serve_id: int
    outcome: Outcome
    landing_point: Vec3
    min_distance_m: float
    plane_crossing: Vec3
    plane_crossing_stamp_ns: int
    racket_speed_at_hit: float
    def __init__(self, stamp_ns: _Optional[int] = ..., serve_id: _Optional[int] = ..., outcome: _Optional[_Union[Outcome, str]] = ..., landing_point: _Optional[_Union[Vec3, _Mapping]] = ..., min_distance_m: _Optional[float] = ..., plane_crossing: _Optional[_Union[Vec3, _Mapping]] = ..., plane_crossing_stamp_ns: _Optional[int] = ..., racket_speed_at_hit: _Optional[float] = ...) -> None: ...

class ServeStart(_message.Message):
    __slots__ = ("stamp_ns", "serve_id", "position", "velocity")
    STAMP_NS_FIELD_NUMBER: _ClassVar[int]
    SERVE_ID_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_FIELD_NUMBER: _ClassVar[int]
    stamp_ns: int
    serve_id: int
    position: Vec3
    velocity: Vec3
    def __init__(self, stamp_ns: _Optional[int] = ..., serve_id: _Optional[int] = ..., position: _Optional[_Union[Vec3, _Mapping]] = ..., velocity: _Optional[_Union[Vec3, _Mapping]] = ...) -> None: ...

class WamReset(_message.Message):
    __slots__ = ("stamp_ns", "requester", "reason")
    STAMP_NS_FIELD_NUMBER: _ClassVar[int]
    REQUESTER_FIELD_NUMBER: _ClassVar[int]
    REASON_FIELD_NUMBER: _ClassVar[int]
    stamp_ns: int
    requester: str
    reason: str
    def __init__(self, stamp_ns: _Optional[int] = ..., requester: _Optional[str] = ..., reason: _Optional[str] = ...) -> None: ...

class WamLimits(_message.Message):
    __slots__ = ("stamp_ns", "rate_hz", "position_min", "position_max", "velocity", "acceleration", "jerk", "watchdog_timeout_s", "max_command_age_s", "keepout_json", "driver")
    STAMP_NS_FIELD_NUMBER: _ClassVar[int]
    RATE_HZ_FIELD_NUMBER: _ClassVar[int]
    POSITION_MIN_FIELD_NUMBER: _ClassVar[int]
    POSITION_MAX_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_FIELD_NUMBER: _ClassVar[int]
    ACCELERATION_FIELD_NUMBER: _ClassVar[int]
    JERK_FIELD_NUMBER: _ClassVar[int]
    WATCHDOG_TIMEOUT_S_FIELD_NUMBER: _ClassVar[int]
    MAX_COMMAND_AGE_S_FIELD_NUMBER: _ClassVar[int]
    KEEPOUT_JSON_FIELD_NUMBER: _ClassVar[int]
    DRIVER_FIELD_NUMBER: _ClassVar[int]
    stamp_ns: int
    rate_hz: float
    position_min: _containers.RepeatedScalarFieldContainer[float]
    position_max: _containers.RepeatedScalarFieldContainer[float]
    velocity: _containers.RepeatedScalarFieldContainer[float]
    acceleration: _containers.RepeatedScalarFieldContainer[float]
    jerk: _containers.RepeatedScalarFieldContainer[float]
    watchdog_timeout_s: float
    max_command_age_s: float
    keepout_json: str
    driver: str
    def __init__(self, stamp_ns: _Optional[int] = ..., rate_hz: _Optional[float] = ..., position_min: _Optional[_Iterable[float]] = ..., position_max: _Optional[_Iterable[float]] = ..., velocity: _Optional[_Iterable[float]] = ..., acceleration: _Optional[_Iterable[float]] = ..., jerk: _Optional[_Iterable[float]] = ..., watchdog_timeout_s: _Optional[float] = ..., max_command_age_s: _Optional[float] = ..., keepout_json: _Optional[str] = ..., driver: _Optional[str] = ...) -> None: ...
