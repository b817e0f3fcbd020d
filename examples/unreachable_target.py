"""A target out of reach: before, the arm swings at its velocity limit; now it comes to rest.

The Panda runs the README's stack (FrameTask, gain 25/s, at priority 0; PostureTask, gain 1/s,
at priority 1; joint position limits with a 0.05 rad margin, velocity limits, a 20 rad/s²
acceleration limit; Δt = 2 ms) and is asked to put its tcp 1.5 m further out than it can reach.
It runs twice for 10 s:

- **before**: the round-1 options (``residual_damping=0`` on the frame task,
  ``braking_damper=False`` on the position limit, ``null_space_fade=False`` on the controller).
  At the workspace boundary the Jacobian is singular, the tiny fixed damping amplifies the
  unreachable error into joint speeds the velocity limit clips: the arm swings.
- **after**: the defaults. The residual damping λ = 2 Δt κ ‖w ⊙ (A θ̇ − b)‖ makes the stretched
  pose a stable rest point of the discrete-time loop (docs/derivations.md §9) and the
  ``stalled`` flag says that the tcp task cannot make progress.

It prints the residual joint speed over the last 2 s of each run and writes the plot of
max_i |θ̇_i| and the tcp position error over time, before and after (``--out``, default
``unreachable_target.png``).

Run:  python examples/unreachable_target.py [--out unreachable_target.png]
"""

from __future__ import annotations

import argparse

import numpy as np

import qpkin
from qpkin import limits, tasks

DT = 0.002  # s
SECONDS = 10.0


def run(legacy: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, qpkin.Command]:
    """(t, max_i |θ̇_i|, ‖tcp position error‖, last command) of one 10 s run."""
    robot = qpkin.Robot.builtin("panda")
    ctrl = qpkin.Controller(
        robot,
        [tasks.FrameTask("tcp", frame="tcp", gain=25.0, **({"residual_damping": 0.0} if legacy else {})),
         tasks.PostureTask("posture", gain=1.0, priority=1)],
        [limits.JointPositionLimit(margin=0.05, braking_damper=not legacy),
         limits.JointVelocityLimit(), limits.JointAccelerationLimit(20.0)],
        dt=DT, null_space_fade=not legacy,
    )
    q = robot.q_home.copy()
    T = robot.fk(q, "tcp")
    radial = T[:2, 3] / np.linalg.norm(T[:2, 3])
    T[:2, 3] += 1.5 * radial  # m: out of reach
    ctrl.set_target("tcp", pose=T)
    n = round(SECONDS / DT)
    speed, err = np.empty(n), np.empty(n)
    cmd = None
    for k in range(n):
        cmd = ctrl.step(q)
        q = cmd.q_next
        speed[k] = np.abs(cmd.qdot).max()
        err[k] = np.linalg.norm(T[:3, 3] - robot.fk(q, "tcp")[:3, 3])
    assert cmd is not None
    return np.arange(1, n + 1) * DT, speed, err, cmd


def plot(runs: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, qpkin.Command]], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_v, ax_e) = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    for label, (t, speed, err, _), color in zip(runs, runs.values(), ("tab:red", "tab:blue"),
                                                 strict=True):
        ax_v.semilogy(t, np.maximum(speed, 1e-16), color=color, lw=0.8, label=label)
        ax_e.plot(t, err * 1e3, color=color, lw=1.2, label=label)
    ax_v.axhline(1e-2, color="k", ls=":", lw=1, label="1e-2 rad/s (rest)")
    ax_v.set_ylabel("max_i |θ̇_i|  [rad/s]")
    ax_v.set_ylim(1e-16, 10)
    ax_v.legend(loc="lower left")
    ax_v.set_title("Panda, tcp target 1.5 m beyond reach: joint speed and error over time")
    ax_e.set_ylabel("tcp position error  [mm]")
    ax_e.set_xlabel("t  [s]")
    ax_e.legend(loc="upper right")
    for ax in (ax_v, ax_e):
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="unreachable_target.png", help="where to write the plot")
    args = parser.parse_args()
    runs = {"before (round-1 options)": run(legacy=True), "after (defaults)": run(legacy=False)}
    for label, (_, speed, err, cmd) in runs.items():
        last = speed[-round(2.0 / DT):]
        print(f"{label}: max |qdot| over the last 2 s {last.max():.3g} rad/s, "
              f"tcp error {err[-1] * 1e3:.1f} mm, stalled {cmd.stalled or '{}'}")
    plot(runs, args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
