"""``gcs report`` on a folder of real engine runs (tiny smoke.yaml seeds), laid out as a sweep.

The runs.csv writer here is the test's (tests/gcs/sweep_folder.py): it follows the contract
from each run's metrics.json, as ``gcs sweep`` does.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gcs.report import REPORT_DIR, make_report
from gcs.report.aggregate import Cell
from gcs.report.markdown import fmt_cell
from gcs.results.stats import summarise
from gcs.simulate import simulate
from tests.gcs.smoke_flow import FLOW as TINY
from tests.gcs.smoke_flow import SMOKE
from tests.gcs.sweep_folder import RunRow, write_sweep
from uav_agent.config import load_scenario

POINTS = [("pipe", 1.0, 0.0), ("pipe", 2.0, 0.0), ("aodv", 2.0, 0.0), ("pipe", 2.0, 0.5)]
SEEDS = (1, 2)


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    work = tmp_path_factory.mktemp("engine")
    rows = []
    for scheme, rate, fraction in POINTS:
        overrides = [
            *TINY,
            f"routing.scheme={scheme}",
            f"radio.data_rate_mbps={rate}",
            f"failures.fraction={fraction}",
        ]
        scenario = load_scenario(SMOKE, overrides)
        for seed in SEEDS:
            out = work / "runs-made" / f"{scheme}-{rate:g}-{fraction:g}-{seed}"
            outcome = simulate(scenario, [seed], out, jobs=1, show_progress=False)
            doc = json.loads((out / "metrics.json").read_text())
            rows.append(
                RunRow(
                    scheme=scheme,
                    rate_mbps=rate,
                    seed=seed,
                    metrics=dict(sorted(doc["seeds"][0]["scalars"].items())),
                    targets="",  # explicit positions: no named set
                    scenario=scenario.name,
                    uavs=scenario.swarm.uavs,
                    speed_mps=scenario.swarm.speed_mps,
                    failure_fraction=fraction,
                    status=outcome.status.value,
                    run_dir=out,
                )
            )
    return write_sweep(work / "sweep", rows, sweep="smoke-tiny")


def metric_values(root: Path, scheme: str, rate: float, fraction: float, name: str) -> list[float]:
    out = []
    for seed in SEEDS:
        path = root.parent / "runs-made" / f"{scheme}-{rate:g}-{fraction:g}-{seed}" / "metrics.json"
        value = json.loads(path.read_text())["seeds"][0]["scalars"][name]
        out.append(float("nan") if value is None else float(value))
    return out


def expected_cell(values: list[float]) -> str:
    s = summarise(values)
    n = sum(1 for v in values if v == v)
    return fmt_cell(Cell(s["mean"], s["ci95"], n))


def test_report_of_real_engine_runs(sweep_dir: Path) -> None:
    text = make_report(sweep_dir).read_text()
    names = {p.name for p in (sweep_dir / REPORT_DIR).glob("*.png")}
    settings = ("smoke-6uav-20mps-fail0", "smoke-6uav-20mps-fail50")
    kinds = ("pdr_vs_rate", "routing_bars", "coverage_time", "coverage_bars")
    assert names == {f"{k}-{s}.png" for k in kinds for s in settings} | {
        "failure-smoke-6uav-20mps-2Mbps.png"
    }
    assert "# Sweep report: smoke-tiny" in text
    assert "- runs: 8 planned (4 points), 8 with a result (ok 8), 0 without" in text
    section = text.split("### PDR, smoke, 6 UAVs at 20 m/s\n", 1)[1].split("\n### ", 1)[0]
    pipe = [expected_cell(metric_values(sweep_dir, "pipe", r, 0.0, "pdr")) for r in (1.0, 2.0)]
    assert f"| pipe | {pipe[0]} | {pipe[1]} |" in section
    aodv = expected_cell(metric_values(sweep_dir, "aodv", 2.0, 0.0, "pdr"))
    assert f"| aodv | – | {aodv} |" in section
    assert "(n 2)" in pipe[1]  # the target was found and a flow measured in both seeds
    cov = text.split("### Cv and F, smoke, 6 UAVs at 20 m/s, 50 % failing\n", 1)[1]
    cv = expected_cell(metric_values(sweep_dir, "pipe", 2.0, 0.5, "coverage"))
    assert f"| pipe | 2 | {cv} |" in cov.split("\n### ", 1)[0]
    curves = text.split("### Coverage against time, smoke, 6 UAVs at 20 m/s\n", 1)[1]
    assert "| pipe | 4 |" in curves.split("\n### ", 1)[0]  # two rates x two seeds
    assert "Inputs left out" not in text
