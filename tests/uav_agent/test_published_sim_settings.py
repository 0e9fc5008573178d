"""The settings of BS-CAP's published simulator that the paper's scenarios use (docs/bscap.md):
the away push, replanning from the position a step ahead, the oracle's global degree, and the
wide whole-map share. Hand-worked geometry; the wire vectors are pinned."""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uav_agent.config import load_scenario
from uav_agent.core.frames import map_share, merge_heard, read_frame
from uav_agent.core.params import agent_params_from_scenario
from uav_agent.mesh.packet_types import WireFormatError
from uav_agent.mesh.pheromone_map import PheromoneMapShare, WidePheromoneMapShare
from uav_agent.mobility.bscap import BscapParams
from uav_agent.mobility.collision import AvoidanceParams, avoidance_waypoint
from uav_agent.mobility.connectivity import oracle_degree_and_bs_connected, weighted_degree
from uav_agent.mobility.grid import Grid
from uav_agent.mobility.pheromone import PheromoneMap
from uav_agent.mobility.records import NeighbourView, OracleView, OwnState, waypoint_reached

REPO_SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"

WIDE16 = WidePheromoneMapShare(7, 1.5, 16, np.array([[65535, 0, 1], [2, 32768, 5]], np.uint16))
WIDE16_HEX = "50030b00150007000005dc030210ffff00000001000280000005"
WIDE8 = WidePheromoneMapShare(7, 1.5, 8, np.array([[255, 0, 1], [2, 128, 5]], np.uint16))
WIDE8_HEX = "50030b000f0007000005dc030208ff0001028005"


def _nb(node: int, position: tuple[float, float]) -> NeighbourView:
    return NeighbourView(node, position, (0.0, 0.0), 0.0, None, 1)


# --- avoidance push ---------------------------------------------------------------------


def test_away_push_follows_the_whole_away_vector() -> None:
    # Own at (3000, 3000) flying north at 20 m/s: predicted (3000, 3020). A still neighbour
    # at (3100, 3020) is 100 m east of that: away = west. Waypoint: 60 m west + 60 m north.
    own = OwnState(0, (3000.0, 3000.0), 0.0, 20.0)
    away = avoidance_waypoint(0.0, own, [_nb(1, (3100.0, 3020.0))], AvoidanceParams(push_away=True))
    side = avoidance_waypoint(0.0, own, [_nb(1, (3100.0, 3020.0))], AvoidanceParams())
    assert away is not None and away.waypoint == pytest.approx((2940.0, 3060.0))
    # Abeam the two agree; from behind they differ: a neighbour 100 m behind pushes forward.
    assert side is not None and side.waypoint == pytest.approx((2940.0, 3060.0))
    behind = avoidance_waypoint(
        0.0, own, [_nb(2, (3000.0, 2920.0))], AvoidanceParams(push_away=True)
    )
    assert behind is not None and behind.waypoint == pytest.approx((3000.0, 3120.0))


def test_head_on_away_push_cancels_onto_the_uav() -> None:
    # The authors' push head-on: away (south) + forward (north) = the UAV's own position.
    own = OwnState(0, (3000.0, 3000.0), 0.0, 20.0)
    a = avoidance_waypoint(0.0, own, [_nb(1, (3000.0, 3200.0))], AvoidanceParams(push_away=True))
    assert a is not None and a.waypoint == pytest.approx((3000.0, 3000.0))


# --- replanning a step ahead ------------------------------------------------------------


def test_lookahead_counts_a_waypoint_reached_one_step_early() -> None:
    # 65 m short of the waypoint at 20 m/s: not within 50 m now, but 45 m after 1 s.
    own = OwnState(0, (3000.0, 3000.0), 0.0, 20.0)
    wp = (3000.0, 3065.0)
    assert not waypoint_reached(own, wp, 50.0, 250.0)
    assert waypoint_reached(own, wp, 50.0, 250.0, lookahead_s=1.0)
    assert not waypoint_reached(own, (3000.0, 3075.0), 50.0, 250.0, lookahead_s=1.0)


# --- the oracle's degree ------------------------------------------------------------------


def test_oracle_degree_counts_every_next_waypoint_and_the_bs() -> None:
    bs = (3000.0, 200.0)
    view = OracleView({0: (0.0, 0.0), 1: (3000.0, 700.0), 2: (3000.0, 1900.0)})
    cand = [(3000.0, 1000.0)]
    # Node 1 at 300 m: weight 1. Node 2 at 900 m: 2.5 (1 - 0.9) = 0.25. The BS at 800 m:
    # 2.5 (1 - 0.8) = 0.5. The deciding UAV's own entry (node 0) is left out.
    deg, connected = oracle_degree_and_bs_connected(cand, 0, view, bs, 1000.0)
    assert connected == [True]
    assert deg == pytest.approx([1.75])
    assert weighted_degree(cand, [(3000.0, 700.0), (3000.0, 1900.0)], 1000.0)[0] == pytest.approx(
        1.25
    )


# --- the wide map share -------------------------------------------------------------------


def test_wide_share_pinned_vectors_and_round_trip() -> None:
    assert WIDE16.encode().hex() == WIDE16_HEX
    assert WIDE8.encode().hex() == WIDE8_HEX
    for share, hex_ in ((WIDE16, WIDE16_HEX), (WIDE8, WIDE8_HEX)):
        back = WidePheromoneMapShare.decode(bytes.fromhex(hex_))
        assert back.node_id == 7 and back.send_time_s == 1.5 and back.bits == share.bits
        assert np.array_equal(back.codes, share.codes)
    full = WidePheromoneMapShare(3, 12.25, 16, np.arange(3600, dtype=np.uint16).reshape(60, 60))
    assert len(full.encode()) == 5 + 9 + 7200


@pytest.mark.parametrize(
    ("bits", "codes", "field"),
    [(12, np.zeros((1, 1), np.uint16), "bits"), (8, np.full((1, 1), 256, np.uint16), "codes")],
)
def test_unencodable_wide_shares_are_refused(bits: int, codes: np.ndarray, field: str) -> None:
    with pytest.raises(WireFormatError, match=rf"WidePheromoneMapShare\.{field}"):
        WidePheromoneMapShare(1, 0.0, bits, codes).encode()


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=48))
def test_random_wide_bytes_only_raise_wire_format_error(data: bytes) -> None:
    for blob in (data, bytes.fromhex("50030b") + data):
        try:
            share = WidePheromoneMapShare.decode(blob)
        except WireFormatError:
            continue
        assert share.encode() == blob


def test_a_16_bit_share_keeps_what_6_bits_floor_away() -> None:
    grid = Grid()
    sender = PheromoneMap(grid)
    start = np.zeros((grid.ny, grid.nx))
    start[10, 10] = 0.01  # a cell visited about 13 minutes ago: under 1/63
    start[20, 20] = 0.5
    sender.merge_map(start)
    for bits, kept in ((6, 0.0), (16, math.floor(0.01 * 65535) / 65535)):
        frame = map_share(4, 2.0, sender, bits)
        packet = read_frame(frame, Counter(), "test")
        assert isinstance(packet, PheromoneMapShare if bits == 6 else WidePheromoneMapShare)
        receiver = PheromoneMap(grid)
        merge_heard(receiver, packet, True, Counter())
        assert receiver.values[10, 10] == pytest.approx(kept, abs=1e-12)
        assert receiver.values[20, 20] <= 0.5 and receiver.values[20, 20] > 0.49


def test_the_paper_scenarios_use_the_published_settings() -> None:
    for name in ("c1", "c4", "c6"):
        p = agent_params_from_scenario(load_scenario(REPO_SCENARIOS / f"{name}.yaml"))
        assert p.whole_map_merge and p.map_share_bits == 16
        m = p.mobility_params
        assert isinstance(m, BscapParams)
        assert m.oracle_connectivity and m.avoidance_push_away
        assert m.acceptance_lookahead_s == 1.0
    d = agent_params_from_scenario(load_scenario(REPO_SCENARIOS / "defaults.yaml"))
    assert not d.whole_map_merge and d.map_share_bits == 6
    assert (
        not d.mobility_params.avoidance_push_away and d.mobility_params.acceptance_lookahead_s == 0
    )


def test_map_share_bits_other_than_6_8_16_are_refused(tmp_path: object) -> None:
    with pytest.raises(Exception, match=r"mobility\.map_share_bits"):
        load_scenario(REPO_SCENARIOS / "c1.yaml", ["mobility.map_share_bits=12"])


def test_airframe_knobs_reach_the_engines_airframe() -> None:
    from gcs.engine.world import airframe_params

    default = airframe_params(load_scenario(REPO_SCENARIOS / "defaults.yaml"))
    assert default.roll_rate_deg_s == 90.0 and default.l1_period == 17.0  # ArduPlane's
    for name in ("c1", "c2", "c3", "c4", "c5", "c6", "c1-50uav-40ms", "c4-fail30"):
        paper = airframe_params(load_scenario(REPO_SCENARIOS / f"{name}.yaml"))
        # A small fixed wing's tuning: the roll and bank of the ArduPlane class, tighter L1.
        assert (paper.roll_rate_deg_s, paper.max_bank_deg, paper.l1_period) == (90.0, 60.0, 12.0)
    point_mass = airframe_params(
        load_scenario(
            REPO_SCENARIOS / "c1.yaml",
            ["swarm.roll_rate_deg_s=100000", "swarm.l1_period_s=8", "swarm.max_bank_deg=80"],
        )
    )
    assert point_mass.roll_rate_deg_s == 100000.0 and point_mass.l1_period == 8.0
    assert point_mass.max_bank_deg == 80.0
