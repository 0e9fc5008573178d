"""Load a scenario: YAML files chained by ``extends:``, then ``--set`` overrides, validated.

Layers, lowest first: the schema defaults (``Scenario()``), the root of the ``extends:``
chain (normally ``scenarios/defaults.yaml``), each file down to the one named, then each
``KEY=VALUE`` override. Mappings merge key by key; any other value (a number, a list)
replaces what is below it. The merged tree is then converted and validated against the
schema in one pass, and the cross-field checks run, so a bad value is refused before anything
starts, with one line naming the layer that gave it: ``scenarios/c1.yaml: swarm.uavs:
expected an integer >= 1, got 'thirty'``.
"""

from __future__ import annotations

import copy
import logging
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml

from uav_agent.config.convert import build
from uav_agent.config.errors import ScenarioError
from uav_agent.config.render import scenario_to_dict
from uav_agent.config.schema import Scenario

__all__ = [
    "OVERRIDE_SOURCE",
    "load_scenario",
    "parse_override",
    "read_yaml",
    "scenario_from_dict",
    "with_overrides",
]

logger = logging.getLogger(__name__)

OVERRIDE_SOURCE = "--set"
"""The source named in errors about a ``KEY=VALUE`` override."""

_SCHEMA_SOURCE = "<schema defaults>"
_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*")


class _Loader(yaml.SafeLoader):
    """Safe YAML, plus: ``1e3`` is a float (YAML 1.2), and a duplicate key is an error."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*(\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _construct_mapping(loader: yaml.SafeLoader, node: yaml.MappingNode) -> dict[Any, Any]:
    seen: set[object] = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=True)
        if isinstance(key, str | int | float | bool) and key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r}", key_node.start_mark
            )
        seen.add(key)
    return loader.construct_mapping(node, deep=True)


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


class _Provenance:
    """Which layer set each dotted path (the deepest recorded prefix answers)."""

    def __init__(self) -> None:
        self._by_path: dict[str, tuple[int, str]] = {"": (0, _SCHEMA_SOURCE)}

    def record(self, path: str, layer: int, source: str) -> None:
        for old in [p for p in self._by_path if p.startswith(path + ".") or p == path]:
            del self._by_path[old]
        self._by_path[path] = (layer, source)

    def _lookup(self, path: str) -> tuple[int, str]:
        probe = re.sub(r"\[\d+\]", "", path)
        while probe not in self._by_path:
            probe = probe.rpartition(".")[0]
        return self._by_path[probe]

    def source(self, path: str) -> str:
        return self._lookup(path)[1]

    def latest(self, paths: Iterable[str]) -> str:
        return max((self._lookup(p) for p in paths), key=lambda entry: entry[0])[1]


def read_yaml(path: Path, source: str) -> dict[str, Any]:
    """One scenario file as a mapping.

    Refused (one line each): a file that cannot be read, is not UTF-8, is not YAML, is empty
    (or only comments: a truncated or wrong file, which would otherwise run the defaults),
    or whose top level is not a mapping.
    """
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ScenarioError(source, "", f"cannot read: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        row = raw[: exc.start].count(b"\n") + 1
        raise ScenarioError(
            source,
            "",
            f"not UTF-8 text: byte 0x{raw[exc.start]:02x} at line {row} (offset {exc.start})",
        ) from None
    try:
        data = yaml.load(text, Loader=_Loader)  # _Loader is a SafeLoader
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = f"line {mark.line + 1}: " if mark is not None else ""
        raise ScenarioError(source, "", f"invalid YAML: {line}{exc.problem}") from None
    except yaml.YAMLError as exc:
        raise ScenarioError(source, "", f"invalid YAML: {exc}") from None
    except (ValueError, OverflowError, RecursionError) as exc:
        # A scalar YAML resolves but Python cannot build (a date 2024-13-45), or nesting
        # deeper than the stack.
        raise ScenarioError(source, "", f"invalid YAML value: {exc}") from None
    if data is None:
        raise ScenarioError(
            source, "", "empty file: a scenario needs at least `extends: defaults.yaml`"
        )
    if not isinstance(data, dict):
        raise ScenarioError(
            source, "", f"expected a mapping at top level, got {type(data).__name__}"
        )
    return data


def parse_override(text: str) -> tuple[str, object]:
    """``"swarm.uavs=50"`` -> ``("swarm.uavs", 50)``; the value is read as a YAML scalar."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not _KEY.fullmatch(key):
        raise ScenarioError(
            OVERRIDE_SOURCE, "", f"expected KEY=VALUE with a dotted KEY, got {text!r}"
        )
    if key == "extends":
        raise ScenarioError(OVERRIDE_SOURCE, key, "extends can only be used in files")
    try:
        value = yaml.load(raw, Loader=_Loader)  # _Loader is a SafeLoader
    except (yaml.YAMLError, ValueError, OverflowError, RecursionError):
        raise ScenarioError(OVERRIDE_SOURCE, key, f"cannot read value {raw!r} as YAML") from None
    return key, value


def load_scenario(path: str | Path, overrides: Iterable[str] = ()) -> Scenario:
    """Load, merge and validate a scenario file and ``KEY=VALUE`` overrides.

    Raises :class:`ScenarioError` (one line: file, dotted field, reason) on any problem.
    """
    layers = [(source, data) for source, data in _chain(Path(path), str(path))]
    return _resolve(scenario_to_dict(Scenario()), layers, overrides)


def scenario_from_dict(
    data: Mapping[str, Any], source: str = "<dict>", overrides: Iterable[str] = ()
) -> Scenario:
    """Validate plain data (e.g. a dumped scenario) layered on the schema defaults."""
    return _resolve(scenario_to_dict(Scenario()), [(source, dict(data))], overrides)


def with_overrides(scenario: Scenario, overrides: Iterable[str]) -> Scenario:
    """A copy of ``scenario`` with ``KEY=VALUE`` overrides applied and validated."""
    return _resolve(scenario_to_dict(scenario), [], overrides)


# -- internals ----------------------------------------------------------------------------------


def _chain(path: Path, source: str) -> list[tuple[str, dict[str, Any]]]:
    """The files of the ``extends:`` chain, root first, each with its ``extends`` removed."""
    chain: list[tuple[str, dict[str, Any]]] = []
    seen: list[Path] = []
    while True:
        resolved = path.resolve()
        if resolved in seen:
            loop = " -> ".join([*(p.name for p in seen), resolved.name])
            raise ScenarioError(source, "extends", f"extends loop: {loop}")
        seen.append(resolved)
        data = read_yaml(path, source)
        parent = data.pop("extends", None)
        chain.append((source, data))
        if parent is None:
            return chain[::-1]
        if not isinstance(parent, str) or not parent:
            raise ScenarioError(source, "extends", f"expected a file name, got {parent!r}")
        path = path.parent / parent
        if not path.is_file():
            raise ScenarioError(source, "extends", f"no such file {str(path)!r}")
        source = str(path)


def _resolve(
    base: dict[str, Any],
    layers: list[tuple[str, dict[str, Any]]],
    overrides: Iterable[str],
) -> Scenario:
    provenance = _Provenance()
    tree = base
    for index, (source, data) in enumerate(layers, start=1):
        _merge(tree, data, "", index, source, provenance)
    for index, text in enumerate(overrides, start=len(layers) + 1):
        key, value = parse_override(text)
        nested: object = value
        for part in reversed(key.split(".")):
            nested = {part: nested}
        assert isinstance(nested, dict)
        _merge(tree, nested, "", index, OVERRIDE_SOURCE, provenance)
    scenario = build(Scenario, tree, "", provenance.source)
    for problem in scenario.problems():
        source = provenance.latest(problem.paths)
        raise ScenarioError(source, problem.paths[0], problem.message)
    for warning in scenario.warnings():
        logger.warning("scenario %s: %s", scenario.name, warning)
    return scenario


def _merge(
    tree: dict[str, Any],
    layer: Mapping[Any, Any],
    prefix: str,
    index: int,
    source: str,
    provenance: _Provenance,
) -> None:
    for raw_key, value in layer.items():
        key = str(raw_key)
        path = f"{prefix}.{key}" if prefix else key
        below = tree.get(key)
        if isinstance(below, dict) and value is None:
            continue  # an empty section (all its lines commented out) changes nothing
        if isinstance(below, dict) and isinstance(value, dict):
            _merge(below, value, path, index, source, provenance)
        else:
            tree[key] = copy.deepcopy(value)
            provenance.record(path, index, source)
