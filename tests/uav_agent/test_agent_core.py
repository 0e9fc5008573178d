"""The agent core and the BS role under a manual clock, wired together by hand."""

from __future__ import annotations

import numpy as np
import pytest

from uav_agent.core.agent import Role, UavAgent
from uav_agent.core.base_station import BaseStation
from uav_agent.core.io import Frame, GoTo, Loiter, Telemetry
from uav_agent.core.params import AgentParams
from uav_agent.mesh.hello import Hello, MaskAnnouncement
from uav_agent.mesh.packet_types import PacketType, peek_type
from uav_agent.mobility.mask import MaskOrientation
from uav_agent.routing.base import RoutingParams


def agent(node: int, **kw: object) -> UavAgent:
    return UavAgent(node, AgentParams(**kw), np.random.default_rng(node))  # type: ignore[arg-type]


def role(a: UavAgent) -> Role:
    return a.role


def fly(
    a: UavAgent, t: float, pos: tuple[float, float], vel: tuple[float, float] = (0, 20)
) -> None:
    a.on_telemetry(t, Telemetry(pos, vel, 300.0, 80.0))


def test_hello_says_what_the_agent_knows() -> None:
    a = agent(3)
    fly(a, 0.0, (3050.0, 450.0))
    t = a.get_timer()
    while not a._frames and t < 5.0:  # first Hello comes within one period
        a.handle_timer(t)
        t = a.get_timer()
    frames = a.frames_to_send()
    hello = Hello.decode(frames[0].data)
    assert frames[0].dest is None
    assert hello.node_id == 3 and hello.position == (3050.0, 450.0)
    assert hello.hop_count is None  # no BS heard yet
    assert hello.energy_pct == 80.0
    assert hello.patch_centre_cell == (30, 4)
    assert hello.patch_array()[2, 2] == 63  # its own cell: just deposited


def test_the_first_control_step_commands_a_goto_aimed_beyond_the_waypoint() -> None:
    a = agent(1)
    fly(a, 0.0, (3000.0, 300.0))
    a.handle_timer(0.0)
    cmds = a.commands()
    assert len(cmds) == 1 and isinstance(cmds[0], GoTo)
    wp, aim = cmds[0].point, cmds[0].aim
    d_wp = np.hypot(wp[0] - 3000.0, wp[1] - 300.0)
    d_aim = np.hypot(aim[0] - 3000.0, aim[1] - 300.0)
    assert d_aim == pytest.approx(d_wp + 500.0)
    assert [r.kind for r in a.records()] == ["waypoint"]


def test_hop_count_comes_from_the_bs_hellos() -> None:
    params = AgentParams()
    bs = BaseStation(params, np.random.default_rng(0))
    a = agent(1)
    fly(a, 0.0, (3000.0, 500.0))
    t = 0.0
    while t < 10.0:
        t = round(t + 0.1, 6)
        if bs.get_timer() <= t:
            bs.handle_timer(t)
        for f in bs.frames_to_send():
            a.on_frame(t, f.data)
        if a.get_timer() <= t:
            a.handle_timer(t)
        for f in a.frames_to_send():
            bs.on_frame(t, f.data)
    assert a.neighbours.hop_count(t) == 1
    assert bs.neighbours.get(1, t) is not None


def test_malformed_frames_are_counted_and_dropped() -> None:
    a = agent(1)
    for blob in (b"", b"\x50", b"garbage" * 10, bytes.fromhex("5003010005") + b"\x00" * 5):
        a.on_frame(1.0, blob)
    assert a.counters["frames_malformed"] == 4
    assert len(a.neighbours) == 0


def test_a_target_is_taken_once() -> None:
    a, b = agent(1), agent(2)
    fly(a, 0.0, (2550.0, 1550.0))
    a.on_target_seen(0.0, 0, (25, 15))
    assert a.role is Role.TARGET
    cmds = a.commands()
    assert isinstance(cmds[-1], Loiter) and cmds[-1].centre == (2550.0, 1550.0)
    assert cmds[-1].radius_m == 100.0
    # b hears a's Hello announcing the target, then sees the same target: it leaves it to a.
    t = 0.0
    while not a._frames:
        t = a.get_timer()
        a.handle_timer(t)
    for f in a.frames_to_send():
        b.on_frame(t, f.data)
    fly(b, t, (2560.0, 1540.0))
    b.on_target_seen(t, 0, (25, 15))
    assert role(b) is Role.SEARCH
    # Once a is no longer heard (expired), the target is free again.
    later = t + 10.0
    b.neighbours.handle_timer(later)
    b.on_target_seen(later, 0, (25, 15))
    assert role(b) is Role.TARGET


def test_whole_map_merge_shares_the_whole_map() -> None:
    a = agent(1, whole_map_merge=True)
    b = agent(2, whole_map_merge=True)
    fly(a, 0.0, (150.0, 150.0))  # far corner: outside b's 5 x 5 patch reach
    fly(b, 0.0, (5850.0, 5850.0))
    t = 0.0
    frames: list[Frame] = []
    # The first Hello may be a triggered one (the plan changed); the map rides only with
    # the periodic Hello.
    while not any(peek_type(f.data) is PacketType.PHEROMONE_MAP for f in frames):
        t = a.get_timer()
        a.handle_timer(t)
        frames += a.frames_to_send()
    kinds = [peek_type(f.data) for f in frames]
    assert kinds.count(PacketType.PHEROMONE_MAP) == 1
    assert kinds[-2:] == [PacketType.HELLO, PacketType.PHEROMONE_MAP]
    for f in frames:
        b.on_frame(t, f.data)
    assert b.pheromone.values[1, 1] > 0.9  # a's cell, known to b from the whole map
    c = agent(3)  # patch-only agent ignores maps
    for f in frames:
        c.on_frame(t, f.data)
    assert c.counters["maps_ignored"] == 1


def test_masks_heard_in_hellos_reach_the_scoring_map_and_lapse_with_the_neighbour() -> None:
    a = agent(4)
    fly(a, 0.0, (3000.0, 1000.0))
    assert a._heard_masks(0.0) is None
    mask = MaskAnnouncement((30, 15), MaskOrientation.EAST_WEST)
    hello = Hello(
        node_id=9,
        send_time_s=0.0,
        position=(3000.0, 1550.0),
        velocity=(0.0, 20.0),
        patch_centre_cell=(30, 15),
        patch=(0,) * 25,
        hop_count=2,
        energy_pct=90.0,
        il=0,
        mask=mask,
    )
    a.on_frame(0.0, hello.encode(), 9)
    grid = a._heard_masks(0.0)
    assert grid is not None
    # 21 x 11 cells (east-west long side) centred on (30, 15): [iy, ix].
    assert grid.sum() == 21 * 11
    assert grid[15, 20] and grid[15, 40] and not grid[15, 41] and grid[10, 30] and not grid[9, 30]
    # The neighbour falls silent: its mask goes with it.
    later = 10.0
    a.handle_timer(later)
    assert a._heard_masks(later) is None


def test_a_relay_loiters_at_its_point_and_resumes_search_when_released() -> None:
    a = agent(5, routing=RoutingParams(scheme="relay"))
    fly(a, 0.0, (3050.0, 950.0))
    a.handle_timer(0.0)
    a.commands()
    point = (3050.0, 950.0)
    a.routing.relay_point = lambda now: point  # type: ignore[method-assign]
    a.handle_timer(1.0)
    cmds = a.commands()
    assert role(a) is Role.RELAY
    assert cmds == [Loiter(point, 100.0, 300.0)]
    a.routing.relay_point = lambda now: None  # type: ignore[method-assign]
    a.handle_timer(2.0)
    assert role(a) is Role.SEARCH
    assert [type(c) for c in a.commands()] == [GoTo]
