"""Generate a seeded dataset of trajectory files for ``qpkin batch`` (not committed).

Each file is a waypoints CSV (``t,x,y,z,qw,qx,qy,qz``) for the tcp of a configuration: the
path starts at the tcp pose at robot.q0 and visits ``--points`` random waypoints within
``--radius`` m and ``--angle`` rad of it, at times spread over ``--length`` s (jittered ±10 %
per file), ending where it started. With ``--multi-task`` the files are multi-task CSVs that
also drive the posture task (each joint ±0.2 rad about q0). Same seed, same files.

    python benchmarks/batch_dataset.py /tmp/qpkin-dataset --files 200 --seed 7
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def generate(
    out: Path,
    files: int,
    seed: int,
    config: Path,
    length: float = 2.0,
    points: int = 6,
    radius: float = 0.08,
    angle: float = 0.2,
    frame: str = "tcp",
    multi_task: str | None = None,
    prefix: str = "traj",
) -> list[Path]:
    """Write ``files`` CSVs into ``out``; returns their paths (module docstring)."""
    import qpkin.config

    cfg = qpkin.config.load(config)
    robot = cfg.build_robot()
    q0 = cfg.initial_q(robot)
    T0 = robot.fk(q0, frame)
    R0 = Rotation.from_matrix(T0[:3, :3])
    rng = np.random.default_rng(seed)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for k in range(files):
        dur = length * rng.uniform(0.9, 1.1)
        times = np.linspace(0.0, dur, points + 2)
        offsets = rng.uniform(-radius, radius, (points + 2, 3))
        offsets[0] = offsets[-1] = 0.0
        rotvecs = rng.uniform(-angle, angle, (points + 2, 3))
        rotvecs[0] = rotvecs[-1] = 0.0
        quats = (Rotation.from_rotvec(rotvecs) * R0).as_quat(scalar_first=True)
        pos = T0[:3, 3] + offsets
        path = out / f"{prefix}_{k:05d}.csv"
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            if multi_task is None:
                w.writerow(["t", "x", "y", "z", "qw", "qx", "qy", "qz"])
                for i in range(points + 2):
                    w.writerow(
                        [f"{times[i]:.6f}", *(f"{x:.9f}" for x in pos[i]), *(f"{x:.12f}" for x in quats[i])]
                    )
            else:
                qs = q0 + rng.uniform(-0.2, 0.2, (points + 2, robot.n))
                qs[0] = q0
                head = ["t"] + [f"{frame}.{c}" for c in ("x", "y", "z", "qw", "qx", "qy", "qz")]
                head += [f"{multi_task}.{j}" for j in robot.joint_names]
                w.writerow(head)
                for i in range(points + 2):
                    w.writerow(
                        [f"{times[i]:.6f}", *(f"{x:.9f}" for x in pos[i]), *(f"{x:.12f}" for x in quats[i])]
                        + [f"{x:.9f}" for x in qs[i]]
                    )
        paths.append(path)
    return paths


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out", type=Path)
    ap.add_argument("--files", type=int, default=200)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--config", type=Path, default=ROOT / "configs" / "panda_circle.yaml")
    ap.add_argument("--length", type=float, default=2.0, help="trajectory length in s (±10 %%)")
    ap.add_argument("--points", type=int, default=6)
    ap.add_argument("--radius", type=float, default=0.08, help="m")
    ap.add_argument("--angle", type=float, default=0.2, help="rad")
    ap.add_argument("--multi-task", metavar="POSTURE_TASK", default=None)
    a = ap.parse_args()
    paths = generate(
        a.out, a.files, a.seed, a.config, a.length, a.points, a.radius, a.angle, multi_task=a.multi_task
    )
    print(f"wrote {len(paths)} files to {a.out}")


if __name__ == "__main__":
    main()
