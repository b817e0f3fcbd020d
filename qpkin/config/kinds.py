"""The YAML models of the registered task and limit kinds, built from the classes themselves.

For a class of :data:`qpkin.tasks.KINDS` or :data:`qpkin.limits.KINDS`:

- ``kind`` is a literal field, described by the first sentence of the class docstring;
- every keyword parameter of the class's own ``__init__`` (the nearest in its MRO) becomes a
  field, with the constructor's default and the description given for it in the ``Args:``
  section of a docstring in the MRO. For tasks, ``name``, ``gain``, ``weight``, ``priority``
  and ``mask`` are the common fields of :class:`~qpkin.config.models.TaskSpecBase` (a ``**kw``
  forwards them);
- a task with a target gets ``target``, shaped by its wire kind (``target_wire``).

Parameter annotations map to YAML types: ``float``, ``int``, ``bool``, ``str`` (a name),
``Literal[...]``, ``float | Sequence[float]`` (a scalar or one value per axis / joint),
``Sequence[str]`` and ``Sequence[float]`` (non-empty lists), ``X | None``, and
``Annotated[X, pydantic.Field(...)]`` or ``Annotated[X, annotated_types.Ge(0)]`` (``Gt``, ``Le``,
...) to add bounds; the core's constructors use ``annotated_types``, which the schema shows as
``minimum``, ``exclusiveMinimum``, ``maximum`` (a scalar-or-per-axis parameter with ``Gt(0)``
becomes :data:`~qpkin.config.models.PerAxisPositive`). The constructors check the values; what
they reject comes back as a problem at the field's path (:mod:`qpkin.config.validate`).
"""

from __future__ import annotations

import inspect
import re
import types
from collections.abc import Sequence
from typing import Annotated, Any, Literal, Union, get_args, get_origin, get_type_hints

import annotated_types
from pydantic import BaseModel, Field, create_model

from ..errors import InvalidInput
from ..limits import KINDS as LIMIT_KINDS
from ..limits import Limit
from ..tasks import KINDS as TASK_KINDS
from ..tasks import Task
from . import models as m

#: Task parameters that every task spec has (qpkin.config.models.TaskSpecBase).
COMMON_TASK_PARAMS = ("name", "gain", "weight", "priority", "mask")

_ARG = re.compile(r"^(\s*)(\w+)\s*:\s*(.*)$")


def docstring_args(cls: type) -> dict[str, str]:
    """Parameter → description from the ``Args:`` sections of the docstrings in ``cls``'s MRO
    (the class's own first), continuation lines joined."""
    out: dict[str, str] = {}
    for klass in cls.__mro__:
        for doc in (klass.__dict__.get("__doc__"), getattr(klass.__dict__.get("__init__"), "__doc__", None)):
            if not doc:
                continue
            lines = inspect.cleandoc(doc).splitlines()
            try:
                start = next(i for i, ln in enumerate(lines) if ln.strip() == "Args:")
            except StopIteration:
                continue
            indent: int | None = None
            current: str | None = None
            parsed: dict[str, list[str]] = {}
            for ln in lines[start + 1 :]:
                if not ln.strip():
                    break
                lead = len(ln) - len(ln.lstrip())
                match = _ARG.match(ln)
                if match and (indent is None or lead == indent):
                    indent = lead
                    current = match.group(2)
                    parsed[current] = [match.group(3).strip()]
                elif current is not None and indent is not None and lead > indent:
                    parsed[current].append(ln.strip())
                else:
                    break
            for key, parts in parsed.items():
                out.setdefault(key, " ".join(parts))
    return out


def first_sentence(cls: type) -> str:
    """The first sentence of the class docstring (its summary)."""
    doc = inspect.cleandoc(cls.__dict__.get("__doc__") or "")
    para = doc.split("\n\n", 1)[0].replace("\n", " ").strip()
    return para.split(". ", 1)[0].rstrip(".") if para else cls.__name__


def description(cls: type) -> str:
    """The class docstring without its ``Args:`` section (those become the fields' descriptions)."""
    return (inspect.getdoc(cls) or cls.__name__).split("\nArgs:", 1)[0].strip()


def _is_union(ann: Any) -> bool:
    return get_origin(ann) in (Union, types.UnionType)


def _seq_item(ann: Any) -> Any:
    origin = get_origin(ann)
    if origin in (list, tuple, Sequence) and get_args(ann):
        return get_args(ann)[0]
    return None


def _positive(meta: Any) -> bool:
    """True for a bound that makes a value > 0 (``annotated_types.Gt(0)``)."""
    return isinstance(meta, annotated_types.Gt) and meta.gt == 0


def yaml_type(ann: Any, where: str) -> Any:
    """The pydantic type of a constructor parameter annotated ``ann`` (see module docstring)."""
    if get_origin(ann) is Annotated:
        base, *meta = get_args(ann)
        inner = yaml_type(base, where)
        if inner is m.PerAxis:  # a scalar or one value per axis: its own check and schema (≥ 0)
            return m.PerAxisPositive if any(_positive(md) for md in meta) else inner
        return Annotated[(inner, *meta)]
    if ann is float:
        return float
    if ann is int or ann is bool:
        return ann
    if ann is str:
        return m.Name
    if get_origin(ann) is Literal:
        return ann
    item = _seq_item(ann)
    if item is str:
        return Annotated[list[m.Name], Field(min_length=1)]
    if item in (float, int):
        return Annotated[list[float], Field(min_length=1)]
    if _is_union(ann):
        args = get_args(ann)
        rest = tuple(a for a in args if a is not type(None))
        optional = len(rest) < len(args)
        scalar_or_list = len(rest) == 2 and float in rest and any(_seq_item(a) in (float, int) for a in rest)
        inner = m.PerAxis if scalar_or_list else (yaml_type(rest[0], where) if len(rest) == 1 else None)
        if inner is not None:
            return inner | None if optional else inner
    raise InvalidInput(
        where,
        f"cannot describe the annotation {ann!r} in YAML; use float, int, bool, str, Literal[...], "
        "float | Sequence[float], Sequence[str], Sequence[float], X | None or Annotated[X, Field(...)]",
    )


def constructor_params(cls: type) -> list[inspect.Parameter]:
    """The keyword parameters of the class's own ``__init__`` (nearest in the MRO), in order."""
    init = next(k.__dict__["__init__"] for k in cls.__mro__ if "__init__" in k.__dict__)
    sig = inspect.signature(init)
    kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    return [p for p in list(sig.parameters.values())[1:] if p.kind in kinds]


def _fields(cls: type, skip: Sequence[str]) -> dict[str, Any]:
    init = next(k.__dict__["__init__"] for k in cls.__mro__ if "__init__" in k.__dict__)
    hints = get_type_hints(init, include_extras=True)
    docs = docstring_args(cls)
    fields: dict[str, Any] = {}
    for p in constructor_params(cls):
        if p.name in skip:
            continue
        where = f"{cls.__name__}.{p.name}"
        if p.name not in hints:
            raise InvalidInput(where, "a kind's constructor parameters need type annotations")
        desc = docs.get(p.name) or f"The {p.name} parameter of {cls.__name__}."
        default = ... if p.default is inspect.Parameter.empty else p.default
        fields[p.name] = (yaml_type(hints[p.name], where), Field(default=default, description=desc))
    return fields


def _kind_field(cls: type) -> Any:
    kind: str = cls.kind  # type: ignore[attr-defined]
    return (Literal[kind], Field(description=f"{kind}: {first_sentence(cls)}."))


def target_model(cls: type[Task]) -> type[BaseModel] | None:
    """The YAML model of a task's initial target (by its wire kind), None if it takes none."""
    wire = cls.target_wire
    if not wire:
        return None
    fixed: dict[str, type[BaseModel]] = {
        "frame": m.PoseTarget,
        "position": m.PositionTarget,
        "orientation": m.OrientationTarget,
        "posture": m.PostureTarget,
    }
    if wire in fixed:
        return fixed[wire]
    if wire != "values":
        raise InvalidInput(f"{cls.__name__}.target_wire", f"unknown wire kind {wire!r}")
    fields: dict[str, Any] = {
        key: (
            m.Values | None,
            Field(default=None, description=f"Initial {key} (see {cls.__name__}.set_target)."),
        )
        for key in cls.target_keys
    }
    model: type[BaseModel] = create_model(
        f"{cls.__name__}Target", __base__=m.Model, __doc__=f"A {cls.kind} target.", **fields
    )
    return model


_TASK_MODELS: dict[type, type[BaseModel]] = {}
_LIMIT_MODELS: dict[type, type[BaseModel]] = {}


def task_model(cls: type[Task]) -> type[BaseModel]:
    """The YAML model of one task kind (cached per class)."""
    if cls not in _TASK_MODELS:
        fields = _fields(cls, COMMON_TASK_PARAMS)
        tm = target_model(cls)
        if tm is not None:
            fields["target"] = (
                tm | None,
                Field(default=None, description="Initial target. Default: hold at the first tick."),
            )
        _TASK_MODELS[cls] = create_model(
            f"{cls.__name__}Spec",
            __base__=m.TaskSpecBase,
            __doc__=description(cls),
            kind=_kind_field(cls),
            **fields,
        )
    return _TASK_MODELS[cls]


def limit_model(cls: type[Limit]) -> type[BaseModel]:
    """The YAML model of one limit kind (cached per class)."""
    if cls not in _LIMIT_MODELS:
        _LIMIT_MODELS[cls] = create_model(
            f"{cls.__name__}Spec",
            __base__=m.Model,
            __doc__=description(cls),
            kind=_kind_field(cls),
            **_fields(cls, ()),
        )
    return _LIMIT_MODELS[cls]


def task_class(spec: Any) -> type[Task]:
    """The registered class of a task spec."""
    return TASK_KINDS.get(spec.kind)


def limit_class(spec: Any) -> type[Limit]:
    """The registered class of a limit spec."""
    return LIMIT_KINDS.get(spec.kind)


def params(spec: BaseModel, skip: Sequence[str] = ("kind", "target")) -> dict[str, Any]:
    """The constructor keyword arguments of a spec (every field but ``skip``)."""
    return {k: getattr(spec, k) for k in type(spec).model_fields if k not in skip}
