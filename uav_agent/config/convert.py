"""Generic, dataclass-driven conversion of plain data (parsed YAML) into the frozen schema.

Nothing here knows the scenario's fields: it walks the dataclass type hints and their
:class:`Param` metadata. Supported field types: ``bool``, ``int``, ``float``, ``str``,
``StrEnum`` subclasses, ``X | None``, ``tuple[X, ...]``, ``tuple[X, Y]`` and nested
dataclasses. Type rules: a bool is not an int; an int is accepted for a float; numbers must be
finite. Every refusal is a :class:`ScenarioError` naming the source (from ``origin``) and the
dotted path.
"""

from __future__ import annotations

import dataclasses
import difflib
import types
import typing
from collections.abc import Callable, Mapping
from enum import StrEnum
from typing import Any, TypeVar

import yaml

from uav_agent.config.errors import ScenarioError
from uav_agent.config.params import Param

__all__ = ["FieldInfo", "Origin", "build", "expectation", "schema_fields", "show"]

T = TypeVar("T")

Origin = Callable[[str], str]
"""Maps a dotted field path to the source (file name or ``--set``) that gave its value."""

_NO_PARAM = Param("", "")


@dataclasses.dataclass(frozen=True, slots=True)
class FieldInfo:
    """One field of a schema dataclass: name, type (``Annotated`` stripped) and metadata."""

    name: str
    hint: Any
    param: Param | None


_FIELDS: dict[type, tuple[FieldInfo, ...]] = {}


def schema_fields(cls: type) -> tuple[FieldInfo, ...]:
    """The fields of a schema dataclass, in declaration order (cached per class)."""
    cached = _FIELDS.get(cls)
    if cached is not None:
        return cached
    hints = typing.get_type_hints(cls, include_extras=True)
    out = []
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        param = None
        if typing.get_origin(hint) is typing.Annotated:
            hint, *extras = typing.get_args(hint)
            param = next((e for e in extras if isinstance(e, Param)), None)
        out.append(FieldInfo(f.name, hint, param))
    _FIELDS[cls] = tuple(out)
    return _FIELDS[cls]


def build(cls: type[T], data: object, path: str, origin: Origin) -> T:
    """Convert ``data`` (a mapping) into the dataclass ``cls``, validating every value."""
    if not isinstance(data, Mapping):
        raise ScenarioError(origin(path), path, f"expected a mapping, got {show(data)}")
    fields = schema_fields(cls)
    known = {f.name: f for f in fields}
    for key in data:
        if key not in known:
            raise _unknown_key(str(key), list(known), _join(path, str(key)), origin)
    values = {
        name: _convert(known[name].hint, value, _join(path, name), known[name].param, origin)
        for name, value in data.items()
    }
    return cls(**values)


def expectation(hint: Any, param: Param | None) -> str:
    """What a field takes, in words: ``"an integer >= 1"``, ``"one of aodv, pipe"``."""
    rng = (param or _NO_PARAM).range_text()
    suffix = f" {rng}" if rng else ""
    if hint is bool:
        return "true or false"
    if hint is int:
        return f"an integer{suffix}"
    if hint is float:
        return f"a number{suffix}"
    if hint is str:
        return "a string"
    if isinstance(hint, type) and issubclass(hint, StrEnum):
        return "one of " + ", ".join(m.value for m in hint)
    if dataclasses.is_dataclass(hint):
        return "a mapping"
    inner = _optional_inner(hint)
    if inner is not None:
        return f"{expectation(inner, param)} or null"
    args = typing.get_args(hint)
    if typing.get_origin(hint) is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list, each {expectation(args[0], param)}"
        if len(set(args)) == 1:
            return f"a list of {len(args)} items, each {expectation(args[0], param)}"
    raise TypeError(f"unsupported schema type {hint!r}")


def show(value: object) -> str:
    """A given value as the user wrote it, on one short line."""
    if isinstance(value, str):
        text = repr(value)
    elif value is None or isinstance(value, bool | list | dict):
        text = yaml.safe_dump(value, default_flow_style=True, width=10_000).strip()
        text = text.removesuffix("...").strip()
    else:
        text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _convert(
    hint: Any, value: object, path: str, param: Param | None, origin: Origin, shown: Any = None
) -> object:
    """Check and convert one value; ``shown`` is the type named in the message if not ``hint``."""

    def refuse() -> ScenarioError:
        wanted = expectation(hint if shown is None else shown, param)
        return ScenarioError(origin(path), path, f"expected {wanted}, got {show(value)}")

    if dataclasses.is_dataclass(hint) and isinstance(hint, type):
        return build(hint, {} if value is None else value, path, origin)
    inner = _optional_inner(hint)
    if inner is not None:
        return None if value is None else _convert(inner, value, path, param, origin, hint)
    if hint is bool:
        if not isinstance(value, bool):
            raise refuse()
        return value
    if hint is int or hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise refuse()
        if hint is int and not isinstance(value, int):
            raise refuse()
        if not (param or _NO_PARAM).admits(value):  # NaN, inf and the bounds
            raise refuse()
        return value if hint is int else float(value)
    if hint is str:
        if not isinstance(value, str):
            raise refuse()
        return value
    if isinstance(hint, type) and issubclass(hint, StrEnum):
        if not isinstance(value, str) or value not in {m.value for m in hint}:
            raise refuse()
        return hint(value)
    if typing.get_origin(hint) is tuple:
        return _convert_tuple(hint, value, path, param, origin, refuse)
    raise TypeError(f"unsupported schema type {hint!r} at {path}")


def _convert_tuple(
    hint: Any,
    value: object,
    path: str,
    param: Param | None,
    origin: Origin,
    refuse: Callable[[], ScenarioError],
) -> tuple[object, ...]:
    if not isinstance(value, list | tuple):
        raise refuse()
    args = typing.get_args(hint)
    if len(args) == 2 and args[1] is Ellipsis:
        item_types = [args[0]] * len(value)
    elif len(args) == len(value):
        item_types = list(args)
    else:
        raise refuse()
    return tuple(
        _convert(t, v, f"{path}[{i}]", param, origin)
        for i, (t, v) in enumerate(zip(item_types, value, strict=True))
    )


def _optional_inner(hint: Any) -> Any:
    """``X`` for ``X | None`` / ``Optional[X]``, else ``None``."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) == 1 and len(typing.get_args(hint)) == 2:
            return args[0]
    return None


_REPLACED = {
    "mobility.oracle_connectivity": "replaced by mobility.connectivity "
    "(oracle, distributed, gossip or one-hop; true was oracle, false one-hop)",
    "mobility.concov_attract_fraction": "replaced by mobility.concov_cohesion_on_fraction "
    "(ConCov's cohesion now ramps from that fraction of R up to R)",
    "routing.discovery_timeout_s": "replaced by RFC 3561's timing: routing."
    "node_traversal_time_s and routing.net_diameter_hops (the wait after attempt k is "
    "2 x node_traversal_time_s x net_diameter_hops x 2^k)",
}
"""Keys of earlier scenario versions, by path, and what took their place."""


def _unknown_key(key: str, known: list[str], path: str, origin: Origin) -> ScenarioError:
    replaced = _REPLACED.get(path)
    if replaced is not None:
        return ScenarioError(origin(path), path, replaced)
    close = difflib.get_close_matches(key, known, n=1)
    hint = f"did you mean {close[0]!r}?" if close else "known keys: " + ", ".join(known)
    return ScenarioError(origin(path), path, f"unknown key; {hint}")


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key
