"""MavlinkLink's own reading of GLOBAL_POSITION_INT (its fast path) against pymavlink's:
the same datagrams, over real loopback UDP, into a link that decodes positions itself and
one that leaves everything to pymavlink, must give the same state and the same counters,
with frames batched several to a datagram, trailing zeros cut, bad checksums, other
senders, garbage and frames split across datagrams."""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from fw_sim.geo import GeoFrame
from uav_agent.adapters.mavlink_link import MavlinkLink

GEO = GeoFrame(47.397742, 8.545594, 488.0)


class _Sink:
    def write(self, data: bytes) -> None:
        pass


def _frames(sysid: int = 1, comp: int = 1) -> Any:
    mav = M.MAVLink(_Sink(), srcSystem=sysid, srcComponent=comp)
    mav.robust_parsing = True
    return mav


def _heartbeat(mav: Any) -> bytes:
    msg = mav.heartbeat_encode(
        M.MAV_TYPE_FIXED_WING, M.MAV_AUTOPILOT_ARDUPILOTMEGA, 1, 15, M.MAV_STATE_ACTIVE
    )
    return bytes(msg.pack(mav))


def _position(mav: Any, boot_ms: int, lat: int, lon: int, vx: int = 0, vy: int = 0) -> bytes:
    msg = mav.global_position_int_encode(boot_ms, lat, lon, 600_000, 100_000, vx, vy, 0, 0)
    return bytes(msg.pack(mav))


def _status(mav: Any, battery: int) -> bytes:
    msg = mav.sys_status_encode(0, 0, 0, 500, 12000, -1, battery, 0, 0, 0, 0, 0, 0)
    return bytes(msg.pack(mav))


class _Pair:
    """A fast link and a pymavlink-only link, each on its own loopback socket pair."""

    def __init__(self) -> None:
        self.sockets: list[socket.socket] = []
        self.links: list[MavlinkLink] = []
        self.peers: list[tuple[str, int]] = []
        for fast in (True, False):
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.bind(("127.0.0.1", 0))
            link = MavlinkLink(f"udpout:127.0.0.1:{sock.getsockname()[1]}", GEO, sysid_target=1)
            if not fast:
                link._fast_socket = None  # the way every link read before
            link.poll(0.0)  # its heartbeat: the "autopilot" learns where it is
            _, peer = sock.recvfrom(65535)
            self.sockets.append(sock)
            self.links.append(link)
            self.peers.append(peer)

    def send(self, data: bytes) -> None:
        for sock, peer in zip(self.sockets, self.peers, strict=True):
            sock.sendto(data, peer)

    def settle(self, now: float, want: int) -> None:
        """Poll both until each has read ``want`` datagrams' worth of frames (no pacing)."""
        deadline = time.monotonic() + 30.0
        for link in self.links:
            while link.counters["messages_in"] + link.counters["frames_bad"] < want:
                assert time.monotonic() < deadline, dict(link.counters)
                link.wait(0.05)
                link.poll(now)

    def close(self) -> None:
        for link in self.links:
            link.close()
        for sock in self.sockets:
            sock.close()


@pytest.fixture
def pair() -> Iterator[_Pair]:
    p = _Pair()
    yield p
    p.close()


def _state(link: MavlinkLink) -> tuple[Any, ...]:
    tel = link.telemetry
    return (
        None if tel is None else (tel.position, tel.velocity, tel.altitude_m, tel.battery_pct),
        link.position_boot_s,
        link.target_system,
        link.mode,
    )


def test_positions_decoded_by_the_link_equal_pymavlink_s(pair: _Pair) -> None:
    ap = _frames()
    pair.send(_heartbeat(ap))
    pair.settle(0.1, 1)
    fast, slow = pair.links
    assert fast.target_system == slow.target_system == 1
    parsed: list[bytes] = []
    parse = fast._conn.mav.parse_buffer

    def counting(data: bytes) -> Any:
        parsed.append(bytes(data))
        return parse(data)

    fast._conn.mav.parse_buffer = counting
    sent = 1
    # One per datagram, then several to a datagram (as fw-sim batches them), with zeros at
    # the end of the payload (MAVLink 2 cuts them: the frame is shorter).
    for k in range(20):
        pair.send(_position(ap, 200 * k, 473977420 + 37 * k, 85455940 - 11 * k, 1234, -567))
        sent += 1
    batch = _position(ap, 5000, 473977999, 85455000) + _status(ap, 77) + _heartbeat(ap)
    pair.send(batch)
    sent += 3
    pair.send(_position(ap, 5200, 473978000, 85455001, 0, 0))  # vx, vy, vz, hdg zero: cut
    sent += 1
    pair.settle(0.2, sent)
    assert _state(fast) == _state(slow)
    assert fast.telemetry is not None and fast.telemetry.battery_pct == 77.0
    assert fast.position_boot_s == 5.2
    assert dict(fast.counters) == dict(slow.counters)
    assert fast.counters["positions"] == 22
    # The fast link read every position itself: pymavlink saw the other two frames only.
    assert [M.MAVLink(_Sink()).parse_buffer(d)[0].get_type() for d in parsed] == [
        "SYS_STATUS",
        "HEARTBEAT",
    ]


def test_bad_frames_other_senders_and_split_frames_count_the_same(pair: _Pair) -> None:
    ap = _frames()
    other = _frames(sysid=9)
    pair.send(_heartbeat(ap))
    pair.settle(0.1, 1)
    good = _position(ap, 1000, 473977420, 85455940, 10, 20)
    broken = bytearray(_position(ap, 1200, 473977421, 85455941))
    broken[-1] ^= 0xFF  # a bad checksum: pymavlink's BAD_DATA, in both links
    pair.send(bytes(broken))
    pair.send(_position(other, 1400, 1, 2))  # another system: counted, not taken
    pair.send(b"\x00garbage")  # not a frame
    split = _position(ap, 1600, 473977500, 85455900, 3, 4)
    pair.send(split[:15])  # a frame cut across two datagrams
    pair.send(split[15:] + good)
    time.sleep(0.2)
    for link in pair.links:
        for _ in range(20):
            link.poll(0.3)
            link.wait(0.02)
    fast, slow = pair.links
    assert dict(fast.counters) == dict(slow.counters)
    assert _state(fast) == _state(slow)
    assert fast.counters["messages_other"] >= 1
    assert fast.counters["frames_bad"] >= 1
    assert fast.position_boot_s == 1.0  # the last good one, after the split one


def test_a_signed_link_leaves_every_frame_to_pymavlink() -> None:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    link = MavlinkLink(f"udpout:127.0.0.1:{sock.getsockname()[1]}", GEO, signing_key=bytes(32))
    try:
        assert link._fast_socket is None  # signatures are pymavlink's to check
    finally:
        link.close()
        sock.close()
    listening = MavlinkLink("udpin:127.0.0.1:0", GEO)
    try:
        assert listening._fast_socket is None  # udpin learns its peers in pymavlink
    finally:
        listening.close()
