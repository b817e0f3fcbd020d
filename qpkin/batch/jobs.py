"""What a batch is made of: inputs, sweep grid points, and one job per (input, grid point).

Pure functions, no Ray and no controller: the driver builds the jobs here, a worker turns one
job into the configuration text that :func:`qpkin.run.runner.run` receives.

Inputs are trajectory files (globs are expanded, duplicates dropped, order kept):

- the **waypoints CSV** of :meth:`qpkin.trajectory.Waypoints.from_csv`, header
  ``t,x,y,z,qw,qx,qy,qz``: it drives one task, the configuration's ``trajectory.task`` (or the
  ``task`` argument, or the configuration's only Cartesian task);
- the **multi-task CSV** of :mod:`qpkin.config.multitask`, header ``t,<task>.<key>,...``: one
  column group per driven task.

A job's configuration is the batch configuration with the sweep overrides of its grid point
applied, ``trajectory`` replaced by the input (``kind: waypoints`` or ``kind: multi_task``,
absolute ``path``), every relative model path made absolute and ``run.duration`` set to the
input's length (its last time ``t``) unless a duration is given. ``qpkin run`` of that text
runs exactly what the batch ran (it is written next to the outputs as ``config.yaml``).

Resume key: sha256 over the grid point's configuration text, the input's bytes, the driven task
and the duration option. A job whose output directory holds ``metrics.json`` with that key is
done.
"""

from __future__ import annotations

import copy
import glob
import hashlib
import itertools
import json
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import yaml

from ..errors import ConfigError, InvalidInput

Form = Literal["waypoints", "multi_task"]

__all__ = [
    "Job",
    "Override",
    "Point",
    "detect_form",
    "expand_inputs",
    "grid",
    "input_length",
    "job_config_text",
    "make_jobs",
    "parse_override",
]

_CARTESIAN = ("frame", "position", "orientation", "relative_frame")


@dataclass(frozen=True)
class Override:
    """``--set PATH=V1,V2,...``: a dotted path into the YAML document and the values to sweep.

    Path segments index mappings by key and lists by integer position, by ``name`` (tasks) or
    by ``kind`` (limits): ``tasks.tcp.gain``, ``limits.joint_velocity.v_max``, ``controller.solver``.
    """

    path: tuple[str, ...]
    values: tuple[Any, ...]

    @property
    def key(self) -> str:
        """The dotted path, e.g. ``"tasks.tcp.gain"``."""
        return ".".join(self.path)


@dataclass(frozen=True)
class Point:
    """One grid point: its label (a summary column) and the values it sets."""

    label: str
    settings: tuple[tuple[str, Any], ...]

    @property
    def slug(self) -> str:
        """A directory name for the point: the label with unsafe characters replaced."""
        return re.sub(r"[^A-Za-z0-9._=-]+", "_", self.label)[:120] or "base"


@dataclass(frozen=True)
class Job:
    """One input file run under one grid point.

    ``config_text`` is the grid point's YAML (before the input is substituted), ``base_dir``
    the directory its relative paths resolve against, ``out_dir`` where the outputs go,
    ``key`` the resume key (module docstring).
    """

    input: str
    point: Point
    config_text: str
    base_dir: str
    out_dir: str
    key: str
    task: str | None = None
    duration: float | None = None

    @property
    def name(self) -> str:
        """``<point>/<input stem>`` (the job's output directory relative to ``runs/``)."""
        return f"{self.point.slug}/{Path(self.out_dir).name}"


def split_values(text: str) -> list[str]:
    """Split ``"10,25,[1,2]"`` at top-level commas (not inside brackets or quotes)."""
    out: list[str] = []
    depth = 0
    quote = ""
    cur = ""
    for ch in text:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append(cur)
            cur = ""
            continue
        cur += ch
    out.append(cur)
    return [v.strip() for v in out]


def parse_override(text: str) -> Override:
    """``"tasks.tcp.gain=10,25,50"`` → Override; each value is read as YAML (10 → int 10)."""
    path, eq, rest = text.partition("=")
    parts = tuple(p for p in path.strip().split("."))
    if not eq or not parts or any(not p for p in parts) or not rest.strip():
        raise InvalidInput("--set", f"expected PATH=V1,V2,... (e.g. tasks.tcp.gain=10,25), got {text!r}")
    values = []
    for v in split_values(rest):
        if not v:
            raise InvalidInput("--set", f"{text!r}: empty value")
        try:
            values.append(yaml.safe_load(v))
        except yaml.YAMLError as exc:
            raise InvalidInput("--set", f"{text!r}: value {v!r} is not YAML: {exc}") from None
    return Override(parts, tuple(values))


def _label(key: str, value: Any) -> str:
    return f"{key}={json.dumps(value) if not isinstance(value, str) else value}"


def grid(overrides: Sequence[Override]) -> list[Point]:
    """The cartesian product of the overrides, first override slowest; one ``base`` point if none."""
    if not overrides:
        return [Point("base", ())]
    keys = [o.key for o in overrides]
    if len(set(keys)) != len(keys):
        raise InvalidInput("--set", f"a path is given twice: {', '.join(keys)}")
    points = []
    for combo in itertools.product(*(o.values for o in overrides)):
        settings = tuple(zip(keys, combo, strict=True))
        points.append(Point(" ".join(_label(k, v) for k, v in settings), settings))
    return points


def _descend(node: Any, seg: str, where: str) -> tuple[Any, Any]:
    """(container, index) of ``seg`` inside ``node``."""
    if isinstance(node, dict):
        return node, seg
    if isinstance(node, list):
        if seg.lstrip("-").isdigit():
            i = int(seg)
            if not -len(node) <= i < len(node):
                raise InvalidInput("--set", f"{where}: index {i} out of range (0..{len(node) - 1})")
            return node, i
        named = [i for i, item in enumerate(node) if isinstance(item, dict) and item.get("name") == seg]
        kinds = [i for i, item in enumerate(node) if isinstance(item, dict) and item.get("kind") == seg]
        hits = named or kinds
        if len(hits) == 1:
            return node, hits[0]
        valid = sorted({str(item.get("name", item.get("kind"))) for item in node if isinstance(item, dict)})
        why = "ambiguous" if hits else "no item"
        raise InvalidInput("--set", f"{where}: {why} {seg!r}; items: {', '.join(valid)}")
    raise InvalidInput("--set", f"{where}: cannot index a {type(node).__name__} with {seg!r}")


def apply_settings(doc: dict[str, Any], settings: Sequence[tuple[str, Any]]) -> dict[str, Any]:
    """A copy of the YAML document with each dotted path set (intermediate mappings created)."""
    out = copy.deepcopy(doc)
    for key, value in settings:
        node: Any = out
        segs = key.split(".")
        for depth, seg in enumerate(segs):
            where = ".".join(segs[: depth + 1])
            container, idx = _descend(node, seg, where)
            if depth == len(segs) - 1:
                container[idx] = copy.deepcopy(value)
            else:
                if isinstance(container, dict) and idx not in container:
                    container[idx] = {}
                node = container[idx]
    return out


def expand_inputs(patterns: Sequence[str | Path]) -> list[Path]:
    """Files named or matched by glob patterns (``**`` recursive), absolute, in order, no repeats.

    A pattern that matches nothing is an error naming it (a typo must not shrink a dataset).
    """
    out: list[Path] = []
    seen: set[Path] = set()
    for pat in patterns:
        s = str(pat)
        matches = sorted(glob.glob(s, recursive=True)) if glob.has_magic(s) else [s]
        files = [Path(m).resolve() for m in matches if Path(m).is_file()]
        if not files:
            raise InvalidInput(
                "inputs", f"{s}: no such file" + (" (pattern matched nothing)" if glob.has_magic(s) else "")
            )
        for f in files:
            if f not in seen:
                seen.add(f)
                out.append(f)
    return out


def detect_form(path: Path) -> Form:
    """``multi_task`` when a header column is ``<task>.<key>`` (has a dot), else ``waypoints``.

    Reads up to the first line that is neither blank nor a ``#`` comment; errors name the file.
    """
    try:
        with path.open(encoding="utf-8") as fh:
            for line in fh:
                s = line.strip()
                if not s or s.startswith("#"):
                    continue
                cols = [c.strip() for c in s.split(",")]
                return "multi_task" if any("." in c for c in cols) else "waypoints"
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidInput("trajectory.csv", f"cannot read {path}: {exc}") from None
    raise InvalidInput("trajectory.csv", f"{path}: empty file; expected a CSV header")


def input_length(path: Path) -> float | None:
    """The last time ``t`` (s) of a trajectory CSV, or None when it cannot be read from the file.

    A cheap scan (header and last data line); the file is validated when the run reads it.
    """
    try:
        lines = [s.strip() for s in path.read_text(encoding="utf-8").splitlines()]
    except (OSError, UnicodeDecodeError):
        return None
    rows = [s for s in lines if s and not s.startswith("#")]
    if len(rows) < 2:
        return None
    header = [c.strip() for c in rows[0].split(",")]
    cells = rows[-1].split(",")
    if "t" not in header or len(cells) != len(header):
        return None
    try:
        t = float(cells[header.index("t")])
    except ValueError:
        return None
    return t if t > 0 and t < 1e7 else None


def load_document(text: str, source: str) -> dict[str, Any]:
    """The YAML mapping of a configuration text (ConfigError if it is not one)."""
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError([f"config: not YAML: {exc}"], source) from None
    if not isinstance(doc, dict):
        raise ConfigError(["config: the document is not a mapping"], source)
    return doc


def driven_task(doc: dict[str, Any], task: str | None) -> str:
    """The task a waypoints CSV drives: ``task``, else trajectory.task, else the only Cartesian task."""
    if task is not None:
        return task
    traj = doc.get("trajectory")
    if isinstance(traj, dict) and isinstance(traj.get("task"), str):
        return str(traj["task"])
    cart = [
        t.get("name") for t in doc.get("tasks", []) if isinstance(t, dict) and t.get("kind") in _CARTESIAN
    ]
    if len(cart) == 1 and isinstance(cart[0], str):
        return cart[0]
    raise InvalidInput(
        "task",
        "the configuration has no trajectory.task and not exactly one Cartesian task; name the "
        f"task a waypoints file drives (--task); Cartesian tasks: {', '.join(map(str, cart)) or 'none'}",
    )


def job_config_text(job: Job, duration: float | None = None) -> str:
    """The YAML text ``qpkin run`` would need to run this job (module docstring).

    ``duration`` (s) overrides the job's; with neither, the input's length
    (:func:`input_length`) is used, and ``run.duration`` is left as it is when that cannot be
    read (the run then reports why the file is unreadable).
    """
    doc = load_document(job.config_text, job.input)
    base = Path(job.base_dir)
    robot = doc.get("robot")
    if (
        isinstance(robot, dict)
        and isinstance(robot.get("model"), str)
        and not Path(robot["model"]).is_absolute()
    ):
        robot["model"] = str((base / robot["model"]).resolve())
    form = detect_form(Path(job.input))
    old = doc.get("trajectory") if isinstance(doc.get("trajectory"), dict) else {}
    ff = old.get("feedforward", True) if isinstance(old, dict) else True
    if form == "waypoints":
        doc["trajectory"] = {
            "task": driven_task(doc, job.task),
            "kind": "waypoints",
            "path": job.input,
            "feedforward": ff,
        }
    else:
        doc["trajectory"] = {"kind": "multi_task", "path": job.input, "feedforward": ff}
    d = duration if duration is not None else job.duration
    if d is None:
        d = input_length(Path(job.input))
    if d is not None:
        run = doc.get("run")
        doc["run"] = {**(run if isinstance(run, dict) else {}), "duration": float(d)}
    return yaml.safe_dump(doc, sort_keys=False, allow_unicode=True)


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _names(inputs: Sequence[Path]) -> list[str]:
    """Output directory names: the file stem, with a path hash where stems collide."""
    stems = [p.stem for p in inputs]
    return [
        s if stems.count(s) == 1 else f"{s}-{hashlib.sha256(str(p).encode()).hexdigest()[:8]}"
        for s, p in zip(stems, inputs, strict=True)
    ]


def make_jobs(
    config_text: str,
    source: str,
    base_dir: Path,
    inputs: Sequence[Path],
    points: Sequence[Point],
    out: Path,
    task: str | None = None,
    duration: float | None = None,
) -> list[Job]:
    """One job per (grid point, input), grid point major; the resume key of each (module doc)."""
    doc = load_document(config_text, source)
    texts = {
        p.label: yaml.safe_dump(apply_settings(doc, p.settings), sort_keys=False, allow_unicode=True)
        for p in points
    }
    digests = [_sha256_file(p) for p in inputs]
    names = _names(inputs)
    jobs = []
    for point in points:
        text = texts[point.label]
        for path, digest, name in zip(inputs, digests, names, strict=True):
            key = hashlib.sha256(
                json.dumps([text, digest, task, duration], sort_keys=True).encode("utf-8")
            ).hexdigest()
            jobs.append(
                Job(
                    input=str(path),
                    point=point,
                    config_text=text,
                    base_dir=str(base_dir),
                    out_dir=str(out / "runs" / point.slug / name),
                    key=key,
                    task=task,
                    duration=duration,
                )
            )
    return jobs
