"""Sessions of the service: clients and the writer lease, the watchdog, and the tick.

Pure logic: no gRPC, no asyncio, no I/O. Time comes in as ``now`` (monotonic s), so every rule
below is testable with a fake clock.

**Clients.** A session has one controller and any number of attached clients, each with a role:
WRITER (holds the lease, streams states, may set targets), COMMANDER (sets targets) or OBSERVER
(reads). Every request refreshes its client's ``last_seen``.

**Lease.** At most one writer holds the lease. It is *live* while the holder was heard within
``state_timeout_s``; a second writer is refused (:class:`LeaseHeld`) only while the lease is
live. When the holder's stream ends, or it is silent for ``state_timeout_s``, the lease is free:
the next writer takes it, and the old holder, when it speaks again, either re-takes a still-free
lease or gets :class:`LeaseLost`.

**Tick** (one per Control message, in order), first rule that applies:

1. malformed input → hold, INVALID_INPUT (nothing of the message is applied);
2. first valid message of a stream → tasks without a target take the measured state, and the
   reply is a hold (status OK): nothing jumps at start;
3. the message's targets and obstacle updates are applied (latest value wins);
4. ``seq`` ≠ previous + 1, or more than ``state_timeout_s`` since the previous message (server
   clock), or a client timestamp that went backwards or jumped by more than
   ``state_timeout_s`` → hold, STALE_STATE;
5. an obstacle with a ``max_age_s`` (``ServiceSettings.obstacle_max_age_s``) whose last update
   is older than that (before its first update: the session's creation) → decelerate as in
   rule 6, STALE_TARGET, the message naming the obstacle (watchdog ``stale_obstacle``): where
   it is now is unknown, so no command can be shown to keep its distance;
6. targets set at least once and none for more than ``target_timeout_s`` → decelerate,
   STALE_TARGET: θ̇_k = s θ̇_{k−1} with the largest s ∈ [0, 1] such that
   |θ̇_k,i − θ̇_{k−1,i}| ≤ θ̈_max,i Δt on every joint (the joint-space direction is kept, |θ̇|
   reaches exactly 0 in finite time), q_next = θ_base + θ̇ Δt clipped to the range;
7. otherwise the controller's step, after moving every obstacle that was updated by its last
   twist for the ticks since that update, τ = (ticks since) × Δt (a constant-velocity
   prediction, :class:`~qpkin.trajectory.ConstantTwist`: a commander at 30 Hz, a tick at
   500 Hz). The clock of the prediction is the tick's, as the collision limit's is.

A *hold* is θ̇ = 0 and q_next = the measured q clipped to the range (the last valid measured q
when this message's q is itself malformed; empty if there never was one). After a hold the
controller's previous command is zero, so the next command starts from rest within the
acceleration bound.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import secrets
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..controller import Controller
from ..errors import InvalidInput, QpkinError
from ..limits import JointAccelerationLimit
from ..obstacles import Obstacle
from ..status import Status
from ..trajectory import ConstantTwist
from .configs import ServiceSettings, SessionConfig

Array = NDArray[np.float64]

#: A non-writer client silent for this long (s) is detached (writers lose the lease long before).
CLIENT_IDLE_TIMEOUT_S = 60.0
#: Most sessions one server hosts.
MAX_SESSIONS = 32
_EMPTY = np.zeros(0)


class Role(enum.Enum):
    """What a client may do in a session."""

    WRITER = "writer"
    COMMANDER = "commander"
    OBSERVER = "observer"


# ---------------------------------------------------------------------- protocol faults
class ServiceError(QpkinError):
    """A protocol fault; ``code`` names the gRPC status code the server answers with."""

    code = "FAILED_PRECONDITION"


class NotFound(ServiceError):
    """Unknown session or client id."""

    code = "NOT_FOUND"


class LeaseHeld(ServiceError):
    """Another writer holds a live lease on the session."""

    code = "FAILED_PRECONDITION"


class LeaseLost(ServiceError):
    """This writer's lease expired and another writer took it (or its stream was replaced)."""

    code = "FAILED_PRECONDITION"


class PermissionDenied(ServiceError):
    """The client's role does not allow the request."""

    code = "PERMISSION_DENIED"


class TooManySessions(ServiceError):
    """The server hosts :data:`MAX_SESSIONS` sessions already."""

    code = "RESOURCE_EXHAUSTED"


# ---------------------------------------------------------------------- value types
@dataclass(frozen=True)
class TargetUpdate:
    """A validated target: ``Controller.set_target(task, **kwargs)`` accepts it as is."""

    task: str
    kwargs: Mapping[str, Any]


@dataclass(frozen=True)
class ObstacleUpdate:
    """A validated obstacle update: ``Controller.set_obstacle(name, **kwargs)`` accepts it."""

    name: str
    kwargs: Mapping[str, Any]


@dataclass(frozen=True)
class ControlInput:
    """One validated ControlRequest. ``error`` is set when it was malformed (``q`` is then the
    measured q if that part was valid, else None)."""

    seq: int
    timestamp_s: float
    q: Array | None
    qdot: Array | None
    targets: tuple[TargetUpdate, ...]
    error: InvalidInput | None = None
    obstacles: tuple[ObstacleUpdate, ...] = ()


@dataclass
class Client:
    """A client attached to a session."""

    client_id: str
    name: str
    role: Role
    last_seen: float
    streams: int = 0  # open Control / WatchTelemetry streams


@dataclass(frozen=True)
class TickResult:
    """The reply to one Control message (or the final hold of a stream)."""

    seq: int
    tick: int
    qdot: Array
    q_next: Array
    status: Status
    message: str = ""
    field: str = ""
    errors: dict[str, Array] = dataclasses.field(default_factory=dict)
    solve_time_s: float = 0.0
    active_limits: tuple[str, ...] = ()
    final: bool = False
    #: Monitored pair "geomA|geomB" → distance (m), the pairs within d_influence
    #: (``Command.distances``; empty on a hold).
    distances: Mapping[str, float] = dataclasses.field(default_factory=dict)
    #: The watchdog rule that produced this reply: "", "stale_state", "stale_target",
    #: "stale_obstacle".
    watchdog: str = ""
    #: True when this reply started a watchdog episode (counted as one trip).
    trip: bool = False


@dataclass
class ControlStream:
    """The state of one open Control stream (one per writer at a time)."""

    client_id: str
    started: bool = False
    last_seq: int | None = None
    last_rx: float | None = None
    last_ts: float | None = None
    closed: bool = False


@dataclass(frozen=True)
class Snapshot:
    """What GetStatus reports."""

    session_id: str
    config_hash: str
    tick: int
    last_seq: int
    last_status: Status | None
    last_message: str
    writer: str
    lease_held: bool
    target_age_s: float
    q: Array
    qdot: Array
    clients: tuple[tuple[str, str, Role, float], ...]
    watchdog_trips: int
    targets_version: int
    streaming: bool
    #: (obstacle, pose 4×4, age of its last update in s or −1 when never updated).
    obstacles: tuple[tuple[str, Array, float], ...] = ()
    obstacles_version: int = 0


TelemetrySink = Callable[[TickResult, "Session"], None]


def _new_id() -> str:
    return secrets.token_hex(8)


# ---------------------------------------------------------------------- the session
class Session:
    """One controller, its clients, the writer lease and the watchdog (module docstring)."""

    def __init__(self, session_id: str, config: SessionConfig, controller: Controller, now: float):
        self.session_id = session_id
        self.config = config
        self.settings: ServiceSettings = config.service
        self.ctrl = controller
        self.robot = controller.robot
        self.n = controller.robot.n
        self.created = now
        self.clients: dict[str, Client] = {}
        self.writer: str | None = None
        self.writer_seen = -math.inf
        self.stream: ControlStream | None = None
        self.tick_count = 0
        self.last_seq = 0
        self.last_status: Status | None = None
        self.last_message = ""
        self.last_q: Array | None = None
        self.last_qdot: Array = np.zeros(self.n)
        self.target_time: float | None = None
        self.targets_version = 0
        #: Obstacle name → when it was last updated (server clock, s); absent: never.
        self.obstacle_time: dict[str, float] = {}
        #: Obstacle name → (its pose 4×4 when it was last updated, the tick count then): where
        #: the prediction starts.
        self._obstacle_anchor: dict[str, tuple[Array, int]] = {}
        self.obstacles_version = 0
        self.watchdog_trips = 0
        self._decelerating = False
        self._targets_initialised = False
        self.subscribers: dict[int, tuple[int, TelemetrySink]] = {}
        self._next_sub = 0
        accel = [lim for lim in controller.limits if isinstance(lim, JointAccelerationLimit)]
        #: θ̈_max per joint (rad/s²) used by the deceleration; None: no acceleration limit.
        self.a_max: Array | None = (
            np.min([a.a_max for a in accel], axis=0) if accel else None
        )

    # ------------------------------------------------------------------ clients, lease
    def lease_live(self, now: float) -> bool:
        """True while a writer holds the lease and was heard within ``state_timeout_s``."""
        return self.writer is not None and now - self.writer_seen <= self.settings.state_timeout_s

    def attach(self, name: str, role: Role, now: float) -> Client:
        """Attach a client; a WRITER takes the lease or gets :class:`LeaseHeld`."""
        if role is Role.WRITER and self.lease_live(now):
            holder = self.clients.get(self.writer or "")
            raise LeaseHeld(
                f"session {self.session_id} has a writer ({holder.name if holder else '?'}); "
                "open it as OBSERVER or COMMANDER, or wait for the lease to expire "
                f"({self.settings.state_timeout_s:g} s after the writer goes silent)"
            )
        client = Client(_new_id(), name or "anonymous", role, now)
        self.clients[client.client_id] = client
        if role is Role.WRITER:
            self.writer, self.writer_seen = client.client_id, now
        return client

    def client(self, client_id: str, now: float | None = None) -> Client:
        """The attached client ``client_id`` (refreshing ``last_seen`` when ``now`` is given)."""
        c = self.clients.get(client_id)
        if c is None:
            raise NotFound(f"client {client_id!r} is not attached to session {self.session_id}")
        if now is not None:
            c.last_seen = now
        return c

    def detach(self, client_id: str) -> None:
        """Detach a client; frees the lease if it held it."""
        self.clients.pop(client_id, None)
        if self.writer == client_id:
            self.writer = None
        if self.stream is not None and self.stream.client_id == client_id:
            self.stream.closed = True
            self.stream = None

    def sweep(self, now: float) -> tuple[list[str], bool]:
        """Free a stale lease and detach idle clients.

        Returns the detached client ids and whether a lease expired (a watchdog trip).
        """
        expired = self.writer is not None and not self.lease_live(now)
        if expired:
            self.writer = None
            self.watchdog_trips += 1
        gone = [
            cid
            for cid, c in self.clients.items()
            if c.streams == 0 and now - c.last_seen > CLIENT_IDLE_TIMEOUT_S
        ]
        for cid in gone:
            self.detach(cid)
        return gone, expired

    # ------------------------------------------------------------------ streams
    def open_stream(self, client_id: str, now: float) -> ControlStream:
        """Start a Control stream for a WRITER (it takes a free lease; a newer stream of the
        same writer replaces an older one)."""
        c = self.client(client_id, now)
        if c.role is not Role.WRITER:
            raise PermissionDenied(f"a {c.role.value} may not stream Control; open as WRITER")
        if self.writer != client_id:
            if self.lease_live(now):
                raise LeaseLost("another writer holds the lease of this session")
            self.writer = client_id
        self.writer_seen = now
        if self.stream is not None:
            self.stream.closed = True
        self.stream = ControlStream(client_id)
        return self.stream

    def close_stream(self, stream: ControlStream) -> None:
        """The stream ended (half-close, cancel or disconnect): the lease is free at once."""
        stream.closed = True
        if self.stream is stream:
            self.stream = None
            if self.writer == stream.client_id:
                self.writer = None
        self._decelerating = False

    def _check_stream(self, stream: ControlStream, now: float) -> None:
        if stream.closed or self.stream is not stream:
            raise LeaseLost("this stream was replaced by a newer stream or the client detached")
        if self.writer != stream.client_id:
            if self.lease_live(now):
                raise LeaseLost("the lease expired and another writer took it")
            self.writer = stream.client_id
        self.writer_seen = now
        c = self.clients.get(stream.client_id)
        if c is None:
            raise LeaseLost("this client was detached")
        c.last_seen = now

    # ------------------------------------------------------------------ targets
    def set_targets(self, client_id: str, updates: tuple[TargetUpdate, ...], now: float) -> int:
        """Apply validated targets from a WRITER or COMMANDER; returns the targets version."""
        c = self.client(client_id, now)
        if c.role is Role.OBSERVER:
            raise PermissionDenied("an observer is read-only; open as COMMANDER to set targets")
        self._apply(updates, now)
        return self.targets_version

    def _apply(self, updates: tuple[TargetUpdate, ...], now: float) -> None:
        for u in updates:
            self.ctrl.set_target(u.task, **u.kwargs)
        self.target_time = now
        self.targets_version += 1

    def target_age(self, now: float) -> float:
        """Seconds since the last target update (−1: never)."""
        return -1.0 if self.target_time is None else now - self.target_time

    # ------------------------------------------------------------------ obstacles
    @property
    def obstacles(self) -> dict[str, Obstacle]:
        """The controller's obstacles by name (empty without a collision scene)."""
        scene = self.ctrl.scene
        return scene.obstacles if scene is not None else {}

    def set_obstacles(self, client_id: str, updates: tuple[ObstacleUpdate, ...], now: float) -> int:
        """Apply validated obstacle updates from a WRITER or COMMANDER; returns the version."""
        c = self.client(client_id, now)
        if c.role is Role.OBSERVER:
            raise PermissionDenied("an observer is read-only; open as COMMANDER to move obstacles")
        self._apply_obstacles(updates, now)
        return self.obstacles_version

    def _apply_obstacles(self, updates: tuple[ObstacleUpdate, ...], now: float) -> None:
        obstacles = self.obstacles
        for u in updates:
            self.ctrl.set_obstacle(u.name, **u.kwargs)
            self.obstacle_time[u.name] = now
            self._obstacle_anchor[u.name] = (obstacles[u.name].pose.copy(), self.tick_count)
        self.obstacles_version += 1

    def _predict_obstacles(self) -> None:
        """Move every updated obstacle with its last twist for the ticks since its update,
        τ = (ticks since) × Δt (constant-velocity prediction, :class:`qpkin.trajectory.ConstantTwist`),
        before the controller's step: the motion the collision limit assumes over each step."""
        obstacles, dt = self.obstacles, self.ctrl.dt
        for name, (T, tick) in self._obstacle_anchor.items():
            V = obstacles[name].twist
            if V.any():
                pose = ConstantTwist(T, V).sample((self.tick_count - tick) * dt).pose
                self.ctrl.set_obstacle(name, pose=pose)

    def obstacle_age(self, name: str, now: float) -> float:
        """Seconds since the obstacle's last update (−1: never)."""
        t = self.obstacle_time.get(name)
        return -1.0 if t is None else now - t

    def stale_obstacle(self, now: float) -> tuple[str, float] | None:
        """The first obstacle whose last update (before any: the session's creation) is older
        than its max_age_s, and that age (s); None when every obstacle is fresh (rule 5)."""
        for name, max_age in self.settings.obstacle_max_age_s.items():
            age = now - self.obstacle_time.get(name, self.created)
            if age > max_age:
                return name, age
        return None

    # ------------------------------------------------------------------ the tick
    def tick(self, stream: ControlStream, inp: ControlInput, now: float) -> TickResult:
        """One Control message → one reply (module docstring). Raises only ServiceError."""
        self._check_stream(stream, now)
        prev_seq, prev_rx, prev_ts = stream.last_seq, stream.last_rx, stream.last_ts
        stream.last_seq, stream.last_rx = inp.seq, now
        self.last_seq = inp.seq
        q = inp.q
        if inp.error is not None or q is None:
            err = inp.error or InvalidInput("q", "missing")
            q_hold = q if q is not None else self.last_q
            return self._finish(self._hold(inp.seq, Status.INVALID_INPUT, str(err), q_hold, err.field))
        if inp.timestamp_s > 0.0:
            stream.last_ts = inp.timestamp_s
        self.last_q = q
        try:
            if not stream.started:
                stream.started = True
                self._init_targets(q)
                if inp.targets:
                    self._apply(inp.targets, now)
                if inp.obstacles:
                    self._apply_obstacles(inp.obstacles, now)
                self._decelerating = False
                return self._finish(
                    self._hold(inp.seq, Status.OK, "first tick of the stream: holding the measured state", q)
                )
            if inp.targets:
                self._apply(inp.targets, now)
            if inp.obstacles:
                self._apply_obstacles(inp.obstacles, now)
            stale = self._stale_state(inp, prev_seq, prev_rx, prev_ts, now)
            if stale:
                self.watchdog_trips += 1
                self._decelerating = False
                r = self._hold(inp.seq, Status.STALE_STATE, stale, q)
                return self._finish(_with(r, watchdog="stale_state", trip=True))
            old = self.stale_obstacle(now)
            if old is not None:
                name, age = old
                max_age = self.settings.obstacle_max_age_s[name]
                why = f"obstacle {name!r} not updated for {age:.3f} s (max_age_s {max_age:g} s)"
                return self._finish(self._decelerate(inp.seq, q, why, "stale_obstacle"))
            age = self.target_age(now)
            if age > self.settings.target_timeout_s:
                why = f"no targets for {age:.3f} s (target_timeout {self.settings.target_timeout_s:g} s)"
                return self._finish(self._decelerate(inp.seq, q, why, "stale_target"))
            self._decelerating = False
            self._predict_obstacles()
            cmd = self.ctrl.step(q)
        except QpkinError as exc:  # a target the pre-validation let through, or a bad q
            fld = exc.field if isinstance(exc, InvalidInput) else "targets"
            return self._finish(self._hold(inp.seq, Status.INVALID_INPUT, str(exc), q, fld))
        return self._finish(
            TickResult(
                seq=inp.seq,
                tick=self.tick_count,
                qdot=cmd.qdot,
                q_next=cmd.q_next,
                status=cmd.status,
                message=cmd.message,
                errors=cmd.errors,
                solve_time_s=cmd.solve_time_s,
                active_limits=cmd.active_limits,
                distances=cmd.distances,  # a dict of its own per command (Controller.step)
            )
        )

    def final_hold(self, stream: ControlStream, message: str) -> TickResult:
        """The last reply of a stream (server shutdown): a hold at the last measured state."""
        seq = stream.last_seq if stream.last_seq is not None else 0
        r = self._hold(seq, Status.STALE_STATE, message, self.last_q)
        return self._finish(_with(r, final=True))

    def _stale_state(
        self,
        inp: ControlInput,
        prev_seq: int | None,
        prev_rx: float | None,
        prev_ts: float | None,
        now: float,
    ) -> str:
        timeout = self.settings.state_timeout_s
        if prev_seq is not None and inp.seq != prev_seq + 1:
            what = "gap" if inp.seq > prev_seq + 1 else ("repeat" if inp.seq == prev_seq else "reversal")
            return f"seq {what}: got {inp.seq} after {prev_seq}; holding"
        if prev_rx is not None and now - prev_rx > timeout:
            return f"no state for {now - prev_rx:.3f} s (state_timeout {timeout:g} s); holding"
        if inp.timestamp_s > 0.0 and prev_ts is not None:
            if inp.timestamp_s <= prev_ts:
                return f"timestamp_s went backwards ({inp.timestamp_s!r} after {prev_ts!r}); holding"
            if inp.timestamp_s - prev_ts > timeout:
                return (
                    f"timestamps {inp.timestamp_s - prev_ts:.3f} s apart "
                    f"(state_timeout {timeout:g} s); holding"
                )
        return ""

    def _init_targets(self, q: Array) -> None:
        self.robot.update(q)
        for t in self.ctrl.tasks.values():
            t.init_target(self.robot, q)
        self._targets_initialised = True

    def _errors(self, q: Array | None) -> dict[str, Array]:
        if q is None or not self._targets_initialised:
            return {}
        self.robot.update(q)
        return {name: t.rows(self.robot, q).error for name, t in self.ctrl.tasks.items()}

    def _hold(
        self, seq: int, status: Status, message: str, q: Array | None, fld: str = ""
    ) -> TickResult:
        ctrl = self.ctrl
        qdot = np.zeros(self.n)
        if q is None:
            q_next = _EMPTY
        else:
            q_next = np.clip(q, self.robot.q_min, self.robot.q_max)
            ctrl.q_ref = q_next.copy()
        ctrl.qdot_prev = qdot.copy()
        return TickResult(
            seq=seq,
            tick=self.tick_count,
            qdot=qdot,
            q_next=q_next,
            status=status,
            message=message,
            field=fld,
            errors=self._errors(q),
        )

    def _decelerate(self, seq: int, q: Array, why: str, watchdog: str) -> TickResult:
        """Rules 5 and 6: θ̇ ramps down within the acceleration bound; ``why`` starts the message."""
        ctrl = self.ctrl
        prev = ctrl.qdot_prev
        dt = ctrl.dt
        if self.a_max is None:
            s = 0.0
        else:
            speed = np.abs(prev)
            moving = speed > 0.0
            ratio = self.a_max[moving] * dt / speed[moving] if moving.any() else np.ones(1)
            s = float(max(0.0, 1.0 - np.min(ratio)))
        qdot = s * prev
        base = q if ctrl.integrate_from == "measured" or ctrl.q_ref is None else ctrl.q_ref
        q_next = np.clip(base + qdot * dt, self.robot.q_min, self.robot.q_max)
        ctrl.qdot_prev = qdot
        ctrl.q_ref = q_next
        trip = not self._decelerating
        if trip:
            self.watchdog_trips += 1
        self._decelerating = True
        return TickResult(
            seq=seq,
            tick=self.tick_count,
            qdot=qdot,
            q_next=q_next,
            status=Status.STALE_TARGET,
            message=f"{why}: " + ("decelerating" if s > 0.0 else "stopped"),
            errors=self._errors(q),
            watchdog=watchdog,
            trip=trip,
        )

    def _finish(self, r: TickResult) -> TickResult:
        self.tick_count += 1
        self.last_status = r.status
        self.last_message = r.message
        self.last_qdot = r.qdot
        for decimation, sink in self.subscribers.values():
            if r.final or r.tick % decimation == 0:
                sink(r, self)
        return r

    # ------------------------------------------------------------------ telemetry
    def subscribe(self, sink: TelemetrySink, decimation: int = 0) -> int:
        """Call ``sink(result, session)`` every ``decimation`` ticks (0: the config's)."""
        d = decimation if decimation > 0 else self.settings.telemetry_decimation
        key = self._next_sub
        self._next_sub += 1
        self.subscribers[key] = (max(1, int(d)), sink)
        return key

    def unsubscribe(self, key: int) -> None:
        self.subscribers.pop(key, None)

    # ------------------------------------------------------------------ status
    def snapshot(self, now: float) -> Snapshot:
        """The state GetStatus reports."""
        live = self.lease_live(now)
        holder = self.clients.get(self.writer or "") if live else None
        return Snapshot(
            session_id=self.session_id,
            config_hash=self.config.config_hash,
            tick=self.tick_count,
            last_seq=self.last_seq,
            last_status=self.last_status,
            last_message=self.last_message,
            writer=holder.name if holder else "",
            lease_held=live,
            target_age_s=self.target_age(now),
            q=self.last_q if self.last_q is not None else _EMPTY,
            qdot=self.last_qdot,
            clients=tuple((c.client_id, c.name, c.role, now - c.last_seen) for c in self.clients.values()),
            watchdog_trips=self.watchdog_trips,
            targets_version=self.targets_version,
            streaming=self.stream is not None,
            obstacles=tuple(
                (name, o.pose.copy(), self.obstacle_age(name, now))
                for name, o in self.obstacles.items()
            ),
            obstacles_version=self.obstacles_version,
        )


def _with(r: TickResult, **changes: object) -> TickResult:
    return dataclasses.replace(r, **changes)  # type: ignore[arg-type]


# ---------------------------------------------------------------------- all sessions
class Registry:
    """Every session of a server."""

    def __init__(self, max_sessions: int = MAX_SESSIONS) -> None:
        self.sessions: dict[str, Session] = {}
        self.max_sessions = max_sessions

    def create(self, config: SessionConfig, controller: Controller, now: float) -> Session:
        """A new session (no client yet)."""
        if len(self.sessions) >= self.max_sessions:
            raise TooManySessions(f"this server hosts {self.max_sessions} sessions already")
        s = Session(_new_id(), config, controller, now)
        self.sessions[s.session_id] = s
        return s

    def get(self, session_id: str) -> Session:
        """The session ``session_id`` or :class:`NotFound`."""
        s = self.sessions.get(session_id)
        if s is None:
            raise NotFound(f"no session {session_id!r}")
        return s

    def detach(self, session_id: str, client_id: str) -> bool:
        """Detach a client; returns True when that ended the session (no client left)."""
        s = self.get(session_id)
        s.client(client_id)
        s.detach(client_id)
        if not s.clients:
            del self.sessions[session_id]
            return True
        return False

    def sweep(self, now: float) -> tuple[list[tuple[str, str]], list[str]]:
        """Sweep every session and drop those without clients.

        Returns the detached (session, client) pairs and the sessions whose lease expired.
        """
        detached: list[tuple[str, str]] = []
        expired: list[str] = []
        for sid, s in list(self.sessions.items()):
            gone, lease_expired = s.sweep(now)
            detached += [(sid, cid) for cid in gone]
            if lease_expired:
                expired.append(sid)
            if not s.clients and s.stream is None:
                del self.sessions[sid]
        return detached, expired
