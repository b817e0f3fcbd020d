"""Drawing :class:`~qpkin.view.frame.ViewFrame` s with rerun: the 3-D scene, the plots, the status.

Entity tree (timelines ``tick`` (sequence) and ``time`` (s)):

- ``world/robot/<body>``: the body pose (``Transform3D``, every frame); its geoms are children
  in the body frame (``Capsules3D``, ``Cylinders3D``, ``Boxes3D``, ``Ellipsoids3D``, ``Mesh3D``),
  logged once, re-coloured when their colour changes;
- ``world/tasks/<task>/current`` and ``.../target``: the task frame and its target, with axes;
- ``world/tasks/<task>/trail`` and ``.../target_path``: the frame's and the target's path so far
  (every :attr:`RerunScene.path_every` frames);
- ``world/distances/<pair>``: the closest-distance segment of each monitored pair within
  d_influence (collision limits), labelled with its distance in mm, green while positive, red
  when penetrating, and cleared when the pair leaves; ``world/obstacles/<name>``: each
  obstacle's pose (every frame), its shape a child logged once (:func:`obstacle_archetype`);
- ``plots/error/<task> <quantity>``: task error norms in mm or mrad;
  ``plots/solve_time``: QP solve time in µs; ``plots/active_limits``: number of active bounds;
  ``plots/closest_distance``: the smallest distance of the frame's segments in mm (obstacles);
  ``plots/joints/q`` (rad) and ``plots/joints/closeness`` (0..1) per joint;
- ``status``: markdown with tick, time, status, errors, the tasks that make no progress
  (``Command.stalled``) and active limits (every :attr:`RerunScene.status_every` frames);
  ``log``: a line whenever the status, the stalled tasks or the set of active limits changes.

A link's geoms are coloured by how close the joint that moves it is to a limit
(:func:`~qpkin.view.scene.limit_closeness`, quantised to eighths so colours are re-sent only
when they change).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from ..status import stall_message
from .frame import Array, ObstacleShape, Segment, TaskFrame, ViewFrame
from .scene import Geom, Kinematics, joint_bodies, limit_closeness, limit_rgb, robot_geoms

#: Timelines of every logged value.
TICK_TIMELINE = "tick"
TIME_TIMELINE = "time"
#: At most this many points per drawn path (older points are thinned out, every other one).
MAX_PATH_POINTS = 2000
#: Length of the drawn frame axes (m).
AXIS_LENGTH = 0.08
_KINDS = {
    "FrameTask": "frame",
    "RelativeFrameTask": "frame",
    "PositionTask": "position",
    "OrientationTask": "orientation",
    "PostureTask": "posture",
    "relative_frame": "frame",
}


def task_kind(kind: str) -> str:
    """A task kind as the config names it (``frame``, ``position``, ...), from either spelling."""
    return _KINDS.get(kind, kind)


#: The unit of each plotted error quantity.
UNITS = {"position": "mm", "orientation": "mrad", "joint": "mrad"}


def error_series(kind: str, e: Array) -> dict[str, float]:
    """The plotted norms of one task error: position in mm (‖e_lin‖), orientation and joint
    errors in mrad (‖e_ang‖, ‖θ_d − θ‖). Frame tasks give both, over all their axes."""
    k = task_kind(kind)
    e = np.asarray(e, dtype=np.float64)
    if k == "frame" and e.size == 6:
        return {"position": 1e3 * float(np.linalg.norm(e[:3])),
                "orientation": 1e3 * float(np.linalg.norm(e[3:]))}
    if k == "position":
        return {"position": 1e3 * float(np.linalg.norm(e))}
    if k == "orientation":
        return {"orientation": 1e3 * float(np.linalg.norm(e))}
    if k == "posture":
        return {"joint": 1e3 * float(np.linalg.norm(e))}
    return {}


def _part(name: str) -> str:
    return str(rr.escape_entity_path_part(name))


def _xyzw(wxyz: Array) -> list[float]:
    return [float(wxyz[1]), float(wxyz[2]), float(wxyz[3]), float(wxyz[0])]


def _rgb255(rgba: Array) -> Array:
    return np.asarray(np.clip(rgba[:3], 0.0, 1.0) * 255.0, dtype=np.float64)


def geom_archetype(g: Geom, rgb: Array) -> Any:
    """The rerun archetype of one geom at its pose in the body frame, coloured ``rgb`` (0..255).

    MuJoCo's capsule/cylinder is centred on its origin along z with half length h; rerun's
    capsule runs from its origin to (0, 0, length), so it is shifted by −h along the geom's z.
    """
    color = [int(c) for c in rgb] + [int(255 * float(np.clip(g.rgba[3], 0.0, 1.0)))]
    quat = rr.Quaternion(xyzw=_xyzw(g.quat))
    if g.kind == "sphere":
        return rr.Ellipsoids3D(half_sizes=[[g.size[0]] * 3], centers=[g.pos], quaternions=[quat],
                               colors=[color], fill_mode="solid")
    if g.kind == "ellipsoid":
        return rr.Ellipsoids3D(half_sizes=[g.size[:3]], centers=[g.pos], quaternions=[quat],
                               colors=[color], fill_mode="solid")
    if g.kind == "box":
        return rr.Boxes3D(half_sizes=[g.size[:3]], centers=[g.pos], quaternions=[quat],
                          colors=[color], fill_mode="solid")
    if g.kind == "cylinder":
        return rr.Cylinders3D(lengths=[2 * g.size[1]], radii=[g.size[0]], centers=[g.pos],
                              quaternions=[quat], colors=[color], fill_mode="solid")
    if g.kind == "capsule":
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, g.quat)
        start = g.pos - R.reshape(3, 3)[:, 2] * g.size[1]
        return rr.Capsules3D(lengths=[2 * g.size[1]], radii=[g.size[0]], translations=[start],
                             quaternions=[quat], colors=[color], fill_mode="solid")
    assert g.vertices is not None and g.faces is not None
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, g.quat)
    verts = g.vertices @ R.reshape(3, 3).T + g.pos
    return rr.Mesh3D(vertex_positions=verts, triangle_indices=g.faces, albedo_factor=color)


#: Colour of the obstacles (RGBA, 0..255).
OBSTACLE_RGBA = (235, 150, 40, 200)
#: Half-size (m) an infinite plane is drawn with.
PLANE_DRAWN_HALF_SIZE = 1.5


def obstacle_archetype(o: ObstacleShape) -> Any:
    """The rerun archetype of an obstacle's shape in its own frame (MuJoCo sizes, m): a plane
    is drawn as a 2 mm thick square below its z = 0 (1.5 m half-size where it is infinite)."""
    size = list(o.size)
    if o.shape == "plane":
        hx, hy = (x if x > 0 else PLANE_DRAWN_HALF_SIZE for x in size[:2])
        return rr.Boxes3D(half_sizes=[[hx, hy, 0.001]], centers=[[0.0, 0.0, -0.001]],
                          colors=[OBSTACLE_RGBA], fill_mode="solid")
    kind = "sphere" if o.shape == "sphere" else o.shape
    g = Geom(name=o.name, kind=kind, body="world", pos=np.zeros(3), quat=np.array([1.0, 0.0, 0.0, 0.0]),
             size=np.array(size + [0.0] * (3 - len(size))), rgba=np.array(OBSTACLE_RGBA) / 255.0)
    return geom_archetype(g, np.array(OBSTACLE_RGBA[:3], dtype=np.float64))


def _recolor(g: Geom, rgb: Array) -> Any:
    color = [int(c) for c in rgb] + [int(255 * float(np.clip(g.rgba[3], 0.0, 1.0)))]
    if g.kind == "mesh":
        return rr.Mesh3D.from_fields(albedo_factor=color)
    cls: Any = {"sphere": rr.Ellipsoids3D, "ellipsoid": rr.Ellipsoids3D, "box": rr.Boxes3D,
           "cylinder": rr.Cylinders3D, "capsule": rr.Capsules3D}[g.kind]
    return cls.from_fields(colors=[color])


def _thin(points: list[Array]) -> list[Array]:
    return points[::2] if len(points) > MAX_PATH_POINTS else points


def blueprint(
    eye: Array | None = None, look_at: Array | None = None, distances: bool = False
) -> rrb.Blueprint:
    """The layout: the 3-D scene on the left (camera at ``eye`` looking at ``look_at``, m);
    status, errors, (with ``distances``) the closest distance, solve time, joints on the right;
    the time panel follows the newest frame."""
    controls = None
    if eye is not None and look_at is not None:
        controls = rrb.EyeControls3D(position=eye, look_target=look_at, eye_up=(0.0, 0.0, 1.0))
    views: list[Any] = [
        rrb.TextDocumentView(origin="status", name="status"),
        rrb.TimeSeriesView(origin="plots/error", name="task error (mm, mrad)"),
    ]
    shares = [2.0, 2.0]
    if distances:
        views.append(rrb.TimeSeriesView(origin="plots/closest_distance", name="closest distance (mm)"))
        shares.append(1.5)
    views += [
        rrb.TimeSeriesView(origin="plots/solve_time", name="QP solve time (µs)"),
        rrb.TimeSeriesView(origin="plots/joints/closeness", name="closeness to a joint limit"),
        rrb.TextLogView(origin="log", name="status and active limits"),
    ]
    shares += [1.5, 1.5, 1.5]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="robot", eye_controls=controls),
            rrb.Vertical(*views, row_shares=shares),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline=TIME_TIMELINE, play_state="following"),
        collapse_panels=True,
    )


class RerunScene:
    """Draws the frames of one robot into a rerun recording stream.

    Args:
        rec: the recording stream (its sinks decide: a served viewer, a ``.rrd`` file, ...).
        model: the robot's MuJoCo model (geoms and kinematics).
        joints: the controlled joints, in the order of ``ViewFrame.q``.
        q_min, q_max: joint ranges (rad); margin: the position limit's margin (rad).
        frames: the tasks bound to a frame (target next to current).
        kinds: task name → kind (``frame``, ``posture``, ... or the service's class names).
        obstacles: the obstacles' shapes (their poses come with each frame).
    """

    path_every = 5
    status_every = 5

    def __init__(
        self,
        rec: rr.RecordingStream,
        model: mujoco.MjModel,
        joints: Sequence[str],
        q_min: Array,
        q_max: Array,
        margin: float,
        frames: Sequence[TaskFrame],
        kinds: Mapping[str, str],
        obstacles: Sequence[ObstacleShape] = (),
    ) -> None:
        self.rec = rec
        self.obstacles = tuple(obstacles)
        self._segments: set[str] = set()
        self.kin = Kinematics(model, joints)
        self.joints = tuple(joints)
        self.q_min, self.q_max, self.margin = np.asarray(q_min), np.asarray(q_max), float(margin)
        self.frames = tuple(frames)
        self.kinds = dict(kinds)
        self.geoms = robot_geoms(model)
        self._moved_by = joint_bodies(model, joints)
        self._levels: dict[str, int] = {}
        self._trail: dict[str, list[Array]] = {f.task: [] for f in self.frames}
        self._target_path: dict[str, list[Array]] = {f.task: [] for f in self.frames}
        self._count = 0
        self._named: set[str] = set()
        self._last_status = ""
        self._last_limits: tuple[str, ...] | None = None
        self._last_stalled: dict[str, str] = {}
        self._body_ids = {name: i for i, name in enumerate(self.kin.bodies)}
        self._geom_paths = [f"world/robot/{_part(g.body)}/{_part(g.name)}" for g in self.geoms]

    # ------------------------------------------------------------------ static parts
    def log_static(self) -> None:
        """The geoms, the frame axes, the series names: everything that does not move."""
        rec = self.rec
        rec.send_blueprint(blueprint(*self.camera(), distances=bool(self.obstacles)))
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for g, path in zip(self.geoms, self._geom_paths, strict=True):
            rec.log(path, geom_archetype(g, _rgb255(g.rgba)), static=True)
        for f in self.frames:
            for part in ("current", "target"):
                rec.log(f"world/tasks/{_part(f.task)}/{part}", rr.TransformAxes3D(AXIS_LENGTH), static=True)
        rec.log("plots/joints/q", rr.SeriesLines(names=list(self.joints)), static=True)
        rec.log("plots/solve_time", rr.SeriesLines(names=["QP solve [µs]"]), static=True)
        rec.log("plots/joints/closeness", rr.SeriesLines(names=list(self.joints)), static=True)
        for o in self.obstacles:
            rec.log(f"world/obstacles/{_part(o.name)}/shape", obstacle_archetype(o), static=True)
        if self.obstacles:
            rec.log("plots/closest_distance", rr.SeriesLines(names=["closest distance [mm]"]), static=True)

    def camera(self) -> tuple[Array, Array]:
        """(eye, look-at) of the 3-D view (m): from the front-right, above, at a distance that
        shows every body of the model at its reference configuration ``qpos0``."""
        mujoco.mj_kinematics(self.kin.model, self.kin.data)
        pts = np.array(self.kin.data.xpos[1:]) if self.kin.model.nbody > 1 else np.zeros((1, 3))
        center = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        radius = max(float(np.max(np.linalg.norm(pts - center, axis=1))), 0.2) + 0.15
        return center + radius * np.array([1.15, -1.15, 0.6]), center

    def log_obstacle(self, name: str, archetype: Any) -> None:
        """A static extra (any rerun 3-D archetype in world coordinates) under
        ``world/fixtures/<name>``, drawn for the whole run."""
        self.rec.log(f"world/fixtures/{_part(name)}", archetype, static=True)

    # ------------------------------------------------------------------ one frame
    def log(self, fr: ViewFrame) -> None:
        """Draw one frame at its tick and time."""
        rec = self.rec
        rec.set_time(TICK_TIMELINE, sequence=int(fr.tick))
        rec.set_time(TIME_TIMELINE, duration=float(fr.t))
        self.kin.update(fr.q)
        for name, b in self._body_ids.items():
            if b == 0:
                continue
            p, quat = self.kin.body_pose(b)
            pose = rr.Transform3D(translation=p, quaternion=rr.Quaternion(xyzw=_xyzw(quat)))
            rec.log(f"world/robot/{_part(name)}", pose)
        self._log_colours(fr.q)
        self._log_tasks(fr)
        for name, T in fr.obstacles.items():
            self._log_pose(f"world/obstacles/{_part(name)}", np.asarray(T, dtype=np.float64))
        self._log_segments(fr.segments)
        self._log_plots(fr)
        if self._count % self.status_every == 0 or fr.final:
            rec.log("status", rr.TextDocument(self.status_markdown(fr), media_type="text/markdown"))
        self._log_changes(fr)
        self._count += 1

    def _log_colours(self, q: Array) -> None:
        c = limit_closeness(q, self.q_min, self.q_max, self.margin)
        self.rec.log("plots/joints/q", rr.Scalars(q))
        self.rec.log("plots/joints/closeness", rr.Scalars(c))
        for g, path in zip(self.geoms, self._geom_paths, strict=True):
            k = self._moved_by.get(g.body)
            if k is None:
                continue
            level = round(8 * float(c[k]))
            if self._levels.get(path) == level:
                continue
            self._levels[path] = level
            self.rec.log(path, _recolor(g, limit_rgb(_rgb255(g.rgba), level / 8)))

    def _log_tasks(self, fr: ViewFrame) -> None:
        rec = self.rec
        paths = self._count % self.path_every == 0 or fr.final
        for f in self.frames:
            T = self.kin.frame_pose(f.frame)
            self._log_pose(f"world/tasks/{_part(f.task)}/current", T)
            self._trail[f.task].append(T[:3, 3].copy())
            Td = fr.targets.get(f.task)
            if Td is not None:
                Td = np.array(Td, dtype=np.float64)
                if f.root is not None:
                    Td = self.kin.frame_pose(f.root) @ Td
                if not np.all(np.isfinite(Td[:3, 3])):  # orientation-only: at the current frame
                    Td[:3, 3] = T[:3, 3]
                self._log_pose(f"world/tasks/{_part(f.task)}/target", Td)
                self._target_path[f.task].append(Td[:3, 3].copy())
            if paths:
                for key, pts, rgb in (("trail", self._trail, (40, 120, 230)),
                                      ("target_path", self._target_path, (240, 170, 20))):
                    pts[f.task] = _thin(pts[f.task])
                    if len(pts[f.task]) >= 2:
                        rec.log(f"world/tasks/{_part(f.task)}/{key}",
                                rr.LineStrips3D([np.array(pts[f.task])], radii=0.002, colors=[rgb]))

    def _log_pose(self, path: str, T: Array) -> None:
        q = np.empty(4)
        mujoco.mju_mat2Quat(q, np.ascontiguousarray(T[:3, :3]).reshape(9))
        self.rec.log(path, rr.Transform3D(translation=T[:3, 3], quaternion=rr.Quaternion(xyzw=_xyzw(q))))

    def _log_segments(self, segments: Mapping[str, Segment]) -> None:
        for gone in self._segments - set(segments):
            self.rec.log(f"world/distances/{_part(gone)}", rr.Clear(recursive=False))
        self._segments = set(segments)
        if segments:
            closest = min(s.distance for s in segments.values())
            self.rec.log("plots/closest_distance", rr.Scalars(1e3 * closest))
        for name, s in segments.items():
            color = (230, 40, 30) if s.distance <= 0 else (30, 200, 90)
            self.rec.log(
                f"world/distances/{_part(name)}",
                rr.LineStrips3D([np.array([s.p_a, s.p_b])], radii=0.002, colors=[color],
                                labels=[f"{1e3 * s.distance:.1f} mm"]),
            )

    def _log_plots(self, fr: ViewFrame) -> None:
        rec = self.rec
        for task, e in fr.errors.items():
            for quantity, value in error_series(self.kinds.get(task, ""), e).items():
                path = f"plots/error/{_part(task)}/{quantity}"
                if path not in self._named:
                    self._named.add(path)
                    name = f"{task} {quantity} [{UNITS[quantity]}]"
                    rec.log(path, rr.SeriesLines(names=[name]), static=True)
                rec.log(path, rr.Scalars(value))
        rec.log("plots/solve_time", rr.Scalars(1e6 * fr.solve_time_s))
        rec.log("plots/active_limits", rr.Scalars(float(len(fr.active_limits))))

    def _log_changes(self, fr: ViewFrame) -> None:
        if fr.status != self._last_status:
            level = "INFO" if fr.status in ("ok", "constrained") else "WARN"
            self.rec.log("log", rr.TextLog(f"status {fr.status}", level=level))
            self._last_status = fr.status
        if fr.stalled != self._last_stalled:
            text = stall_message(fr.stalled) if fr.stalled else "every task makes progress"
            self.rec.log("log", rr.TextLog(text, level="WARN" if fr.stalled else "INFO"))
            self._last_stalled = dict(fr.stalled)
        if fr.active_limits != self._last_limits:
            text = ", ".join(fr.active_limits) if fr.active_limits else "none"
            self.rec.log("log", rr.TextLog(f"active limits: {text}", level="DEBUG"))
            self._last_limits = fr.active_limits

    def status_markdown(self, fr: ViewFrame) -> str:
        """The status panel of one frame (markdown)."""
        lines = [
            f"**tick** {fr.tick} · **t** {fr.t:.3f} s · **status** `{fr.status}`",
            f"**QP solve** {1e6 * fr.solve_time_s:.0f} µs",
            "",
            "| task | error | progress |",
            "|---|---|---|",
        ]
        for task, e in fr.errors.items():
            series = error_series(self.kinds.get(task, ""), e)
            text = ", ".join(f"{k} {v:.3g} {UNITS[k]}" for k, v in series.items())
            why = fr.stalled.get(task)
            lines.append(f"| {task} | {text or '—'} | {f'**none: {why}**' if why else '—'} |")
        lines += ["", f"**active limits** ({len(fr.active_limits)}): "
                  + (", ".join(f"`{a}`" for a in fr.active_limits) or "none")]
        if fr.segments:
            pair, seg = min(fr.segments.items(), key=lambda kv: kv[1].distance)
            lines += ["", f"**closest pair** `{pair}`: {1e3 * seg.distance:.1f} mm"]
        return "\n".join(lines)
