"""The run-control messages of a SITL run: round trips, pinned bytes, one-line errors."""

from __future__ import annotations

import contextlib
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from uav_agent.adapters.lockstep_clock import LockstepClock
from uav_agent.core.agent import Role
from uav_agent.sitl.protocol import Ack, OracleFrame, Phase, PhaseKind, Report, SyncError

PINNED_PHASE = bytes.fromhex(
    "5350"  # magic "SP"
    "02"
    "01"  # version 2, kind serve
    "00000007"  # seq 7
    "3ff8000000000000"  # t 1.5
    "0002"
    "0002"
    "0002"  # 2 shares, 2 marks, 2 nodes
    "0001"
    "40800000"
    "0003"
    "41480000"  # shares: 1 -> 4.0, 3 -> 12.5
    "0000"
    "0000000a"
    "0003"
    "00000002"  # marks: 0 -> 10, 3 -> 2
    "0001"
    "0003"  # nodes 1, 3
)


def test_phase_round_trip_and_pinned_bytes() -> None:
    p = Phase(7, 1.5, PhaseKind.SERVE, {3: 12.5, 1: 4.0}, {0: 10, 3: 2}, (1, 3))
    assert p.encode() == PINNED_PHASE
    assert Phase.decode(PINNED_PHASE) == p
    every = Phase(8, 2.0, PhaseKind.STEP, marks={1: 5})
    assert Phase.decode(every.encode()) == every
    assert every.takes_part(42) and not p.takes_part(2)


def test_the_docs_pin_the_same_phase_bytes() -> None:
    text = Path("docs/sitl.md").read_text()
    assert PINNED_PHASE.hex() in "".join(text.split())


PINNED_ACK = bytes.fromhex(
    "5341"
    "02"
    "17"  # magic "SA", version 2, flags busy | route | control_broadcast | role relay (2 << 3)
    "0004"
    "00000009"
    "0002"  # node 4, seq 9, 2 control frames
    "0000001e"
    "00000064"
    "00000037"  # backlog 30, generated 100, sent 55
    "0002"
    "0001"  # 2 burst next hops, 1 control destination
    "0002"
    "0000"
    "0007"  # bursts to 2 and 0; control to 7
)


def test_ack_round_trip_and_pinned_bytes() -> None:
    a = Ack(4, 9, 2, 30, True, (2, 0), 100, True, 55, (7,), True, Role.RELAY)
    assert a.encode() == PINNED_ACK
    assert Ack.decode(PINNED_ACK) == a
    assert Ack.decode(Ack(1, 2).encode()) == Ack(1, 2)
    for role in Role:
        assert Ack.decode(Ack(1, 2, role=role).encode()).role is role
    # A sender from before the role field leaves bits 3-4 clear: a searching UAV.
    assert Ack.decode(PINNED_ACK[:3] + b"\x07" + PINNED_ACK[4:]).role is Role.SEARCH
    assert PINNED_ACK.hex() in "".join(Path("docs/sitl.md").read_text().split())


def test_report_round_trip() -> None:
    r = Report(3, [(1.25, 3, "target_found", {"cell": [1, 2]})], final={"counters": {"a": 1}})
    assert Report.decode(r.encode()) == r


@pytest.mark.parametrize(
    ("data", "field"),
    [
        (b"", "Phase: 0 bytes"),
        (b"XX" + PINNED_PHASE[2:], "Phase.magic"),
        (PINNED_PHASE[:2] + b"\x01" + PINNED_PHASE[3:], "Phase.version"),
        (PINNED_PHASE[:3] + b"\x09" + PINNED_PHASE[4:], "Phase.kind"),
        (PINNED_PHASE[:8] + bytes.fromhex("7ff8000000000000") + PINNED_PHASE[16:], "Phase.t"),
        (PINNED_PHASE[:-1], "Phase: 49 bytes"),
        (
            PINNED_PHASE[:18] + bytes.fromhex("0001") + PINNED_PHASE[20:],
            "Phase: 50 bytes, the counts say 44",
        ),
    ],
)
def test_bad_phases_name_the_field(data: bytes, field: str) -> None:
    with pytest.raises(SyncError) as info:
        Phase.decode(data)
    assert str(info.value).startswith(field)
    assert "\n" not in str(info.value)


def test_bad_acks_and_reports_name_the_field() -> None:
    with pytest.raises(SyncError, match=r"^Ack\.magic"):
        Ack.decode(b"XX" + PINNED_ACK[2:])
    with pytest.raises(SyncError, match=r"^Ack: 33 bytes, the counts say 34"):
        Ack.decode(PINNED_ACK[:-1])
    with pytest.raises(SyncError, match=r"^Report\.records\[0\]"):
        Report.decode(b'{"v":2,"id":1,"records":[[1,2]]}')


PINNED_ORACLE = bytes.fromhex(
    "534f"  # magic "SO"
    "02"
    "00"  # version 2, reserved
    "0000000c"  # for STEP phase 12
    "0002"  # two UAVs
    "0001"
    "40a7d40000000000"
    "408a900000000000"  # UAV 1 flies to (3050, 850)
    "0002"
    "40a6450000000000"
    "4092c00000000000"  # UAV 2 flies to (2850.5, 1200)
)


def test_oracle_frame_round_trip_and_pinned_bytes() -> None:
    frame = OracleFrame(12, {1: (3050.0, 850.0), 2: (2850.5, 1200.0)})
    assert frame.encode() == PINNED_ORACLE
    assert OracleFrame.decode(PINNED_ORACLE) == frame
    assert PINNED_ORACLE.hex() in "".join(Path("docs/sitl.md").read_text().split())


@pytest.mark.parametrize(
    ("data", "field"),
    [
        (PINNED_ORACLE[:9], "OracleFrame: 9 bytes"),
        (b"SX" + PINNED_ORACLE[2:], "OracleFrame.magic"),
        (PINNED_ORACLE[:2] + b"\x01" + PINNED_ORACLE[3:], "OracleFrame.version"),
        (PINNED_ORACLE[:3] + b"\x01" + PINNED_ORACLE[4:], "OracleFrame.reserved"),
        (PINNED_ORACLE[:-1], "OracleFrame: 45 bytes"),
        (PINNED_ORACLE[:28] + b"\x00\x01" + PINNED_ORACLE[30:], "OracleFrame.node: 1 listed"),
        (PINNED_ORACLE[:-8] + b"\x7f\xf8" + b"\x00" * 6, "OracleFrame.waypoint: node 2"),
    ],
)
def test_bad_oracle_frames_name_the_field(data: bytes, field: str) -> None:
    with pytest.raises(SyncError) as info:
        OracleFrame.decode(data)
    assert str(info.value).startswith(field)


def test_ack_carries_the_waypoint_only_when_asked() -> None:
    plain = Ack(4, 9, role=Role.TARGET)
    with_wp = Ack(4, 9, role=Role.TARGET, waypoint=(3050.25, -12.5))
    assert len(with_wp.encode()) == len(plain.encode()) + 16
    assert with_wp.encode()[3] == plain.encode()[3] | 32  # flags bit 5
    assert Ack.decode(with_wp.encode()) == with_wp
    assert Ack.decode(plain.encode()).waypoint is None
    nan = with_wp.encode()[:-16] + bytes.fromhex("7ff8000000000000") + b"\x00" * 8
    with pytest.raises(SyncError, match=r"^Ack\.waypoint"):
        Ack.decode(nan)
    with pytest.raises(SyncError, match=r"^Ack\.flags: reserved"):
        Ack.decode(plain.encode()[:3] + bytes([plain.encode()[3] | 128]) + plain.encode()[4:])


# Node 4's answer to DATA phase 11: busy, backlog 30, of which 5 packets are due in deadline
# class 12 and 25 in class 13; its queued data goes to node 2.
PINNED_DEMAND_ACK = bytes.fromhex(
    "5341 02 41 0004 0000000b 0000 0000001e 00000000 00000000 0000 0000"
    "0002 0000000c 00000005 0000000d 00000019 0001 0002"
)


def test_ack_carries_the_demand_split_with_flags_bit_6() -> None:
    a = Ack(4, 11, backlog=30, busy=True, due=((12, 5), (13, 25)), data_to=(2,))
    assert a.encode() == PINNED_DEMAND_ACK
    assert Ack.decode(PINNED_DEMAND_ACK) == a
    assert PINNED_DEMAND_ACK.hex() in "".join(Path("docs/sitl.md").read_text().split())
    assert Ack.decode(Ack(4, 11, backlog=30).encode()).due is None
    both = Ack(4, 11, backlog=3, due=((7, 3),), data_to=(0, 9), waypoint=(1.0, 2.0))
    assert Ack.decode(both.encode()) == both


@pytest.mark.parametrize(
    ("due", "field"),
    [
        (((13, 25), (12, 5)), "classes must ascend"),
        (((12, 5), (12, 25)), "classes must ascend"),
        (((12, 0), (13, 30)), "classes must ascend"),
        (((12, 5), (13, 24)), "29 packets, the backlog says 30"),
    ],
)
def test_a_bad_demand_split_is_refused_in_one_line(
    due: tuple[tuple[int, int], ...], field: str
) -> None:
    data = Ack(4, 11, backlog=30, due=due, data_to=(2,)).encode()
    with pytest.raises(SyncError, match=rf"^Ack\.due: .*{field}") as info:
        Ack.decode(data)
    assert "\n" not in str(info.value)
    for cut in (29, 31, len(data) - 1):
        with pytest.raises(SyncError, match=r"^Ack"):
            Ack.decode(PINNED_DEMAND_ACK[:cut])


@given(st.binary(max_size=200))
def test_decoders_raise_only_sync_errors(data: bytes) -> None:
    for decode in (Phase.decode, Ack.decode, Report.decode, OracleFrame.decode):
        with contextlib.suppress(SyncError):
            decode(data)


def test_lockstep_clock_runs_below_zero_while_connecting_then_follows_phases() -> None:
    clock = LockstepClock(30.0)
    assert -30.0 <= clock.now() <= 0.0
    assert not clock.started
    clock.set(0.2)
    assert clock.now() == 0.2
    clock.set(0.1)  # never back
    assert clock.now() == 0.2
