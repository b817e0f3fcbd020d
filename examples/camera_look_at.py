"""A camera on the Panda's hand keeps a moving point in view while the arm does something else.

The camera's optical axis is the tcp's z axis. A :class:`qpkin.tasks.LookAtTask` (gain 10/s, at
priority 0) points it at a point running a Lissajous figure on the table (0.15 m × 0.20 m,
up to 0.67 m/s), with the point's velocity as feedforward. The look-at task fixes only two of the
seven degrees of freedom (where the axis points); a posture task at priority 1 swings joint1
and joint7 (±0.4 rad and ±1.0 rad at 0.25 Hz) in the null space, so the camera moves and rolls
while it keeps looking at the point. Position, velocity and acceleration limits are on. The same
run without feedforward shows the lag of about (angular rate)/K it removes.

It prints the pointing error after the first second with and without feedforward and how far
the null space moved the camera, and writes a plot (``--out``, default ``camera_look_at.png``):
the pointing error over time, the point's path with the camera's own path and the spot where
its axis meets the table (top view), and the roll about the axis with the posture target.

Run:  python examples/camera_look_at.py [--out camera_look_at.png]
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np

import qpkin
from qpkin import limits, tasks

DT = 0.002  # s
SECONDS = 8.0
K = 10.0  # 1/s
AXIS = np.array([0.0, 0.0, 1.0])  # the camera's optical axis, tcp coordinates
CENTER = np.array([0.45, 0.0, 0.05])  # m, the middle of the point's figure on the table
AMPLITUDE = np.array([0.15, 0.20])  # m, along x and y
OMEGA = 2 * np.pi / 4.0  # rad/s: x at OMEGA, y at 2 OMEGA
SWING = np.array([0.4, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])  # rad, the posture's swing per joint
SWING_RATE = 2 * np.pi * 0.25  # rad/s
STEADY_FROM = 1.0  # s


def point(t: float) -> tuple[np.ndarray, np.ndarray]:
    """The point (m) and its velocity (m/s), world."""
    a, b = AMPLITUDE
    x = CENTER + np.array([a * np.sin(OMEGA * t), b * np.sin(2 * OMEGA * t), 0.0])
    v = np.array([a * OMEGA * np.cos(OMEGA * t), b * 2 * OMEGA * np.cos(2 * OMEGA * t), 0.0])
    return x, v


@dataclass
class Run:
    t: np.ndarray
    error: np.ndarray  # rad, ‖e‖ of the look-at task (the angle between the axis and the point)
    points: np.ndarray  # (n, 3) m
    origins: np.ndarray  # (n, 3) m, the camera's origin
    spots: np.ndarray  # (n, 3) m, where the optical axis meets the table plane
    roll: np.ndarray  # rad, the camera's x axis about its optical axis (unwrapped)
    q: np.ndarray  # (n, 7) rad
    q_posture: np.ndarray  # (n, 7) rad, the posture target


def _roll(R: np.ndarray) -> float:
    """Angle of the camera's x axis in the plane ⊥ its optical axis, from world x (rad)."""
    u = R @ AXIS
    x = R[:, 0]
    ref = np.array([1.0, 0.0, 0.0]) - u[0] * u
    ref /= np.linalg.norm(ref)
    return float(np.arctan2(np.cross(ref, x) @ u, ref @ x))


def run(feedforward: bool) -> Run:
    robot = qpkin.Robot.builtin("panda")
    ctrl = qpkin.Controller(
        robot,
        tasks=[
            tasks.LookAtTask("camera", frame="tcp", axis=AXIS, gain=K, priority=0),
            tasks.PostureTask("posture", gain=2.0, priority=1),
        ],
        limits=[
            limits.JointPositionLimit(0.05),
            limits.JointVelocityLimit(),
            limits.JointAccelerationLimit(20.0),
        ],
        dt=DT,
    )
    q = robot.q_home.copy()
    n = round(SECONDS / DT)
    out = Run(np.arange(n) * DT, np.empty(n), np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3)),
              np.empty(n), np.empty((n, 7)), np.empty((n, 7)))  # fmt: skip
    for k in range(n):
        t = k * DT
        x, v = point(t)
        ctrl.set_target("camera", position=x, velocity=v if feedforward else np.zeros(3))
        s, c = np.sin(SWING_RATE * t), np.cos(SWING_RATE * t)
        q_d = robot.q_home + SWING * s
        ctrl.set_target("posture", q=q_d, qdot=SWING * SWING_RATE * c)
        cmd = ctrl.step(q)
        T = robot.fk(q, "tcp")
        u = T[:3, :3] @ AXIS
        out.error[k] = np.linalg.norm(cmd.errors["camera"])
        out.points[k], out.origins[k] = x, T[:3, 3]
        out.spots[k] = T[:3, 3] + u * (CENTER[2] - T[2, 3]) / u[2]
        out.roll[k] = _roll(T[:3, :3])
        out.q[k], out.q_posture[k] = q, q_d
        q = cmd.q_next
    out.roll = np.unwrap(out.roll)
    return out


def plot(ff: Run, fb: Run, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(13, 8))
    grid = fig.add_gridspec(2, 2, width_ratios=(1.25, 1))
    ax_e = fig.add_subplot(grid[0, 0])
    ax_r = fig.add_subplot(grid[1, 0], sharex=ax_e)
    ax_xy = fig.add_subplot(grid[:, 1])
    for r, color, label in ((ff, "tab:blue", "with feedforward"), (fb, "tab:red", "without feedforward")):
        ax_e.semilogy(r.t, np.maximum(r.error, 1e-9) * 1e3, color=color, lw=1.0, label=label)
    ax_e.axvline(STEADY_FROM, color="k", ls=":", lw=1)
    ax_e.set_ylabel("pointing error ‖e‖  [mrad]")
    ax_e.set_title(f"LookAtTask, K = {K:g}/s: angle between the optical axis and the point")
    ax_e.legend(loc="upper right")
    ax_r.plot(ff.t, ff.roll, color="tab:green", lw=1.2, label="camera roll about its axis")
    ax_r.plot(ff.t, ff.q[:, 6] - ff.q[0, 6], color="tab:purple", lw=1.0, label="joint7 − joint7(0)")
    ax_r.plot(ff.t, ff.q_posture[:, 6] - ff.q_posture[0, 6], color="tab:purple", lw=0.8, ls="--",
              label="posture target joint7 − joint7(0)")  # fmt: skip
    ax_r.plot(ff.t, ff.q[:, 0] - ff.q[0, 0], color="tab:orange", lw=1.0, label="joint1 − joint1(0)")
    ax_r.set_ylabel("[rad]")
    ax_r.set_xlabel("t  [s]")
    ax_r.set_title("the null space at work (with feedforward)")
    ax_r.legend(loc="lower left", fontsize=8)
    for ax in (ax_e, ax_r):
        ax.grid(True, which="both", alpha=0.3)
    after = ff.t >= STEADY_FROM
    ax_xy.plot(ff.points[:, 0], ff.points[:, 1], color="k", lw=2.5, label="point (on the table)")
    ax_xy.plot(ff.spots[after, 0], ff.spots[after, 1], color="tab:cyan", lw=1.0,
               label="optical axis ∩ table, t ≥ 1 s")  # fmt: skip
    ax_xy.plot(fb.spots[after, 0], fb.spots[after, 1], color="tab:red", lw=0.8, ls="--",
               label="same, without feedforward")  # fmt: skip
    ax_xy.plot(ff.origins[:, 0], ff.origins[:, 1], color="tab:blue", lw=1.0,
               label="camera origin (0.49-0.63 m high)")  # fmt: skip
    ax_xy.plot(*ff.origins[0, :2], "o", color="tab:blue")
    step = round(0.25 / DT)
    for k in range(round(STEADY_FROM / DT), len(ff.t), step):  # a few lines of sight
        ax_xy.plot([ff.origins[k, 0], ff.points[k, 0]], [ff.origins[k, 1], ff.points[k, 1]],
                   color="tab:gray", lw=0.5, alpha=0.6)  # fmt: skip
    ax_xy.set_aspect("equal")
    ax_xy.set_xlabel("x  [m]")
    ax_xy.set_ylabel("y  [m]")
    ax_xy.set_title("top view (gray: lines of sight every 0.25 s)")
    ax_xy.legend(loc="lower left", fontsize=8)
    ax_xy.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="camera_look_at.png", help="where to write the plot")
    args = parser.parse_args()
    ff, fb = run(feedforward=True), run(feedforward=False)
    after = ff.t >= STEADY_FROM
    speed = np.linalg.norm(np.diff(ff.points, axis=0), axis=1).max() / DT
    print(f"point up to {speed:.2f} m/s; pointing error after {STEADY_FROM:g} s:")
    print(f"with feedforward:    max {ff.error[after].max() * 1e3:.3f} mrad, "
          f"RMS {np.sqrt(np.mean(ff.error[after] ** 2)) * 1e3:.3f} mrad")
    print(f"without feedforward: max {fb.error[after].max() * 1e3:.3f} mrad, "
          f"RMS {np.sqrt(np.mean(fb.error[after] ** 2)) * 1e3:.3f} mrad")
    travel = np.ptp(ff.origins, axis=0)
    print(f"null space: camera origin moved over {travel[0]:.3f} x {travel[1]:.3f} x {travel[2]:.3f} m, "
          f"roll range {np.ptp(ff.roll):.2f} rad, joint7 range {np.ptp(ff.q[:, 6]):.2f} rad")
    plot(ff, fb, args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
