"""Task keys: the name of one (point, seed) result, derived from what produced it.

``KEY`` = the first 16 hex digits of the SHA-256 of the canonical JSON of
``{"scenario": <resolved scenario as plain data>, "seed": S, "version": V}`` (keys sorted, no
spaces, ASCII, no NaN). A result folder ``DIR/runs/<KEY>/`` is therefore reused only by a task
that would compute the same thing: same resolved scenario (every field, defaults included),
same seed, same project version. A new release changes every key, so results of an older
engine are never mixed into a newer sweep's table.
"""

from __future__ import annotations

import functools
import hashlib
import json
import tomllib
from collections.abc import Iterable, Mapping
from importlib import metadata
from pathlib import Path
from typing import Any

__all__ = [
    "DIST_NAME",
    "KEY_HEX_DIGITS",
    "canonical_json",
    "project_version",
    "seed_keys",
    "task_key",
    "version_in_pyproject",
]

DIST_NAME = "pipe-swarm-sitl"
"""The installed distribution (pyproject.toml ``[project] name``) whose version keys results."""

KEY_HEX_DIGITS = 16

_UNKNOWN_VERSION = "0+unknown"


_CHECKOUT_PYPROJECT = Path(__file__).resolve().parents[2] / "pyproject.toml"
"""Where this module's checkout keeps its pyproject.toml, when it runs from one."""


@functools.cache
def project_version() -> str:
    """The project's version: the checkout's ``pyproject.toml`` when this module runs from a
    source checkout, else the installed distribution's (``0+unknown`` when neither says).

    The checkout first because an editable install's metadata keeps the version it was
    installed with: after a version bump it would key new results with the old version, and
    a sweep would take the old engine's results for done.
    """
    checkout = version_in_pyproject(_CHECKOUT_PYPROJECT)
    if checkout is not None:
        return checkout
    try:
        return metadata.version(DIST_NAME)
    except metadata.PackageNotFoundError:
        return _UNKNOWN_VERSION


def version_in_pyproject(path: Path) -> str | None:
    """``[project] version`` of the pyproject.toml at ``path`` if it is this project's, else
    None (no file, unreadable, another project, or no static version)."""
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None
    project = data.get("project")
    if not isinstance(project, dict) or project.get("name") != DIST_NAME:
        return None
    version = project.get("version")
    return version if isinstance(version, str) and version else None


def canonical_json(data: Any) -> str:
    """One spelling per value: sorted keys, no spaces, ASCII only, NaN refused."""
    return json.dumps(
        data, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False
    )


def task_key(scenario: Mapping[str, Any], seed: int, version: str) -> str:
    """The key of one seed of a resolved scenario (``scenario_to_dict``) under ``version``."""
    text = canonical_json({"scenario": scenario, "seed": int(seed), "version": version})
    return hashlib.sha256(text.encode("ascii")).hexdigest()[:KEY_HEX_DIGITS]


def seed_keys(scenario_json: str, seeds: Iterable[int], version: str) -> tuple[str, ...]:
    """:func:`task_key` of each seed, given the scenario's :func:`canonical_json` once.

    The canonical text of ``{"scenario", "seed", "version"}`` (sorted keys) is the scenario's
    text between two fixed strings, so the scenario is serialised and hashed once per point
    rather than once per seed (16,800 times for the paper's sweep).
    """
    head = hashlib.sha256(f'{{"scenario":{scenario_json},"seed":'.encode("ascii"))
    tail = f',"version":{canonical_json(version)}}}'
    out = []
    for seed in seeds:
        h = head.copy()
        h.update(f"{int(seed)}{tail}".encode("ascii"))
        out.append(h.hexdigest()[:KEY_HEX_DIGITS])
    return tuple(out)
