"""Text → validated :class:`QpkinConfig`, or every problem as ``"<field.path> (line N): <what>"``.

Three passes, each collecting every problem it finds before the next one runs:

1. YAML: syntax (with the parser's line), duplicate keys, a document that is not a mapping;
2. schema (pydantic): unknown keys (with "did you mean"), types, ranges, missing fields,
   unknown kinds;
3. semantics, against the robot model: each task and limit is built by its own class and
   bound to the robot, and what the core rejects (:class:`~qpkin.InvalidInput`,
   :class:`~qpkin.UnknownFrame`) becomes a problem at the field's path; then what only the
   whole file can tell: duplicate task names, per-axis list lengths, joint names of posture
   targets, the trajectory's task and kind, the plant timestep; finally building the controller
   and the reference, with any :class:`~qpkin.QpkinError` turned into a message.

Nothing here raises anything but :class:`~qpkin.ConfigError` for a bad input.
"""

from __future__ import annotations

import difflib
import inspect
import re
import types
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, Union, get_args, get_origin

from pydantic import BaseModel, ValidationError

from ..errors import ConfigError, InvalidInput, ModelWarning, QpkinError, UnknownFrame
from ..limits import KINDS as LIMIT_KINDS
from ..limits import SceneLimit
from ..obstacles import Obstacle, Scene
from ..robot import Robot
from ..tasks import KINDS as TASK_KINDS
from ..tasks import JointReferenced, PoseReferenced, Task
from . import build as b
from . import kinds, schema
from . import models as m
from .yamlio import Parsed, Path_, YamlSyntaxError, format_path, parse

Problem = tuple[Path_, str]


def _unions() -> dict[tuple[str | int, ...], tuple[str, ...]]:
    """Where a discriminated union sits (pydantic puts the tag into the error location there),
    and its kinds."""
    return {
        ("tasks", "*"): TASK_KINDS.kinds(),
        ("limits", "*"): LIMIT_KINDS.kinds(),
        ("trajectory",): (
            m.CARTESIAN_TRAJECTORY_KINDS + m.JOINT_TRAJECTORY_KINDS + m.MULTI_TASK_TRAJECTORY_KINDS
        ),
        ("plant",): ("ideal", "mujoco"),
        ("obstacles", "*", "motion"): m.OBSTACLE_MOTION_KINDS,
    }


def _pattern(path: Path_) -> tuple[str | int, ...]:
    return tuple("*" if isinstance(p, int) else p for p in path)


# ---------------------------------------------------------------------------------------------
# pass 2: pydantic errors → (path, message)
# ---------------------------------------------------------------------------------------------


def _strip(ann: Any) -> Any:
    while get_origin(ann) is Annotated:
        ann = get_args(ann)[0]
    return ann


def _kind_of(model: type[BaseModel]) -> tuple[Any, ...]:
    f = model.model_fields.get("kind")
    return get_args(_strip(f.annotation)) if f is not None else ()


def _model_of(ann: Any, value: Any) -> type[BaseModel] | None:
    ann = _strip(ann)
    if inspect.isclass(ann) and issubclass(ann, BaseModel):
        return ann
    if get_origin(ann) in (Union, types.UnionType):
        cands = [c for a in get_args(ann) if (c := _model_of(a, value)) is not None]
        if len(cands) == 1:
            return cands[0]
        kind = value.get("kind") if isinstance(value, dict) else None
        for c in cands:
            if kind in _kind_of(c):
                return c
    return None


def _item_of(ann: Any) -> Any:
    ann = _strip(ann)
    if get_origin(ann) in (Union, types.UnionType):
        for a in get_args(ann):
            if get_origin(_strip(a)) is list:
                return get_args(_strip(a))[0]
    if get_origin(ann) is list:
        return get_args(ann)[0]
    return None


def model_at(path: Path_, data: Any) -> type[BaseModel] | None:
    """The model class that validates the mapping at ``path`` of ``data`` (None if not a model)."""
    ann: Any = schema.config_model()
    cur = data
    for el in path:
        if isinstance(el, int):
            ann = _item_of(ann)
            cur = cur[el] if isinstance(cur, list) and 0 <= el < len(cur) else None
        else:
            model = _model_of(ann, cur)
            if model is None or el not in model.model_fields:
                return None
            ann = model.model_fields[el].annotation
            cur = cur.get(el) if isinstance(cur, dict) else None
        if ann is None:
            return None
    return _model_of(ann, cur)


def _data_path(loc: tuple[str | int, ...], data: Any) -> Path_:
    """Pydantic's location with the union tags removed, as a path into the data."""
    out: list[str | int] = []
    cur = data
    unions = _unions()
    tagged = -1  # the length of ``out`` at which a tag was skipped (once per union)
    for el in loc:
        if (
            tagged != len(out)
            and _pattern(tuple(out)) in unions
            and isinstance(cur, dict)
            and isinstance(el, str)
            and el == cur.get("kind")
        ):
            tagged = len(out)
            continue  # the discriminator's tag, not a key of the data
        out.append(el)
        if isinstance(cur, dict):
            cur = cur.get(el)
        elif isinstance(cur, list) and isinstance(el, int) and 0 <= el < len(cur):
            cur = cur[el]
        else:
            cur = None
    return tuple(out)


def _short(value: Any) -> str | None:
    if isinstance(value, (dict, list)):
        return None
    r = repr(value)
    return r if len(r) <= 60 else r[:57] + "..."


_CLEAN = ("Value error, ", "Assertion failed, ")


def _message(err: Any, path: Path_, data: Any) -> tuple[Path_, str]:
    typ = err["type"]
    msg: str = err["msg"]
    for prefix in _CLEAN:
        if msg.startswith(prefix):
            msg = msg[len(prefix) :]
    pat = _pattern(path)
    unions = _unions()
    if typ in ("union_tag_invalid", "union_tag_not_found") and pat in unions:
        kinds = ", ".join(unions[pat])
        if typ == "union_tag_invalid":
            return (*path, "kind"), f"unknown kind {err['ctx']['tag']!r}; kinds: {kinds}"
        return (*path, "kind"), f"missing key 'kind'; kinds: {kinds}"
    if typ == "extra_forbidden":
        model = model_at(path[:-1], data)
        key = path[-1]
        text = f"unknown key {key!r}"
        if model is not None:
            valid = [k for k in model.model_fields if k != "kind"]
            close = difflib.get_close_matches(str(key), valid, n=1, cutoff=0.6)
            if close:
                text += f"; did you mean {close[0]!r}?"
            text += f" valid keys here: {', '.join(valid)}"
        return path, text
    if typ == "missing":
        return path, "required key is missing"
    shown = _short(err.get("input"))
    if shown is not None and typ not in ("value_error", "assertion_error") and "got" not in msg:
        msg += f" (got {shown})"
    return path, msg[0].lower() + msg[1:] if msg[:1].isupper() and not msg[1:2].isupper() else msg


def schema_problems(parsed: Parsed) -> tuple[schema.QpkinConfig | None, list[Problem]]:
    """Validate the data against the models; every pydantic error becomes one problem."""
    try:
        return schema.config_model().model_validate(parsed.data), []
    except ValidationError as exc:
        out: list[Problem] = []
        for err in exc.errors():
            path = _data_path(tuple(err["loc"]), parsed.data)
            out.append(_message(err, path, parsed.data))
        return None, out


# ---------------------------------------------------------------------------------------------
# pass 3: semantics against the robot
# ---------------------------------------------------------------------------------------------


def _known(kind: str, name: str, known: tuple[str, ...]) -> str:
    close = difflib.get_close_matches(name, known, n=1, cutoff=0.6)
    hint = f"; did you mean {close[0]!r}?" if close else ";"
    plural = "axes" if kind == "axis" else kind + "s"
    return f"unknown {kind} {name!r}{hint} {plural}: {', '.join(known)}"


def _count(value: Any, n: int, names: tuple[str, ...], path: Path_, what: str) -> list[Problem]:
    if isinstance(value, list) and len(value) != n:
        return [(path, f"{what}: expected 1 or {n} values ({', '.join(names)}), got {len(value)}")]
    return []


def _joint_values(value: Any, names: tuple[str, ...], path: Path_) -> list[Problem]:
    if isinstance(value, dict):
        return [((*path, k), _known("joint", k, names)) for k in value if k not in names]
    if isinstance(value, list) and len(value) != len(names):
        return [(path, f"expected {len(names)} values ({', '.join(names)}), got {len(value)}")]
    return []


def _load_robot(cfg: m.ConfigBase) -> tuple[Robot | None, list[Problem]]:
    """The configured robot, checking the model file, the joint subset and velocity limits."""
    spec = cfg.robot
    where: Path_ = ("robot", "builtin") if spec.builtin is not None else ("robot", "model")
    path = b.model_path(cfg)
    if not path.is_file():
        return None, [(where, f"no such model file: {path}")]
    try:
        with warnings.catch_warnings():  # the robot is loaded again below, warning then
            warnings.simplefilter("ignore", ModelWarning)
            full = Robot.load(path, package_dirs=b.package_dirs(cfg))
    except QpkinError as exc:
        return None, [(where, str(exc.problem if isinstance(exc, InvalidInput) else exc))]
    problems: list[Problem] = []
    every = full.joint_names
    leaders = {c.follower: c.leader for c in full.couplings}
    chosen = tuple(spec.joints) if spec.joints is not None else every
    if spec.joints is not None:
        seen: dict[str, int] = {}
        for i, j in enumerate(spec.joints):
            if j in leaders:
                problems.append(
                    (
                        ("robot", "joints", i),
                        f"joint {j!r} follows {leaders[j]!r} (a coupling): list its leader",
                    )
                )
            elif j not in every:
                problems.append((("robot", "joints", i), _known("joint", j, every)))
            elif j in seen:
                problems.append((("robot", "joints", i), f"joint {j!r} is listed twice"))
            seen.setdefault(j, i)
    for j in spec.velocity_limits:
        if j not in chosen:
            problems.append((("robot", "velocity_limits", j), _known("joint", j, chosen)))
    if spec.home is not None:
        problems += _joint_values(spec.home, chosen, ("robot", "home"))
    if problems:
        return None, problems
    try:
        return b.build_robot(cfg), []
    except InvalidInput as exc:
        field = ("robot", "home") if exc.field == "home" else ("robot",)
        return None, [(field, exc.problem if exc.field == "home" else str(exc))]
    except QpkinError as exc:
        return None, [(("robot",), str(exc))]


def _core_path(at: Path_, field: str) -> Path_:
    """``at`` + the part of a core field name after its first dot, as path elements:
    ``("tasks", 0)`` + ``"tcp.mask[1]"`` → ``("tasks", 0, "mask", 1)``."""
    _, dot, rest = field.partition(".")
    out: list[str | int] = list(at)
    for part in re.findall(r"[^.\[\]]+|\[\d+\]", rest if dot else ""):
        out.append(int(part[1:-1]) if part.startswith("[") else part)
    return tuple(out)


def _unknown_name(at: Path_, spec: Any, exc: UnknownFrame) -> Problem:
    """An UnknownFrame of the core, at the field of ``spec`` that holds the name."""
    for key in type(spec).model_fields:
        v = getattr(spec, key)
        if v == exc.name:
            return (*at, key), _known(exc.kind, exc.name, exc.known)
        if isinstance(v, list) and exc.name in v:
            return (*at, key, v.index(exc.name)), _known(exc.kind, exc.name, exc.known)
    return at, _known(exc.kind, exc.name, exc.known)


_PER_AXIS = {get_args(m.PerAxis)[1], get_args(m.PerAxisPositive)[1]}  # their validators


def _per_axis_fields(spec: Any) -> list[str]:
    """The fields of a spec that take a scalar or one value per axis / joint (m.PerAxis)."""
    out = []
    for key, f in type(spec).model_fields.items():
        inner = [md for a in get_args(f.annotation) for md in getattr(a, "__metadata__", ())]
        if any(md in _PER_AXIS for md in (*f.metadata, *inner)):
            out.append(key)
    return out


def _task_problems(cfg: m.ConfigBase, robot: Robot, q0: Any) -> list[Problem]:
    out: list[Problem] = []
    first: dict[str, int] = {}
    for i, t in enumerate(cfg.tasks):
        at: Path_ = ("tasks", i)
        if t.name in first:
            out.append(((*at, "name"), f"task name {t.name!r} is already used by tasks[{first[t.name]}]"))
        first.setdefault(t.name, i)
        try:
            task: Task = b.build_task(t)
            task.bind(robot)
        except InvalidInput as exc:
            out.append((_core_path(at, exc.field), exc.problem))
            continue
        except UnknownFrame as exc:
            out.append(_unknown_name(at, t, exc))
            continue
        axes = task.axes  # the per-axis counts (gain, weight, mask) are the core's (Task.bind)
        tgt = getattr(t, "target", None)
        if isinstance(tgt, m.PostureTarget):
            for key in ("q", "qdot"):
                v = getattr(tgt, key)
                if v is not None:
                    out += _joint_values(v, axes, (*at, "target", key))
    return out


def _scene(cfg: m.ConfigBase, robot: Robot) -> tuple[Scene | None, list[Problem]]:
    """The collision scene of the robot and the obstacles, as the controller builds it."""
    try:
        return Scene(robot, b.build_obstacles(cfg)), []
    except InvalidInput as exc:
        return None, [(_obstacle_path(cfg, exc.field) or ("obstacles",), exc.problem)]


def _limit_problems(cfg: m.ConfigBase, robot: Robot, scene: Scene | None) -> list[Problem]:
    out: list[Problem] = []
    n, names = robot.n, robot.joint_names
    built = []
    for i, lim in enumerate(cfg.limits):
        at: Path_ = ("limits", i)
        try:
            built.append(b.build_limit(lim))
        except InvalidInput as exc:
            out.append((_core_path(at, exc.field), exc.problem))
            continue
        for key in _per_axis_fields(lim):
            out += _count(getattr(lim, key), n, names, (*at, key), f"one {key} per joint")
    if out:
        return out
    siblings = tuple(built)
    for i, (lim, obj) in enumerate(zip(cfg.limits, built, strict=True)):
        at = ("limits", i)
        try:
            if isinstance(obj, SceneLimit):
                if scene is None:
                    continue  # the obstacles' problems are reported
                obj.bind_scene(scene)
            obj.bind(robot, siblings)
        except InvalidInput as exc:
            out.append((_core_path(at, exc.field), exc.problem))
        except UnknownFrame as exc:
            out.append(_unknown_name(at, lim, exc))
    return out


_OBSTACLE_FIELD = re.compile(r"^obstacle\[(?P<name>[^\]]*)\]\.(?P<key>\w+)$")


def _obstacle_path(cfg: m.ConfigBase, field: str) -> Path_ | None:
    """The path of a core obstacle field (``obstacle[ball].size`` → obstacles.<i>.size)."""
    match = _OBSTACLE_FIELD.match(field)
    if match is None:
        return ("obstacles",) if field in ("obstacles", "obstacle.name") else None
    for i, o in enumerate(cfg.obstacles):
        if o.name == match["name"]:
            key = match["key"]
            return ("obstacles", i, key if key in type(o).model_fields else "position")
    return ("obstacles",)


def _obstacle_problems(cfg: m.ConfigBase) -> list[Problem]:
    """Each obstacle built by :class:`qpkin.Obstacle` (its sizes per shape), unique names, and
    waypoint motions after t = 0 with increasing times."""
    out: list[Problem] = []
    first: dict[str, int] = {}
    for i, o in enumerate(cfg.obstacles):
        at: Path_ = ("obstacles", i)
        if o.name in first:
            used = f"obstacle name {o.name!r} is already used by obstacles[{first[o.name]}]"
            out.append(((*at, "name"), used))
        first.setdefault(o.name, i)
        try:
            Obstacle(o.name, o.shape, o.size, b.obstacle_pose(o))
        except InvalidInput as exc:
            out.append((_obstacle_path(cfg, exc.field) or at, exc.problem))
        if isinstance(o.motion, m.WaypointsMotionSpec):
            prev = 0.0
            for k, pt in enumerate(o.motion.points):
                if not pt.t > prev:
                    what = "after the previous" if k else "after the start, t ="
                    out.append(((*at, "motion", "points", k, "t"), f"time {pt.t} s is not {what} {prev} s"))
                prev = pt.t
    return out


def _trajectory_problems(cfg: m.ConfigBase, robot: Robot) -> list[Problem]:
    spec = cfg.trajectory
    if spec is None:
        return []
    if isinstance(spec, m.MultiTaskTrajectorySpec):
        p = Path(spec.path)
        p = p if p.is_absolute() else cfg.base_dir / p
        return [] if p.is_file() else [(("trajectory", "path"), f"no such file: {p}")]
    names = tuple(t.name for t in cfg.tasks)
    if spec.task not in names:
        return [(("trajectory", "task"), _known("task", spec.task, names))]
    task = b.task_spec(cfg, spec.task)
    out: list[Problem] = []
    cls = kinds.task_class(task)
    if isinstance(spec, m.JointSineTrajectorySpec):
        if not issubclass(cls, JointReferenced):
            return [
                (
                    ("trajectory", "kind"),
                    f"joint_sine drives a posture task; task {spec.task!r} is {task.kind}",
                )
            ]
        obj = b.build_task(task)
        obj.bind(robot)
        axes = obj.axes
        for k, j in enumerate(spec.joints):
            if j not in axes:
                out.append(
                    (("trajectory", "joints", k), _known("joint", j, axes) + f" (of task {spec.task!r})")
                )
        out += _count(
            spec.amplitude,
            len(spec.joints),
            tuple(spec.joints),
            ("trajectory", "amplitude"),
            "one amplitude per listed joint",
        )
    elif not issubclass(cls, PoseReferenced):
        cartesian = [k for k, c in TASK_KINDS.classes().items() if issubclass(c, PoseReferenced)]
        out.append(
            (
                ("trajectory", "kind"),
                f"{spec.kind} drives a Cartesian task ({', '.join(cartesian)}); "
                f"task {spec.task!r} is {task.kind} (use joint_sine for a posture task)",
            )
        )
    if isinstance(spec, m.WaypointsTrajectorySpec) and spec.path is not None:
        p = Path(spec.path)
        p = p if p.is_absolute() else cfg.base_dir / p
        if not p.is_file():
            out.append((("trajectory", "path"), f"no such file: {p}"))
    if isinstance(spec, m.WaypointsTrajectorySpec) and spec.points is not None:
        ts = [pt.t for pt in spec.points]
        for k in range(1, len(ts)):
            if not ts[k] > ts[k - 1]:
                out.append(
                    (
                        ("trajectory", "points", k, "t"),
                        f"time {ts[k]} s is not after the previous {ts[k - 1]} s",
                    )
                )
    return out


def _plant_problems(cfg: m.ConfigBase, robot: Robot) -> list[Problem]:
    p = cfg.plant
    out: list[Problem] = []
    if isinstance(p, m.MujocoPlantSpec):
        if p.timestep > cfg.controller.dt:
            out.append(
                (
                    ("plant", "timestep"),
                    f"{p.timestep} s is coarser than controller.dt = {cfg.controller.dt} s",
                )
            )
        velocity = p.servo == "velocity" or (
            p.servo == "auto" and cfg.controller.integrate_from == "measured"
        )
        if velocity and p.kp is not None:
            out.append(
                (
                    ("plant", "kp"),
                    "a velocity servo has no position gain (servo auto is velocity "
                    "with integrate_from measured); give kv only, or servo: position",
                )
            )
        for key in ("kp", "kv"):
            out += _count(getattr(p, key), robot.n, robot.joint_names, ("plant", key), f"one {key} per joint")
    if cfg.run.duration < cfg.controller.dt:
        out.append(
            (("run", "duration"), f"{cfg.run.duration} s is shorter than one tick ({cfg.controller.dt} s)")
        )
    return out


def _field_path(cfg: m.ConfigBase, field: str) -> Path_:
    """Map a core InvalidInput field (e.g. "tcp.gain", "trajectory.amplitude") to a path."""
    obstacle = _obstacle_path(cfg, field)
    if obstacle is not None:
        return obstacle
    head = field.partition(".")[0]
    for i, t in enumerate(cfg.tasks):
        if t.name == head:
            return _core_path(("tasks", i), field)
    if head in ("trajectory", "robot", "controller", "plant"):
        return _core_path((head,), field)
    return ()


def _build_problems(cfg: m.ConfigBase, robot: Robot) -> list[Problem]:
    """Build the controller and the reference; turn what the core rejects into problems."""
    try:
        b.build_controller(cfg, robot)
        q0 = b.initial_q(cfg, robot)
        b.build_reference(cfg, robot, q0)
    except InvalidInput as exc:
        return [(_field_path(cfg, exc.field), exc.problem)]
    except UnknownFrame as exc:
        return [((), str(exc))]
    except QpkinError as exc:
        return [((), str(exc))]
    return []


def semantic_problems(cfg: m.ConfigBase) -> list[Problem]:
    """Every problem of a schema-valid configuration against its robot (pass 3)."""
    robot, problems = _load_robot(cfg)
    if robot is None:
        return problems
    q0: Any = None
    if cfg.robot.q0 is not None:
        bad = _joint_values(cfg.robot.q0, robot.joint_names, ("robot", "q0"))
        if bad:
            problems += bad
        else:
            q0 = b.initial_q(cfg, robot)
            for k, j in enumerate(robot.joint_names):
                if not robot.q_min[k] <= q0[k] <= robot.q_max[k]:
                    key: str | int = j if isinstance(cfg.robot.q0, dict) else k
                    problems.append(
                        (
                            ("robot", "q0", key),
                            f"{q0[k]} rad is outside the range of {j}: "
                            f"[{robot.q_min[k]:.4g}, {robot.q_max[k]:.4g}] rad",
                        )
                    )
    problems += _task_problems(cfg, robot, q0)
    obstacle_problems = _obstacle_problems(cfg)
    scene, scene_problems = _scene(cfg, robot) if not obstacle_problems else (None, [])
    problems += obstacle_problems + scene_problems
    problems += _limit_problems(cfg, robot, scene)
    problems += _trajectory_problems(cfg, robot)
    problems += _plant_problems(cfg, robot)
    if not problems:
        problems += _build_problems(cfg, robot)
    return problems


# ---------------------------------------------------------------------------------------------
# the entry point
# ---------------------------------------------------------------------------------------------


def _render(problems: list[tuple[Path_, int | None, str]]) -> list[str]:
    out = []
    for path, line, msg in problems:
        where = f" (line {line})" if line is not None else ""
        out.append(f"{format_path(path)}{where}: {msg}")
    return out


def validate_text(
    text: str,
    source: str = "<string>",
    base_dir: Path | None = None,
    on_schema_valid: Callable[[schema.QpkinConfig], None] | None = None,
) -> schema.QpkinConfig:
    """Parse, validate and check a YAML text; raises ConfigError with every problem found.

    ``on_schema_valid(cfg)`` is called once the text matches the schema, before the checks
    against the robot (which build the controller and the reference, and so load numba's
    kernels); ``cfg`` may still fail those checks.
    """
    try:
        parsed = parse(text)
    except YamlSyntaxError as exc:
        raise ConfigError(_render([((), exc.line, exc.message)]), source) from None
    located = list(parsed.problems)
    if parsed.data is None:
        located.append(((), 1, "the document is empty; expected a mapping with robot and tasks"))
    elif not isinstance(parsed.data, dict):
        located.append(
            (
                (),
                parsed.line_of(()),
                f"expected a mapping with robot and tasks, got a {type(parsed.data).__name__}",
            )
        )
    if located:
        raise ConfigError(_render(located), source)
    cfg, problems = schema_problems(parsed)
    if cfg is not None:
        cfg._source = source
        cfg._base_dir = base_dir
        cfg._text = text
        if on_schema_valid is not None:
            on_schema_valid(cfg)
        problems = semantic_problems(cfg)
    if problems:
        raise ConfigError(_render([(p, parsed.line_of(p), msg) for p, msg in problems]), source)
    assert cfg is not None
    return cfg
