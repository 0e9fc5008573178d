"""Sweep files: parse, validate and expand into points x seeds (docs/sweeps.md).

    plan = load_sweep("sweeps/paper-quick.yaml")
    plan.points[0].point_id, len(plan.tasks)

A sweep file names scenario files (relative to the sweep file), routing schemes, data rates,
seeds, ``set`` overrides and ``vary`` products, either at its top level (one study) or as a
list of ``studies`` that take the top level's values as defaults. Every point's scenario is
resolved and validated by the scenario loader before anything runs; any problem is one
:class:`SweepError` line naming the sweep file and the field: ``sweeps/x.yaml:
studies[1].vary.swarm.uavs[0]: expected an integer >= 1, got 0``.

Overrides apply lowest first: the top level's ``set``, the study's ``set``, the scenario
entry's ``set``, one combination of ``vary`` (first key outermost), then the point's scheme
(``routing.scheme``) and rate (``radio.data_rate_mbps``).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gcs.sweep.keys import canonical_json, project_version, seed_keys
from uav_agent.config import Scenario, ScenarioError, load_scenario, scenario_to_dict
from uav_agent.config import with_overrides as _with_overrides
from uav_agent.config.loader import OVERRIDE_SOURCE, read_yaml

__all__ = [
    "MAX_SEED",
    "SweepError",
    "SweepPlan",
    "SweepPoint",
    "SweepTask",
    "load_sweep",
    "point_id_base",
]

MAX_SEED = 2**32 - 1
"""``run.seed``'s bound."""

_TOP_KEYS = ("name", "description", "scenarios", "schemes", "rates_mbps", "seeds", "set", "vary")
_STUDY_KEYS = ("name", "scenarios", "schemes", "rates_mbps", "seeds", "set", "vary")
_ENTRY_KEYS = ("file", "set")
_RESERVED = {
    "routing.scheme": "schemes",
    "radio.data_rate_mbps": "rates_mbps",
}
_DOTTED = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*")
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")


class SweepError(ValueError):
    """A sweep file was refused; ``str()`` is one line: ``<file>: <field>: <reason>``."""

    def __init__(self, source: str, path: str, message: str) -> None:
        self.source = source
        self.path = path
        self.message = " ".join(message.split())
        where = f"{source}: {path}" if path else source
        super().__init__(f"{where}: {self.message}")


@dataclass(frozen=True, slots=True)
class SweepPoint:
    """One resolved scenario (a scenario file with its overrides, scheme and rate) and its
    seeds; ``keys[i]`` names the result of ``seeds[i]``."""

    point_id: str
    scenario: Scenario
    scenario_file: str
    """The scenario file as the sweep file names it."""
    where: str
    """The sweep-file field that made the point, e.g. ``studies[0].scenarios[2]``."""
    study: str
    overrides: dict[str, Any]
    """Every override applied, lowest first (``routing.scheme`` and the rate last)."""
    seeds: tuple[int, ...]
    keys: tuple[str, ...]

    @property
    def scheme(self) -> str:
        return self.scenario.routing.scheme.value

    @property
    def rate_mbps(self) -> float:
        return float(self.scenario.radio.data_rate_mbps)

    @property
    def targets(self) -> str:
        """The paper's target set (``C1`` .. ``C6``), ``""`` for explicit positions."""
        named = self.scenario.targets.set
        return "" if named is None else str(named.value)

    def manifest_entry(self) -> dict[str, Any]:
        """The point as listed in manifest.json (sweep_contract)."""
        s = self.scenario
        return {
            "point": self.point_id,
            "scenario": s.name,
            "targets": self.targets,
            "scheme": self.scheme,
            "rate_mbps": self.rate_mbps,
            "uavs": int(s.swarm.uavs),
            "speed_mps": float(s.swarm.speed_mps),
            "failure_fraction": float(s.failures.fraction),
            "overrides": dict(self.overrides),
            "seeds": list(self.seeds),
            "keys": list(self.keys),
            "scenario_file": self.scenario_file,
            "study": self.study,
        }


@dataclass(frozen=True, slots=True)
class SweepTask:
    """One seed of one point: the unit a worker runs."""

    key: str
    point_id: str
    seed: int
    scenario: Scenario


@dataclass(frozen=True, slots=True)
class SweepPlan:
    """A validated sweep: its points (file order) and tasks (seed-major order)."""

    name: str
    description: str
    source: str
    text: bytes
    """The sweep file as given (copied to DIR/sweep.yaml)."""
    version: str
    points: tuple[SweepPoint, ...]
    tasks: tuple[SweepTask, ...] = field(default=())


@dataclass(slots=True)
class _Defaults:
    schemes: tuple[tuple[str, str], ...] | None = None
    """(scheme, its field) pairs."""
    rates: tuple[tuple[float, str], ...] | None = None
    seeds: tuple[Any, str] | None = None
    set_: tuple[tuple[str, Any, str], ...] = ()
    vary: tuple[tuple[str, tuple[tuple[Any, str], ...]], ...] = ()


def load_sweep(path: str | Path, version: str | None = None) -> SweepPlan:
    """Read, validate and expand a sweep file; raises :class:`SweepError` (one line).

    ``version`` (default: the installed project's) goes into every task key.
    """
    source = str(path)
    p = Path(path)
    try:
        text = p.read_bytes()
    except OSError as exc:
        raise SweepError(source, "", f"cannot read: {exc.strerror or exc}") from None
    try:
        data = read_yaml(p, source)
    except ScenarioError as exc:
        if exc.message.startswith("empty file"):
            raise SweepError(
                source, "", "empty file: a sweep needs name, scenarios, schemes, rates_mbps, seeds"
            ) from None
        raise SweepError(source, "", exc.message) from None
    return _Parser(source, p.parent, version or project_version()).plan(data, text)


def point_id_base(scenario: Scenario) -> str:
    """``<name>-<uavs>uav-<speed>mps-<scheme>-<rate>Mbps``: ``c1-30uav-20mps-tc-pipe-2Mbps``."""
    return (
        f"{scenario.name}-{scenario.swarm.uavs}uav-{scenario.swarm.speed_mps:g}mps-"
        f"{scenario.routing.scheme.value}-{scenario.radio.data_rate_mbps:g}Mbps"
    )


def _override_text(key: str, value: Any) -> str:
    # JSON is YAML's flow syntax: the loader reads the value back with its own types.
    return f"{key}={json.dumps(value)}"


class _Parser:
    def __init__(self, source: str, base_dir: Path, version: str) -> None:
        self.source = source
        self.base_dir = base_dir
        self.version = version
        self._files: dict[Path, Scenario] = {}
        self._digests: list[str] = []
        """The SHA-256 of each point's canonical scenario, in point order."""

    def fail(self, where: str, message: str) -> SweepError:
        return SweepError(self.source, where, message)

    # -- the file's structure ----------------------------------------------------------------

    def plan(self, data: dict[str, Any], text: bytes) -> SweepPlan:
        self._keys(data, _TOP_KEYS, "")
        name = data.get("name")
        if not isinstance(name, str) or not _NAME.fullmatch(name):
            raise self.fail(
                "name", f"expected a name of letters, digits, '-', '_', '.', got {name!r}"
            )
        description = data.get("description", "")
        if not isinstance(description, str):
            raise self.fail("description", f"expected text, got {description!r}")
        top = self._defaults(data, "", _Defaults())
        studies: list[tuple[str, str, dict[str, Any], _Defaults]] = []
        if "studies" in data:
            if "scenarios" in data:
                raise self.fail("scenarios", "with studies, each study names its scenarios")
            raw = data["studies"]
            if not isinstance(raw, list) or not raw:
                raise self.fail("studies", f"expected a non-empty list of studies, got {raw!r}")
            seen: set[str] = set()
            for i, study in enumerate(raw):
                where = f"studies[{i}]"
                if not isinstance(study, dict):
                    raise self.fail(where, f"expected a mapping, got {study!r}")
                self._keys(study, _STUDY_KEYS, f"{where}.")
                label = study.get("name", f"study{i + 1}")
                if not isinstance(label, str) or not _NAME.fullmatch(label):
                    raise self.fail(f"{where}.name", f"expected a name, got {label!r}")
                if label in seen:
                    raise self.fail(f"{where}.name", f"study {label!r} is named twice")
                seen.add(label)
                studies.append((where, label, study, self._defaults(study, f"{where}.", top)))
        else:
            studies.append(("", "main", data, top))
        points: list[SweepPoint] = []
        for where, label, study, defaults in studies:
            points += self._study(where, label, study, defaults)
        points = self._unique_ids(points)
        tasks = tuple(
            SweepTask(key, pt.point_id, seed, pt.scenario)
            for rank in range(max(len(pt.seeds) for pt in points))
            for pt in points
            if rank < len(pt.seeds)
            for seed, key in [(pt.seeds[rank], pt.keys[rank])]
        )
        return SweepPlan(name, description, self.source, text, self.version, tuple(points), tasks)

    def _keys(self, data: Mapping[str, Any], allowed: Sequence[str], prefix: str) -> None:
        extra = [k for k in data if k not in allowed and not (prefix == "" and k == "studies")]
        if extra:
            known = ", ".join([*allowed, *(["studies"] if prefix == "" else [])])
            raise self.fail(f"{prefix}{extra[0]}", f"unknown key (expected one of: {known})")

    def _defaults(self, data: Mapping[str, Any], prefix: str, parent: _Defaults) -> _Defaults:
        out = _Defaults(parent.schemes, parent.rates, parent.seeds, parent.set_, parent.vary)
        if "schemes" in data:
            out.schemes = self._schemes(data["schemes"], f"{prefix}schemes")
        if "rates_mbps" in data:
            out.rates = self._rates(data["rates_mbps"], f"{prefix}rates_mbps")
        if "seeds" in data:
            out.seeds = (self._seeds(data["seeds"], f"{prefix}seeds"), f"{prefix}seeds")
        if "set" in data:
            out.set_ = parent.set_ + self._set(data["set"], f"{prefix}set")
        if "vary" in data:
            # A study's vary replaces the top level's (``vary: {}`` turns it off).
            out.vary = self._vary(data["vary"], f"{prefix}vary")
        return out

    def _schemes(self, raw: Any, where: str) -> tuple[tuple[str, str], ...]:
        if not isinstance(raw, list) or not raw:
            raise self.fail(where, f"expected a non-empty list of scheme names, got {raw!r}")
        for i, s in enumerate(raw):
            if not isinstance(s, str) or not s:
                raise self.fail(f"{where}[{i}]", f"expected a scheme name, got {s!r}")
        if len(set(raw)) != len(raw):
            raise self.fail(where, f"names a scheme twice: {raw}")
        return tuple((s, f"{where}[{i}]") for i, s in enumerate(raw))

    def _rates(self, raw: Any, where: str) -> tuple[tuple[float, str], ...]:
        if not isinstance(raw, list) or not raw:
            raise self.fail(where, f"expected a non-empty list of rates (Mbit/s), got {raw!r}")
        out = []
        for i, r in enumerate(raw):
            if isinstance(r, bool) or not isinstance(r, int | float) or not math.isfinite(r):
                raise self.fail(f"{where}[{i}]", f"expected a number (Mbit/s), got {r!r}")
            out.append((float(r), f"{where}[{i}]"))
        if len({r for r, _ in out}) != len(out):
            raise self.fail(where, f"names a rate twice: {raw}")
        return tuple(out)

    def _seeds(self, raw: Any, where: str) -> Any:
        """A list of seeds, or ``{"count": N, "first": F | None}``; an integer is a count."""

        def seed_ok(s: Any) -> bool:
            return isinstance(s, int) and not isinstance(s, bool) and 0 <= s <= MAX_SEED

        if isinstance(raw, bool):
            raise self.fail(where, f"expected a count, {{count, first}} or a list, got {raw!r}")
        if isinstance(raw, int):
            raw = {"count": raw}
        if isinstance(raw, list):
            if not raw:
                raise self.fail(where, "expected at least one seed")
            for i, s in enumerate(raw):
                if not seed_ok(s):
                    raise self.fail(
                        f"{where}[{i}]", f"expected an integer in [0, {MAX_SEED}], got {s!r}"
                    )
            if len(set(raw)) != len(raw):
                raise self.fail(where, f"names a seed twice: {raw}")
            return tuple(raw)
        if not isinstance(raw, dict):
            raise self.fail(where, f"expected a count, {{count, first}} or a list, got {raw!r}")
        self._keys(raw, ("count", "first"), f"{where}.")
        count = raw.get("count")
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise self.fail(f"{where}.count", f"expected an integer >= 1, got {count!r}")
        first = raw.get("first")
        if first is not None and (not seed_ok(first) or first + count - 1 > MAX_SEED):
            raise self.fail(
                f"{where}.first",
                f"expected an integer in [0, {MAX_SEED - count + 1}], got {first!r}",
            )
        return {"count": count, "first": first}

    def _flat(self, raw: Any, where: str) -> list[tuple[str, Any, str]]:
        """A mapping of dotted keys (nested mappings flattened) as (key, value, field)."""
        if not isinstance(raw, dict):
            raise self.fail(where, f"expected a mapping of field: value, got {raw!r}")
        out: list[tuple[str, Any, str]] = []
        for key, value in raw.items():
            if not isinstance(key, str) or not _DOTTED.fullmatch(key):
                raise self.fail(where, f"expected a dotted field name, got {key!r}")
            if isinstance(value, dict):
                out += [(f"{key}.{k}", v, w) for k, v, w in self._flat(value, f"{where}.{key}")]
                continue
            out.append((key, value, f"{where}.{key}"))
        for key, _, w in out:
            if key in _RESERVED:
                raise self.fail(w, f"give {key} with {_RESERVED[key]}")
            if key == "extends":
                raise self.fail(w, "extends can only be used in scenario files")
        return out

    def _set(self, raw: Any, where: str) -> tuple[tuple[str, Any, str], ...]:
        return tuple(self._flat(raw, where))

    def _vary(self, raw: Any, where: str) -> tuple[tuple[str, tuple[tuple[Any, str], ...]], ...]:
        out = []
        for key, values, w in self._flat(raw, where):
            if not isinstance(values, list) or not values:
                raise self.fail(w, f"expected a non-empty list of values, got {values!r}")
            if len({canonical_json(v) for v in values}) != len(values):
                raise self.fail(w, f"names a value twice: {values}")
            out.append((key, tuple((v, f"{w}[{i}]") for i, v in enumerate(values))))
        return tuple(out)

    # -- expansion ---------------------------------------------------------------------------

    def _study(
        self, where: str, label: str, study: Mapping[str, Any], d: _Defaults
    ) -> list[SweepPoint]:
        prefix = f"{where}." if where else ""
        for name, value in (("schemes", d.schemes), ("rates_mbps", d.rates), ("seeds", d.seeds)):
            if value is None:
                raise self.fail(f"{prefix}{name}", "missing (give it here or at the top level)")
        assert d.schemes is not None and d.rates is not None and d.seeds is not None
        entries = study.get("scenarios")
        if not isinstance(entries, list) or not entries:
            raise self.fail(
                f"{prefix}scenarios",
                f"expected a non-empty list of scenario files, got {entries!r}",
            )
        points = []
        for i, entry in enumerate(entries):
            at = f"{prefix}scenarios[{i}]"
            file, entry_set = self._entry(entry, at)
            base = self._scenario_file(file, at)
            combos = itertools.product(*[values for _, values in d.vary])
            for combo in combos:
                layered: list[tuple[str, Any, str]] = [
                    *d.set_,
                    *entry_set,
                    *[(key, v, w) for (key, _), (v, w) in zip(d.vary, combo, strict=True)],
                ]
                for scheme, scheme_at in d.schemes:
                    for rate, rate_at in d.rates:
                        overrides = [
                            *layered,
                            ("routing.scheme", scheme, scheme_at),
                            ("radio.data_rate_mbps", rate, rate_at),
                        ]
                        scenario = self._resolve(base, overrides, at)
                        seeds = self._seed_list(d.seeds, scenario)
                        text = canonical_json(scenario_to_dict(scenario))
                        keys = seed_keys(text, seeds, self.version)
                        self._digests.append(hashlib.sha256(text.encode("ascii")).hexdigest())
                        points.append(
                            SweepPoint(
                                point_id_base(scenario),
                                scenario,
                                file,
                                at,
                                label,
                                {k: v for k, v, _ in overrides},
                                seeds,
                                keys,
                            )
                        )
        return points

    def _entry(self, entry: Any, at: str) -> tuple[str, list[tuple[str, Any, str]]]:
        if isinstance(entry, str) and entry:
            return entry, []
        if not isinstance(entry, dict):
            raise self.fail(at, f"expected a scenario file or {{file, set}}, got {entry!r}")
        self._keys(entry, _ENTRY_KEYS, f"{at}.")
        file = entry.get("file")
        if not isinstance(file, str) or not file:
            raise self.fail(f"{at}.file", f"expected a scenario file name, got {file!r}")
        return file, self._flat(entry.get("set", {}), f"{at}.set")

    def _scenario_file(self, file: str, at: str) -> Scenario:
        path = (self.base_dir / file).resolve()
        if path not in self._files:
            if not path.is_file():
                raise self.fail(at, f"no such scenario file {file!r} (relative to the sweep file)")
            try:
                # Loaded once per file: overrides then go on the resolved scenario, which
                # gives the same scenario as loading with them and is ~40x faster.
                self._files[path] = load_scenario(path)
            except ScenarioError as exc:
                raise self.fail(at, str(exc)) from None
        return self._files[path]

    def _resolve(
        self, base: Scenario, overrides: Sequence[tuple[str, Any, str]], at: str
    ) -> Scenario:
        try:
            return _with_overrides(base, [_override_text(k, v) for k, v, _ in overrides])
        except ScenarioError as exc:
            origin = {k: w for k, _, w in overrides}
            if exc.source == OVERRIDE_SOURCE and exc.path in origin:
                raise self.fail(origin[exc.path], exc.message) from None
            detail = f"{exc.path}: {exc.message}" if exc.source == OVERRIDE_SOURCE else str(exc)
            scheme, rate = overrides[-2][1], overrides[-1][1]
            raise self.fail(at, f"({scheme}, {rate:g} Mbit/s) {detail}") from None

    def _seed_list(self, spec: tuple[Any, str], scenario: Scenario) -> tuple[int, ...]:
        value, where = spec
        if isinstance(value, tuple):
            return value
        first = scenario.run.seed if value["first"] is None else value["first"]
        if first + value["count"] - 1 > MAX_SEED:
            raise self.fail(where, f"run.seed + count - 1 must be <= {MAX_SEED}")
        return tuple(range(first, first + value["count"]))

    def _unique_ids(self, points: list[SweepPoint]) -> list[SweepPoint]:
        """Refuse repeated scenarios; give points whose ids collide a short hash suffix."""
        seen: dict[str, SweepPoint] = {}
        digests = self._digests
        for pt, digest in zip(points, digests, strict=True):
            if digest in seen:
                other = seen[digest]
                raise self.fail(
                    pt.where,
                    f"point {pt.point_id} ({pt.scheme}, {pt.rate_mbps:g} Mbit/s) is the same "
                    f"scenario as one of {other.where}: each result would count twice",
                )
            seen[digest] = pt
        counts: dict[str, int] = {}
        for pt in points:
            counts[pt.point_id] = counts.get(pt.point_id, 0) + 1
        out = []
        for pt, digest in zip(points, digests, strict=True):
            if counts[pt.point_id] > 1:
                pt = _renamed(pt, f"{pt.point_id}-{digest[:6]}")
            out.append(pt)
        return out


def _renamed(pt: SweepPoint, point_id: str) -> SweepPoint:
    return SweepPoint(
        point_id,
        pt.scenario,
        pt.scenario_file,
        pt.where,
        pt.study,
        pt.overrides,
        pt.seeds,
        pt.keys,
    )
