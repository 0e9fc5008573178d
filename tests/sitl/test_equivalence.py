"""Lockstep SITL against the in-process engine: the same scenario and seeds agree within
their confidence intervals (they cannot be identical: docs/sitl.md says why)."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.sitl.equivalence import compare, markdown
from uav_agent.config import load_scenario

pytestmark = pytest.mark.timeout(900)


def test_sitl_and_engine_agree_within_their_confidence_intervals(tmp_path: Path) -> None:
    # The smoke scenario (10 UAVs, one target) cut to 300 s to keep CI short; three seeds.
    scenario = load_scenario(
        "scenarios/smoke.yaml",
        ["run.duration_s=300", "run.metrics_start_s=100", "run.metrics_end_s=300"],
    )
    metrics = ("coverage", "fairness", "node_degree", "bs_connected", "components")
    rows = compare(scenario, [1, 2, 3], tmp_path, metrics)
    print(markdown(rows))
    for row in rows:
        assert row.agree, f"{row.metric}: engine {row.engine} vs SITL {row.sitl}"
    # And the two are not trivially equal because nothing ran: coverage grew in both.
    assert all(v > 5.0 for r in rows if r.metric == "coverage" for v in r.sitl["per_seed"])
