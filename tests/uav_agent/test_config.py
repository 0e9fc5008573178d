"""Scenario configuration: shipped files, refusals, overrides, defaults and round trips."""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

import pytest
import yaml

from uav_agent.config import (
    MobilityModel,
    RoutingScheme,
    Scenario,
    ScenarioError,
    TargetSet,
    dump_scenario_yaml,
    load_scenario,
    parse_override,
    scenario_from_dict,
    scenario_to_dict,
    target_set_positions,
    with_overrides,
)
from uav_agent.config.convert import schema_fields
from uav_agent.config.enums import BsConnectivity
from uav_agent.config.render import (
    DOCS_BEGIN,
    DOCS_END,
    render_defaults_yaml,
    render_fields_markdown,
)

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"
DEFAULTS = SCENARIOS / "defaults.yaml"
SHIPPED = sorted(SCENARIOS.glob("*.yaml"))


def leaf_paths(cls: type, prefix: str = "") -> list[str]:
    out: list[str] = []
    for f in schema_fields(cls):
        if dataclasses.is_dataclass(f.hint):
            assert isinstance(f.hint, type)
            out += leaf_paths(f.hint, f"{prefix}{f.name}.")
        else:
            out.append(prefix + f.name)
    return out


def data_paths(data: dict[str, object], prefix: str = "") -> list[str]:
    out: list[str] = []
    for key, value in data.items():
        if isinstance(value, dict):
            out += data_paths(value, f"{prefix}{key}.")
        else:
            out.append(prefix + key)
    return out


@pytest.fixture
def scenario_dir(tmp_path: Path) -> Path:
    """A scratch scenarios folder holding a copy of the shipped defaults."""
    (tmp_path / "defaults.yaml").write_text(DEFAULTS.read_text(encoding="utf-8"))
    return tmp_path


def write(folder: Path, name: str, body: str) -> Path:
    path = folder / name
    path.write_text(body, encoding="utf-8")
    return path


def refusal(path: Path, overrides: tuple[str, ...] = ()) -> str:
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, overrides)
    message = str(info.value)
    assert "\n" not in message
    return message


# -- shipped scenarios ---------------------------------------------------------------------------


def test_the_paper_settings_are_shipped() -> None:
    names = {p.stem for p in SHIPPED}
    assert {"defaults", "smoke", *(f"c{i}" for i in range(1, 7))} <= names
    assert {"c1-fail20", "c1-fail30", "c4-50uav-40ms"} <= names


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_every_shipped_scenario_loads(path: Path) -> None:
    scenario = load_scenario(path)
    assert scenario.name == path.stem
    assert scenario.swarm.uavs in (5, 10, 30, 50)
    assert scenario.swarm.speed_mps in (20.0, 40.0)
    assert scenario.failures.fraction in (0.0, 0.2, 0.3)
    assert scenario.target_positions


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_dump_and_reload_round_trip(path: Path, tmp_path: Path) -> None:
    scenario = load_scenario(path)
    text = dump_scenario_yaml(scenario, header=f"resolved from {path.name}\nseed sweep")
    assert text.startswith(f"# resolved from {path.name}\n# seed sweep\n")
    dumped = write(tmp_path, "resolved.yaml", text)
    assert load_scenario(dumped) == scenario
    assert scenario_from_dict(scenario_to_dict(scenario)) == scenario
    plain = yaml.safe_load(text)
    assert plain == scenario_to_dict(scenario)
    assert "extends" not in plain


def test_variants_differ_only_in_what_their_name_says() -> None:
    c4 = load_scenario(SCENARIOS / "c4.yaml")
    fast_dense = load_scenario(SCENARIOS / "c4-50uav-40ms.yaml")
    assert fast_dense.swarm == dataclasses.replace(c4.swarm, uavs=50, speed_mps=40.0)
    assert dataclasses.replace(fast_dense, swarm=c4.swarm, name="c4", description="") == (
        dataclasses.replace(c4, description="")
    )
    fail = load_scenario(SCENARIOS / "c1-fail30.yaml")
    assert fail.failures.fraction == 0.3
    assert fail.failed_uavs == 9
    assert load_scenario(SCENARIOS / "c1-fail20.yaml").failed_uavs == 6


def test_smoke_is_small_and_quick() -> None:
    smoke = load_scenario(SCENARIOS / "smoke.yaml")
    assert smoke.swarm.uavs == 10
    assert smoke.run.duration_s == 600.0
    assert len(smoke.target_positions) == 1
    assert smoke.run.metrics_end_s <= smoke.run.duration_s


# -- defaults ------------------------------------------------------------------------------------


def test_defaults_file_is_the_schema_defaults_and_holds_every_parameter() -> None:
    assert load_scenario(DEFAULTS) == Scenario()
    raw = yaml.safe_load(DEFAULTS.read_text(encoding="utf-8"))
    assert sorted(data_paths(raw)) == sorted(leaf_paths(Scenario))


def test_defaults_file_has_a_unit_comment_on_every_parameter() -> None:
    lines = DEFAULTS.read_text(encoding="utf-8").splitlines()
    params = [ln for ln in lines if ln.startswith("  ") and not ln.lstrip().startswith("#")]
    assert len(params) == len(leaf_paths(Scenario)) - 2  # name, description: no unit
    assert all("  # [" in ln for ln in params)


def test_generated_files_are_up_to_date() -> None:
    """Fails after a schema change until `python -m uav_agent.config` is run."""
    assert DEFAULTS.read_text(encoding="utf-8") == render_defaults_yaml()
    docs = (ROOT / "docs" / "scenarios.md").read_text(encoding="utf-8")
    generated = docs.split(DOCS_BEGIN, 1)[1].split(DOCS_END, 1)[0]
    assert generated.strip() == render_fields_markdown().strip()


def test_every_field_has_unit_and_doc() -> None:
    def walk(cls: type) -> None:
        for f in schema_fields(cls):
            if dataclasses.is_dataclass(f.hint):
                assert isinstance(f.hint, type)
                walk(f.hint)
                continue
            assert f.param is not None, f.name
            assert f.param.doc, f.name

    walk(Scenario)


def test_defaults_are_the_values_of_the_paper_and_algorithms_md() -> None:
    s = load_scenario(DEFAULTS)
    # World and swarm (Table I, "Simulation Setup").
    assert (s.world.width_m, s.world.height_m, s.world.cell_m) == (6000, 6000, 100)
    assert (s.world.cells_e, s.world.cells_n, s.world.n_cells) == (60, 60, 3600)
    assert s.world.bs_position_m == (3000, 200)
    assert s.world.radio_range_m == 1000
    assert (s.swarm.uavs, s.swarm.speed_mps) == (30, 20)
    assert s.swarm.launch_center_m == (3000, 300)
    assert s.swarm.launch_half_extent_m == (200, 200)
    assert (s.swarm.max_bank_deg, s.swarm.loiter_radius_m) == (60, 100)
    assert (s.failures.window_start_s, s.failures.window_end_s) == (1000, 3000)
    assert (s.run.duration_s, s.run.metrics_start_s, s.run.metrics_end_s) == (1000 * 3, 1000, 3000)
    assert (s.energy.initial_min_pct, s.energy.initial_max_pct) == (60, 100)
    # BS-CAP and ConCov.
    assert s.mobility.evaporation == 0.006
    assert s.mobility.diffusion == 0.006
    assert s.mobility.beta == 1.5
    assert (s.mobility.acceptance_radius_m, s.mobility.edge_margin_m) == (50, 40)
    assert s.mobility.avoidance_distance_m == 280
    assert s.mobility.patch_cells == 5
    assert s.mobility.concov_omega == 0.5
    assert s.mobility_model is MobilityModel.BS_CAP
    # Hello, routing (eq. 4, Algorithm 1).
    assert (s.hello.period_s, s.hello.missed_periods) == (2, 2)
    assert s.routing.scheme is RoutingScheme.TC_PIPE
    assert (s.routing.w1, s.routing.w2, s.routing.alpha, s.routing.hc_slack) == (0.5, 0.5, 0.3, 3)
    assert (s.routing.notify_period_s, s.routing.bs_answer_window_s) == (2, 0.1)
    assert s.routing.tc_threshold == 2
    assert s.mask_cells == (21, 11)
    assert s.routing.llt_cap_s == 300
    assert (s.routing.en_th_pct, s.routing.delta_e_factor) == (20, 2)
    assert s.delta_e_pct == pytest.approx(2 * 0.015)  # twice the drain at 20 m/s
    # Radio.
    assert (s.radio.channel_rate_mbps, s.radio.packet_bytes, s.radio.ttl_s) == (11, 1500, 3)
    assert s.radio.data_rate_mbps == 2
    assert s.link_stability_llt_s == 3
    assert s.radio.slot_s == pytest.approx(1500 * 8 / 11e6)


def test_target_sets_are_read_from_the_paper_figure() -> None:
    km: dict[str, list[tuple[float, float]]] = {
        "C1": [(1.5, 5)],
        "C2": [(4, 4)],
        "C3": [(2, 2)],
        "C4": [(1, 4.5), (3, 5), (5, 4.5)],
        "C5": [(1, 4), (3.6, 2.5), (5, 4.8)],
        "C6": [(1, 1.5), (3, 2), (5, 1.5)],
    }
    for name, positions in km.items():
        expected = tuple((round(e * 1000), round(n * 1000)) for e, n in positions)
        assert target_set_positions(name) == expected
        assert target_set_positions(name.lower()) == target_set_positions(TargetSet(name))
        assert load_scenario(SCENARIOS / f"{name.lower()}.yaml").target_positions == expected
    with pytest.raises(ValueError, match="unknown target set 'C7'"):
        target_set_positions("C7")


def test_scenario_is_frozen_and_slotted() -> None:
    s = Scenario()
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.swarm.uavs = 5  # type: ignore[misc]
    assert not hasattr(s.swarm, "__dict__")


# -- refusals ------------------------------------------------------------------------------------


def test_wrong_type_names_file_and_field(scenario_dir: Path) -> None:
    path = write(scenario_dir, "c1.yaml", "extends: defaults.yaml\nswarm:\n  uavs: thirty\n")
    assert (
        refusal(path) == f"{path}: swarm.uavs: expected an integer in [1, 1000000000], got 'thirty'"
    )


def test_unknown_key_names_file_and_field(scenario_dir: Path) -> None:
    path = write(scenario_dir, "x.yaml", "extends: defaults.yaml\nrouting:\n  schme: aodv\n")
    assert refusal(path) == f"{path}: routing.schme: unknown key; did you mean 'scheme'?"
    path = write(scenario_dir, "y.yaml", "bogus: 1\n")
    message = refusal(path)
    assert message.startswith(f"{path}: bogus: unknown key; known keys: name, description")


def test_out_of_range_value_names_file_and_field(scenario_dir: Path) -> None:
    path = write(scenario_dir, "x.yaml", "extends: defaults.yaml\nfailures:\n  fraction: 1.5\n")
    assert refusal(path) == f"{path}: failures.fraction: expected a number in [0, 1], got 1.5"
    path = write(scenario_dir, "y.yaml", "world:\n  bs_position_m: [3000, -1]\n")
    assert (
        refusal(path)
        == f"{path}: world.bs_position_m[1]: expected a number in [0, 1000000], got -1"
    )


def test_unknown_enum_name_names_file_and_field(scenario_dir: Path) -> None:
    path = write(scenario_dir, "x.yaml", "extends: defaults.yaml\nrouting:\n  scheme: tcpipe\n")
    assert refusal(path) == (
        f"{path}: routing.scheme: expected one of aodv, pipe, tc-pipe, relay, concov-pipe, "
        "got 'tcpipe'"
    )
    path = write(scenario_dir, "y.yaml", "targets:\n  set: C7\n")
    assert refusal(path) == (
        f"{path}: targets.set: expected one of C1, C2, C3, C4, C5, C6 or null, got 'C7'"
    )


@pytest.mark.parametrize(
    ("line", "expected"),
    [
        ("swarm:\n  uavs: true", "swarm.uavs: expected an integer in [1, 1000000000], got true"),
        ("swarm:\n  uavs: 30.0", "swarm.uavs: expected an integer in [1, 1000000000], got 30.0"),
        ("mobility:\n  connectivity: 1", "mobility.connectivity: expected one of"),
        (
            "mobility:\n  oracle_connectivity: true",
            "mobility.oracle_connectivity: replaced by mobility.connectivity",
        ),
        ("swarm:\n  speed_mps: .inf", "swarm.speed_mps: expected a number in [5, 100], got inf"),
        ("swarm: 5", "swarm: expected a mapping, got 5"),
        ("name: 5", "name: expected a string, got 5"),
        (
            "world:\n  bs_position_m: [1]",
            "expected a list of 2 items, each a number in [0, 1000000]",
        ),
    ],
)
def test_type_rules(scenario_dir: Path, line: str, expected: str) -> None:
    path = write(scenario_dir, "x.yaml", line + "\n")
    assert expected in refusal(path)


def test_an_int_is_accepted_for_a_float(scenario_dir: Path) -> None:
    path = write(scenario_dir, "x.yaml", "swarm:\n  speed_mps: 40\n  max_bank_deg: 1e1\n")
    scenario = load_scenario(path)
    assert scenario.swarm.speed_mps == 40.0
    assert isinstance(scenario.swarm.speed_mps, float)
    assert scenario.swarm.max_bank_deg == 10.0


def test_the_file_that_gave_the_value_is_blamed(scenario_dir: Path) -> None:
    base = write(scenario_dir, "base.yaml", "extends: defaults.yaml\nswarm:\n  uavs: 0\n")
    child = write(scenario_dir, "child.yaml", "extends: base.yaml\nname: child\n")
    assert refusal(child) == f"{base}: swarm.uavs: expected an integer in [1, 1000000000], got 0"
    fixed = write(scenario_dir, "fixed.yaml", "extends: base.yaml\nswarm:\n  uavs: 3\n")
    assert load_scenario(fixed).swarm.uavs == 3


def test_cross_field_constraints_are_refused(scenario_dir: Path) -> None:
    path = write(scenario_dir, "x.yaml", "extends: defaults.yaml\nrun:\n  duration_s: 600\n")
    assert refusal(path) == f"{path}: run.metrics_end_s: must be <= run.duration_s (600), got 3000"
    path = write(scenario_dir, "y.yaml", "targets:\n  positions_m: [[100, 100]]\n")
    assert refusal(path).startswith(f"{path}: targets.positions_m: give either targets.set")
    path = write(scenario_dir, "z.yaml", "targets:\n  set: null\n  positions_m: [[100, 7000]]\n")
    assert refusal(path) == f"{path}: targets.positions_m[0]: (100, 7000) is off the map"
    path = write(scenario_dir, "w.yaml", "routing:\n  w1: 0.7\n")
    assert refusal(path) == f"{path}: routing.w1: routing.w1 + routing.w2 must be 1, got 1.2"


def test_scheme_and_mobility_must_fit(scenario_dir: Path) -> None:
    path = write(scenario_dir, "x.yaml", "routing:\n  scheme: concov-pipe\n")
    assert load_scenario(path).mobility_model is MobilityModel.CONCOV
    assert load_scenario(path, ["mobility.model=concov"]).mobility_model is MobilityModel.CONCOV
    message = refusal(path, ("mobility.model=bs-cap",))
    assert message == (
        "--set: mobility.model: routing.scheme concov-pipe needs mobility.model concov "
        "or auto, got bs-cap"
    )
    rwp = load_scenario(path, ["routing.scheme=aodv", "mobility.model=random-waypoint"])
    assert rwp.mobility_model is MobilityModel.RANDOM_WAYPOINT


def test_bad_yaml_is_one_line(scenario_dir: Path) -> None:
    path = write(scenario_dir, "dup.yaml", "swarm:\n  uavs: 3\n  uavs: 4\n")
    assert refusal(path) == f"{path}: invalid YAML: line 3: duplicate key 'uavs'"
    path = write(scenario_dir, "broken.yaml", "swarm: [\n")
    assert refusal(path).startswith(f"{path}: invalid YAML: line 2:")
    path = write(scenario_dir, "list.yaml", "- 1\n")
    assert refusal(path) == f"{path}: expected a mapping at top level, got list"


def test_extends_errors(scenario_dir: Path) -> None:
    a = write(scenario_dir, "a.yaml", "extends: b.yaml\n")
    write(scenario_dir, "b.yaml", "extends: a.yaml\n")
    assert refusal(a) == f"{a}: extends: extends loop: a.yaml -> b.yaml -> a.yaml"
    path = write(scenario_dir, "x.yaml", "extends: nowhere.yaml\n")
    assert refusal(path) == f"{path}: extends: no such file '{scenario_dir / 'nowhere.yaml'}'"
    missing = scenario_dir / "missing.yaml"
    assert refusal(missing).startswith(f"{missing}: cannot read")


def test_an_empty_section_changes_nothing(scenario_dir: Path) -> None:
    path = write(scenario_dir, "x.yaml", "extends: defaults.yaml\nswarm:\nrun:\n  seed: 7\n")
    scenario = load_scenario(path)
    assert scenario.swarm == Scenario().swarm
    assert scenario.run.seed == 7


def test_loiter_tighter_than_turn_radius_is_a_warning(
    scenario_dir: Path, caplog: pytest.LogCaptureFixture
) -> None:
    path = write(scenario_dir, "x.yaml", "swarm:\n  speed_mps: 40\n  max_bank_deg: 45\n")
    with caplog.at_level(logging.WARNING, logger="uav_agent.config"):
        load_scenario(path)
    assert "loiter_radius_m (100 m) is tighter than the 163 m turn radius" in caplog.text


# -- overrides -----------------------------------------------------------------------------------


def test_set_overrides_apply() -> None:
    scenario = load_scenario(
        SCENARIOS / "c1.yaml",
        [
            "swarm.uavs=50",
            "routing.scheme=pipe",
            "radio.data_rate_mbps=3.5",
            "targets.set=null",
            "targets.positions_m=[[1000, 2000], [4000, 4500]]",
            "mobility.connectivity=oracle",
        ],
    )
    assert scenario.swarm.uavs == 50
    assert scenario.routing.scheme is RoutingScheme.PIPE
    assert scenario.radio.data_rate_mbps == 3.5
    assert scenario.target_positions == ((1000.0, 2000.0), (4000.0, 4500.0))
    assert scenario.mobility.connectivity is BsConnectivity.ORACLE
    later = load_scenario(SCENARIOS / "c1.yaml", ["swarm.uavs=40", "swarm.uavs=45"])
    assert later.swarm.uavs == 45


def test_set_overrides_are_validated_like_files() -> None:
    c1 = SCENARIOS / "c1.yaml"
    assert refusal(c1, ("swarm.uavs=thirty",)) == (
        "--set: swarm.uavs: expected an integer in [1, 1000000000], got 'thirty'"
    )
    assert refusal(c1, ("routing.scheme=tcpipe",)).startswith(
        "--set: routing.scheme: expected one of aodv,"
    )
    assert refusal(c1, ("swarm.uavz=3",)) == "--set: swarm.uavz: unknown key; did you mean 'uavs'?"
    assert refusal(c1, ("run.duration_s=600",)) == (
        "--set: run.metrics_end_s: must be <= run.duration_s (600), got 3000"
    )
    assert refusal(c1, ("swarm.uavs",)) == (
        "--set: expected KEY=VALUE with a dotted KEY, got 'swarm.uavs'"
    )
    assert refusal(c1, ("extends=c2.yaml",)) == "--set: extends: extends can only be used in files"


def test_parse_override_reads_yaml_scalars() -> None:
    assert parse_override("swarm.uavs=50") == ("swarm.uavs", 50)
    assert parse_override("routing.scheme=tc-pipe") == ("routing.scheme", "tc-pipe")
    assert parse_override("run.physics_dt_s=1e-2") == ("run.physics_dt_s", 0.01)
    assert parse_override("targets.set=null") == ("targets.set", None)
    assert parse_override("description=a=b") == ("description", "a=b")


def test_with_overrides_on_a_loaded_scenario() -> None:
    base = load_scenario(SCENARIOS / "c4.yaml")
    swept = [with_overrides(base, [f"routing.scheme={s.value}"]) for s in RoutingScheme]
    assert [s.routing.scheme for s in swept] == list(RoutingScheme)
    assert swept[-1].mobility_model is MobilityModel.CONCOV
    assert all(s.swarm == base.swarm for s in swept)
    with pytest.raises(ScenarioError, match=r"^--set: swarm\.uavs: "):
        with_overrides(base, ["swarm.uavs=-1"])
