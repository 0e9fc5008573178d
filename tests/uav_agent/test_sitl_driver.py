"""The per-phase node driver of a SITL run, over an in-memory lockstep network."""

from __future__ import annotations

import pytest

from tests.uav_agent.lockstep_net import LockstepNet, smoke_params
from uav_agent.core.agent import UavAgent
from uav_agent.mesh.data_burst import DataBurstPacket
from uav_agent.mesh.routing_packets import LinkAck
from uav_agent.radio.burst import DataBurst
from uav_agent.radio.ledger import PacketLedger
from uav_agent.sitl.protocol import Phase, PhaseKind

BS = (3000.0, 200.0)


def chain(hops: int) -> dict[int, object]:
    """UAVs 1..hops on a line north of the BS, 800 m apart (each hears only its neighbours)."""
    return {k: (lambda t, k=k: (BS[0], BS[1] + 800.0 * k)) for k in range(1, hops + 1)}


def _start_flow(net: LockstepNet, source: int, hellos_s: float = 20.0) -> UavAgent:
    """Let the Hellos settle, then start ``source``'s flow; its agent."""
    net.run_until(hellos_s)
    agent = net.drivers[source].node
    assert isinstance(agent, UavAgent)
    agent.start_source(net.t)
    net.busy.add(source)
    return agent


@pytest.mark.parametrize("scheme", ["aodv", "pipe", "tc-pipe", "relay"])
def test_a_flow_over_a_chain_reaches_the_bs(scheme: str) -> None:
    net = LockstepNet(smoke_params(scheme=scheme), chain(3))  # type: ignore[arg-type]
    source = _start_flow(net, 3)
    net.run_until(80.0)
    delivered = net.bs.radio.ledger.totals(window=False)["delivered"]
    generated = source.radio.ledger.totals(window=False)["generated"]
    assert generated > 1000
    assert delivered > 0.8 * generated
    # Every hop was acknowledged: nothing was lost on the links.
    assert all(d.counters["bursts_unacked"] == 0 for d in net.drivers.values())
    assert net.drivers[2].counters["acks_in"] > 0


def test_a_next_hop_that_leaves_is_a_link_failure() -> None:
    positions = chain(2)
    net = LockstepNet(smoke_params(scheme="aodv"), positions)  # type: ignore[arg-type]
    src = _start_flow(net, 2)
    net.run_until(40.0)
    assert net.bs.radio.ledger.totals(window=False)["delivered"] > 0
    positions[1] = lambda t: (BS[0] + 5000.0, BS[1])
    net.run_until(45.0)
    assert net.drivers[2].counters["bursts_unacked"] > 0
    assert src.radio.ledger.totals(window=False)["link"] > 0
    route = src.routing.active_route(2)
    assert route is None or 1 not in route


def test_every_packet_is_accounted_for_in_the_final_reports() -> None:
    net = LockstepNet(smoke_params(scheme="pipe"), chain(3))  # type: ignore[arg-type]
    _start_flow(net, 3)
    net.run_until(33.3)
    net.finish()
    total = PacketLedger(net.params.metrics_window)
    for d in net.drivers.values():
        total.merge(PacketLedger.from_dict(d.final_report(net.t)["ledger"]))
    counts = total.totals(window=False)
    fates = sum(v for k, v in counts.items() if k != "generated")
    assert counts["generated"] > 0
    assert fates == counts["generated"]


def test_bursts_and_acks_for_someone_else_or_malformed_are_counted_and_dropped() -> None:
    net = LockstepNet(smoke_params(scheme="aodv"), chain(1))  # type: ignore[arg-type]
    d = net.drivers[1]
    burst = DataBurst(flow_id=5, first_seq=0, count=3, gen_time_s=1.0, interval_s=0.01, ttl_s=3.0)
    other = DataBurstPacket.from_burst(burst, 5, 7, 1, 1500).encode()
    d.on_frames(
        1.0, [(5, other), (0, b"\x50\x02\x0a\x00\x02\x00\x00"), (0, LinkAck(0, 99).encode())]
    )
    assert d.counters["bursts_not_for_us"] == 1
    assert d.counters["bursts_malformed"] == 1
    assert d.counters["acks_unmatched"] == 1
    res = d.run_phase(Phase(1, 1.0, PhaseKind.DELIVER))
    assert res.frames == []  # nothing acknowledged
