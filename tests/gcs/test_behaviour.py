"""Behaviour the paper relies on, measured in the engine: these can fail if mobility is wrong.

20 UAVs for 2000 s, seeds 1 and 2 (each run takes a few seconds); metrics over the whole run.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
import pytest

from gcs.engine import SwarmEngine
from gcs.metrics import SeedMetrics
from uav_agent.config import load_scenario

DEFAULTS = Path(__file__).resolve().parents[2] / "scenarios" / "defaults.yaml"
SEEDS = (1, 2)


@cache
def run(seed: int, *overrides: str) -> SeedMetrics:
    scenario = load_scenario(
        DEFAULTS,
        [
            "swarm.uavs=20",
            "run.duration_s=2000",
            "run.metrics_start_s=0",
            "run.metrics_end_s=2000",
            "targets.set=null",
            "targets.positions_m=[]",
            "routing.scheme=aodv",
            *overrides,
        ],
    )
    return SwarmEngine(scenario, seed).run().metrics


def coverage_at(m: SeedMetrics, t: float) -> float:
    times, percent = m.coverage_curve
    return float(np.interp(t, times, percent))


@pytest.mark.parametrize("seed", SEEDS)
def test_bscap_covers_more_than_random_waypoint_by_2000_s(seed: int) -> None:
    # BS-CAP as the paper ran it: the published (oracle) connectivity rule.
    bscap = coverage_at(run(seed, "mobility.connectivity=oracle"), 2000.0)
    rwp = coverage_at(run(seed, "mobility.model=random-waypoint"), 2000.0)
    assert bscap > rwp + 5.0, (bscap, rwp)


@pytest.mark.parametrize("seed", SEEDS)
def test_beta_1_5_keeps_uavs_connected_to_the_bs_longer_than_beta_0_5(seed: int) -> None:
    high = run(seed).scalars["bs_connected"]
    low = run(seed, "mobility.beta=0.5").scalars["bs_connected"]
    assert high > low, (high, low)
    # The degree follows the same way: beta = 1.5 values neighbours more.
    assert run(seed).scalars["node_degree"] > run(seed, "mobility.beta=0.5").scalars["node_degree"]


@pytest.mark.parametrize("seed", SEEDS)
def test_the_distributed_rule_keeps_more_uavs_connected_than_the_one_hop_rule(seed: int) -> None:
    # The distributed rule (the default) rebuilds the published rule's graph of next
    # waypoints from the Hellos' planned routes; the one-hop rule of the earlier spec counts a
    # candidate only next to a neighbour's plan that has a route now.
    distributed = run(seed).scalars["bs_connected"]
    one_hop = run(seed, "mobility.connectivity=one-hop").scalars["bs_connected"]
    assert distributed > one_hop, (distributed, one_hop)


def test_the_oracle_connectivity_rule_keeps_more_uavs_connected_than_the_one_hop_rule() -> None:
    # The published BS-CAP code checks a global graph of everyone's next waypoints: the
    # upper reference of the rules.
    one_hop = run(1, "mobility.connectivity=one-hop").scalars["bs_connected"]
    oracle = run(1, "mobility.connectivity=oracle").scalars["bs_connected"]
    assert oracle > one_hop + 10.0, (oracle, one_hop)
