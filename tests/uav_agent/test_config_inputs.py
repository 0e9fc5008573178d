"""Hostile scenario input: files that are not scenarios, and numbers no field should take.

Every refusal is one ``ScenarioError`` line naming the file (or ``--set``) and the field.
"""

from __future__ import annotations

import dataclasses
import typing
from pathlib import Path

import pytest

from uav_agent.config import Scenario, ScenarioError, load_scenario
from uav_agent.config.convert import schema_fields
from uav_agent.config.params import MAX_MAGNITUDE, UNIT_CEILING, Param

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ROOT / "scenarios" / "smoke.yaml"


def refusal(path: Path, overrides: tuple[str, ...] = (), **kwargs: typing.Any) -> str:
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, overrides, **kwargs)
    message = str(info.value)
    assert "\n" not in message
    return message


def numeric_leaves(cls: type = Scenario, prefix: str = "") -> list[tuple[str, typing.Any]]:
    """Every field holding numbers, with its type: ``("run.duration_s", float)``."""
    out: list[tuple[str, typing.Any]] = []
    for f in schema_fields(cls):
        path = f"{prefix}{f.name}"
        if isinstance(f.hint, type) and dataclasses.is_dataclass(f.hint):
            out += numeric_leaves(f.hint, path + ".")
            continue
        flat = repr(f.hint)
        if f.hint in (int, float) or "float" in flat or "int" in flat:
            out.append((path, f.hint))
    return out


def shaped(hint: typing.Any, number: str) -> str:
    """``number`` in the shape of the field: a scalar, a pair, a list, a list of pairs."""
    if typing.get_origin(hint) is not tuple:
        return number
    args = typing.get_args(hint)
    if len(args) == 2 and args[1] is Ellipsis:
        return f"[{shaped(args[0], number)}]"
    return "[" + ", ".join(shaped(a, number) for a in args) + "]"


# -- files that are not scenarios -----------------------------------------------------------


@pytest.mark.parametrize("text", ["", "\n\n", "# nothing but a comment\n", "---\n"])
def test_an_empty_file_is_refused_not_run_as_the_defaults(tmp_path: Path, text: str) -> None:
    path = tmp_path / "empty.yaml"
    path.write_text(text)
    assert (
        refusal(path) == f"{path}: empty file: a scenario needs at least `extends: defaults.yaml`"
    )


def test_an_empty_parent_in_the_extends_chain_is_refused(tmp_path: Path) -> None:
    (tmp_path / "parent.yaml").write_text("# emptied by mistake\n")
    child = tmp_path / "child.yaml"
    child.write_text("extends: parent.yaml\nname: child\n")
    assert refusal(child).startswith(f"{tmp_path / 'parent.yaml'}: empty file")


def test_a_file_that_is_not_utf8_is_refused_with_where(tmp_path: Path) -> None:
    path = tmp_path / "latin1.yaml"
    data = b"extends: defaults.yaml\ndescription: caf\xe9\n"
    path.write_bytes(data)
    at = data.index(b"\xe9")
    assert refusal(path) == f"{path}: not UTF-8 text: byte 0xe9 at line 2 (offset {at})"


def test_yaml_that_python_cannot_build_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "date.yaml"
    path.write_text("name: 2024-13-45\n")  # a YAML timestamp with month 13
    assert refusal(path).startswith(f"{path}: invalid YAML value: ")
    assert "cannot read value" in refusal(SMOKE, ("description=2024-13-45",))


# -- numbers --------------------------------------------------------------------------------


NUMERIC = numeric_leaves()


def test_the_audit_walks_every_numeric_field() -> None:
    paths = [p for p, _ in NUMERIC]
    assert {"run.duration_s", "swarm.uavs", "world.bs_position_m", "targets.positions_m"} <= set(
        paths
    )
    assert len(paths) > 90


@pytest.mark.parametrize(("path", "hint"), NUMERIC, ids=[p for p, _ in NUMERIC])
def test_no_numeric_field_takes_nan_infinity_or_an_absurd_magnitude(
    path: str, hint: typing.Any
) -> None:
    for number in (".nan", ".inf", "-.inf", "1e300", "-1e300", "10" * 200):
        message = refusal(SMOKE, (f"{path}={shaped(hint, number)}",))
        assert message.startswith(f"--set: {path}"), message
        assert "expected" in message, message


def test_duration_is_bounded_to_a_day_and_the_bound_is_stated() -> None:
    message = refusal(SMOKE, ("run.duration_s=1e300",))
    assert message == "--set: run.duration_s: expected a number in [0.001, 86400], got 1e+300"
    ok = load_scenario(
        SMOKE, ["run.duration_s=86400", "run.metrics_end_s=86400", "run.metrics_start_s=0"]
    )
    assert ok.run.duration_s == 86400.0


def test_a_positive_time_is_at_least_a_millisecond() -> None:
    assert "[0.001, 1]" in refusal(SMOKE, ("run.physics_dt_s=1e-300",))
    assert "[0.001, 86400]" in refusal(SMOKE, ("hello.period_s=1e-9",))
    assert load_scenario(SMOKE, ["run.physics_dt_s=0.001"]).run.physics_dt_s == 0.001
    # A time that may be zero stays so: only the positive ones have the floor.
    assert load_scenario(SMOKE, ["routing.discovery_holdoff_s=0"]).routing.discovery_holdoff_s == 0


def test_the_generic_bounds_come_from_the_unit() -> None:
    assert Param("s", "").range_text() == "in [-1000000000, 86400]"
    assert Param("m", "", ge=0).range_text() == "in [0, 1000000]"
    assert Param("1", "", ge=1).range_text() == "in [1, 1000000000]"
    assert Param("s", "", ge=0, le=5).range_text() == "in [0, 5]"  # its own bound wins
    assert not Param("1", "").admits(float("nan"))
    assert not Param("1", "").admits(10**400)  # an int too large for a float: no overflow
    assert Param("s", "", gt=0).admits(UNIT_CEILING["s"])
    assert not Param("1", "").admits(MAX_MAGNITUDE * 1.5)


def test_a_map_of_too_many_cells_is_refused_before_any_allocation() -> None:
    message = refusal(SMOKE, ("world.width_m=1000000", "world.height_m=1000000"))
    assert message.startswith("--set: world.")
    assert "cells, more than 1000000" in message


def test_at_most_255_uavs_one_mavlink_system_id_each(tmp_path: Path) -> None:
    assert load_scenario(SMOKE, ["swarm.uavs=255"]).swarm.uavs == 255
    message = refusal(SMOKE, ("swarm.uavs=256",))
    assert (
        message
        == "--set: swarm.uavs: at most 255 UAVs, one MAVLink system id each (1..255), got 256"
    )
    wide = tmp_path / "wide.yaml"
    wide.write_text(f"extends: {SMOKE}\nswarm:\n  uavs: 300\n")
    assert refusal(wide).startswith(f"{wide}: swarm.uavs: at most 255 UAVs")


def _ends(param: Param, hint: typing.Any) -> list[float]:
    """The extreme values a field admits (its bounds, or just inside an exclusive one)."""
    out = []
    for bound, inclusive, step in (
        (*param._low(), 1.0),  # the bounds as the validator applies them
        (*param._high(), -1.0),
    ):
        if inclusive:
            out.append(bound)
        else:
            out.append(bound + step if hint is int else bound + step * max(1e-6, abs(bound) * 1e-6))
    return [int(v) if hint is int else v for v in out]


SCALARS = [(p, h) for p, h in NUMERIC if h in (int, float)]


@pytest.mark.parametrize(("path", "hint"), SCALARS, ids=[p for p, _ in SCALARS])
def test_every_value_the_schema_admits_builds_an_engine(path: str, hint: typing.Any) -> None:
    # A bound the schema states but a parameter object below it refuses would pass the
    # loader and then fail as a traceback when the run starts (it did: hello.max_hop_count
    # above 254, routing.alpha 0, swarm.loiter_radius_m above ArduPilot's 16-bit limit).
    from gcs.engine import SwarmEngine

    field = next(f for f in _leaf_fields() if f[0] == path)
    short = ["run.duration_s=4", "run.metrics_start_s=0", "run.metrics_end_s=4", "swarm.uavs=3"]
    for value in _ends(field[1], hint):
        try:
            scenario = load_scenario(SMOKE, [*short, f"{path}={value!r}"])
        except ScenarioError:
            continue  # refused by a constraint between fields: one line, fine
        SwarmEngine(scenario, 1)


def _leaf_fields(cls: type = Scenario, prefix: str = "") -> list[tuple[str, Param]]:
    out: list[tuple[str, Param]] = []
    for f in schema_fields(cls):
        if isinstance(f.hint, type) and dataclasses.is_dataclass(f.hint):
            out += _leaf_fields(f.hint, f"{prefix}{f.name}.")
        elif f.param is not None:
            out.append((f"{prefix}{f.name}", f.param))
    return out
