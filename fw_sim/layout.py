"""``fw-sim --layout FILE``: the plane's parameters and each vehicle's initial state, from JSON.

A launcher that also runs the in-process swarm engine (``gcs/engine/swarm.py``) writes one, so
that fw-sim starts exactly the fleet its engine would draw: the same airframe and battery
parameters, loiter radius, homes, headings, charges and failure times. Schema (version 1)::

    {"version": 1,
     "airframe": {"cruise_speed": 20.0, "max_bank_deg": 30.0, "cruise_altitude": 100.0},
     "battery": {"idle_rate": 0.0, "speed_rate": 0.00075, "bank_rate": 0.0},
     "loiter_radius": 100.0,
     "vehicles": [{"sysid": 1, "east": 1234.5, "north": 987.0, "heading_deg": 45.0,
                   "battery_pct": 80.0, "fail_time_s": null}]}

``airframe`` and ``battery`` take any subset of the ``AirframeParams`` and ``BatteryParams``
fields; the rest keep the values the caller passes in (the command line's). Everything is
checked before anything starts, and a bad file is refused with one line that names the file
and the field: ``layout.json: vehicles[3].heading_deg: expected a number``. The full
description is in docs/fw_sim_lockstep.md.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

from fw_sim.model.params import AirframeParams, BatteryParams
from fw_sim.simulation import VehicleInit

LAYOUT_VERSION = 1
MAX_VEHICLES = 254
MAX_FAIL_TIME_S = 1e7  # the range of the SIM_FAIL_TIME parameter


class LayoutError(ValueError):
    """A layout file that cannot be used; ``str()`` is one line: ``FILE: FIELD: reason``."""

    def __init__(self, source: str, field: str | None, reason: str) -> None:
        self.source = source
        self.field = field
        self.reason = reason
        where = f"{source}: {field}" if field else source
        super().__init__(f"{where}: {reason}")


@dataclass(frozen=True, slots=True)
class Layout:
    """A parsed layout: complete parameters, and one ``VehicleInit`` per vehicle."""

    airframe: AirframeParams
    battery: BatteryParams
    loiter_radius: float
    vehicles: tuple[VehicleInit, ...]

    @property
    def first_sysid(self) -> int:
        return self.vehicles[0].sysid


# A check returns None when the value is fine, else what is wrong with it.
Check = Callable[[float], str | None]


def _between(low: float, high: float, *, low_open: bool = False, high_open: bool = False) -> Check:
    text = f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"

    def check(x: float) -> str | None:
        ok_low = x > low if low_open else x >= low
        ok_high = x < high if high_open else x <= high
        return None if ok_low and ok_high else f"must be in {text}, got {x:g}"

    return check


def _positive(x: float) -> str | None:
    return None if x > 0 else f"must be positive, got {x:g}"


def _not_negative(x: float) -> str | None:
    return None if x >= 0 else f"must be >= 0, got {x:g}"


# Ranges are those of the matching ArduPlane parameters where there is one (AIRSPEED_CRUISE,
# ROLL_LIMIT_DEG, NAVL1_*, BATT_CAPACITY, WP_LOITER_RAD), so a vehicle can always be built.
AIRFRAME_CHECKS: dict[str, Check] = {
    "cruise_speed": _between(5.0, 100.0),
    "min_speed": _positive,
    "max_speed": _positive,
    "speed_accel": _positive,
    "max_bank_deg": _between(1.0, 89.0, high_open=True),
    "roll_rate_deg_s": _positive,
    "l1_period": _between(1.0, 60.0),
    "l1_damping": _between(0.6, 1.0),
    "climb_rate": _positive,
    "cruise_altitude": _not_negative,
}
BATTERY_CHECKS: dict[str, Check] = {
    "capacity_mah": _between(0.0, 1e6, low_open=True),
    "idle_rate": _not_negative,
    "speed_rate": _not_negative,
    "bank_rate": _not_negative,
    "voltage_full": _positive,
    "voltage_empty": _positive,
}
LOITER_RADIUS_CHECK = _between(1.0, 32767.0)
TOP_KEYS = ("version", "airframe", "battery", "loiter_radius", "vehicles")
VEHICLE_KEYS = ("sysid", "east", "north", "heading_deg", "battery_pct", "fail_time_s")
VEHICLE_REQUIRED = ("sysid", "east", "north")

# Every field of the parameter classes must have a check: a new field must be thought about.
assert set(AIRFRAME_CHECKS) == {f.name for f in dataclasses.fields(AirframeParams)}
assert set(BATTERY_CHECKS) == {f.name for f in dataclasses.fields(BatteryParams)}

_PLAIN_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,40}")


def _key(key: str) -> str:
    """A key as it may appear in a one-line message."""
    return key if _PLAIN_KEY.fullmatch(key) else repr(key[:40])


class _DuplicateKey(Exception):
    def __init__(self, key: str) -> None:
        super().__init__(key)
        self.key = key


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise _DuplicateKey(k)
        out[k] = v
    return out


def load_layout(
    path: str | Path,
    *,
    airframe: AirframeParams | None = None,
    battery: BatteryParams | None = None,
    loiter_radius: float = 100.0,
) -> Layout:
    """Read and check a layout file; LayoutError (one line, naming the file) if unusable.

    ``airframe``, ``battery`` and ``loiter_radius`` supply what the file leaves out.
    """
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise LayoutError(source, None, "not UTF-8 text") from None
    except OSError as exc:
        raise LayoutError(source, None, f"cannot read: {exc.strerror or exc}") from None
    try:
        data = json.loads(text, object_pairs_hook=_no_duplicates)
    except _DuplicateKey as exc:
        raise LayoutError(source, None, f"duplicate key {_key(exc.key)}") from None
    except json.JSONDecodeError as exc:
        raise LayoutError(
            source, None, f"not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}"
        ) from None
    return parse_layout(
        data, source, airframe=airframe, battery=battery, loiter_radius=loiter_radius
    )


def parse_layout(
    data: object,
    source: str = "layout",
    *,
    airframe: AirframeParams | None = None,
    battery: BatteryParams | None = None,
    loiter_radius: float = 100.0,
) -> Layout:
    """Check decoded JSON; ``source`` names the file in error messages."""
    p = _Parser(source)
    top = p.obj(data, None, "a JSON object with version and vehicles")
    p.keys(top, None, TOP_KEYS)
    if "version" not in top:
        p.fail("version", f"missing (this fw-sim reads version {LAYOUT_VERSION})")
    version = top["version"]
    if not _is_int(version) or version != LAYOUT_VERSION:
        p.fail("version", f"unsupported version {_show(version)} (expected {LAYOUT_VERSION})")
    af = _airframe(p, top.get("airframe"), airframe or AirframeParams())
    bp = _battery(p, top.get("battery"), battery or BatteryParams())
    radius = loiter_radius
    if "loiter_radius" in top:
        radius = p.number(top["loiter_radius"], "loiter_radius", LOITER_RADIUS_CHECK)
    if "vehicles" not in top:
        p.fail("vehicles", "missing (a list of {sysid, east, north, ...})")
    vehicles = _vehicles(p, top["vehicles"])
    return Layout(af, bp, radius, vehicles)


def _airframe(p: _Parser, raw: object, base: AirframeParams) -> AirframeParams:
    if raw is None:
        return base
    section = p.obj(raw, "airframe", "an object of airframe parameters")
    p.keys(section, "airframe", tuple(AIRFRAME_CHECKS))
    values = {k: p.number(v, f"airframe.{k}", AIRFRAME_CHECKS[k]) for k, v in section.items()}
    if "cruise_speed" in values:
        # As the command line and the swarm engine do: the speed range widens to hold cruise.
        cruise = values["cruise_speed"]
        values.setdefault("min_speed", min(base.min_speed, cruise))
        values.setdefault("max_speed", max(base.max_speed, cruise))
    try:
        return dataclasses.replace(base, **values)
    except ValueError as exc:
        p.fail("airframe", str(exc))


def _battery(p: _Parser, raw: object, base: BatteryParams) -> BatteryParams:
    if raw is None:
        return base
    section = p.obj(raw, "battery", "an object of battery parameters")
    p.keys(section, "battery", tuple(BATTERY_CHECKS))
    values = {k: p.number(v, f"battery.{k}", BATTERY_CHECKS[k]) for k, v in section.items()}
    try:
        result = dataclasses.replace(base, **values)
    except ValueError as exc:
        p.fail("battery", str(exc))
    if result.voltage_empty >= result.voltage_full:
        p.fail(
            "battery",
            f"voltage_empty ({result.voltage_empty:g}) must be below voltage_full "
            f"({result.voltage_full:g})",
        )
    return result


def _vehicles(p: _Parser, raw: object) -> tuple[VehicleInit, ...]:
    if not isinstance(raw, list):
        p.fail("vehicles", f"expected a list of vehicles, got {_kind(raw)}")
    if not raw:
        p.fail("vehicles", "expected at least one vehicle")
    if len(raw) > MAX_VEHICLES:
        p.fail("vehicles", f"at most {MAX_VEHICLES} vehicles, got {len(raw)}")
    out: list[VehicleInit] = []
    first = 0
    for k, item in enumerate(raw):
        where = f"vehicles[{k}]"
        v = p.obj(item, where, "an object with sysid, east and north")
        p.keys(v, where, VEHICLE_KEYS)
        for name in VEHICLE_REQUIRED:
            if name not in v:
                p.fail(f"{where}.{name}", "missing")
        sysid = v["sysid"]
        if not _is_int(sysid):
            p.fail(f"{where}.sysid", f"expected an integer, got {_show(sysid)}")
        if k == 0:
            if not 1 <= sysid <= 255 - len(raw):
                p.fail(
                    f"{where}.sysid",
                    f"system ids {sysid}..{sysid + len(raw) - 1} do not fit in 1..254",
                )
            first = sysid
        elif sysid != first + k:
            p.fail(
                f"{where}.sysid",
                f"expected {first + k}: system ids are consecutive from vehicles[0].sysid "
                f"({first}), got {sysid}",
            )
        fail = v.get("fail_time_s")
        out.append(
            VehicleInit(
                sysid=sysid,
                east=p.number(v["east"], f"{where}.east"),
                north=p.number(v["north"], f"{where}.north"),
                heading_deg=p.number(v.get("heading_deg", 0.0), f"{where}.heading_deg"),
                battery_pct=p.number(
                    v.get("battery_pct", 100.0),
                    f"{where}.battery_pct",
                    _between(0.0, 100.0, low_open=True),
                ),
                fail_time_s=None
                if fail is None
                else p.number(
                    fail,
                    f"{where}.fail_time_s",
                    _between(0.0, MAX_FAIL_TIME_S, low_open=True),
                    expected="null or a number of seconds",
                ),
            )
        )
    return tuple(out)


class _Parser:
    """Type checks that raise LayoutError naming ``source`` and the field."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, field: str | None, reason: str) -> NoReturn:
        raise LayoutError(self.source, field, reason)

    def obj(self, raw: object, field: str | None, what: str) -> Mapping[str, Any]:
        if not isinstance(raw, dict):
            self.fail(field, f"expected {what}, got {_kind(raw)}")
        return raw

    def keys(self, obj: Mapping[str, Any], field: str | None, allowed: tuple[str, ...]) -> None:
        for k in obj:
            if k not in allowed:
                where = f"{field}.{_key(k)}" if field else _key(k)
                self.fail(where, f"unknown key (expected one of {', '.join(allowed)})")

    def number(
        self, raw: object, field: str, check: Check | None = None, *, expected: str = "a number"
    ) -> float:
        if isinstance(raw, bool) or not isinstance(raw, int | float):
            self.fail(field, f"expected {expected}, got {_show(raw)}")
        x = float(raw)
        if not math.isfinite(x):
            self.fail(field, f"expected a finite number, got {_show(raw)}")
        if check is not None:
            problem = check(x)
            if problem is not None:
                self.fail(field, problem)
        return x


def _is_int(raw: object) -> bool:
    return isinstance(raw, int) and not isinstance(raw, bool)


def _kind(raw: object) -> str:
    if raw is None:
        return "null"
    if isinstance(raw, bool):
        return "a boolean"
    if isinstance(raw, int | float):
        return "a number"
    if isinstance(raw, str):
        return "a string"
    if isinstance(raw, list):
        return "a list"
    if isinstance(raw, dict):
        return "an object"
    return type(raw).__name__


def _show(raw: object) -> str:
    """A JSON value in a one-line message: short scalars as written, the rest by kind."""
    if raw is None:
        return "null"
    if isinstance(raw, bool):
        return "true" if raw else "false"
    if isinstance(raw, int | float):
        return repr(raw)
    if isinstance(raw, str):
        return json.dumps(raw[:40])
    return _kind(raw)
