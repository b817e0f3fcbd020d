"""Collision avoidance (self and obstacles) as inequality rows G θ̇ ≤ h, one tick at a time.

For every monitored pair of geoms (a on the robot, b on the robot or an obstacle) closer than
``d_influence`` (bounding-sphere broadphase; then, for two spheres or capsules, the closed-form
segment distance in one compiled kernel, and ``mujoco.mj_geomDistance`` for any other shape),
rows on θ̇:

    nᵀ(J_a(c_k) − J_b(c_l)) θ̇ ≤ u(x_kl) + nᵀ v_b(c_l),
    x_kl = nᵀ(c_l − c_k) − r_a − r_b − d_safe − δ,

with n the unit normal from a to b at the witness points, c_k the core points of a geom (a
capsule's two segment ends, a sphere's centre, else the witness point; r its radius), v_b an
obstacle's own velocity, u the velocity damper of the joint position limit (γ x/Δt, capped by
the braking speed under an acceleration limit) and δ the second-order margin of one Euler step.
Then d ≥ d_safe after the step (docs/derivations.md §11). See :mod:`qpkin.obstacles` for the
scene, the pair names and ``Command.distances``.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from ..errors import InvalidInput
from ..obstacles import NearPairs, Scene, distances_of
from ..robot import Robot
from . import kernels
from .base import Array, InequalityLimit, Limit, register

#: The prefix of a collision row's name in ``active_limits``.
PREFIX = "collision:"


def reach(robot: Robot) -> float:
    """ρ (m): a bound on the distance from any point of a robot geom or frame to any joint axis,
    Σ over the bodies of ‖body_pos‖ + ‖joint pos‖, plus the largest ‖geom_pos‖ + r_bound and
    ‖site_pos‖. It bounds the second derivative of a point's position in the joint angles:
    ‖∂²p/∂θ_i∂θ_j‖ = ‖z_i × (z_j × (p − o_j))‖ ≤ ρ."""
    m = robot.model
    chain = float(np.sum(np.linalg.norm(m.body_pos[1:], axis=1)))
    if m.njnt:
        chain += float(np.sum(np.linalg.norm(m.jnt_pos, axis=1)))
    tip = 0.0
    if m.ngeom:
        tip = float(np.max(np.linalg.norm(m.geom_pos, axis=1) + m.geom_rbound))
    if m.nsite:
        tip = max(tip, float(np.max(np.linalg.norm(m.site_pos, axis=1))))
    return chain + tip


def step_limits(robot: Robot, siblings: tuple[Limit, ...]) -> tuple[Array, Array]:
    """(θ̇_max, θ̈_max) a step is bounded by: the siblings' velocity limit (else the robot's
    v_max) and their acceleration limit (empty when there is none)."""
    from .velocity import JointAccelerationLimit, JointVelocityLimit

    v = [s for s in siblings if isinstance(s, JointVelocityLimit)]
    a = [s for s in siblings if isinstance(s, JointAccelerationLimit)]
    for s in (*v, *a):
        s.bind(robot, siblings)
    v_max = np.min([s.v_max for s in v], axis=0) if v else robot.v_max.copy()
    a_max = np.min([s.a_max for s in a], axis=0) if a else np.zeros(0)
    return np.ascontiguousarray(v_max, dtype=np.float64), np.ascontiguousarray(a_max, dtype=np.float64)


def check_gain(gain: float, field: str) -> float:
    """γ in (0, 1], or InvalidInput naming ``field``."""
    try:
        g = float(gain)
    except (TypeError, ValueError):
        raise InvalidInput(field, f"not a number: {gain!r}") from None
    if not (np.isfinite(g) and 0.0 < g <= 1.0):
        raise InvalidInput(field, f"must be in (0, 1], got {gain!r}")
    return g


class SceneLimit(InequalityLimit):
    """An inequality limit that reads the controller's :class:`qpkin.obstacles.Scene`: the
    controller calls :meth:`bind_scene` before :meth:`bind` (a limit bound without one builds
    the robot's own scene, without obstacles), and reads :meth:`near_pairs` after each tick."""

    scene: Scene | None = None

    def bind_scene(self, scene: Scene | None) -> None:
        """Use ``scene`` (the controller's)."""
        self.scene = scene

    def near_pairs(self) -> NearPairs | None:
        """The monitored pairs within d_influence at the last tick, as a copy (None: none)."""
        return None

    @property
    def distances(self) -> dict[str, float]:
        """Pair name → distance (m) of the monitored pairs within d_influence at the last tick."""
        near = self.near_pairs()
        return {} if near is None else distances_of((near,))


@register
class CollisionAvoidanceLimit(SceneLimit):
    """Keep every monitored pair of geoms at least ``d_safe`` apart after each tick.

    Monitored pairs: with ``self_collision`` the robot's collision geoms (nonzero contype or
    conaffinity) two by two, except geoms of one body or of a parent and its child, pairs whose
    bodies move together (no controlled joint between them), the model's ``<exclude>`` body
    pairs and pairs already closer than ``d_safe`` at the home pose; ``pairs`` replaces that
    default set; and every moving robot collision geom against each of ``obstacles``.

    Args:
        self_collision: Watch the default self-collision pairs (ignored when ``pairs`` is given).
        obstacles: Names of the obstacles (``Controller(obstacles=...)``) or of named geoms of
            the robot's model the robot must keep away from.
        pairs: Pairs "geomA|geomB" to watch instead of the default self-collision pairs.
        d_safe: Smallest distance allowed after every tick, m (≥ 0).
        d_influence: Pairs closer than this get rows and are reported, m (> d_safe).
        gain: Velocity-damper gain γ in (0, 1]: the gap may close by at most γ per tick.
    """

    kind = "collision"
    name = "collision"

    def __init__(
        self,
        self_collision: bool = True,
        obstacles: Sequence[str] = (),
        pairs: Sequence[str] | None = None,
        d_safe: float = 0.01,
        d_influence: float = 0.10,
        gain: float = 0.5,
    ) -> None:
        if not isinstance(self_collision, (bool, np.bool_)):
            raise InvalidInput("collision.self_collision", f"must be true or false, got {self_collision!r}")
        if isinstance(obstacles, str) or not all(isinstance(o, str) for o in obstacles):
            raise InvalidInput("collision.obstacles", f"must be a list of names, got {obstacles!r}")
        if pairs is not None:
            if isinstance(pairs, str):
                raise InvalidInput("collision.pairs", f"must be a list of 'geomA|geomB', got {pairs!r}")
            for p in pairs:
                if not isinstance(p, str) or p.count("|") != 1 or "" in p.split("|"):
                    raise InvalidInput("collision.pairs", f"each pair is 'geomA|geomB', got {p!r}")
        try:
            d_safe_f, d_inf_f = float(d_safe), float(d_influence)
        except (TypeError, ValueError):
            raise InvalidInput("collision.d_safe", f"not numbers: {d_safe!r}, {d_influence!r}") from None
        if not (np.isfinite(d_safe_f) and d_safe_f >= 0.0):
            raise InvalidInput("collision.d_safe", f"must be ≥ 0 m, got {d_safe!r}")
        if not (np.isfinite(d_inf_f) and d_inf_f > d_safe_f):
            raise InvalidInput(
                "collision.d_influence", f"must be > d_safe = {d_safe_f} m, got {d_influence!r}"
            )
        self.self_collision = bool(self_collision)
        self.obstacle_names = tuple(obstacles)
        self.pair_spec = None if pairs is None else tuple(pairs)
        self.d_safe, self.d_influence = d_safe_f, d_inf_f
        self.gain = check_gain(gain, "collision.gain")
        self._pair_names: tuple[str, ...] = ()
        self._rows: tuple[str, ...] = ()
        self._k = self._n_near = 0

    # ------------------------------------------------------------------ bind time
    def bind(self, robot: Robot, siblings: tuple[Limit, ...]) -> None:
        if self.scene is None or self.scene.robot is not robot:
            self.scene = Scene(robot, ())
        scene = self.scene
        m = robot.model
        ancestors = _dof_sets(robot)
        moving = [i for i, g in enumerate(scene.geoms[: scene.n_robot]) if ancestors[g.body]]
        collision = set(range(len(scene.collision_geoms)))
        pairs: list[tuple[int, int]] = []
        if self.pair_spec is not None:
            for p in self.pair_spec:
                a, b = (scene.resolve(s, "collision.pairs") for s in p.split("|"))
                pairs.append((min(a, b), max(a, b)) if b < scene.n_robot else (a, b))
        elif self.self_collision:
            excluded = {int(s) for s in m.exclude_signature}
            home = sorted(collision)
            cand = []
            for x, a in enumerate(home):
                for b in home[x + 1 :]:
                    ba, bb = scene.geoms[a].body, scene.geoms[b].body
                    if ba == bb or int(m.body_parentid[ba]) == bb or int(m.body_parentid[bb]) == ba:
                        continue
                    if ancestors[ba] == ancestors[bb]:
                        continue
                    if ((min(ba, bb) << 16) + max(ba, bb)) in excluded or ((ba << 16) + bb) in excluded:
                        continue
                    cand.append((a, b))
            pairs += self._not_touching_at_home(robot, cand)
        for name in self.obstacle_names:
            o = scene.resolve(name, "collision.obstacles")
            for a in moving:
                if (
                    a in collision
                    and a != o
                    and (o >= scene.n_robot or scene.geoms[a].body != scene.geoms[o].body)
                ):
                    pairs.append((a, o))
        pairs = list(dict.fromkeys(pairs))
        self._pair_a = np.array([a for a, _ in pairs], dtype=np.intp)
        self._pair_b = np.array([b for _, b in pairs], dtype=np.intp)
        names = [g.name for g in scene.geoms]
        self._pair_names = tuple(f"{names[a]}|{names[b]}" for a, b in pairs)
        self._row_prefixed = tuple(PREFIX + p for p in self._pair_names)
        self._rows = tuple(r for r in self._row_prefixed for _ in range(4))
        v_max, a_max = step_limits(robot, siblings)
        self._reach = reach(robot)
        ng = len(scene.geoms)
        core = np.array([g.core for g in scene.geoms], dtype=np.intp)
        k = len(pairs)
        # every constant input and scratch array of the tick in two buffers (kernels.pack_workspace);
        # the attributes below are views into them
        self._ints, self._floats, w = kernels.pack_workspace(
            {
                "pair_a": self._pair_a, "pair_b": self._pair_b, "cand": np.zeros(k), "is_round": core > 0,
                "core": core, "near": np.zeros(k), "other": np.zeros(k),
                "body": [g.body for g in scene.geoms], "is_obstacle": [i >= scene.n_robot for i in range(ng)],
                "body_dofnum": m.body_dofnum, "body_dofadr": m.body_dofadr,
                "body_parentid": m.body_parentid, "body_rootid": m.body_rootid,
                "dof_parentid": m.dof_parentid, "done": np.zeros(m.nbody), "dof": robot.dof_index,
                "row_pair": np.zeros(4 * k), "robot_ids": scene.robot_ids,
            },
            {
                "rbound": scene.rbound, "radius": [g.radius for g in scene.geoms],
                "half_length": [g.half_length for g in scene.geoms], "v_max": v_max, "a_max": a_max,
                "dist": np.zeros(k), "fromto": np.zeros((k, 6)), "jac": np.zeros((m.nbody, 6, m.nv)),
                "scalars": [self.d_influence, self._reach, self.d_safe, self.gain],
            },
        )  # fmt: skip
        self._pair_a, self._pair_b = w["pair_a"], w["pair_b"]
        self._v_max, self._a_max = w["v_max"], w["a_max"]
        self._core, self._radius, self._half = w["core"], w["radius"], w["half_length"]
        self._body, self._is_obstacle, self._is_round = w["body"], w["is_obstacle"], w["is_round"]
        self._cand, self._other, self._near = w["cand"], w["other"], w["near"]
        self._dist, self._fromto, self._jac = w["dist"], w["fromto"], w["jac"]
        self._row_pair, self._body_done = w["row_pair"], w["done"]
        self._fromto_rows = list(self._fromto)  # one view per row, made once
        self._pa_list, self._pb_list = self._pair_a.tolist(), self._pair_b.tolist()
        self._names_key = b""
        self._names: tuple[str, ...] = ()
        self._n_near = 0
        self._bodies_moving = {g.body for g in scene.geoms[: scene.n_robot] if ancestors[g.body]}
        self._no_ids = np.zeros(0, dtype=np.intp)
        # every pair closed-form and no couplings to fold: the whole tick is one kernel call
        self._one_kernel = bool(
            scene.plain
            and not robot._coupled
            and all(self._is_round[a] and self._is_round[b] for a, b in pairs)
        )
        self._jac_model = (w["body_dofnum"], w["body_dofadr"], w["body_parentid"], w["body_rootid"],
                           w["dof_parentid"])  # fmt: skip
        rd, sd = robot.data, scene.data
        self._jac_data = (rd.cdof, rd.subtree_com, rd.xpos)  # views, updated by robot.update
        #: the live inputs of the one-kernel tick (views: robot.update, the scene and
        #: set_obstacle write into them)
        self._live = (rd.geom_xpos, rd.geom_xmat, sd.geom_xpos, sd.geom_xmat, scene.twists, *self._jac_data)

    def _not_touching_at_home(self, robot: Robot, cand: list[tuple[int, int]]) -> list[tuple[int, int]]:
        """The candidate self pairs that are at least d_safe apart at the home pose."""
        scene = self.scene
        assert scene is not None
        robot.update(robot.q_home)
        scene.sync()
        ft = np.zeros(6)
        out = []
        for a, b in cand:
            if mujoco.mj_geomDistance(scene.model, scene.data, a, b, self.d_safe + 1.0, ft) >= self.d_safe:
                out.append((a, b))
        return out

    @property
    def pair_names(self) -> tuple[str, ...]:
        """Every monitored pair, "geomA|geomB" (robot geom first)."""
        return self._pair_names

    def inequality_layout(self) -> tuple[str, ...]:
        return self._rows

    # ------------------------------------------------------------------ the tick
    def write_inequalities(
        self, robot: Robot, q_base: Array, qdot_prev: Array, dt: float, G: Array, h: Array
    ) -> int:
        """Broadphase, distances, then the rows of the near pairs (module docstring): the scene
        pose copy, the broadphase and the closed-form distances in one kernel
        (:func:`kernels.near_round_pairs`), ``mj_geomDistance`` for the other candidate pairs,
        then the body Jacobians, the step bound and the rows in one more
        (:func:`kernels.near_pair_rows`; with joint couplings, the Jacobians are folded in
        between). When every pair is closed-form and there are no couplings, all of it is one
        call, :func:`kernels.collision_tick`, on the workspace packed at bind time. The near pairs
        stay in the workspace until the next tick (:meth:`near_pairs` copies them)."""
        if self._one_kernel:
            t, k = kernels.collision_tick(self._ints, self._floats, *self._live, qdot_prev, dt, G, h)
            self._n_near, self._k = t, k
            return self._k
        scene = self.scene
        assert scene is not None
        sd, rd = scene.data, robot.data
        if scene.plain:
            robot_ids = scene.robot_ids
        else:
            scene.sync()
            robot_ids = self._no_ids
        xpos, xmat = sd.geom_xpos, sd.geom_xmat
        dist, fromto, near, d_inf = self._dist, self._fromto, self._near, self.d_influence
        pa, pb = self._pair_a, self._pair_b
        t, n_other = kernels.near_round_pairs(
            rd.geom_xpos, rd.geom_xmat, robot_ids, xpos, xmat, scene.rbound, pa, pb, d_inf,
            self._cand, self._is_round, self._core, self._radius, self._half, dist, fromto, near,
            self._other,
        )  # fmt: skip
        if n_other:  # a box, cylinder, mesh or plane: MuJoCo's distance
            sm = scene.model
            pa_list, pb_list, rows_ft = self._pa_list, self._pb_list, self._fromto_rows
            geom_distance = mujoco.mj_geomDistance
            for c in self._other[:n_other].tolist():
                d = geom_distance(sm, sd, pa_list[c], pb_list[c], d_inf, rows_ft[t])
                if d < d_inf:
                    dist[t] = d
                    near[t] = c
                    t += 1
        self._n_near = t
        if t == 0:
            self._k = 0
            return 0
        jac, body = self._jac, self._body
        cdof, subtree_com, body_xpos = self._jac_data
        if robot._coupled:
            kernels.near_body_jacobians(
                near[:t], pa, pb, body, *self._jac_model, cdof, subtree_com, body_xpos, jac,
                self._body_done,
            )  # fmt: skip
            for b in np.flatnonzero(self._body_done).tolist():
                robot._couplings.fold(jac[b])
            step = float(kernels.step_bound(qdot_prev, self._v_max, self._a_max, dt))
            k = kernels.collision_rows(
                near[:t], pa, pb, dist[:t], fromto[:t], xpos, xmat, self._core, self._radius,
                self._half, scene.rbound, body, self._is_obstacle, scene.twists, jac, body_xpos,
                robot.dof_index, self._a_max, qdot_prev, step, self._reach, self.d_safe,
                self.gain, dt, G, h, self._row_pair,
            )  # fmt: skip
        else:
            k = kernels.near_pair_rows(
                t, near, pa, pb, dist, fromto, xpos, xmat, self._core, self._radius, self._half,
                scene.rbound, body, self._is_obstacle, scene.twists, *self._jac_model, cdof,
                subtree_com, body_xpos, jac, self._body_done, robot.dof_index, self._v_max,
                self._a_max, qdot_prev, self._reach, self.d_safe, self.gain, dt, G, h,
                self._row_pair,
            )  # fmt: skip
        self._k = int(k)
        return self._k

    def hard_gap_limit(self, robot: Robot, siblings: tuple[Limit, ...]) -> CollisionAvoidanceLimit:
        """The same pairs, on the same scene, with only the hard gap bound: U(x) = x/Δt (γ = 1,
        no damper) and no acceleration bound, so that the margin δ comes from the velocity limit
        alone (s = Σ_i θ̇_max,i Δt). Its rows keep d ≥ d_safe after one Euler step for every θ̇
        in the velocity box that meets them, whatever θ̇_prev was: the rows of the collision
        evasion, which may break the acceleration bound (docs/derivations.md §11.5)."""
        twin = CollisionAvoidanceLimit(
            pairs=self.pair_names, d_safe=self.d_safe, d_influence=self.d_influence, gain=1.0
        )
        twin.bind_scene(self.scene)
        from .velocity import JointAccelerationLimit

        twin.bind(robot, tuple(s for s in siblings if not isinstance(s, JointAccelerationLimit)))
        return twin

    def stop_keeps_pairs(self) -> bool:
        """True when a stop keeps every pair within d_influence at the last tick at d ≥ d_safe:
        each is at least d_safe apart now and neither of its geoms is a moving obstacle (a stop
        then leaves them where they are)."""
        scene = self.scene
        assert scene is not None, "bind() first"
        t, twists, obstacle = self._n_near, scene.twists, self._is_obstacle
        for c, d in zip(self._near[:t].tolist(), self._dist[:t].tolist(), strict=True):
            if d < self.d_safe:
                return False
            for g in (self._pa_list[c], self._pb_list[c]):
                if obstacle[g] and np.any(twists[g] != 0.0):
                    return False
        return True

    def near_pairs(self) -> NearPairs | None:
        t = self._n_near
        if t == 0:
            return None
        return self._pair_names, self._near[:t].copy(), self._dist[:t].copy()

    def inequality_row_names(self, k: int) -> tuple[str, ...]:
        near, rows = self._near[: self._n_near], self._row_pair[:k]
        key = near.tobytes() + rows.tobytes()
        if key != self._names_key:  # the same near pairs and rows as last tick: the same names
            prefixed, near_list = self._row_prefixed, near.tolist()
            self._names = tuple(prefixed[near_list[t]] for t in rows.tolist())
            self._names_key = key
        return self._names


def _dof_sets(robot: Robot) -> list[frozenset[int]]:
    """Per body of the robot's model, the controlled dofs that move it (its ancestors' joints)."""
    m = robot.model
    controlled = set(robot.dof_index.tolist())
    out: list[frozenset[int]] = []
    for b in range(m.nbody):
        dofs: set[int] = set()
        x = b
        while x > 0:
            for j in range(int(m.body_dofadr[x]), int(m.body_dofadr[x]) + int(m.body_dofnum[x])):
                if j in controlled:
                    dofs.add(j)
            x = int(m.body_parentid[x])
        out.append(frozenset(dofs))
    return out
