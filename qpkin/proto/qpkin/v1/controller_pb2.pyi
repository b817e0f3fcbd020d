# mypy: ignore-errors
from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class Role(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    ROLE_UNSPECIFIED: _ClassVar[Role]
    ROLE_WRITER: _ClassVar[Role]
    ROLE_OBSERVER: _ClassVar[Role]
    ROLE_COMMANDER: _ClassVar[Role]

class Status(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    STATUS_UNSPECIFIED: _ClassVar[Status]
    STATUS_OK: _ClassVar[Status]
    STATUS_CONSTRAINED: _ClassVar[Status]
    STATUS_NEAR_SINGULAR: _ClassVar[Status]
    STATUS_FALLBACK: _ClassVar[Status]
    STATUS_STALE_TARGET: _ClassVar[Status]
    STATUS_STALE_STATE: _ClassVar[Status]
    STATUS_INVALID_INPUT: _ClassVar[Status]

class TwistFrame(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    TWIST_FRAME_UNSPECIFIED: _ClassVar[TwistFrame]
    TWIST_FRAME_WORLD: _ClassVar[TwistFrame]
    TWIST_FRAME_BODY: _ClassVar[TwistFrame]
ROLE_UNSPECIFIED: Role
ROLE_WRITER: Role
ROLE_OBSERVER: Role
ROLE_COMMANDER: Role
STATUS_UNSPECIFIED: Status
STATUS_OK: Status
STATUS_CONSTRAINED: Status
STATUS_NEAR_SINGULAR: Status
STATUS_FALLBACK: Status
STATUS_STALE_TARGET: Status
STATUS_STALE_STATE: Status
STATUS_INVALID_INPUT: Status
TWIST_FRAME_UNSPECIFIED: TwistFrame
TWIST_FRAME_WORLD: TwistFrame
TWIST_FRAME_BODY: TwistFrame

class Vector3(_message.Message):
    __slots__ = ("x", "y", "z")
    X_FIELD_NUMBER: _ClassVar[int]
    Y_FIELD_NUMBER: _ClassVar[int]
    Z_FIELD_NUMBER: _ClassVar[int]
    x: float
    y: float
    z: float
    def __init__(self, x: _Optional[float] = ..., y: _Optional[float] = ..., z: _Optional[float] = ...) -> None: ...

class Quaternion(_message.Message):
    __slots__ = ("w", "x", "y", "z")
    W_FIELD_NUMBER: _ClassVar[int]
    X_FIELD_NUMBER: _ClassVar[int]
    Y_FIELD_NUMBER: _ClassVar[int]
    Z_FIELD_NUMBER: _ClassVar[int]
    w: float
    x: float
    y: float
    z: float
    def __init__(self, w: _Optional[float] = ..., x: _Optional[float] = ..., y: _Optional[float] = ..., z: _Optional[float] = ...) -> None: ...

class Pose(_message.Message):
    __slots__ = ("position", "orientation")
    POSITION_FIELD_NUMBER: _ClassVar[int]
    ORIENTATION_FIELD_NUMBER: _ClassVar[int]
    position: Vector3
    orientation: Quaternion
    def __init__(self, position: _Optional[_Union[Vector3, _Mapping]] = ..., orientation: _Optional[_Union[Quaternion, _Mapping]] = ...) -> None: ...

class Twist(_message.Message):
    __slots__ = ("linear", "angular", "frame")
    LINEAR_FIELD_NUMBER: _ClassVar[int]
    ANGULAR_FIELD_NUMBER: _ClassVar[int]
    FRAME_FIELD_NUMBER: _ClassVar[int]
    linear: Vector3
    angular: Vector3
    frame: TwistFrame
    def __init__(self, linear: _Optional[_Union[Vector3, _Mapping]] = ..., angular: _Optional[_Union[Vector3, _Mapping]] = ..., frame: _Optional[_Union[TwistFrame, str]] = ...) -> None: ...

class FrameTarget(_message.Message):
    __slots__ = ("pose", "twist")
    POSE_FIELD_NUMBER: _ClassVar[int]
    TWIST_FIELD_NUMBER: _ClassVar[int]
    pose: Pose
    twist: Twist
    def __init__(self, pose: _Optional[_Union[Pose, _Mapping]] = ..., twist: _Optional[_Union[Twist, _Mapping]] = ...) -> None: ...

class PositionTarget(_message.Message):
    __slots__ = ("position", "velocity")
    POSITION_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_FIELD_NUMBER: _ClassVar[int]
    position: Vector3
    velocity: Vector3
    def __init__(self, position: _Optional[_Union[Vector3, _Mapping]] = ..., velocity: _Optional[_Union[Vector3, _Mapping]] = ...) -> None: ...

class OrientationTarget(_message.Message):
    __slots__ = ("rotation", "angular_velocity")
    ROTATION_FIELD_NUMBER: _ClassVar[int]
    ANGULAR_VELOCITY_FIELD_NUMBER: _ClassVar[int]
    rotation: Quaternion
    angular_velocity: Vector3
    def __init__(self, rotation: _Optional[_Union[Quaternion, _Mapping]] = ..., angular_velocity: _Optional[_Union[Vector3, _Mapping]] = ...) -> None: ...

class PostureTarget(_message.Message):
    __slots__ = ("q", "qdot")
    Q_FIELD_NUMBER: _ClassVar[int]
    QDOT_FIELD_NUMBER: _ClassVar[int]
    q: _containers.RepeatedScalarFieldContainer[float]
    qdot: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, q: _Optional[_Iterable[float]] = ..., qdot: _Optional[_Iterable[float]] = ...) -> None: ...

class NamedValues(_message.Message):
    __slots__ = ("key", "values")
    KEY_FIELD_NUMBER: _ClassVar[int]
    VALUES_FIELD_NUMBER: _ClassVar[int]
    key: str
    values: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, key: _Optional[str] = ..., values: _Optional[_Iterable[float]] = ...) -> None: ...

class ValuesTarget(_message.Message):
    __slots__ = ("entries",)
    ENTRIES_FIELD_NUMBER: _ClassVar[int]
    entries: _containers.RepeatedCompositeFieldContainer[NamedValues]
    def __init__(self, entries: _Optional[_Iterable[_Union[NamedValues, _Mapping]]] = ...) -> None: ...

class TaskTarget(_message.Message):
    __slots__ = ("task", "frame", "position", "orientation", "posture", "values")
    TASK_FIELD_NUMBER: _ClassVar[int]
    FRAME_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    ORIENTATION_FIELD_NUMBER: _ClassVar[int]
    POSTURE_FIELD_NUMBER: _ClassVar[int]
    VALUES_FIELD_NUMBER: _ClassVar[int]
    task: str
    frame: FrameTarget
    position: PositionTarget
    orientation: OrientationTarget
    posture: PostureTarget
    values: ValuesTarget
    def __init__(self, task: _Optional[str] = ..., frame: _Optional[_Union[FrameTarget, _Mapping]] = ..., position: _Optional[_Union[PositionTarget, _Mapping]] = ..., orientation: _Optional[_Union[OrientationTarget, _Mapping]] = ..., posture: _Optional[_Union[PostureTarget, _Mapping]] = ..., values: _Optional[_Union[ValuesTarget, _Mapping]] = ...) -> None: ...

class ObstacleUpdate(_message.Message):
    __slots__ = ("name", "pose", "twist")
    NAME_FIELD_NUMBER: _ClassVar[int]
    POSE_FIELD_NUMBER: _ClassVar[int]
    TWIST_FIELD_NUMBER: _ClassVar[int]
    name: str
    pose: Pose
    twist: Twist
    def __init__(self, name: _Optional[str] = ..., pose: _Optional[_Union[Pose, _Mapping]] = ..., twist: _Optional[_Union[Twist, _Mapping]] = ...) -> None: ...

class ObstacleInfo(_message.Message):
    __slots__ = ("name", "shape", "size", "pose", "max_age_s")
    NAME_FIELD_NUMBER: _ClassVar[int]
    SHAPE_FIELD_NUMBER: _ClassVar[int]
    SIZE_FIELD_NUMBER: _ClassVar[int]
    POSE_FIELD_NUMBER: _ClassVar[int]
    MAX_AGE_S_FIELD_NUMBER: _ClassVar[int]
    name: str
    shape: str
    size: _containers.RepeatedScalarFieldContainer[float]
    pose: Pose
    max_age_s: float
    def __init__(self, name: _Optional[str] = ..., shape: _Optional[str] = ..., size: _Optional[_Iterable[float]] = ..., pose: _Optional[_Union[Pose, _Mapping]] = ..., max_age_s: _Optional[float] = ...) -> None: ...

class PairDistance(_message.Message):
    __slots__ = ("pair", "distance", "point_a", "point_b")
    PAIR_FIELD_NUMBER: _ClassVar[int]
    DISTANCE_FIELD_NUMBER: _ClassVar[int]
    POINT_A_FIELD_NUMBER: _ClassVar[int]
    POINT_B_FIELD_NUMBER: _ClassVar[int]
    pair: str
    distance: float
    point_a: Vector3
    point_b: Vector3
    def __init__(self, pair: _Optional[str] = ..., distance: _Optional[float] = ..., point_a: _Optional[_Union[Vector3, _Mapping]] = ..., point_b: _Optional[_Union[Vector3, _Mapping]] = ...) -> None: ...

class ObstacleState(_message.Message):
    __slots__ = ("name", "pose", "age_s")
    NAME_FIELD_NUMBER: _ClassVar[int]
    POSE_FIELD_NUMBER: _ClassVar[int]
    AGE_S_FIELD_NUMBER: _ClassVar[int]
    name: str
    pose: Pose
    age_s: float
    def __init__(self, name: _Optional[str] = ..., pose: _Optional[_Union[Pose, _Mapping]] = ..., age_s: _Optional[float] = ...) -> None: ...

class OpenSessionRequest(_message.Message):
    __slots__ = ("config_yaml", "config_name", "client_name", "role", "session_id")
    CONFIG_YAML_FIELD_NUMBER: _ClassVar[int]
    CONFIG_NAME_FIELD_NUMBER: _ClassVar[int]
    CLIENT_NAME_FIELD_NUMBER: _ClassVar[int]
    ROLE_FIELD_NUMBER: _ClassVar[int]
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    config_yaml: str
    config_name: str
    client_name: str
    role: Role
    session_id: str
    def __init__(self, config_yaml: _Optional[str] = ..., config_name: _Optional[str] = ..., client_name: _Optional[str] = ..., role: _Optional[_Union[Role, str]] = ..., session_id: _Optional[str] = ...) -> None: ...

class JointLimits(_message.Message):
    __slots__ = ("q_min", "q_max", "v_max", "a_max")
    Q_MIN_FIELD_NUMBER: _ClassVar[int]
    Q_MAX_FIELD_NUMBER: _ClassVar[int]
    V_MAX_FIELD_NUMBER: _ClassVar[int]
    A_MAX_FIELD_NUMBER: _ClassVar[int]
    q_min: _containers.RepeatedScalarFieldContainer[float]
    q_max: _containers.RepeatedScalarFieldContainer[float]
    v_max: _containers.RepeatedScalarFieldContainer[float]
    a_max: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, q_min: _Optional[_Iterable[float]] = ..., q_max: _Optional[_Iterable[float]] = ..., v_max: _Optional[_Iterable[float]] = ..., a_max: _Optional[_Iterable[float]] = ...) -> None: ...

class TaskInfo(_message.Message):
    __slots__ = ("name", "kind", "priority", "axes", "target_kind", "target_keys", "frame", "root")
    NAME_FIELD_NUMBER: _ClassVar[int]
    KIND_FIELD_NUMBER: _ClassVar[int]
    PRIORITY_FIELD_NUMBER: _ClassVar[int]
    AXES_FIELD_NUMBER: _ClassVar[int]
    TARGET_KIND_FIELD_NUMBER: _ClassVar[int]
    TARGET_KEYS_FIELD_NUMBER: _ClassVar[int]
    FRAME_FIELD_NUMBER: _ClassVar[int]
    ROOT_FIELD_NUMBER: _ClassVar[int]
    name: str
    kind: str
    priority: int
    axes: _containers.RepeatedScalarFieldContainer[str]
    target_kind: str
    target_keys: _containers.RepeatedScalarFieldContainer[str]
    frame: str
    root: str
    def __init__(self, name: _Optional[str] = ..., kind: _Optional[str] = ..., priority: _Optional[int] = ..., axes: _Optional[_Iterable[str]] = ..., target_kind: _Optional[str] = ..., target_keys: _Optional[_Iterable[str]] = ..., frame: _Optional[str] = ..., root: _Optional[str] = ...) -> None: ...

class OpenSessionResponse(_message.Message):
    __slots__ = ("session_id", "client_id", "role", "robot", "joint_names", "dt", "task_names", "config_hash", "tasks", "limits", "target_timeout_s", "state_timeout_s", "telemetry_decimation", "session_token", "udp_port", "uds_path", "obstacles")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    CLIENT_ID_FIELD_NUMBER: _ClassVar[int]
    ROLE_FIELD_NUMBER: _ClassVar[int]
    ROBOT_FIELD_NUMBER: _ClassVar[int]
    JOINT_NAMES_FIELD_NUMBER: _ClassVar[int]
    DT_FIELD_NUMBER: _ClassVar[int]
    TASK_NAMES_FIELD_NUMBER: _ClassVar[int]
    CONFIG_HASH_FIELD_NUMBER: _ClassVar[int]
    TASKS_FIELD_NUMBER: _ClassVar[int]
    LIMITS_FIELD_NUMBER: _ClassVar[int]
    TARGET_TIMEOUT_S_FIELD_NUMBER: _ClassVar[int]
    STATE_TIMEOUT_S_FIELD_NUMBER: _ClassVar[int]
    TELEMETRY_DECIMATION_FIELD_NUMBER: _ClassVar[int]
    SESSION_TOKEN_FIELD_NUMBER: _ClassVar[int]
    UDP_PORT_FIELD_NUMBER: _ClassVar[int]
    UDS_PATH_FIELD_NUMBER: _ClassVar[int]
    OBSTACLES_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    client_id: str
    role: Role
    robot: str
    joint_names: _containers.RepeatedScalarFieldContainer[str]
    dt: float
    task_names: _containers.RepeatedScalarFieldContainer[str]
    config_hash: str
    tasks: _containers.RepeatedCompositeFieldContainer[TaskInfo]
    limits: JointLimits
    target_timeout_s: float
    state_timeout_s: float
    telemetry_decimation: int
    session_token: bytes
    udp_port: int
    uds_path: str
    obstacles: _containers.RepeatedCompositeFieldContainer[ObstacleInfo]
    def __init__(self, session_id: _Optional[str] = ..., client_id: _Optional[str] = ..., role: _Optional[_Union[Role, str]] = ..., robot: _Optional[str] = ..., joint_names: _Optional[_Iterable[str]] = ..., dt: _Optional[float] = ..., task_names: _Optional[_Iterable[str]] = ..., config_hash: _Optional[str] = ..., tasks: _Optional[_Iterable[_Union[TaskInfo, _Mapping]]] = ..., limits: _Optional[_Union[JointLimits, _Mapping]] = ..., target_timeout_s: _Optional[float] = ..., state_timeout_s: _Optional[float] = ..., telemetry_decimation: _Optional[int] = ..., session_token: _Optional[bytes] = ..., udp_port: _Optional[int] = ..., uds_path: _Optional[str] = ..., obstacles: _Optional[_Iterable[_Union[ObstacleInfo, _Mapping]]] = ...) -> None: ...

class ControlRequest(_message.Message):
    __slots__ = ("session_id", "client_id", "seq", "timestamp_s", "q", "qdot", "targets", "obstacles")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    CLIENT_ID_FIELD_NUMBER: _ClassVar[int]
    SEQ_FIELD_NUMBER: _ClassVar[int]
    TIMESTAMP_S_FIELD_NUMBER: _ClassVar[int]
    Q_FIELD_NUMBER: _ClassVar[int]
    QDOT_FIELD_NUMBER: _ClassVar[int]
    TARGETS_FIELD_NUMBER: _ClassVar[int]
    OBSTACLES_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    client_id: str
    seq: int
    timestamp_s: float
    q: _containers.RepeatedScalarFieldContainer[float]
    qdot: _containers.RepeatedScalarFieldContainer[float]
    targets: _containers.RepeatedCompositeFieldContainer[TaskTarget]
    obstacles: _containers.RepeatedCompositeFieldContainer[ObstacleUpdate]
    def __init__(self, session_id: _Optional[str] = ..., client_id: _Optional[str] = ..., seq: _Optional[int] = ..., timestamp_s: _Optional[float] = ..., q: _Optional[_Iterable[float]] = ..., qdot: _Optional[_Iterable[float]] = ..., targets: _Optional[_Iterable[_Union[TaskTarget, _Mapping]]] = ..., obstacles: _Optional[_Iterable[_Union[ObstacleUpdate, _Mapping]]] = ...) -> None: ...

class TaskError(_message.Message):
    __slots__ = ("task", "error")
    TASK_FIELD_NUMBER: _ClassVar[int]
    ERROR_FIELD_NUMBER: _ClassVar[int]
    task: str
    error: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, task: _Optional[str] = ..., error: _Optional[_Iterable[float]] = ...) -> None: ...

class ControlReply(_message.Message):
    __slots__ = ("seq", "qdot", "q_next", "status", "message", "errors", "solve_time_us", "active_limits", "field", "tick", "final", "distances")
    SEQ_FIELD_NUMBER: _ClassVar[int]
    QDOT_FIELD_NUMBER: _ClassVar[int]
    Q_NEXT_FIELD_NUMBER: _ClassVar[int]
    STATUS_FIELD_NUMBER: _ClassVar[int]
    MESSAGE_FIELD_NUMBER: _ClassVar[int]
    ERRORS_FIELD_NUMBER: _ClassVar[int]
    SOLVE_TIME_US_FIELD_NUMBER: _ClassVar[int]
    ACTIVE_LIMITS_FIELD_NUMBER: _ClassVar[int]
    FIELD_FIELD_NUMBER: _ClassVar[int]
    TICK_FIELD_NUMBER: _ClassVar[int]
    FINAL_FIELD_NUMBER: _ClassVar[int]
    DISTANCES_FIELD_NUMBER: _ClassVar[int]
    seq: int
    qdot: _containers.RepeatedScalarFieldContainer[float]
    q_next: _containers.RepeatedScalarFieldContainer[float]
    status: Status
    message: str
    errors: _containers.RepeatedCompositeFieldContainer[TaskError]
    solve_time_us: float
    active_limits: _containers.RepeatedScalarFieldContainer[str]
    field: str
    tick: int
    final: bool
    distances: _containers.RepeatedCompositeFieldContainer[PairDistance]
    def __init__(self, seq: _Optional[int] = ..., qdot: _Optional[_Iterable[float]] = ..., q_next: _Optional[_Iterable[float]] = ..., status: _Optional[_Union[Status, str]] = ..., message: _Optional[str] = ..., errors: _Optional[_Iterable[_Union[TaskError, _Mapping]]] = ..., solve_time_us: _Optional[float] = ..., active_limits: _Optional[_Iterable[str]] = ..., field: _Optional[str] = ..., tick: _Optional[int] = ..., final: _Optional[bool] = ..., distances: _Optional[_Iterable[_Union[PairDistance, _Mapping]]] = ...) -> None: ...

class SetTargetsRequest(_message.Message):
    __slots__ = ("session_id", "client_id", "targets")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    CLIENT_ID_FIELD_NUMBER: _ClassVar[int]
    TARGETS_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    client_id: str
    targets: _containers.RepeatedCompositeFieldContainer[TaskTarget]
    def __init__(self, session_id: _Optional[str] = ..., client_id: _Optional[str] = ..., targets: _Optional[_Iterable[_Union[TaskTarget, _Mapping]]] = ...) -> None: ...

class SetTargetsResponse(_message.Message):
    __slots__ = ("status", "message", "field", "targets_version")
    STATUS_FIELD_NUMBER: _ClassVar[int]
    MESSAGE_FIELD_NUMBER: _ClassVar[int]
    FIELD_FIELD_NUMBER: _ClassVar[int]
    TARGETS_VERSION_FIELD_NUMBER: _ClassVar[int]
    status: Status
    message: str
    field: str
    targets_version: int
    def __init__(self, status: _Optional[_Union[Status, str]] = ..., message: _Optional[str] = ..., field: _Optional[str] = ..., targets_version: _Optional[int] = ...) -> None: ...

class SetObstaclesRequest(_message.Message):
    __slots__ = ("session_id", "client_id", "obstacles")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    CLIENT_ID_FIELD_NUMBER: _ClassVar[int]
    OBSTACLES_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    client_id: str
    obstacles: _containers.RepeatedCompositeFieldContainer[ObstacleUpdate]
    def __init__(self, session_id: _Optional[str] = ..., client_id: _Optional[str] = ..., obstacles: _Optional[_Iterable[_Union[ObstacleUpdate, _Mapping]]] = ...) -> None: ...

class SetObstaclesResponse(_message.Message):
    __slots__ = ("status", "message", "field", "obstacles_version")
    STATUS_FIELD_NUMBER: _ClassVar[int]
    MESSAGE_FIELD_NUMBER: _ClassVar[int]
    FIELD_FIELD_NUMBER: _ClassVar[int]
    OBSTACLES_VERSION_FIELD_NUMBER: _ClassVar[int]
    status: Status
    message: str
    field: str
    obstacles_version: int
    def __init__(self, status: _Optional[_Union[Status, str]] = ..., message: _Optional[str] = ..., field: _Optional[str] = ..., obstacles_version: _Optional[int] = ...) -> None: ...

class GetStatusRequest(_message.Message):
    __slots__ = ("session_id", "client_id")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    CLIENT_ID_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    client_id: str
    def __init__(self, session_id: _Optional[str] = ..., client_id: _Optional[str] = ...) -> None: ...

class ClientInfo(_message.Message):
    __slots__ = ("client_id", "name", "role", "idle_s")
    CLIENT_ID_FIELD_NUMBER: _ClassVar[int]
    NAME_FIELD_NUMBER: _ClassVar[int]
    ROLE_FIELD_NUMBER: _ClassVar[int]
    IDLE_S_FIELD_NUMBER: _ClassVar[int]
    client_id: str
    name: str
    role: Role
    idle_s: float
    def __init__(self, client_id: _Optional[str] = ..., name: _Optional[str] = ..., role: _Optional[_Union[Role, str]] = ..., idle_s: _Optional[float] = ...) -> None: ...

class GetStatusResponse(_message.Message):
    __slots__ = ("session_id", "config_hash", "tick", "last_seq", "last_status", "last_message", "writer", "lease_held", "target_age_s", "q", "qdot", "clients", "watchdog_trips", "targets_version", "streaming", "obstacles", "obstacles_version")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    CONFIG_HASH_FIELD_NUMBER: _ClassVar[int]
    TICK_FIELD_NUMBER: _ClassVar[int]
    LAST_SEQ_FIELD_NUMBER: _ClassVar[int]
    LAST_STATUS_FIELD_NUMBER: _ClassVar[int]
    LAST_MESSAGE_FIELD_NUMBER: _ClassVar[int]
    WRITER_FIELD_NUMBER: _ClassVar[int]
    LEASE_HELD_FIELD_NUMBER: _ClassVar[int]
    TARGET_AGE_S_FIELD_NUMBER: _ClassVar[int]
    Q_FIELD_NUMBER: _ClassVar[int]
    QDOT_FIELD_NUMBER: _ClassVar[int]
    CLIENTS_FIELD_NUMBER: _ClassVar[int]
    WATCHDOG_TRIPS_FIELD_NUMBER: _ClassVar[int]
    TARGETS_VERSION_FIELD_NUMBER: _ClassVar[int]
    STREAMING_FIELD_NUMBER: _ClassVar[int]
    OBSTACLES_FIELD_NUMBER: _ClassVar[int]
    OBSTACLES_VERSION_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    config_hash: str
    tick: int
    last_seq: int
    last_status: Status
    last_message: str
    writer: str
    lease_held: bool
    target_age_s: float
    q: _containers.RepeatedScalarFieldContainer[float]
    qdot: _containers.RepeatedScalarFieldContainer[float]
    clients: _containers.RepeatedCompositeFieldContainer[ClientInfo]
    watchdog_trips: int
    targets_version: int
    streaming: bool
    obstacles: _containers.RepeatedCompositeFieldContainer[ObstacleState]
    obstacles_version: int
    def __init__(self, session_id: _Optional[str] = ..., config_hash: _Optional[str] = ..., tick: _Optional[int] = ..., last_seq: _Optional[int] = ..., last_status: _Optional[_Union[Status, str]] = ..., last_message: _Optional[str] = ..., writer: _Optional[str] = ..., lease_held: _Optional[bool] = ..., target_age_s: _Optional[float] = ..., q: _Optional[_Iterable[float]] = ..., qdot: _Optional[_Iterable[float]] = ..., clients: _Optional[_Iterable[_Union[ClientInfo, _Mapping]]] = ..., watchdog_trips: _Optional[int] = ..., targets_version: _Optional[int] = ..., streaming: _Optional[bool] = ..., obstacles: _Optional[_Iterable[_Union[ObstacleState, _Mapping]]] = ..., obstacles_version: _Optional[int] = ...) -> None: ...

class CloseSessionRequest(_message.Message):
    __slots__ = ("session_id", "client_id")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    CLIENT_ID_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    client_id: str
    def __init__(self, session_id: _Optional[str] = ..., client_id: _Optional[str] = ...) -> None: ...

class CloseSessionResponse(_message.Message):
    __slots__ = ("session_ended",)
    SESSION_ENDED_FIELD_NUMBER: _ClassVar[int]
    session_ended: bool
    def __init__(self, session_ended: _Optional[bool] = ...) -> None: ...

class WatchTelemetryRequest(_message.Message):
    __slots__ = ("session_id", "client_id", "decimation")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    CLIENT_ID_FIELD_NUMBER: _ClassVar[int]
    DECIMATION_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    client_id: str
    decimation: int
    def __init__(self, session_id: _Optional[str] = ..., client_id: _Optional[str] = ..., decimation: _Optional[int] = ...) -> None: ...

class Telemetry(_message.Message):
    __slots__ = ("tick", "seq", "server_time_s", "q", "qdot", "q_next", "status", "message", "errors", "solve_time_us", "target_age_s", "writer", "targets", "active_limits", "distances", "obstacles")
    TICK_FIELD_NUMBER: _ClassVar[int]
    SEQ_FIELD_NUMBER: _ClassVar[int]
    SERVER_TIME_S_FIELD_NUMBER: _ClassVar[int]
    Q_FIELD_NUMBER: _ClassVar[int]
    QDOT_FIELD_NUMBER: _ClassVar[int]
    Q_NEXT_FIELD_NUMBER: _ClassVar[int]
    STATUS_FIELD_NUMBER: _ClassVar[int]
    MESSAGE_FIELD_NUMBER: _ClassVar[int]
    ERRORS_FIELD_NUMBER: _ClassVar[int]
    SOLVE_TIME_US_FIELD_NUMBER: _ClassVar[int]
    TARGET_AGE_S_FIELD_NUMBER: _ClassVar[int]
    WRITER_FIELD_NUMBER: _ClassVar[int]
    TARGETS_FIELD_NUMBER: _ClassVar[int]
    ACTIVE_LIMITS_FIELD_NUMBER: _ClassVar[int]
    DISTANCES_FIELD_NUMBER: _ClassVar[int]
    OBSTACLES_FIELD_NUMBER: _ClassVar[int]
    tick: int
    seq: int
    server_time_s: float
    q: _containers.RepeatedScalarFieldContainer[float]
    qdot: _containers.RepeatedScalarFieldContainer[float]
    q_next: _containers.RepeatedScalarFieldContainer[float]
    status: Status
    message: str
    errors: _containers.RepeatedCompositeFieldContainer[TaskError]
    solve_time_us: float
    target_age_s: float
    writer: str
    targets: _containers.RepeatedCompositeFieldContainer[TaskTarget]
    active_limits: _containers.RepeatedScalarFieldContainer[str]
    distances: _containers.RepeatedCompositeFieldContainer[PairDistance]
    obstacles: _containers.RepeatedCompositeFieldContainer[ObstacleState]
    def __init__(self, tick: _Optional[int] = ..., seq: _Optional[int] = ..., server_time_s: _Optional[float] = ..., q: _Optional[_Iterable[float]] = ..., qdot: _Optional[_Iterable[float]] = ..., q_next: _Optional[_Iterable[float]] = ..., status: _Optional[_Union[Status, str]] = ..., message: _Optional[str] = ..., errors: _Optional[_Iterable[_Union[TaskError, _Mapping]]] = ..., solve_time_us: _Optional[float] = ..., target_age_s: _Optional[float] = ..., writer: _Optional[str] = ..., targets: _Optional[_Iterable[_Union[TaskTarget, _Mapping]]] = ..., active_limits: _Optional[_Iterable[str]] = ..., distances: _Optional[_Iterable[_Union[PairDistance, _Mapping]]] = ..., obstacles: _Optional[_Iterable[_Union[ObstacleState, _Mapping]]] = ...) -> None: ...
