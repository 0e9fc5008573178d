"""Write a scenario out: a plain dict, YAML for results folders, the commented defaults file
and the field table of ``docs/scenarios.md``, all from the schema itself.

Regenerate the shipped files after changing the schema::

    python -m uav_agent.config          # from the repository root
"""

from __future__ import annotations

import dataclasses
import logging
import textwrap
import typing
from collections.abc import Sequence
from enum import Enum
from pathlib import Path
from typing import Any

import yaml

from uav_agent.config.convert import FieldInfo, schema_fields
from uav_agent.config.params import Param
from uav_agent.config.schema import Scenario

__all__ = [
    "DOCS_BEGIN",
    "DOCS_END",
    "dump_scenario_yaml",
    "render_defaults_yaml",
    "render_fields_markdown",
    "scenario_to_dict",
]

logger = logging.getLogger(__name__)

DOCS_BEGIN = "<!-- BEGIN GENERATED FIELDS (python -m uav_agent.config) -->"
DOCS_END = "<!-- END GENERATED FIELDS -->"


def scenario_to_dict(scenario: Scenario) -> dict[str, Any]:
    """The scenario as plain YAML/JSON data: dicts, lists, str, int, float, bool, None."""
    data = _plain(scenario)
    assert isinstance(data, dict)
    return data


def dump_scenario_yaml(scenario: Scenario, header: str = "") -> str:
    """The resolved scenario as YAML that ``load_scenario`` reads back to an equal scenario.

    ``header`` (e.g. the command line that produced it) is written as leading comments.
    """
    comments = "".join(f"# {line}\n" for line in header.splitlines())
    body = yaml.safe_dump(
        scenario_to_dict(scenario), sort_keys=False, default_flow_style=None, width=100
    )
    return comments + body


def render_defaults_yaml() -> str:
    """``scenarios/defaults.yaml``: every field of ``Scenario()`` with doc, unit and range."""
    lines = [
        "# Scenario defaults: every parameter, with its unit and valid range.",
        "# The paper's setting: target set C1, 30 UAVs at 20 m/s, TC-Pipe, no failures.",
        "# Scenario files say `extends: defaults.yaml` and override only what differs.",
        "# Generated from uav_agent/config/schema.py by `python -m uav_agent.config`;",
        "# to change a default, edit the schema and regenerate (a test checks they agree).",
        "# Inline comments: [unit] range ('-' = dimensionless).",
        "",
    ]
    _yaml_fields(Scenario(), lines, indent="")
    return "\n".join(lines) + "\n"


def render_fields_markdown() -> str:
    """The generated part of ``docs/scenarios.md``: one table per section."""
    default = Scenario()
    top = [f for f in schema_fields(Scenario) if not dataclasses.is_dataclass(f.hint)]
    out = ["### Top level", "", *_table(default, top, ""), ""]
    for f in schema_fields(Scenario):
        if not dataclasses.is_dataclass(f.hint):
            continue
        section = getattr(default, f.name)
        doc = " ".join((type(section).__doc__ or "").split())
        out += [f"### `{f.name}`", "", _md(doc), ""]
        out += [*_table(section, list(schema_fields(type(section))), f"{f.name}."), ""]
        out += _derived(type(section), f.name)
    out += ["### Derived from several sections", "", *_derived(Scenario, "")]
    return "\n".join(out).rstrip() + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """Rewrite ``scenarios/defaults.yaml`` and the field table of ``docs/scenarios.md``."""
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    root = Path(argv[0] if argv else ".")
    defaults = root / "scenarios" / "defaults.yaml"
    defaults.write_text(render_defaults_yaml(), encoding="utf-8")
    logger.info("wrote %s", defaults)
    docs = root / "docs" / "scenarios.md"
    text = docs.read_text(encoding="utf-8")
    head, _, rest = text.partition(DOCS_BEGIN)
    _, _, tail = rest.partition(DOCS_END)
    docs.write_text(
        f"{head}{DOCS_BEGIN}\n\n{render_fields_markdown()}\n{DOCS_END}{tail}", encoding="utf-8"
    )
    logger.info("updated %s", docs)
    return 0


# -- helpers ------------------------------------------------------------------------------------


def _plain(value: object) -> object:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Enum):
        return value.value
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    return value


def _scalar(value: object) -> str:
    text = yaml.safe_dump(_plain(value), default_flow_style=True, width=10_000).strip()
    return text.removesuffix("...").strip()


def _inline(f: FieldInfo) -> str:
    param = f.param or Param("1", "")
    if not param.unit:
        return ""
    unit = "-" if param.unit == "1" else param.unit
    return f"  # [{unit}] {_range(f)}".rstrip()


def _range(f: FieldInfo) -> str:
    hint = _base(f.hint)
    if isinstance(hint, type) and issubclass(hint, Enum):
        text = "one of " + ", ".join(str(m.value) for m in hint)
        return text + (" or null" if hint is not f.hint else "")
    if hint is bool:
        return "true or false"
    rng = f.param.range_text() if f.param else ""
    if rng and typing.get_origin(f.hint) is tuple:
        return f"each {rng}"
    return rng


def _base(hint: Any) -> Any:
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    return args[0] if typing.get_origin(hint) is not tuple and len(args) == 1 else hint


def _type_name(hint: Any) -> str:
    base = _base(hint)
    if base is not hint:
        return f"{_type_name(base)} or null"
    if isinstance(hint, type) and issubclass(hint, Enum):
        return "enum"
    if isinstance(hint, type):
        return hint.__name__
    args = typing.get_args(hint)
    if len(args) == 2 and args[1] is Ellipsis:
        return f"list of {_type_name(args[0])}"
    return "[" + ", ".join(_type_name(a) for a in args) + "]"


def _yaml_fields(obj: object, lines: list[str], indent: str) -> None:
    for f in schema_fields(type(obj)):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(f.hint):
            doc = " ".join((type(value).__doc__ or "").split("\n\n")[0].split())
            lines += ["", f"{indent}# {doc}", f"{indent}{f.name}:"]
            _yaml_fields(value, lines, indent + "  ")
            continue
        doc = f.param.doc if f.param else ""
        lines += textwrap.wrap(
            doc,
            width=96,
            initial_indent=f"{indent}# ",
            subsequent_indent=f"{indent}# ",
            break_on_hyphens=False,
        )
        lines.append(f"{indent}{f.name}: {_scalar(value)}{_inline(f)}")


def _md(text: str) -> str:
    """Plain text made literal in Markdown (no emphasis from ``*``, no table breaks)."""
    return text.replace("*", "\\*").replace("|", "\\|")


def _table(obj: object, fields: list[FieldInfo], prefix: str) -> list[str]:
    rows = [
        "| Field | Type | Unit | Default | Range | Meaning |",
        "|---|---|---|---|---|---|",
    ]
    for f in fields:
        param = f.param or Param("1", "")
        unit = "-" if param.unit in ("1", "") else param.unit
        default = _scalar(getattr(obj, f.name))
        cells = [
            f"`{prefix}{f.name}`",
            _type_name(f.hint),
            unit,
            f"`{default}`",
            _range(f) or "-",
            param.doc,
        ]
        rows.append("| " + " | ".join(cells[:4] + [_md(c) for c in cells[4:]]) + " |")
    return rows


def _derived(cls: type, section: str) -> list[str]:
    props = [(n, v) for n, v in vars(cls).items() if isinstance(v, property) and v.__doc__]
    if not props:
        return []
    out = [f"Derived (read-only properties of `{cls.__name__}`):", ""]
    for name, prop in props:
        doc = " ".join((prop.__doc__ or "").split())
        out.append(f"- `{section + '.' if section else ''}{name}`: {_md(doc)}")
    return [*out, ""]
