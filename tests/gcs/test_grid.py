"""``gcs grid``: planning, the grid files, stopping early, and the command end to end."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from gcs.grid import (
    GRID_CSV,
    GRID_JSON,
    PDR_VS_RATE_PNG,
    RB_RU_BARS_PNG,
    GridPoint,
    grid_csv,
    parse_rates,
    parse_schemes,
    plan_grid,
    point_dir_name,
    run_grid,
)
from gcs.results import write_results
from tests.gcs.test_writer import TINY_SCENARIO, run_seed
from uav_agent.config import Scenario, ScenarioError

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
GCS = [sys.executable, "-m", "gcs.cli"]
TINY_RUN = [
    "--set", "swarm.uavs=4",
    "--set", "run.duration_s=60",
    "--set", "run.metrics_start_s=0",
    "--set", "run.metrics_end_s=60",
]  # fmt: skip
CSV_HEADER = [
    "scheme", "rate_mbps",
    "pdr_mean", "pdr_ci95", "route_breaks_mean", "route_breaks_ci95",
    "route_up_time_mean", "route_up_time_ci95", "route_length_mean", "route_length_ci95",
    "coverage_mean", "coverage_ci95", "fairness_mean", "fairness_ci95",
    "delay_mean_mean", "delay_mean_ci95", "control_overhead_mean", "control_overhead_ci95",
]  # fmt: skip


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*GCS, *args], capture_output=True, text=True, timeout=300, check=False)


# --- names and planning -----------------------------------------------------------------


def test_point_folder_names() -> None:
    assert point_dir_name("tc-pipe", 3.5) == "tc-pipe-3.5Mbps"
    assert point_dir_name("aodv", 1.0) == "aodv-1Mbps"
    assert point_dir_name("pipe", 0.25) == "pipe-0.25Mbps"


def test_parse_schemes_and_rates() -> None:
    assert parse_schemes("tc-pipe, pipe,aodv") == ["tc-pipe", "pipe", "aodv"]
    assert parse_rates("1,2,3.5") == [1.0, 2.0, 3.5]
    for bad in ("pipe,,aodv", "pipe,pipe"):
        with pytest.raises(ValueError, match="--schemes"):
            parse_schemes(bad)
    for bad in ("1,fast", "1,1.0", "nan"):
        with pytest.raises(ValueError, match="--rates"):
            parse_rates(bad)


def test_plan_grid_sets_scheme_and_rate_on_top_of_overrides() -> None:
    points = plan_grid(
        SCENARIOS / "smoke.yaml",
        ["tc-pipe", "aodv"],
        [1.0, 3.5],
        ["swarm.uavs=4", "radio.data_rate_mbps=2", "routing.scheme=pipe"],
    )
    assert [(p.scheme, p.rate_mbps, p.dir_name) for p in points] == [
        ("tc-pipe", 1.0, "tc-pipe-1Mbps"),
        ("tc-pipe", 3.5, "tc-pipe-3.5Mbps"),
        ("aodv", 1.0, "aodv-1Mbps"),
        ("aodv", 3.5, "aodv-3.5Mbps"),
    ]
    for p in points:
        assert p.scenario.swarm.uavs == 4
        assert p.scenario.routing.scheme.value == p.scheme
        assert p.scenario.radio.data_rate_mbps == p.rate_mbps


def test_plan_grid_refuses_a_bad_scheme() -> None:
    with pytest.raises(ScenarioError, match=r"routing\.scheme"):
        plan_grid(SCENARIOS / "smoke.yaml", ["pipe", "carrier-pigeon"], [1.0])


# --- the grid files, with a stand-in for simulate ----------------------------------------


@dataclass(frozen=True)
class FakeOutcome:
    partial: bool


class FakeSimulate:
    """Writes a real results folder whose PDR depends on the point; may stop early."""

    def __init__(self, stop_at: int | None = None, interrupt_at: int | None = None) -> None:
        self.calls: list[tuple[str, float, list[int]]] = []
        self.stop_at = stop_at
        self.interrupt_at = interrupt_at

    def __call__(
        self, scenario: Scenario, seeds: Sequence[int], out_dir: Path, *, jobs: Any,
        show_progress: bool,
    ) -> FakeOutcome:  # fmt: skip
        k = len(self.calls)
        self.calls.append((scenario.routing.scheme.value, scenario.radio.data_rate_mbps, [*seeds]))
        if k == self.interrupt_at:
            raise KeyboardInterrupt
        partial = k == self.stop_at
        base = 100.0 - 10.0 * scenario.radio.data_rate_mbps
        metrics = [
            run_seed(s).with_scalars({"pdr": base + 2.0 * i, "route_breaks": float(k)})
            for i, s in enumerate(seeds)
        ]
        write_results(out_dir, scenario=TINY_SCENARIO, seeds=metrics, partial=partial)
        return FakeOutcome(partial)


def fake_points(schemes: Sequence[str], rates: Sequence[float]) -> list[GridPoint]:
    return plan_grid(SCENARIOS / "smoke.yaml", schemes, rates)


def test_grid_files_from_every_point(tmp_path: Path) -> None:
    fake = FakeSimulate()
    outcome = run_grid(
        fake_points(["pipe", "aodv"], [1.0, 2.0]), [1, 2], tmp_path, simulate_fn=fake
    )
    assert fake.calls == [
        ("pipe", 1.0, [1, 2]), ("pipe", 2.0, [1, 2]), ("aodv", 1.0, [1, 2]), ("aodv", 2.0, [1, 2])
    ]  # fmt: skip
    assert outcome.partial is False
    names = {p.name for p in tmp_path.iterdir()}
    assert names == {
        "pipe-1Mbps", "pipe-2Mbps", "aodv-1Mbps", "aodv-2Mbps",
        GRID_JSON, GRID_CSV, PDR_VS_RATE_PNG, RB_RU_BARS_PNG,
    }  # fmt: skip
    doc = json.loads((tmp_path / GRID_JSON).read_text())
    assert set(doc) == {
        "format_version",
        "partial",
        "status",
        "reasons",
        "scenario",
        "seeds",
        "points",
    }
    assert (doc["format_version"], doc["partial"], doc["seeds"]) == (1, False, [1, 2])
    first = doc["points"][0]
    assert set(first) == {"scheme", "rate_mbps", "dir", "partial", "status", "reasons", "summary"}
    assert (first["scheme"], first["rate_mbps"], first["dir"]) == ("pipe", 1.0, "pipe-1Mbps")
    # PDR 90 and 92 over seeds 1, 2: mean 91, ci95 = 12.706 * sqrt(2) / sqrt(2).
    assert first["summary"]["pdr"]["mean"] == pytest.approx(91.0)
    assert first["summary"]["pdr"]["ci95"] == pytest.approx(12.706)
    assert first["summary"]["pdr"]["per_seed"] == [90.0, 92.0]
    point_doc = json.loads((tmp_path / "pipe-1Mbps" / "metrics.json").read_text())
    assert first["summary"]["coverage"] == point_doc["summary"]["coverage"]
    with (tmp_path / GRID_CSV).open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == CSV_HEADER
    assert [(r["scheme"], r["rate_mbps"], r["pdr_mean"]) for r in rows] == [
        ("pipe", "1.0", "91.0"), ("pipe", "2.0", "81.0"), ("aodv", "1.0", "91.0"),
        ("aodv", "2.0", "81.0"),
    ]  # fmt: skip
    assert rows[3]["route_breaks_mean"] == "3.0" and rows[3]["route_breaks_ci95"] == "0.0"
    assert rows[0]["delay_mean_mean"] == ""  # a metric the points do not have
    for png in (PDR_VS_RATE_PNG, RB_RU_BARS_PNG):
        assert (tmp_path / png).read_bytes().startswith(b"\x89PNG")


def test_a_point_that_stops_early_ends_the_grid(tmp_path: Path) -> None:
    fake = FakeSimulate(stop_at=1)
    outcome = run_grid(fake_points(["pipe"], [1.0, 2.0, 3.0]), [1], tmp_path, simulate_fn=fake)
    assert len(fake.calls) == 2 and outcome.partial
    doc = json.loads((tmp_path / GRID_JSON).read_text())
    assert doc["partial"] is True
    assert [(p["dir"], p["partial"]) for p in doc["points"]] == [
        ("pipe-1Mbps", False), ("pipe-2Mbps", True)
    ]  # fmt: skip
    assert not (tmp_path / "pipe-3Mbps").exists()


def test_ctrl_c_outside_simulate_keeps_the_finished_points(tmp_path: Path) -> None:
    fake = FakeSimulate(interrupt_at=1)
    outcome = run_grid(fake_points(["pipe", "aodv"], [1.0]), [1], tmp_path, simulate_fn=fake)
    assert outcome.partial and [p["dir"] for p in outcome.points] == ["pipe-1Mbps"]
    assert json.loads((tmp_path / GRID_JSON).read_text())["partial"] is True


def test_grid_csv_blank_for_null() -> None:
    points = [{"scheme": "aodv", "rate_mbps": 2.5,
               "summary": {"pdr": {"mean": None, "ci95": None, "per_seed": [None]}}}]  # fmt: skip
    assert grid_csv(points).splitlines()[1] == "aodv,2.5" + "," * 16


# --- the command ------------------------------------------------------------------------


def test_help_explains_the_grid() -> None:
    out = run("grid", "--help")
    assert out.returncode == 0
    words = ["--schemes", "--rates", "--seeds", "--out", "--set", "grid.json", "grid.csv"]
    words += ["pdr_vs_rate.png", "rb_ru_bars.png", "<scheme>-<rate>Mbps", "examples"]
    for word in words:
        assert word in out.stdout, word


def test_a_bad_scheme_exits_2_before_running(tmp_path: Path) -> None:
    out = run(
        "grid", str(SCENARIOS / "smoke.yaml"), "--schemes", "pipe,warp-drive", "--rates", "1",
        "--out", str(tmp_path / "g"),
    )  # fmt: skip
    assert out.returncode == 2
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "routing.scheme" in lines[0] and "warp-drive" in lines[0]
    assert not (tmp_path / "g").exists()


def test_bad_rates_exit_2(tmp_path: Path) -> None:
    out = run("grid", str(SCENARIOS / "smoke.yaml"), "--schemes", "pipe", "--rates", "1,x",
              "--out", str(tmp_path / "g"))  # fmt: skip
    assert out.returncode == 2 and "--rates" in out.stderr
    assert not (tmp_path / "g").exists()


def test_grid_end_to_end_on_a_tiny_scenario(tmp_path: Path) -> None:
    out_dir = tmp_path / "g"
    out = run(
        "grid", str(SCENARIOS / "smoke.yaml"), "--schemes", "pipe,aodv", "--rates", "2",
        "--seeds", "1", "--quiet", "--out", str(out_dir), *TINY_RUN,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert str(out_dir) in out.stdout
    assert {p.name for p in out_dir.iterdir()} == {
        "pipe-2Mbps", "aodv-2Mbps", GRID_JSON, GRID_CSV, PDR_VS_RATE_PNG, RB_RU_BARS_PNG
    }  # fmt: skip
    for point in ("pipe-2Mbps", "aodv-2Mbps"):
        assert (out_dir / point / "metrics.json").is_file()
        assert "data_rate_mbps: 2.0" in (out_dir / point / "scenario.yaml").read_text()
    doc = json.loads((out_dir / GRID_JSON).read_text())
    assert doc["format_version"] == 1 and doc["partial"] is False and doc["seeds"] == [1]
    assert [(p["scheme"], p["rate_mbps"], p["dir"]) for p in doc["points"]] == [
        ("pipe", 2.0, "pipe-2Mbps"), ("aodv", 2.0, "aodv-2Mbps")
    ]  # fmt: skip
    for p in doc["points"]:
        assert set(p["summary"]["coverage"]) == {"mean", "ci95", "per_seed"}
        assert len(p["summary"]["coverage"]["per_seed"]) == 1
    with (out_dir / GRID_CSV).open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == CSV_HEADER
    assert [(r["scheme"], r["rate_mbps"]) for r in rows] == [("pipe", "2.0"), ("aodv", "2.0")]
    assert all(r["coverage_mean"] != "" for r in rows)
