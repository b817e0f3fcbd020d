"""The benchmark scenarios (issue 5), each the same problem for every library.

1. ``panda``: panda, FrameTask on ``tcp`` + PostureTask (same level, weighted), joint position
   + velocity limits, Δt = 2 ms, target on a horizontal circle r = 0.1 m at 0.31 m/s, K = 25/s.
2. ``iiwa14``: iiwa14, the same circle in a vertical plane, plus a posture in the null space
   whose target turns joint 3 by 0.5 rad (the elbow swings while the tcp tracks).
3. ``ur5e``: ur5e, FrameTask only (6 joints, 6 task rows: square and non-redundant), target on
   a horizontal square of side 0.15 m at 0.25 m/s (the feedforward jumps at the corners).
4. ``scaling``: a chain of 7/14/28/56 panda-like joints (benchmarks.chain) × 1/3/6 frame tasks
   (the tcp on a circle, the other frames holding their start pose) + a posture regulariser.

Every trajectory starts at the tracked frame's pose at q0, so the initial error is zero; the
first ``settle_ticks`` (five time constants 1/K, or the warm-up if longer) are left out of the
tracking statistics. Orientation targets are constant (twist ω = 0).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from benchmarks import chain
from benchmarks.common import Array, FrameTarget, PostureSpec, RobotFiles, Scenario, builtin_files

DT = 0.002
GAIN = 25.0
SPEED = 0.31
RADIUS = 0.1
POSTURE_GAIN = 1.0
POSTURE_WEIGHT = 1e-2
#: Scaling grid: chain sizes × number of frame tasks.
SCALING_JOINTS = chain.SIZES
SCALING_TASKS = (1, 3, 6)


def _fk(robot: RobotFiles, q: Array, frame: str) -> Array:
    import qpkin

    return qpkin.Robot.load(robot.mjcf).fk(q, frame)


def circle(T0: Array, n_ticks: int, dt: float, radius: float, speed: float,
           plane: tuple[int, int]) -> tuple[Array, Array]:
    """Poses and world-aligned twists on a circle through T0's position (orientation fixed).

    p(t) = c + r (cos ωt e_a + sin ωt e_b),  c = p0 − r e_a,  ω = speed / r;
    v(t) = r ω (−sin ωt e_a + cos ωt e_b).
    """
    a, b = plane
    w = speed / radius
    t = np.arange(n_ticks + 1) * dt
    poses = np.repeat(T0[None], n_ticks + 1, axis=0)
    twists = np.zeros((n_ticks + 1, 6))
    poses[:, a, 3] += radius * (np.cos(w * t) - 1.0)
    poses[:, b, 3] += radius * np.sin(w * t)
    twists[:, a] = -radius * w * np.sin(w * t)
    twists[:, b] = radius * w * np.cos(w * t)
    return poses, twists


def square(T0: Array, n_ticks: int, dt: float, side: float, speed: float,
           plane: tuple[int, int]) -> tuple[Array, Array]:
    """Poses and twists going round a square with one corner at T0 (constant speed)."""
    a, b = plane
    corners = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float) * side
    perimeter = 4 * side
    poses = np.repeat(T0[None], n_ticks + 1, axis=0)
    twists = np.zeros((n_ticks + 1, 6))
    for k in range(n_ticks + 1):
        s = (speed * k * dt) % perimeter
        edge = int(s // side)
        frac = (s - edge * side) / side
        p0, p1 = corners[edge], corners[(edge + 1) % 4]
        xy = p0 + frac * (p1 - p0)
        direction = (p1 - p0) / side
        poses[k, a, 3] += xy[0]
        poses[k, b, 3] += xy[1]
        twists[k, a] = speed * direction[0]
        twists[k, b] = speed * direction[1]
    return poses, twists


def _static(T: Array, n_ticks: int) -> tuple[Array, Array]:
    return np.repeat(T[None], n_ticks + 1, axis=0), np.zeros((n_ticks + 1, 6))


def _settle(n_warmup: int, gain: float, dt: float) -> int:
    return max(n_warmup, math.ceil(5.0 / (gain * dt)))


def panda(n_ticks: int, n_warmup: int = 0) -> Scenario:
    robot = builtin_files("panda")
    q0 = robot.q_home.copy()
    T0 = _fk(robot, q0, "tcp")
    poses, twists = circle(T0, n_ticks, DT, RADIUS, SPEED, plane=(0, 1))
    return Scenario(
        name="panda",
        title="panda circle: frame + posture, position + velocity limits",
        robot=robot,
        dt=DT,
        n_ticks=n_ticks,
        q0=q0,
        frames=(FrameTarget("tcp", poses, twists, moving=True),),
        gain=GAIN,
        posture=PostureSpec(q0.copy(), POSTURE_GAIN, POSTURE_WEIGHT, null_space=False),
        settle_ticks=_settle(n_warmup, GAIN, DT),
        info={"radius_m": RADIUS, "speed_m_s": SPEED, "plane": "xy"},
    )


def iiwa14(n_ticks: int, n_warmup: int = 0) -> Scenario:
    robot = builtin_files("iiwa14")
    q0 = robot.q_home.copy()
    T0 = _fk(robot, q0, "tcp")
    poses, twists = circle(T0, n_ticks, DT, RADIUS, SPEED, plane=(1, 2))
    q_posture = q0.copy()
    q_posture[2] += 0.5
    return Scenario(
        name="iiwa14",
        title="iiwa14 circle with a null-space posture (joint 3 target +0.5 rad)",
        robot=robot,
        dt=DT,
        n_ticks=n_ticks,
        q0=q0,
        frames=(FrameTarget("tcp", poses, twists, moving=True),),
        gain=GAIN,
        posture=PostureSpec(q_posture, POSTURE_GAIN, POSTURE_WEIGHT, null_space=True),
        settle_ticks=_settle(n_warmup, GAIN, DT),
        info={"radius_m": RADIUS, "speed_m_s": SPEED, "plane": "yz", "posture_offset_rad": 0.5},
    )


def ur5e(n_ticks: int, n_warmup: int = 0) -> Scenario:
    robot = builtin_files("ur5e")
    q0 = robot.q_home.copy()
    T0 = _fk(robot, q0, "tcp")
    side, speed = 0.15, 0.25
    poses, twists = square(T0, n_ticks, DT, side, speed, plane=(0, 1))
    return Scenario(
        name="ur5e",
        title="ur5e square (6 joints, 6 task rows), frame task only",
        robot=robot,
        dt=DT,
        n_ticks=n_ticks,
        q0=q0,
        frames=(FrameTarget("tcp", poses, twists, moving=True),),
        gain=GAIN,
        posture=None,
        settle_ticks=_settle(n_warmup, GAIN, DT),
        info={"side_m": side, "speed_m_s": speed, "plane": "xy"},
    )


def scaling(n_joints: int, n_tasks: int, n_ticks: int, n_warmup: int = 0,
            robot: RobotFiles | None = None) -> Scenario:
    """Chain of ``n_joints``, ``n_tasks`` frame tasks (tcp moving, others static) + posture."""
    robot = robot if robot is not None else chain.write(n_joints)
    q0 = robot.q_home.copy()
    frames = []
    for name in chain.task_frames(n_joints, n_tasks):
        T = _fk(robot, q0, name)
        if name == "tcp":
            poses, twists = circle(T, n_ticks, DT, RADIUS, SPEED, plane=(0, 1))
            frames.append(FrameTarget(name, poses, twists, moving=True))
        else:
            poses, twists = _static(T, n_ticks)
            frames.append(FrameTarget(name, poses, twists, moving=False))
    frames.sort(key=lambda f: not f.moving)  # the tracked (moving) frame first
    return Scenario(
        name=f"scaling-{n_joints}j-{n_tasks}t",
        title=f"chain of {n_joints} joints, {n_tasks} frame task(s) + posture",
        robot=robot,
        dt=DT,
        n_ticks=n_ticks,
        q0=q0,
        frames=tuple(frames),
        gain=GAIN,
        posture=PostureSpec(q0.copy(), POSTURE_GAIN, POSTURE_WEIGHT, null_space=False),
        settle_ticks=_settle(n_warmup, GAIN, DT),
        info={"n_joints": n_joints, "n_tasks": n_tasks},
    )


BUILDERS: dict[str, Callable[[int, int], Scenario]] = {
    "panda": panda,
    "iiwa14": iiwa14,
    "ur5e": ur5e,
}
NAMES = ("panda", "iiwa14", "ur5e", "scaling")
