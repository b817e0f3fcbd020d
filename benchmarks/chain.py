"""Scaling models: a serial chain of panda-like modules (7, 14, 28, 56 joints), MJCF + URDF.

One module is the Franka Panda's kinematic chain (the modified-DH table of
``qpkin/models/README.md``: per joint a, d, α, range, v_max). Modules are chained flange to
base: module m+1's first joint sits on module m's seventh link at Tz(0.107 + 0.333) (the
panda's flange offset plus its base-to-joint-1 height). 14 joints is "two arms" in series;
28 and 56 are more. Every link i carries a site / fixed link ``s<i>`` at its origin, and the
last link a ``tcp`` (the panda's, Tz(0.2104)·Rz(−π/4)).

Both formats are generated from the same table at run time, into a temporary directory, so
qpkin/mink (MJCF) and pink/placo (URDF) read the same chain; ``benchmarks.fk_check`` verifies
it. Joint i is a hinge about its link's z axis; body i relative to its parent is
``pos = (a, −sin α · d, cos α · d)``, ``quat = RotX(α)`` (URDF ``rpy = (α, 0, 0)``).
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

from benchmarks.common import RobotFiles, robot_files

#: The panda module: (a, d, alpha, q_min, q_max, v_max) per joint (FCI documentation).
PANDA_DH = (
    (0.0, 0.333, 0.0, -2.8973, 2.8973, 2.175),
    (0.0, 0.0, -math.pi / 2, -1.7628, 1.7628, 2.175),
    (0.0, 0.316, math.pi / 2, -2.8973, 2.8973, 2.175),
    (0.0825, 0.0, math.pi / 2, -3.0718, -0.0698, 2.175),
    (-0.0825, 0.384, -math.pi / 2, -2.8973, 2.8973, 2.61),
    (0.0, 0.0, math.pi / 2, -0.0175, 3.7525, 2.61),
    (0.088, 0.0, math.pi / 2, -2.8973, 2.8973, 2.61),
)
PANDA_HOME = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)
FLANGE = 0.107
TCP_Z = 0.2104
SIZES = (7, 14, 28, 56)


@dataclass(frozen=True)
class Link:
    """One joint of the chain: offset of its body from the parent body, and its limits."""

    name: str
    joint: str
    pos: tuple[float, float, float]
    alpha: float
    q_min: float
    q_max: float
    v_max: float
    home: float


def links(n_joints: int) -> list[Link]:
    """The chain's joints, module after module (n_joints must be a multiple of 7)."""
    if n_joints <= 0 or n_joints % 7:
        raise ValueError(f"a panda-like chain has 7·m joints, got {n_joints}")
    out: list[Link] = []
    for i in range(n_joints):
        a, d, alpha, lo, hi, vmax = PANDA_DH[i % 7]
        if i % 7 == 0 and i > 0:
            d = FLANGE + d  # module m+1 starts on module m's flange
        pos = (a, -math.sin(alpha) * d, math.cos(alpha) * d)
        out.append(Link(f"link{i + 1}", f"j{i + 1}", pos, alpha, lo, hi, vmax, PANDA_HOME[i % 7]))
    return out


def _f(x: float) -> str:
    """A float written so that both parsers read back the same double."""
    if x == 0.0:
        return "0"
    return repr(float(x))


def _quat_x(alpha: float) -> str:
    return f"{_f(math.cos(alpha / 2))} {_f(math.sin(alpha / 2))} 0 0"


def mjcf(n_joints: int) -> str:
    """The chain as an MJCF string (sites ``s<i>`` and ``tcp``, v_max numerics, home key)."""
    ls = links(n_joints)
    body_open: list[str] = []
    indent = "    "
    for depth, link in enumerate(ls):
        pad = indent * (depth + 2)
        pos = " ".join(_f(c) for c in link.pos)
        body_open.append(
            f'{pad}<body name="{link.name}" pos="{pos}" quat="{_quat_x(link.alpha)}">\n'
            f'{pad}  <inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>\n'
            f'{pad}  <joint name="{link.joint}" range="{_f(link.q_min)} {_f(link.q_max)}"/>\n'
            f'{pad}  <site name="s{depth + 1}"/>'
        )
    last_pad = indent * (len(ls) + 2) + "  "
    tcp_quat = f"{_f(math.cos(-math.pi / 8))} 0 0 {_f(math.sin(-math.pi / 8))}"
    tcp = f'{last_pad}<site name="tcp" pos="0 0 {_f(TCP_Z)}" quat="{tcp_quat}"/>'
    closes = [indent * (depth + 2) + "</body>" for depth in reversed(range(len(ls)))]
    numerics = "\n".join(
        f'    <numeric name="qpkin/v_max/{link.joint}" data="{_f(link.v_max)}"/>' for link in ls
    )
    home = " ".join(_f(link.home) for link in ls)
    return (
        f'<mujoco model="chain{n_joints}">\n'
        '  <compiler angle="radian" autolimits="true"/>\n'
        '  <default><joint type="hinge" axis="0 0 1" limited="true"/></default>\n'
        "  <worldbody>\n"
        '    <body name="link0">\n'
        '      <inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>\n'
        + "\n".join(body_open)
        + "\n"
        + tcp
        + "\n"
        + "\n".join(closes)
        + "\n    </body>\n  </worldbody>\n"
        f"  <custom>\n{numerics}\n  </custom>\n"
        f'  <keyframe><key name="home" qpos="{home}"/></keyframe>\n'
        "</mujoco>\n"
    )


def urdf(n_joints: int) -> str:
    """The same chain as a URDF string (fixed links ``s<i>`` and ``tcp``)."""
    ls = links(n_joints)
    inertial = (
        '<inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="1"/>'
        '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>'
    )
    parts = [
        f'<?xml version="1.0"?>\n<robot name="chain{n_joints}">',
        f'  <link name="link0">{inertial}</link>',
    ]
    parent = "link0"
    for i, link in enumerate(ls):
        xyz = " ".join(_f(c) for c in link.pos)
        parts.append(f'  <link name="{link.name}">{inertial}</link>')
        parts.append(
            f'  <joint name="{link.joint}" type="revolute"><parent link="{parent}"/>'
            f'<child link="{link.name}"/><origin xyz="{xyz}" rpy="{_f(link.alpha)} 0 0"/>'
            f'<axis xyz="0 0 1"/><limit lower="{_f(link.q_min)}" upper="{_f(link.q_max)}" '
            f'velocity="{_f(link.v_max)}" effort="87"/></joint>'
        )
        parts.append(f'  <link name="s{i + 1}"/>')
        parts.append(
            f'  <joint name="{link.name}_to_s{i + 1}" type="fixed"><parent link="{link.name}"/>'
            f'<child link="s{i + 1}"/><origin xyz="0 0 0" rpy="0 0 0"/></joint>'
        )
        parent = link.name
    parts.append('  <link name="tcp"/>')
    parts.append(
        f'  <joint name="{parent}_to_tcp" type="fixed"><parent link="{parent}"/>'
        f'<child link="tcp"/><origin xyz="0 0 {_f(TCP_Z)}" rpy="0 0 {_f(-math.pi / 4)}"/></joint>'
    )
    parts.append("</robot>\n")
    return "\n".join(parts)


def task_frames(n_joints: int, n_frames: int) -> tuple[str, ...]:
    """``n_frames`` frames spread along the chain, the last one the ``tcp``.

    Frame j (1 ≤ j < n_frames) is the site on link round(j·n/n_frames): e.g. 7 joints,
    3 frames → ``s2``, ``s5``, ``tcp``.
    """
    if n_frames < 1:
        raise ValueError("at least one frame")
    inner = [f"s{max(1, round(j * n_joints / n_frames))}" for j in range(1, n_frames)]
    if len(set(inner)) != len(inner):
        raise ValueError(f"{n_frames} frames do not fit on {n_joints} joints")
    return (*inner, "tcp")


def write(n_joints: int, directory: Path | None = None) -> RobotFiles:
    """Write ``chain<n>.xml`` and ``chain<n>.urdf`` into ``directory`` (default: a temp dir)."""
    d = Path(directory) if directory is not None else Path(tempfile.mkdtemp(prefix="qpkin-chain-"))
    d.mkdir(parents=True, exist_ok=True)
    xml_path = d / f"chain{n_joints}.xml"
    urdf_path = d / f"chain{n_joints}.urdf"
    xml_path.write_text(mjcf(n_joints))
    urdf_path.write_text(urdf(n_joints))
    frames = (*(f"s{i}" for i in range(1, n_joints + 1)), "tcp")
    return robot_files(f"chain{n_joints}", xml_path, urdf_path, frames)
