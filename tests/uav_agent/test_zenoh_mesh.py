"""The Zenoh mesh adapter over real Zenoh sessions on loopback.

Each test opens an in-process router on a free 127.0.0.1 port (admitting only the test run
key's holders) and a few node sessions that connect to it. Zenoh delivers asynchronously (a
new subscription takes a moment to reach the router), so senders repeat a frame until it is
heard, within a deadline; nothing asserts on speed. Fixtures close every mesh and the
router, on failures too.
"""

from __future__ import annotations

import socket
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
import zenoh

from uav_agent.adapters.mesh_envelope import Envelope
from uav_agent.adapters.zenoh_mesh import (
    ZenohMesh,
    cell_of,
    close_session,
    neighbourhood,
    open_router,
    zenoh_config,
)
from uav_agent.core.io import Frame
from uav_agent.mobility.grid import Vec2
from uav_agent.security import Mac, RunKey
from uav_agent.security.keys import write_zenoh_dictionary

KEY = RunKey(bytes(range(32)))
MAC = Mac(KEY.mac_key)

pytestmark = pytest.mark.timeout(30)

RADIUS = 500.0
DEADLINE_S = 10.0
REPO = Path(__file__).parents[2]


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


@dataclass
class Router:
    endpoint: str
    session: zenoh.Session


@pytest.fixture
def router(tmp_path: Path) -> Iterator[Router]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    users = tmp_path / "users"
    write_zenoh_dictionary(users, KEY)
    session = open_router(endpoint, dictionary_file=users)
    try:
        yield Router(endpoint, session)
    finally:
        close_session(session)


@dataclass
class Node:
    """A mesh, where it stands and everything it has heard so far."""

    mesh: ZenohMesh
    position: Vec2
    heard: list[tuple[int, bytes]]

    def poll(self, now: float = 1.0) -> None:
        self.heard.extend(self.mesh.poll(now, self.position))

    def send(self, data: bytes, dest: int | None = None, now: float = 1.0) -> None:
        self.mesh.send(now, self.position, Frame(data, dest))

    def payloads(self) -> list[bytes]:
        return [payload for _, payload in self.heard]


NodeFactory = Callable[..., Node]


@pytest.fixture
def make_node(router: Router) -> Iterator[NodeFactory]:
    made: list[Node] = []

    def make(node_id: int, position: Vec2, mode: str = "client") -> Node:
        mesh = ZenohMesh(node_id, router.endpoint, RADIUS, position=position, mode=mode, key=KEY)
        node = Node(mesh, position, [])
        made.append(node)
        return node

    try:
        yield make
    finally:
        for node in reversed(made):
            node.mesh.close()


def repeat_until(
    done: Callable[[], bool],
    action: Callable[[], None],
    poll: Callable[[], None],
    deadline_s: float = DEADLINE_S,
) -> None:
    """Repeat ``action`` (then poll a few times) until ``done``, or fail at the deadline."""
    deadline = time.monotonic() + deadline_s
    while True:
        action()
        for _ in range(5):
            time.sleep(0.01)
            poll()
            if done():
                return
        if time.monotonic() > deadline:
            raise AssertionError("nothing heard before the deadline")


def poll_all(*nodes: Node) -> Callable[[], None]:
    def poll() -> None:
        for node in nodes:
            node.poll()

    return poll


def settle(*nodes: Node, seconds: float = 0.3) -> None:
    """Keep polling a little while, so late frames would show up."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        time.sleep(0.02)
        poll_all(*nodes)()


# --- the range gate and the cells ------------------------------------------------------------


def test_broadcast_reaches_nodes_within_range_only(make_node: NodeFactory) -> None:
    a = make_node(1, (950.0, 500.0))  # cell (0, 0), near its east border
    b = make_node(2, (1200.0, 500.0))  # cell (1, 0), 250 m from A: across the border, heard
    c = make_node(3, (1700.0, 500.0))  # cell (1, 0), 750 m from A: hears it, gated out
    d = make_node(4, (5500.0, 500.0))  # cell (5, 0): not subscribed to A's cell at all
    everyone = poll_all(b, c, d)

    repeat_until(
        lambda: b"a-hello" in b.payloads() and c.mesh.counters["out_of_range"] > 0,
        lambda: a.send(b"a-hello"),
        everyone,
    )
    settle(b, c, d)
    assert set(b.heard) == {(1, b"a-hello")}
    assert c.heard == []
    assert d.heard == [] and d.mesh.counters["out_of_range"] == 0
    assert b.mesh.counters["received"] == len(b.heard)
    assert a.mesh.counters["sent_broadcast"] > 0


def test_unicast_reaches_only_its_destination(make_node: NodeFactory) -> None:
    a = make_node(1, (100.0, 100.0))
    b = make_node(2, (300.0, 100.0))
    c = make_node(3, (200.0, 200.0))  # in range of A too, but not the destination
    far = make_node(4, (900.0, 900.0))  # same cell, 1131 m away: the gate drops unicasts too

    repeat_until(lambda: b"for-b" in b.payloads(), lambda: a.send(b"for-b", dest=2), poll_all(b))
    # A later broadcast that C hears shows that the unicast had its chance to arrive.
    repeat_until(lambda: b"all" in c.payloads(), lambda: a.send(b"all"), poll_all(b, c))
    assert set(c.payloads()) == {b"all"}
    assert set(b.payloads()) <= {b"for-b", b"all"}

    repeat_until(
        lambda: far.mesh.counters["out_of_range"] > 0,
        lambda: a.send(b"too-far", dest=4),
        poll_all(far),
    )
    assert far.heard == []
    assert a.mesh.counters["sent_unicast"] > 0


def test_unicast_for_another_node_is_dropped(router: Router, make_node: NodeFactory) -> None:
    c = make_node(3, (200.0, 200.0))
    stray = Envelope.make(1, 2, (100.0, 100.0), 1.0, 0, b"for-b").encode(MAC)
    repeat_until(
        lambda: c.mesh.counters["not_for_me"] > 0,
        lambda: router.session.put("swarm/mesh/cell/0/0", stray),
        poll_all(c),
    )
    assert c.heard == []


def test_a_moving_node_takes_its_subscriptions_along(make_node: NodeFactory) -> None:
    old_sender = make_node(1, (500.0, 500.0))  # cell (0, 0)
    new_sender = make_node(2, (5500.0, 500.0))  # cell (5, 0)
    mover = make_node(3, (600.0, 500.0))
    assert mover.mesh.subscribed_cells == neighbourhood((0, 0))

    repeat_until(
        lambda: b"old" in mover.payloads(), lambda: old_sender.send(b"old"), poll_all(mover)
    )
    mover.position = (5400.0, 500.0)  # the next poll moves the subscriptions
    mover.poll()
    assert mover.mesh.cell == (5, 0)
    assert mover.mesh.subscribed_cells == neighbourhood((5, 0))
    # Copies of "old" still in flight from before the move land (or are gated) now, not in
    # the counts below: on a loaded machine they can be late.
    settle(mover)
    mover.heard.clear()
    gated_before = mover.mesh.counters["out_of_range"]

    def both_send() -> None:
        old_sender.send(b"old")
        new_sender.send(b"new")

    repeat_until(lambda: b"new" in mover.payloads(), both_send, poll_all(mover))
    for _ in range(5):
        both_send()
    settle(mover)
    assert set(mover.heard) == {(2, b"new")}
    # The old cell's frames do not even arrive (they would be gated out: 4900 m away).
    assert mover.mesh.counters["out_of_range"] == gated_before


def test_subscriptions_move_only_when_the_cell_changes(make_node: NodeFactory) -> None:
    node = make_node(1, (10.0, 10.0))
    assert node.mesh.counters["cell_changes"] == 1
    node.mesh.update_position((990.0, 990.0))  # same cell
    assert node.mesh.counters["cell_changes"] == 1
    node.mesh.update_position((1010.0, 990.0))  # one cell east: 6 cells shared
    assert node.mesh.counters["cell_changes"] == 2
    assert node.mesh.subscribed_cells == neighbourhood((1, 0))
    node.mesh.update_position((-10.0, -10.0))  # negative coordinates: cell (-1, -1)
    assert node.mesh.cell == (-1, -1) == cell_of((-10.0, -10.0), 1000.0)
    assert node.mesh.subscribed_cells == neighbourhood((-1, -1))


def test_frames_come_in_send_order(make_node: NodeFactory) -> None:
    a = make_node(1, (100.0, 100.0))
    b = make_node(2, (200.0, 100.0))
    repeat_until(lambda: b"warm" in b.payloads(), lambda: a.send(b"warm", dest=2), poll_all(b))
    repeat_until(lambda: b"warm2" in b.payloads(), lambda: a.send(b"warm2"), poll_all(b))
    settle(b)
    b.heard.clear()
    # Same tick: two broadcasts around a unicast. Drained per subscription they would come
    # out as b1, b2, u1; sorted on (send time, sender, seq) they keep the send order.
    a.send(b"b1", now=5.0)
    a.send(b"u1", dest=2, now=5.0)
    a.send(b"b2", now=5.0)
    batch = {b"b1", b"u1", b"b2"}
    repeat_until(lambda: batch <= set(b.payloads()), lambda: None, poll_all(b))
    # A late copy of a warm-up frame (they were repeated until heard) may come in too.
    assert [p for p in b.payloads() if p in batch] == [b"b1", b"u1", b"b2"]


# --- bad input and own frames ----------------------------------------------------------------


def test_malformed_envelopes_are_counted_and_dropped(
    router: Router, make_node: NodeFactory
) -> None:
    a = make_node(1, (100.0, 100.0))
    b = make_node(2, (200.0, 100.0))

    def publish_garbage() -> None:
        router.session.put("swarm/mesh/cell/0/0", b"not an envelope")
        router.session.put("swarm/mesh/node/2", b"ZM\x01" + bytes(60))

    repeat_until(
        lambda: b.mesh.counters["auth_truncated"] >= 1 and b.mesh.counters["auth_malformed"] >= 1,
        publish_garbage,
        poll_all(b),
    )
    assert b.heard == []
    # The mesh still works afterwards.
    repeat_until(lambda: b"ok" in b.payloads(), lambda: a.send(b"ok"), poll_all(b))


def test_own_frames_are_not_returned(router: Router) -> None:
    # Two meshes on one session: a session delivers its own publications locally.
    shared = zenoh.open(zenoh_config("client", listen=[], connect=[router.endpoint], key=KEY))
    try:
        with (
            ZenohMesh(1, None, RADIUS, session=shared, position=(0.0, 0.0), key=KEY) as a,
            ZenohMesh(2, None, RADIUS, session=shared, position=(10.0, 0.0), key=KEY) as b,
        ):
            heard: list[tuple[int, bytes]] = []

            def poll() -> None:
                heard.extend(b.poll(1.0, (10.0, 0.0)))
                a.poll(1.0, (0.0, 0.0))

            repeat_until(
                lambda: heard != [] and a.counters["own"] > 0,
                lambda: a.send(1.0, (0.0, 0.0), Frame(b"mine")),
                poll,
            )
            assert set(heard) == {(1, b"mine")}
        # A session passed in stays open for its owner.
        assert not shared.is_closed()
    finally:
        close_session(shared)


PEER_ATTEMPT_S = 15.0
PEER_ATTEMPTS = 3


@pytest.mark.timeout(PEER_ATTEMPTS * PEER_ATTEMPT_S + 20.0)
def test_peer_mode_works_through_the_router(make_node: NodeFactory) -> None:
    # Two peers link to each other directly once the router has told them of each other, and
    # Zenoh's router then leaves their traffic to that link. With both cores busy (two busy
    # loops beside this test, 2026-12-25) that link sometimes never carried the first frame,
    # in 1 of 6 runs even over 75 s, while new sessions got through within a second: a fresh
    # pair of sessions is tried then, up to PEER_ATTEMPTS times. (The SITL agents use client
    # mode, where everything goes through the router.)
    for _ in range(PEER_ATTEMPTS):
        a = make_node(1, (100.0, 100.0), mode="peer")
        b = make_node(2, (200.0, 100.0), mode="peer")
        if _heard_within(a, b, PEER_ATTEMPT_S):
            return
        a.mesh.close()
        b.mesh.close()
    pytest.fail(f"no frame between two peers in {PEER_ATTEMPTS} pairs of sessions")


def _heard_within(a: Node, b: Node, deadline_s: float) -> bool:
    try:
        repeat_until(
            lambda: b"peer" in b.payloads(), lambda: a.send(b"peer"), poll_all(b), deadline_s
        )
    except AssertionError:
        return False
    return True


# --- construction and closing ----------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"node_id": 0xFFFF}, "node id"),
        ({"radius_m": 1500.0}, "radius_m"),
        ({"radius_m": 0.0}, "radius_m"),
        ({"cell_m": -1.0}, "cell_m"),
        ({"mode": "router"}, "mode"),
        ({"prefix": "swarm/*"}, "prefix"),
        ({"prefix": "/swarm"}, "prefix"),
        ({"capacity": 0}, "capacity"),
        ({"endpoint": None}, "endpoint"),
    ],
)
def test_bad_arguments_are_refused_before_connecting(kwargs: dict[str, object], match: str) -> None:
    args: dict[str, object] = {
        "node_id": 1,
        "endpoint": "tcp/127.0.0.1:9",
        "radius_m": 500.0,
        "key": KEY,
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        ZenohMesh(**args)  # type: ignore[arg-type]


def test_no_router_fails_fast() -> None:
    with pytest.raises(zenoh.ZError):
        ZenohMesh(1, f"tcp/127.0.0.1:{free_port()}", RADIUS, key=KEY)


def test_close_is_idempotent_and_final(router: Router) -> None:
    with ZenohMesh(1, router.endpoint, RADIUS, position=(0.0, 0.0), key=KEY) as mesh:
        assert len(mesh.subscribed_cells) == 9
        session = mesh.session
    assert mesh.closed and session.is_closed()
    assert mesh.subscribed_cells == frozenset()
    mesh.close()
    with pytest.raises(RuntimeError, match="closed"):
        mesh.send(1.0, (0.0, 0.0), Frame(b"x"))
    with pytest.raises(RuntimeError, match="closed"):
        mesh.poll(1.0, (0.0, 0.0))


def test_a_process_using_the_mesh_exits() -> None:
    """Router, two nodes, one frame, close: the interpreter then exits on its own."""
    script = textwrap.dedent(
        f"""
        import pathlib, socket, sys, tempfile, time
        from uav_agent.adapters.zenoh_mesh import ZenohMesh, close_session, open_router
        from uav_agent.core.io import Frame
        from uav_agent.security import RunKey
        from uav_agent.security.keys import write_zenoh_dictionary

        key = RunKey(bytes(32))
        users = pathlib.Path(tempfile.mkdtemp()) / "users"
        write_zenoh_dictionary(users, key)

        with socket.socket() as sock:
            sock.bind(("127.0.0.1", 0))
            endpoint = f"tcp/127.0.0.1:{{sock.getsockname()[1]}}"
        router = open_router(endpoint, dictionary_file=users)
        try:
            with ZenohMesh(1, endpoint, 500.0, position=(0.0, 0.0), key=key) as a, ZenohMesh(
                2, endpoint, 500.0, position=(1.0, 0.0), key=key
            ) as b:
                deadline = time.monotonic() + {DEADLINE_S}
                heard = []
                while not heard and time.monotonic() < deadline:
                    a.send(1.0, (0.0, 0.0), Frame(b"bye"))
                    time.sleep(0.02)
                    heard = b.poll(1.0, (1.0, 0.0))
        finally:
            close_session(router)
        sys.exit(0 if heard and set(heard) == {{(1, b"bye")}} else 3)
        """
    )
    result = subprocess.run(
        [sys.executable, "-c", script], cwd=REPO, timeout=25, capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr


# --- authentication --------------------------------------------------------------------------


def test_forged_unknown_and_replayed_frames_are_counted_and_dropped(router: Router) -> None:
    wrong = Mac(RunKey(bytes(32)).mac_key)
    with (
        ZenohMesh(1, router.endpoint, RADIUS, position=(100.0, 100.0), key=KEY) as a,
        ZenohMesh(
            2, router.endpoint, RADIUS, position=(200.0, 100.0), key=KEY, senders={0, 1, 2}
        ) as b,
    ):
        heard: list[tuple[int, bytes]] = []
        repeat_until(
            lambda: (1, b"real") in heard,
            lambda: a.send(1.0, (100.0, 100.0), Frame(b"real")),
            lambda: heard.extend(b.poll(1.0, (200.0, 100.0))),
        )
        genuine = Envelope.make(1, None, (100.0, 100.0), 1.0, 0, b"real").encode(MAC)
        forged = Envelope.make(1, None, (100.0, 100.0), 2.0, 2**31, b"forged").encode(wrong)
        stranger = Envelope.make(77, None, (100.0, 100.0), 2.0, 0, b"hello").encode(MAC)

        def inject() -> None:
            for data in (genuine, forged, stranger):
                router.session.put("swarm/mesh/cell/0/0", data)

        c = b.counters
        repeat_until(
            lambda: min(c["auth_replay"], c["auth_bad_mac"], c["auth_unknown_sender"]) > 0,
            inject,
            lambda: heard.extend(b.poll(1.0, (200.0, 100.0))),
        )
        assert {payload for _, payload in heard} == {b"real"}
        # The forged frame's huge counter did not move the window: real frames still pass.
        before = len(heard)
        repeat_until(
            lambda: len(heard) > before,
            lambda: a.send(1.5, (100.0, 100.0), Frame(b"later")),
            lambda: heard.extend(b.poll(1.5, (200.0, 100.0))),
        )
        assert heard[-1] == (1, b"later")
