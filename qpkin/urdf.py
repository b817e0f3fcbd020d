"""URDF preprocessing for MuJoCo: mesh URIs, dropped meshes, compiler settings, velocity limits.

MuJoCo's URDF parser reads the kinematic tree, joint ranges and ``<mimic>`` (as a joint
equality), but it opens mesh files relative to the working directory, does not know
``package://`` URIs, rejects implausible inertias and ignores ``<limit velocity>``. This module
turns a URDF file into the text MuJoCo compiles (:func:`prepare_urdf`) and reports what it
changed, so :class:`qpkin.Robot` can say it (``qpkin robots --inspect``).

URI resolution (:func:`resolve_uri`), the order ROS and Pinocchio use:

1. ``package://NAME/rest``: for each directory D of ``package_dirs``, then of ``ROS_PACKAGE_PATH``
   (``os.pathsep``-separated), ``D/NAME/rest`` (or ``D/rest`` when D itself is named NAME); then
   ``P/share/NAME/rest`` for each prefix P of ``AMENT_PREFIX_PATH``; then, for each ancestor A of
   the URDF's folder, ``A/rest`` when A is named NAME, and ``A/NAME/rest``.
2. ``file://path``: that path.
3. a relative path: from the URDF file's folder; an absolute path: itself.

The first candidate that is an existing file wins.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from .errors import InvalidInput

#: Mesh formats MuJoCo reads (by file extension, lower case).
MUJOCO_MESH_FORMATS = (".stl", ".obj", ".msh")

#: qpkin's MuJoCo compiler settings for URDF, merged into the file's own ``<mujoco><compiler>``:
#: keep fixed links (tool frames) as bodies, drop visuals, radians (URDF's unit), and tiny
#: bounded masses/inertias so that kinematics-only files (no ``<inertial>``) compile.
URDF_COMPILER: Mapping[str, str] = {
    "discardvisual": "true",
    "fusestatic": "false",
    "angle": "radian",
    "boundmass": "1e-6",
    "boundinertia": "1e-9",
}
#: Added for a dynamic model (simulation): MuJoCo repairs inertias that violate the triangle
#: inequality instead of refusing the file.
URDF_COMPILER_DYNAMIC: Mapping[str, str] = {"balanceinertia": "true"}


@dataclass(frozen=True)
class DroppedMesh:
    """A mesh of a URDF ``<collision>`` that qpkin left out, and why.

    ``uri`` as written in the file; ``link`` the link it belonged to; ``reason`` is
    ``"not found"`` (with the places searched in ``searched``) or ``"unsupported format"``.
    """

    uri: str
    link: str
    reason: str
    searched: tuple[str, ...] = ()

    def describe(self) -> str:
        """One line: ``uri (link L): reason``."""
        return f"{self.uri} (link {self.link}): {self.reason}"


@dataclass(frozen=True)
class IgnoredMimic:
    """A ``<mimic>`` that cannot hold and was removed: ``independent`` when its joint is a
    1-DoF joint that now moves on its own (its leader is missing or not 1-DoF)."""

    joint: str
    reason: str
    independent: bool


@dataclass(frozen=True)
class PreparedUrdf:
    """A URDF made ready for MuJoCo, and what was learnt or changed on the way.

    - ``text``: the URDF text MuJoCo compiles (absolute mesh paths, merged compiler settings);
    - ``velocity_limits``: ``<limit velocity>`` (rad/s or m/s) of every joint that gives a
      positive one;
    - ``unspecified_velocity``: joints whose ``<limit velocity="0">`` means "not given";
    - ``dropped_meshes``: collision meshes left out (missing file or unsupported format);
    - ``collision_meshes``: link → resolved mesh files kept as collision geometry;
    - ``held_floating``: ``floating`` joints written as fixed (a floating root stays at its
      reference pose in qpkin, so the kinematics are the same);
    - ``ignored_mimics``: each ``<mimic>`` that cannot hold (its leader is not a 1-DoF joint of
      the file, or the joint itself is not); the tag is removed;
    - ``unspecified_range``: revolute/prismatic joints with ``lower == upper`` (exporters'
      "not given"; MuJoCo reads them as unlimited).
    """

    text: str
    velocity_limits: Mapping[str, float]
    unspecified_velocity: tuple[str, ...]
    dropped_meshes: tuple[DroppedMesh, ...]
    collision_meshes: Mapping[str, tuple[str, ...]]
    held_floating: tuple[str, ...] = ()
    ignored_mimics: tuple[IgnoredMimic, ...] = ()
    unspecified_range: tuple[str, ...] = ()


def _env_dirs(var: str) -> list[Path]:
    return [Path(p) for p in os.environ.get(var, "").split(os.pathsep) if p]


def package_candidates(
    package: str, rest: str, urdf_dir: Path, package_dirs: Sequence[str | Path] = ()
) -> Iterator[Path]:
    """Candidate paths of ``package://package/rest``, in the order of the module docstring."""
    for d in [Path(p) for p in package_dirs] + _env_dirs("ROS_PACKAGE_PATH"):
        yield (d / rest) if d.name == package else (d / package / rest)
    for prefix in _env_dirs("AMENT_PREFIX_PATH"):
        yield prefix / "share" / package / rest
    for a in [urdf_dir, *urdf_dir.parents]:
        if a.name == package:
            yield a / rest
        yield a / package / rest


def uri_candidates(uri: str, urdf_dir: Path, package_dirs: Sequence[str | Path] = ()) -> Iterator[Path]:
    """Candidate paths of a mesh URI (``package://``, ``file://``, relative or absolute path)."""
    if uri.startswith("package://"):
        package, _, rest = uri[len("package://") :].lstrip("/").partition("/")
        yield from package_candidates(package, rest, urdf_dir, package_dirs)
        return
    if uri.startswith("file://"):
        yield Path(uri[len("file://") :])
        return
    p = Path(uri)
    yield p if p.is_absolute() else urdf_dir / p


def resolve_uri(uri: str, urdf_dir: Path, package_dirs: Sequence[str | Path] = ()) -> Path | None:
    """The first existing file among :func:`uri_candidates`, or None."""
    for c in uri_candidates(uri, urdf_dir, package_dirs):
        if c.is_file():
            return c.resolve()
    return None


def _merge_compiler(root: ET.Element, settings: Mapping[str, str]) -> None:
    """Set ``settings`` on the file's ``<mujoco><compiler>`` (created when absent).

    qpkin's keys win (they are what makes the model kinematic and keeps fixed-link frames);
    the file's other attributes and elements (e.g. ``<option>``) are kept.
    """
    block = root.find("mujoco")
    if block is None:
        block = ET.Element("mujoco")
        root.insert(0, block)
    compiler = block.find("compiler")
    if compiler is None:
        compiler = ET.SubElement(block, "compiler")
    compiler.attrib.pop("meshdir", None)  # mesh paths are made absolute here
    compiler.attrib.pop("assetdir", None)
    for k, v in settings.items():
        compiler.set(k, v)


def _velocity_limits(root: ET.Element) -> tuple[dict[str, float], tuple[str, ...]]:
    given: dict[str, float] = {}
    unspecified: list[str] = []
    for joint in root.findall("joint"):
        limit = joint.find("limit")
        name = joint.get("name", "")
        if limit is None or limit.get("velocity") is None or joint.get("type") in ("fixed", "floating"):
            continue
        try:
            v = float(limit.get("velocity", "nan"))
        except ValueError:
            v = float("nan")
        if v > 0 and v < float("inf"):
            given[name] = v
        else:
            unspecified.append(name)
    return given, tuple(unspecified)


_ONE_DOF_TYPES = ("revolute", "continuous", "prismatic")


def _check_mimics(root: ET.Element) -> tuple[IgnoredMimic, ...]:
    """Remove each ``<mimic>`` that cannot hold, and say why.

    A mimic on a fixed (or other non-1-DoF) joint couples nothing; one whose leader is not a
    1-DoF joint of the file leaves its joint independent.
    """
    types = {j.get("name", ""): j.get("type", "") for j in root.findall("joint")}
    ignored: list[IgnoredMimic] = []
    for joint in root.findall("joint"):
        mimic = joint.find("mimic")
        if mimic is None:
            continue
        name, leader = joint.get("name", ""), mimic.get("joint", "")
        if types.get(name) not in _ONE_DOF_TYPES:
            ignored.append(IgnoredMimic(name, f"it is a {types.get(name)} joint: nothing to couple", False))
        elif leader not in types:
            why = f"its leader {leader!r} is not a joint of the file: {name} is independent"
            ignored.append(IgnoredMimic(name, why, True))
        elif types[leader] not in _ONE_DOF_TYPES:
            why = f"its leader {leader!r} is a {types[leader]} joint: {name} is independent"
            ignored.append(IgnoredMimic(name, why, True))
        else:
            continue
        joint.remove(mimic)
    return tuple(ignored)


def prepare_urdf(
    path: Path,
    package_dirs: Sequence[str | Path] = (),
    dynamic: bool = False,
    exclude: Mapping[str, str] | None = None,
) -> PreparedUrdf:
    """Parse a URDF file and make it ready for MuJoCo (see the module docstring).

    Visual geometry is removed (qpkin needs none). Each collision mesh is resolved and written
    as an absolute path, or the whole ``<collision>`` is removed and recorded in
    ``dropped_meshes``; ``exclude`` (resolved path → reason) drops found meshes too (e.g. one
    MuJoCo could not compile). With ``dynamic=False`` (kinematics) every ``<inertial>`` is
    removed, so MuJoCo applies no inertia check; ``dynamic=True`` (a simulated plant) keeps
    them. A ``floating`` joint is written as ``fixed`` (qpkin holds it at its reference pose).
    """
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise InvalidInput("path", f"{path} is not well-formed XML: {exc}") from None
    if root.tag != "robot":
        raise InvalidInput(
            "path", f"{path} is not a URDF file: its root element is <{root.tag}>, not <robot>"
        )
    exclude = exclude or {}
    urdf_dir = path.resolve().parent
    dropped: list[DroppedMesh] = []
    kept: dict[str, list[str]] = {}
    for link in root.findall("link"):
        lname = link.get("name", "")
        for visual in link.findall("visual"):
            link.remove(visual)
        if not dynamic:
            for inertial in link.findall("inertial"):
                link.remove(inertial)
        for collision in link.findall("collision"):
            mesh = collision.find("geometry/mesh")
            if mesh is None:
                continue
            uri = mesh.get("filename", "")
            found = resolve_uri(uri, urdf_dir, package_dirs)
            if found is None:
                searched = tuple(str(c) for c in uri_candidates(uri, urdf_dir, package_dirs))
                dropped.append(DroppedMesh(uri, lname, "not found", searched))
                link.remove(collision)
            elif found.suffix.lower() not in MUJOCO_MESH_FORMATS:
                reason = (
                    f"unsupported format {found.suffix} (MuJoCo reads "
                    f"{', '.join(MUJOCO_MESH_FORMATS)}; convert it, e.g. to .stl)"
                )
                dropped.append(DroppedMesh(uri, lname, reason))
                link.remove(collision)
            elif str(found) in exclude:
                dropped.append(DroppedMesh(uri, lname, exclude[str(found)]))
                link.remove(collision)
            else:
                mesh.set("filename", str(found))
                kept.setdefault(lname, []).append(str(found))
    ignored_mimics = _check_mimics(root)
    same = tuple(
        j.get("name", "")
        for j in root.findall("joint")
        if j.get("type") in ("revolute", "prismatic")
        and (lim := j.find("limit")) is not None
        and lim.get("lower") is not None
        and lim.get("lower") == lim.get("upper")
    )
    held = []
    for joint in root.findall("joint"):
        if joint.get("type") == "floating":
            joint.set("type", "fixed")
            held.append(joint.get("name", ""))
    settings = dict(URDF_COMPILER)
    if dynamic:
        settings.update(URDF_COMPILER_DYNAMIC)
    _merge_compiler(root, settings)
    given, unspecified = _velocity_limits(root)
    return PreparedUrdf(
        text=ET.tostring(root, encoding="unicode"),
        velocity_limits=given,
        unspecified_velocity=unspecified,
        dropped_meshes=tuple(dropped),
        collision_meshes={k: tuple(v) for k, v in kept.items()},
        held_floating=tuple(held),
        ignored_mimics=ignored_mimics,
        unspecified_range=same,
    )
