"""TC-Pipe (Algorithm 1): a route node with <= Th other neighbours announces a mask centred
on its cell, perpendicular to its upstream -> downstream vector; it retracts the mask when
more neighbours arrive."""

from __future__ import annotations

import pytest

from tests.uav_agent.routing_net import RoutingNet
from tests.uav_agent.test_routing_aodv import T0
from uav_agent.mesh.hello import MaskAnnouncement
from uav_agent.mobility.mask import MaskOrientation

PARKED = {3: (500.0, 5000.0), 4: (700.0, 5000.0), 5: (900.0, 5000.0)}


@pytest.mark.parametrize(
    ("chain", "cell", "orientation", "extra"),
    [
        # S(1) - A(2) - BS, north to south: the mask's long side runs east-west.
        (
            {1: (3000.0, 1600.0), 2: (3000.0, 900.0)},
            (30, 9),
            MaskOrientation.EAST_WEST,
            [(3600.0, 900.0), (3900.0, 900.0), (3300.0, 1100.0)],
        ),
        # S(1) - A(2) - BS, west to east: long side north-south.
        (
            {1: (1600.0, 200.0), 2: (2300.0, 200.0)},
            (23, 2),
            MaskOrientation.NORTH_SOUTH,
            [(2300.0, 800.0), (2300.0, 1100.0), (2100.0, 500.0)],
        ),
    ],
)
def test_mask_on_with_few_neighbours_off_with_more(
    chain: dict[int, tuple[float, float]],
    cell: tuple[int, int],
    orientation: MaskOrientation,
    extra: list[tuple[float, float]],
) -> None:
    net = RoutingNet("tc-pipe", {**chain, **PARKED})
    net.run_until(T0)
    net.start_flow(1)
    net.run_until(6.5)
    # A took the route when the RouteSetup passed it (T0 + 0.505): its only neighbours are
    # its upstream (S) and downstream (BS) nodes, 0 <= Th = 2 others: mask on at once.
    want = MaskAnnouncement(cell, orientation)
    assert net.routing[2].mask(net.now) == want
    assert net.hellos[2].mask == want  # announced in its Hello of 6 s
    (on,) = net.records_of("mask_on", node=2)
    assert on.time_s == pytest.approx(T0 + 0.505)
    assert on.details == {"flow": 1, "cell": list(cell), "orientation": orientation.name.lower()}
    # Two more neighbours (heard from the Hello of 12 s): 2 <= Th, the mask stays.
    net.move(3, 10.1, position=extra[0])
    net.move(4, 10.1, position=extra[1])
    net.run_until(19.0)
    assert net.routing[2].mask(net.now) == want
    assert not net.records_of("mask_off", node=2)
    # A third (heard at 22 s): 3 > Th; A's next check (its tick, every 2 s from 5.005 s)
    # at 23.005 s retracts the mask.
    net.move(5, 20.1, position=extra[2])
    net.run_until(23.0)
    assert net.routing[2].mask(net.now) == want
    net.run_until(23.01)
    assert net.routing[2].mask(net.now) is None
    (off,) = net.records_of("mask_off", node=2)
    assert off.time_s == pytest.approx(23.005) and off.details == on.details
    net.run_until(24.5)
    assert net.hellos[2].mask is None


def test_source_masks_with_its_own_position_upstream_and_the_bs_never() -> None:
    net = RoutingNet("tc-pipe", {1: (3000.0, 1600.0), 2: (3000.0, 900.0), **PARKED})
    net.run_until(T0)
    net.start_flow(1)
    net.run_until(6.5)
    # S: downstream A due south, no upstream (own position): east-west, S's cell.
    assert net.routing[1].mask(net.now) == MaskAnnouncement((30, 16), MaskOrientation.EAST_WEST)
    assert net.routing[0].mask(net.now) is None
    assert not net.records_of("mask_on", node=0)
    # Pipe (without TC) never masks.
    plain = RoutingNet("pipe", {1: (3000.0, 1600.0), 2: (3000.0, 900.0)})
    plain.run_until(T0)
    plain.start_flow(1)
    plain.run_until(6.5)
    assert plain.routing[2].mask(plain.now) is None
    assert not plain.records_of("mask_on")


def test_mask_retracted_when_the_node_leaves_the_route() -> None:
    net = RoutingNet("tc-pipe", {1: (3000.0, 1600.0), 2: (3000.0, 900.0), **PARKED})
    net.run_until(T0)
    net.start_flow(1)
    net.run_until(8.0)
    assert net.routing[2].mask(net.now) is not None
    net.kill(1, 8.1)  # the source dies: A hears no more data and its entry lapses
    net.run_until(30.0)
    assert net.routing[2].mask(net.now) is None
    (off,) = net.records_of("mask_off", node=2)
    # The last data reached the BS at 8.0 s: the BS's entry lapses at 18.0 s, so its last
    # Notify_Source left at 17.006 s and refreshed A (control traffic of the flow) at
    # 17.007 s: A's entry lapses 10 s later, and the mask goes with it.
    assert off.time_s == pytest.approx(17.007 + net.params.route_timeout_s)
