"""Property tests: random (valid) control packets, link breaks, data and timer calls fed to
a node of every scheme never raise, keep its timer exact (never behind ``now`` once due
timers ran), and every output is a decodable frame or a JSON-able record of a known kind."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.uav_agent.routing_net import RoutingNet, decode_control, timer_checked
from tests.uav_agent.test_routing_aodv import DIAMOND, T0
from uav_agent.mesh.routing_packets import (
    ControlPacket,
    NotifySource,
    PipeLink,
    PipeNode,
    Rerr,
    RouteSetup,
    Rrep,
    Rreq,
    Unreachable,
)
from uav_agent.routing.registry import ROUTING_SCHEMES

KINDS = {
    "discovery",
    "rrep_choice",
    "route_up",
    "route_switch",
    "route_break",
    "discovery_failed",
    "rediscovery",
    "mask_on",
    "mask_off",
    "relay_on",
    "relay_off",
    "pipe",
}

ids = st.one_of(st.integers(0, 6), st.integers(0, 0xFFFF))
u32 = st.integers(0, 0xFFFFFFFF)
small_u32 = st.one_of(st.integers(0, 5), u32)
u8 = st.integers(0, 255)
pos = st.tuples(st.floats(-1000.0, 7000.0), st.floats(-1000.0, 7000.0))
energy = st.floats(0.0, 100.0)
lifetime = st.floats(0.0, 6553.5)
path = st.lists(st.integers(0, 6), max_size=6).map(tuple)
times = st.floats(0.0, 4000.0)

rreqs = st.builds(
    Rreq, ids, small_u32, st.integers(0, 2), u8, pos, st.integers(0, 0xFFFF), lifetime, energy, path
)
rreps = st.builds(
    Rrep, ids, small_u32, st.integers(0, 2), u8, st.integers(0, 0xFFFF), lifetime, energy, path
)
rerrs = st.builds(
    Rerr,
    ids,
    st.lists(st.builds(Unreachable, ids, u32), max_size=4).map(tuple),
)
notifies = st.builds(
    NotifySource,
    st.integers(0, 2),
    ids,
    times,
    path,
    st.lists(st.builds(PipeNode, ids, energy, u8), max_size=8).map(tuple),
    st.lists(st.builds(PipeLink, ids, ids, lifetime), max_size=8).map(tuple),
)
setups = st.builds(RouteSetup, ids, ids, small_u32, path)


@st.composite
def routes(draw: st.DrawFn) -> tuple[int, ...]:
    """A well-formed route of the diamond's ids: a source, distinct hops, the BS last."""
    if draw(st.booleans()):
        return draw(st.sampled_from([(1, 2, 0), (1, 3, 0), (1, 5, 2, 0)]))  # the real ones
    hops = draw(st.permutations(range(1, 7)))
    n = draw(st.integers(1, 4))
    return (*hops[:n], 0)


@st.composite
def shaped(draw: st.DrawFn) -> ControlPacket:
    """Packets that pass validation, so that the handlers behind it are exercised."""
    route = draw(routes())
    src = route[0]
    kind = draw(st.sampled_from(["rreq", "rrep", "setup", "notify", "rerr"]))
    rid = draw(st.integers(1, 4))
    if kind == "rreq":
        cut = draw(st.integers(1, len(route) - 1))
        return Rreq(
            src, rid, 0, cut - 1, draw(pos), draw(u8), draw(lifetime), draw(energy), route[:cut]
        )
    if kind == "rrep":
        return Rrep(src, rid, 0, len(route) - 1, draw(u8), draw(lifetime), draw(energy), route)
    if kind == "setup":
        return RouteSetup(src, src, rid, route)
    if kind == "notify":
        nodes = draw(st.lists(st.builds(PipeNode, st.integers(0, 6), energy, u8), max_size=8))
        links = draw(
            st.lists(
                st.builds(PipeLink, st.integers(0, 6), st.integers(0, 6), lifetime), max_size=12
            )
        )
        return NotifySource(0, src, draw(times), route, tuple(nodes), tuple(links))
    flows = draw(st.lists(st.integers(1, 6), min_size=1, max_size=3))
    return Rerr(
        draw(st.integers(0, 6)), tuple(Unreachable(f, draw(st.integers(0, 4))) for f in flows)
    )


packets: st.SearchStrategy[ControlPacket] = st.one_of(
    rreqs, rreps, rerrs, notifies, setups, shaped(), shaped(), shaped()
).map(
    lambda p: type(p).decode(p.encode())  # exactly what can arrive over the air
)

AUTO = -1
"""Sender: the neighbour the packet would plausibly come from at this node."""

inputs = st.lists(
    st.tuples(
        st.floats(0.0, 3.0),  # time step
        st.sampled_from(["packet", "packet", "packet", "packet", "break", "data", "timer"]),
        st.one_of(st.none(), st.integers(0, 6), st.just(AUTO), st.just(AUTO)),
        packets,
    ),
    max_size=30,
)


def plausible_sender(me: int, p: ControlPacket) -> int | None:
    if isinstance(p, Rreq):
        return p.path[-1] if p.path else None
    route = p.route if isinstance(p, (Rrep, NotifySource, RouteSetup)) else ()
    if me not in route:
        return None
    i = route.index(me)
    if isinstance(p, RouteSetup):
        return route[i - 1] if i > 0 else None
    return route[i + 1] if i + 1 < len(route) else None


@pytest.mark.parametrize("scheme", sorted(ROUTING_SCHEMES))
@pytest.mark.parametrize("node", [0, 1, 2])
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(start=st.sampled_from(["none", "own", "network"]), events=inputs)
def test_random_inputs_never_raise_and_timers_stay_exact(
    scheme: str,
    node: int,
    start: str,
    events: list[tuple[float, str, int | None, ControlPacket]],
) -> None:
    net = RoutingNet(scheme, DIAMOND)
    net.run_until(T0)
    if start == "network":  # a real flow from S first: routes, entries, pipes in place
        net.start_flow(1)
        net.run_until(8.0)
    r = net.routing[node]
    now = net.now
    if start == "own":
        r.start_flow(now, node)
    for dt, what, who, packet in events:
        now += dt
        net.now = now  # own_state reads the harness clock
        if r.get_timer() <= now:
            r.handle_timer(now)
            assert r.get_timer() > now
        if what == "packet":
            r.on_packet(now, plausible_sender(node, packet) if who == AUTO else who, packet)
        elif what == "break":
            r.on_link_break(now, 0 if who is None or who < 0 else who)
        elif what == "data":
            r.on_data(now, 1 if who is None or who < 0 else who, 2)
        else:
            r.handle_timer(now)
        t = timer_checked(r)
        assert t >= now or math.isinf(t)
        r.next_hop(now, 1)
        r.neighbour_list(now)
        r.mask(now)
        r.relay_point(now)
        assert 0 <= r.interfering_links(now) <= 255
        for frame in r.frames_to_send():
            decode_control(frame.data)
        for record in r.records():
            assert record.kind in KINDS
            json.dumps(record.details)


@pytest.mark.parametrize("scheme", sorted(ROUTING_SCHEMES))
def test_random_mobility_run_keeps_the_records_consistent(scheme: str) -> None:
    rng = np.random.default_rng(3)
    n = 16
    pos = {i: (float(rng.uniform(1500, 4500)), float(rng.uniform(300, 3000))) for i in range(1, n)}
    vel = {i: (float(rng.normal(0, 12)), float(rng.normal(0, 12))) for i in range(1, n)}
    energy = {i: float(rng.uniform(19.0, 100.0)) for i in range(1, n)}
    net = RoutingNet(scheme, pos, velocities=vel, energies=energy)
    net.run_until(T0)
    for source in (3, 7):
        net.start_flow(source)
    net.run_until(100.0)  # the harness checks every timer moved past now when handled
    for record in net.records:
        assert record.kind in KINDS
        json.dumps(record.details)
    # Every route_up / route_switch / route_break belongs to a source, in a sane order: a
    # break only ends a route that was up.
    for source in (3, 7):
        up = False
        for r in net.records_of_flow(source):
            if r.kind in ("route_up", "route_switch"):
                assert r.kind == "route_up" or up
                up = True
            elif r.kind == "route_break":
                assert up
                up = False
        assert up == (net.route(source) is not None)
        # A pipe record names the source's current pipe: distinct node ids, the source in it
        # (the live map draws it), or empty when the pipe is forgotten.
        for r in net.records:
            if r.kind == "pipe" and r.details["flow"] == source:
                members = r.details["pipe"]
                assert len(set(members)) == len(members)
                assert not members or source in members
    # Masks and relay roles come in on/off pairs per node: at most one mask (a Hello has
    # one), at most one relay role per flow, left on at the end.
    for on, off, most in (("mask_on", "mask_off", 1), ("relay_on", "relay_off", 2)):
        for node in net.routing:
            left_on = len(net.records_of(on, node)) - len(net.records_of(off, node))
            assert 0 <= left_on <= most
