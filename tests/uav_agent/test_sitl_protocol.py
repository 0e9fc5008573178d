"""The run-control messages of a SITL run: round trips, pinned bytes, one-line errors."""

from __future__ import annotations

import contextlib

import pytest
from hypothesis import given
from hypothesis import strategies as st

from uav_agent.sitl.clock import LockstepClock
from uav_agent.sitl.protocol import Ack, Phase, PhaseKind, Report, SyncError


def test_phase_round_trip_and_pinned_bytes() -> None:
    p = Phase(7, 1.5, PhaseKind.SERVE, {3: 12.5, 1: 4.0})
    data = p.encode()
    assert data == b'{"v":1,"seq":7,"t":1.5,"kind":"serve","shares":{"1":4.0,"3":12.5}}'
    assert Phase.decode(data) == p


def test_ack_round_trip_and_pinned_bytes() -> None:
    a = Ack(4, 9, control=2, backlog=30, busy=True, bursts_to=(2, 0), generated=100, route=True)
    data = a.encode()
    assert data == (
        b'{"v":1,"id":4,"seq":9,"gen":100,"route":true,"control":2,"backlog":30,'
        b'"busy":true,"to":[2,0]}'
    )
    assert Ack.decode(data) == a
    assert Ack.decode(Ack(1, 2).encode()) == Ack(1, 2)


def test_report_round_trip() -> None:
    r = Report(3, [(1.25, 3, "target_found", {"cell": [1, 2]})], final={"counters": {"a": 1}})
    assert Report.decode(r.encode()) == r


@pytest.mark.parametrize(
    ("data", "field"),
    [
        (b"not json", "Phase: not JSON"),
        (b"[1]", "Phase: expected a JSON object"),
        (b'{"v":2,"seq":1,"t":0,"kind":"step"}', "Phase.v"),
        (b'{"v":1,"seq":1,"t":0,"kind":"fly"}', "Phase.kind"),
        (b'{"v":1,"seq":"x","t":0,"kind":"step"}', "Phase.seq"),
        (b'{"v":1,"seq":1,"t":NaN,"kind":"step"}', "Phase.t"),
        (b'{"v":1,"seq":1,"t":0,"kind":"serve","shares":{"a":1}}', "Phase.shares"),
    ],
)
def test_bad_phases_name_the_field(data: bytes, field: str) -> None:
    with pytest.raises(SyncError) as info:
        Phase.decode(data)
    assert str(info.value).startswith(field)
    assert "\n" not in str(info.value)


def test_bad_acks_and_reports_name_the_field() -> None:
    with pytest.raises(SyncError, match=r"^Ack\.to"):
        Ack.decode(b'{"v":1,"id":1,"seq":1,"to":"x"}')
    with pytest.raises(SyncError, match=r"^Report\.records\[0\]"):
        Report.decode(b'{"v":1,"id":1,"records":[[1,2]]}')


@given(st.binary(max_size=200))
def test_decoders_raise_only_sync_errors(data: bytes) -> None:
    for decode in (Phase.decode, Ack.decode, Report.decode):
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
