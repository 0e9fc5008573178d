"""Sweep files: validation (one line naming file and field), expansion, keys, the shipped ones."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path

import pytest
import yaml

from gcs.sweep.keys import (
    canonical_json,
    project_version,
    seed_keys,
    task_key,
    version_in_pyproject,
)
from gcs.sweep.spec import SweepError, load_sweep
from uav_agent.config import load_scenario, scenario_to_dict

REPO = Path(__file__).resolve().parents[2]
SMOKE = REPO / "scenarios" / "smoke.yaml"


def write_sweep(tmp_path: Path, body: Mapping[str, object], name: str = "s.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(body, sort_keys=False))
    return path


def minimal(**more: object) -> dict[str, object]:
    body: dict[str, object] = {
        "name": "t",
        "scenarios": [str(SMOKE)],
        "schemes": ["pipe"],
        "rates_mbps": [2],
        "seeds": 2,
    }
    body.update(more)
    return body


def refusal(tmp_path: Path, body: Mapping[str, object]) -> str:
    path = write_sweep(tmp_path, body)
    with pytest.raises(SweepError) as info:
        load_sweep(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: ")
    return message[len(f"{path}: ") :]


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        ({"name": "has space"}, "name: expected a name"),
        ({"colour": "red"}, "colour: unknown key"),
        ({"schemes": []}, "schemes: expected a non-empty list"),
        ({"schemes": ["pipe", "pipe"]}, "schemes: names a scheme twice"),
        ({"schemes": ["pipe", "olsr"]}, "schemes[1]: expected one of"),
        ({"rates_mbps": [2, "fast"]}, "rates_mbps[1]: expected a number"),
        ({"rates_mbps": [-1]}, "rates_mbps[0]: expected a number in (0, "),
        ({"rates_mbps": [2, 2.0]}, "rates_mbps: names a rate twice"),
        ({"seeds": 0}, "seeds.count: expected an integer >= 1"),
        ({"seeds": [1, 1]}, "seeds: names a seed twice"),
        ({"seeds": [1, -4]}, "seeds[1]: expected an integer in [0, 4294967295]"),
        ({"seeds": {"count": 2, "start": 1}}, "seeds.start: unknown key"),
        ({"set": {"swarm.uavs": 0}}, "set.swarm.uavs: expected an integer in [1, "),
        ({"set": {"swarm.colour": 1}}, "set.swarm.colour: unknown"),
        (
            {"set": {"routing.scheme": "aodv"}},
            "set.routing.scheme: give routing.scheme with schemes",
        ),
        ({"vary": {"swarm.uavs": [5, 0]}}, "vary.swarm.uavs[1]: expected an integer in [1, "),
        ({"vary": {"swarm.uavs": 5}}, "vary.swarm.uavs: expected a non-empty list"),
        ({"vary": {"swarm.uavs": [5, 5]}}, "vary.swarm.uavs: names a value twice"),
        ({"scenarios": ["nowhere.yaml"]}, "scenarios[0]: no such scenario file 'nowhere.yaml'"),
        ({"scenarios": [{"file": str(SMOKE), "sett": {}}]}, "scenarios[0].sett: unknown key"),
        (
            {"scenarios": [str(SMOKE), {"file": str(SMOKE)}]},
            "scenarios[1]: point smoke-10uav-20mps-pipe-2Mbps (pipe, 2 Mbit/s) is the same",
        ),
        ({"set": {"run.metrics_end_s": 900}}, "set.run.metrics_end_s: must be <= run.duration_s"),
        ({"studies": [{"scenarios": [str(SMOKE)]}]}, "scenarios: with studies, each study"),
    ],
)
def test_a_bad_sweep_file_is_refused_in_one_line_naming_the_field(
    tmp_path: Path, change: dict[str, object], expected: str
) -> None:
    assert refusal(tmp_path, minimal(**change)).startswith(expected)


def test_study_errors_name_the_study_and_missing_fields_are_named(tmp_path: Path) -> None:
    body = {
        "name": "t",
        "schemes": ["pipe"],
        "seeds": 1,
        "studies": [
            {"name": "a", "scenarios": [str(SMOKE)], "rates_mbps": [2]},
            {"name": "b", "scenarios": [str(SMOKE)], "vary": {"swarm.speed_mps": [1]}},
        ],
    }
    assert refusal(tmp_path, body).startswith("studies[1].rates_mbps: missing")
    body["studies"][1]["rates_mbps"] = [3]  # type: ignore[index]
    assert refusal(tmp_path, body).startswith("studies[1].vary.swarm.speed_mps[0]: expected")


def test_an_unreadable_or_empty_file_is_refused(tmp_path: Path) -> None:
    with pytest.raises(SweepError, match="cannot read"):
        load_sweep(tmp_path / "missing.yaml")
    empty = tmp_path / "empty.yaml"
    empty.write_text("# nothing\n")
    with pytest.raises(SweepError, match="empty file"):
        load_sweep(empty)
    dup = tmp_path / "dup.yaml"
    dup.write_text("name: a\nname: b\n")
    with pytest.raises(SweepError, match="duplicate key"):
        load_sweep(dup)


def test_expansion_layers_overrides_and_orders_points_and_tasks(tmp_path: Path) -> None:
    (tmp_path / "sc").mkdir()
    local = tmp_path / "sc" / "small.yaml"
    local.write_text(f"extends: {SMOKE}\nname: small\nswarm:\n  uavs: 6\n")
    body = {
        "name": "t",
        "schemes": ["pipe", "aodv"],
        "rates_mbps": [1, 3.5],
        "seeds": {"count": 2, "first": 7},
        "set": {
            "run.duration_s": 100,
            "run": {"metrics_start_s": 10, "metrics_end_s": 80},
            "swarm": {"uavs": 8},
        },
        "scenarios": [
            "sc/small.yaml",  # relative to the sweep file
            {"file": "sc/small.yaml", "set": {"swarm.uavs": 4, "run.duration_s": 90}},
        ],
        "vary": {"swarm.speed_mps": [20, 40]},
    }
    plan = load_sweep(write_sweep(tmp_path, body))
    assert len(plan.points) == 2 * 2 * 2 * 2
    assert len(plan.tasks) == 16 * 2
    first = plan.points[0]
    assert first.point_id == "small-8uav-20mps-pipe-1Mbps"
    assert first.seeds == (7, 8)
    assert first.scenario.run.duration_s == 100.0
    assert first.overrides == {
        "run.duration_s": 100,
        "run.metrics_start_s": 10,
        "run.metrics_end_s": 80,
        "swarm.uavs": 8,
        "swarm.speed_mps": 20,
        "routing.scheme": "pipe",
        "radio.data_rate_mbps": 1.0,
    }
    # Entry set over the top set; vary outer, then schemes, then rates.
    ids = [p.point_id for p in plan.points]
    assert ids[:4] == [
        "small-8uav-20mps-pipe-1Mbps",
        "small-8uav-20mps-pipe-3.5Mbps",
        "small-8uav-20mps-aodv-1Mbps",
        "small-8uav-20mps-aodv-3.5Mbps",
    ]
    assert ids[4] == "small-8uav-40mps-pipe-1Mbps"
    assert ids[8] == "small-4uav-20mps-pipe-1Mbps"
    assert plan.points[8].scenario.run.duration_s == 90.0
    # The same scenario as loading it with the overrides directly.
    direct = load_scenario(
        local,
        [
            *("run.duration_s=100", "run.metrics_start_s=10", "run.metrics_end_s=80"),
            *("swarm.uavs=8", "swarm.speed_mps=20", "routing.scheme=pipe"),
            "radio.data_rate_mbps=1",
        ],
    )
    assert first.scenario == direct
    # Seed-major tasks: every point's first seed before any second seed.
    assert [t.seed for t in plan.tasks[:16]] == [7] * 16
    assert [t.point_id for t in plan.tasks[:16]] == ids
    assert len({t.key for t in plan.tasks}) == 32


def test_colliding_point_ids_get_a_hash_suffix(tmp_path: Path) -> None:
    body = minimal(
        scenarios=[{"file": str(SMOKE)}, {"file": str(SMOKE), "set": {"radio.ttl_s": 2.0}}]
    )
    plan = load_sweep(write_sweep(tmp_path, body))
    a, b = (p.point_id for p in plan.points)
    assert a != b
    assert a.startswith("smoke-10uav-20mps-pipe-2Mbps-") and len(a) == len(b)


def test_seeds_default_to_the_scenario_run_seed(tmp_path: Path) -> None:
    body = minimal(seeds={"count": 3}, set={"run.seed": 40})
    assert load_sweep(write_sweep(tmp_path, body)).points[0].seeds == (40, 41, 42)
    assert load_sweep(write_sweep(tmp_path, minimal(seeds=[5, 2]))).points[0].seeds == (5, 2)


def test_the_key_is_stable_and_changes_with_seed_override_and_version(tmp_path: Path) -> None:
    scenario = scenario_to_dict(load_scenario(SMOKE))
    key = task_key(scenario, 3, "1.0")
    assert len(key) == 16 and int(key, 16) >= 0
    assert task_key(dict(reversed(list(scenario.items()))), 3, "1.0") == key  # order-free
    assert task_key(scenario, 4, "1.0") != key
    assert task_key(scenario, 3, "1.1") != key
    other = scenario_to_dict(load_scenario(SMOKE, ["radio.ttl_s=2.5"]))
    assert task_key(other, 3, "1.0") != key
    assert seed_keys(canonical_json(scenario), [3, 4], "1.0") == (key, task_key(scenario, 4, "1.0"))
    # Through the sweep file: same file twice, same keys; another version, other keys.
    path = write_sweep(tmp_path, minimal())
    one, two = load_sweep(path), load_sweep(path)
    assert [t.key for t in one.tasks] == [t.key for t in two.tasks]
    assert one.version == project_version()
    bumped = load_sweep(path, version="99.0")
    assert not {t.key for t in one.tasks} & {t.key for t in bumped.tasks}
    overridden = load_sweep(write_sweep(tmp_path, minimal(set={"radio.ttl_s": 2.5}), "o.yaml"))
    assert not {t.key for t in one.tasks} & {t.key for t in overridden.tasks}
    assert one.tasks[0].key == task_key(
        scenario_to_dict(one.points[0].scenario), one.tasks[0].seed, one.version
    )


def test_the_shipped_sweeps_load_and_expand() -> None:
    paper = load_sweep(REPO / "sweeps" / "paper.yaml")
    # 6 target sets x 2 swarm sizes x 2 speeds x 5 schemes x 4 rates, + 4 failure scenarios
    # x 5 schemes x 4 rates; 30 seeds each.
    assert len(paper.points) == 480 + 80
    assert len(paper.tasks) == 560 * 30
    assert {p.targets for p in paper.points} == {"C1", "C2", "C3", "C4", "C5", "C6"}
    assert {p.scheme for p in paper.points} == {"tc-pipe", "pipe", "aodv", "relay", "concov-pipe"}
    assert {(p.scenario.swarm.uavs, p.scenario.swarm.speed_mps) for p in paper.points} == {
        (30, 20.0),
        (30, 40.0),
        (50, 20.0),
        (50, 40.0),
    }
    fractions = {p.scenario.failures.fraction for p in paper.points}
    assert fractions == {0.0, 0.2, 0.3}
    assert all(p.scenario.run.duration_s == 3000.0 for p in paper.points)
    assert all(p.seeds == tuple(range(1, 31)) for p in paper.points)
    quick = load_sweep(REPO / "sweeps" / "paper-quick.yaml")
    assert len(quick.points) == 30 + 10 + 10
    assert len(quick.tasks) == 50
    assert {p.scheme for p in quick.points} == {p.scheme for p in paper.points}
    assert {p.scenario.failures.fraction for p in quick.points} == {0.0, 0.2, 0.3}
    assert {p.rate_mbps for p in quick.points} == {1.0, 2.0, 3.5}
    assert {p.targets for p in quick.points} == {"C3", "C6"}
    assert all(p.scenario.run.duration_s == 1500.0 for p in quick.points)
    assert len({p.point_id for p in paper.points}) == len(paper.points)
    routing = load_sweep(REPO / "sweeps" / "routing-c1-c4.yaml")
    # 2 target sets x 2 swarm sizes x 5 schemes x 3 rates, 5 seeds; the 2 Mbit/s study first.
    assert (len(routing.points), len(routing.tasks)) == (60, 300)
    assert [p.rate_mbps for p in routing.points[:20]] == [2.0] * 20
    assert {p.targets for p in routing.points} == {"C1", "C4"}
    assert {p.scenario.swarm.uavs for p in routing.points} == {30, 50}


def test_the_version_keying_results_is_the_checkout_s_not_a_stale_install_s(
    tmp_path: Path,
) -> None:
    # An editable install's metadata keeps the version it was installed with; the keys must
    # follow pyproject.toml as soon as it is bumped, or a sweep reuses the old engine's runs.
    import tomllib

    pyproject = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
    assert project_version() == pyproject["project"]["version"]
    mine = tmp_path / "mine.toml"
    mine.write_text('[project]\nname = "pipe-swarm-sitl"\nversion = "9.8.7"\n')
    assert version_in_pyproject(mine) == "9.8.7"
    other = tmp_path / "other.toml"
    other.write_text('[project]\nname = "someone-else"\nversion = "1.0"\n')
    dynamic = tmp_path / "dynamic.toml"
    dynamic.write_text('[project]\nname = "pipe-swarm-sitl"\ndynamic = ["version"]\n')
    broken = tmp_path / "broken.toml"
    broken.write_bytes(b"[project\n\xff")
    for path in (other, dynamic, broken, tmp_path / "missing.toml"):
        assert version_in_pyproject(path) is None, path.name


def test_every_shipped_sweep_loads() -> None:
    files = sorted((REPO / "sweeps").glob("*.yaml"))
    assert len(files) >= 3
    for path in files:
        assert load_sweep(path).tasks, path.name


def test_gcs_sweep_refuses_bad_input_with_exit_2_before_anything_runs(tmp_path: Path) -> None:
    bad = write_sweep(tmp_path, minimal(schemes=["olsr"]))
    good = write_sweep(tmp_path, minimal(), "good.yaml")
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine\n")
    cases = [
        ([str(bad), "--out", str(tmp_path / "o1")], "schemes[0]: expected one of"),
        ([str(good), "--out", str(tmp_path / "busy")], "not empty and not a sweep's folder"),
        # --dry-run gives the run's verdict on --out (it told of tasks "done" in a folder
        # the run then refused).
        (
            [str(good), "--out", str(tmp_path / "busy"), "--dry-run"],
            "not empty and not a sweep's folder",
        ),
        ([str(good), "--out", str(tmp_path / "o2"), "--workers", "0"], "--workers: expected"),
        ([str(good), "--out", str(tmp_path / "o3"), "--scheduler", "localhost"], "--scheduler"),
    ]
    for argv, expected in cases:
        proc = subprocess.run(
            [sys.executable, "-m", "gcs.cli", "sweep", *argv],
            capture_output=True,
            text=True,
            cwd=REPO,
            timeout=120,
        )
        assert proc.returncode == 2, proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and expected in lines[0], proc.stderr
    assert not (tmp_path / "o1").exists() and not (tmp_path / "o3").exists()
    dry = subprocess.run(
        [
            *(sys.executable, "-m", "gcs.cli", "sweep", str(good)),
            "--out",
            str(tmp_path / "o4"),
            "--dry-run",
        ],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=120,
    )
    assert dry.returncode == 0, dry.stderr
    assert "1 point(s), 2 task(s), 0 done" in dry.stdout
    assert not (tmp_path / "o4").exists()
