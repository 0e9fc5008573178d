"""The run-control channel's authentication over real Zenoh on loopback: the router admits
only the run key's holders; a forged Phase (sequence 2**32 - 1), a replayed Phase, an
unknown sender's Phase and a forged Ack are dropped and counted, and the real phases still
come through in order."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from uav_agent.adapters.zenoh_mesh import close_session, open_router, undeclare, zenoh_config
from uav_agent.adapters.zenoh_sync import SyncClient, SyncServer
from uav_agent.security import Mac, RunKey
from uav_agent.security.keys import write_zenoh_dictionary
from uav_agent.sitl.protocol import Ack, Phase, PhaseKind, seal

pytestmark = pytest.mark.timeout(60)

KEY = RunKey(bytes(range(32)))
WRONG = Mac(RunKey(bytes(32)).mac_key)
RIGHT = Mac(KEY.mac_key)
DEADLINE_S = 10.0


@pytest.fixture
def endpoint(tmp_path: Path) -> Iterator[tuple[str, zenoh.Session]]:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        ep = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    users = tmp_path / "users"
    write_zenoh_dictionary(users, KEY)
    router = open_router(ep, dictionary_file=users)
    try:
        yield ep, router
    finally:
        close_session(router)


def _client(ep: str, key: RunKey | None) -> zenoh.Session:
    return zenoh.open(zenoh_config("client", listen=[], connect=[ep], key=key))


def test_the_router_refuses_sessions_without_the_run_s_credentials(
    endpoint: tuple[str, zenoh.Session],
) -> None:
    ep, _ = endpoint
    with pytest.raises(zenoh.ZError):
        _client(ep, None)
    with pytest.raises(zenoh.ZError):
        _client(ep, RunKey(bytes(32)))
    close_session(_client(ep, KEY))


def test_forged_and_replayed_run_control_is_dropped_and_counted(
    endpoint: tuple[str, zenoh.Session],
) -> None:
    ep, router = endpoint
    node = _client(ep, KEY)
    outsider = _client(ep, KEY)  # past the router, but without the run key's MAC
    server = SyncServer(router, key=KEY, nodes=[1])
    client = SyncClient(node, 1, key=KEY)
    recorded: list[bytes] = []
    got = threading.Event()

    def record(sample: zenoh.Sample) -> None:
        recorded.append(sample.payload.to_bytes())
        got.set()

    spy = outsider.declare_subscriber("swarm/sync/phase", record)
    try:
        # Phase 1, repeated until the client's subscription is up (each copy is a new
        # message with a higher counter, so every one that arrives is authentic).
        deadline = time.monotonic() + DEADLINE_S
        first = None
        while first is None or not got.is_set():
            assert time.monotonic() < deadline, "no phase heard"
            server.publish(Phase(1, 0.2, PhaseKind.STEP))
            first = client.next_phase(0.2) or first
        assert first.seq == 1
        while client.next_phase(0.3) is not None:
            pass  # the other copies
        forged = Phase(2**32 - 1, 9.0, PhaseKind.STEP)
        outsider.put("swarm/sync/phase", seal(forged.encode(), 0, 2**64 - 1, WRONG))
        outsider.put("swarm/sync/phase/1", recorded[0])  # a replay of a genuine phase
        outsider.put("swarm/sync/phase/1", seal(forged.encode(), 7, 5, RIGHT))  # not the GS
        outsider.put("swarm/sync/phase", b"SP")
        server.publish(Phase(2, 0.4, PhaseKind.STEP))
        second = client.next_phase(DEADLINE_S)
        assert second is not None and second.seq == 2 and second.t == 0.4
        end = time.monotonic() + DEADLINE_S
        while sum(v for k, v in client.counters.items() if k.startswith("auth_")) < 4:
            assert time.monotonic() < end, dict(client.counters)
            assert client.next_phase(0.1) is None
        assert client.counters["auth_bad_mac"] == 1
        assert client.counters["auth_replay"] == 1
        assert client.counters["auth_unknown_sender"] == 1
        assert client.counters["auth_truncated"] == 1

        # Acks: a forged one and one claiming another node are dropped; the real one is taken.
        outsider.put("swarm/sync/ack/1", seal(Ack(1, 2).encode(), 1, 2**63, WRONG))
        outsider.put("swarm/sync/ack/1", seal(Ack(1, 2).encode(), 5, 0, RIGHT))
        client.ack(Ack(1, 2))
        end = time.monotonic() + DEADLINE_S
        ack = None
        while ack is None:
            assert time.monotonic() < end
            ack = server.recv_ack(0.2)
        assert ack == Ack(1, 2)
        while server.counters["auth_bad_mac"] + server.counters["auth_unknown_sender"] < 2:
            assert time.monotonic() < end, dict(server.counters)
            assert server.recv_ack(0.1) is None
    finally:
        undeclare(spy)
        client.close()
        server.close()
        close_session(outsider)
        close_session(node)
