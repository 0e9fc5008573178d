"""Hostile MAVLink against the whole endpoint in process: nothing raises, the state stays finite.

The regression tests are the minimal killers of issue 13 (each used to raise out of the
endpoint and stop every vehicle of the process); the Hypothesis tests throw NaN, infinities,
huge values, random payloads and damaged frames at every message type the endpoint handles,
running receive, timers and send between them.
"""

from __future__ import annotations

import logging
import math
import random
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as M

from fw_sim.autopilot.mission import Cmd
from fw_sim.autopilot.modes import PlaneMode
from fw_sim.clock import ScaledClock
from fw_sim.mavlink import endpoint as endpoint_module
from fw_sim.mavlink import telemetry
from fw_sim.mavlink.endpoint import MAX_PARSERS, MAX_PEERS
from fw_sim.mavlink.fuzz import CLASSES, HANDLED, INT_LIMITS, HostileTraffic, frame
from fw_sim.mavlink.guard import BadInputLog
from fw_sim.simulation import SimConfig, Simulation
from fw_sim.udp import UdpHost

from .harness import Harness, ack_of, of_type

DENIED = M.MAV_RESULT_DENIED
ACCEPTED = M.MAV_RESULT_ACCEPTED


def guided(h: Harness) -> Harness:
    h.sim.vehicles[0].start_airborne(PlaneMode.GUIDED, 0.0)
    h.out()
    return h


# --- the minimal killers -------------------------------------------------------------------


def test_get_message_interval_of_an_id_beyond_uint16_is_denied() -> None:
    h = Harness()
    assert h.command(Cmd.GET_MESSAGE_INTERVAL, 70000) == DENIED
    assert h.ep.counters["pack_errors"] == 0
    # The endpoint still answers the same question asked properly.
    h.send(M.MAVLink_command_long_message(1, 1, 510, 0, 33, 0, 0, 0, 0, 0, 0))
    out = h.out()
    assert ack_of(out, 510) == ACCEPTED
    assert of_type(out, "MESSAGE_INTERVAL")[0].interval_us == 250_000


def test_message_interval_beyond_int32_is_denied_and_the_old_one_kept() -> None:
    h = Harness()
    assert h.command(Cmd.SET_MESSAGE_INTERVAL, 33, 1e15) == DENIED
    for bad in (math.nan, math.inf, -math.inf, 1e38):
        assert h.command(Cmd.SET_MESSAGE_INTERVAL, 33, bad) == DENIED
    assert h.ep.schedule.interval_of(33) == 0.25
    h.send(M.MAVLink_command_long_message(1, 1, 510, 0, 33, 0, 0, 0, 0, 0, 0))
    out = h.out()
    assert of_type(out, "MESSAGE_INTERVAL")[0].interval_us == 250_000
    # ArduPilot's floor: no message faster than 1 kHz.
    assert h.command(Cmd.SET_MESSAGE_INTERVAL, 33, 10) == ACCEPTED
    assert h.ep.schedule.interval_of(33) == pytest.approx(0.001)


@pytest.mark.parametrize("current", [2, 3])
@pytest.mark.parametrize("z", [math.nan, math.inf, 1e38, 83_000.0])
def test_guided_item_with_a_bad_altitude_is_invalid_param7(current: int, z: float) -> None:
    h = guided(Harness())
    before = float(h.sim.fleet.alt_target[0])
    h.send(M.MAVLink_mission_item_int_message(1, 1, 0, 6, 16, current, 1, 0, 0, 0, 0, 1, 1, z, 0))
    acks = of_type(h.out(), "MISSION_ACK")
    assert [a.type for a in acks] == [M.MAV_MISSION_INVALID_PARAM7]
    assert (acks[0].target_system, acks[0].target_component) == (255, 190)
    assert float(h.sim.fleet.alt_target[0]) == before
    h.advance(2.0)  # telemetry builders run on the state
    h.assert_finite()
    assert h.ep.counters["build_errors"] == 0


@pytest.mark.parametrize(
    ("x", "y", "result"),
    [
        (2**31 - 1, 0, M.MAV_MISSION_INVALID_PARAM5_X),
        (0, -(2**31), M.MAV_MISSION_INVALID_PARAM6_Y),
        (900_000_001, 10, M.MAV_MISSION_INVALID_PARAM5_X),
    ],
)
def test_guided_item_off_the_globe_is_refused(x: int, y: int, result: int) -> None:
    h = guided(Harness())
    h.send(M.MAVLink_mission_item_int_message(1, 1, 0, 6, 16, 2, 1, 0, 0, 0, 0, x, y, 100, 0))
    assert [a.type for a in of_type(h.out(), "MISSION_ACK")] == [result]
    assert h.vehicle.guided_target is None


def test_legacy_guided_item_with_nan_position_is_refused() -> None:
    h = guided(Harness())
    h.send(M.MAVLink_mission_item_message(1, 1, 0, 3, 16, 2, 1, 0, 0, 0, 0, math.nan, 1, 100, 0))
    assert [a.type for a in of_type(h.out(), "MISSION_ACK")] == [M.MAV_MISSION_INVALID_PARAM5_X]


def test_do_set_home_with_huge_coordinates_is_denied() -> None:
    h = Harness()
    home = h.vehicle.home
    amsl = h.vehicle.home_alt_amsl
    assert h.command(Cmd.DO_SET_HOME, 0, 0, 0, 0, 1e38, -1e38, 1e38) == DENIED
    assert h.command(Cmd.DO_SET_HOME, 0, 0, 0, 0, math.inf, 1, 0) == DENIED
    assert h.command(Cmd.DO_SET_HOME, 0, 0, 0, 0, 91.0, 1.0, 0) == DENIED
    ok_lat, ok_lon = -35.36, 149.16
    assert h.command(Cmd.DO_SET_HOME, 0, 0, 0, 0, ok_lat, ok_lon, math.inf) == DENIED
    assert h.command_int(Cmd.DO_SET_HOME, 0, [0], 2**31 - 1, -(2**31), 3e38) == DENIED
    assert h.command_int(Cmd.DO_SET_HOME, 0, [0], -353600000, 1491600000, 1e5) == DENIED
    assert (h.vehicle.home, h.vehicle.home_alt_amsl) == (home, amsl)
    # A NaN altitude in an absolute frame keeps the old home altitude.
    assert h.command_int(Cmd.DO_SET_HOME, 0, [0], -353600000, 1491600000, math.nan) == ACCEPTED
    assert h.vehicle.home_alt_amsl == amsl
    h.advance(1.0)
    h.assert_finite()


@pytest.mark.parametrize("value", [math.inf, -math.inf, math.nan, 1e38])
def test_param_set_out_of_range_keeps_the_value(value: float) -> None:
    h = Harness()
    for name in (b"WP_RADIUS", b"AIRSPEED_CRUISE"):
        before = h.vehicle.params[name.decode()]
        h.send(M.MAVLink_param_set_message(1, 1, name, value, M.MAV_PARAM_TYPE_REAL32))
        out = h.out()
        assert [m.param_value for m in of_type(out, "PARAM_VALUE")] == [before]
        assert of_type(out, "STATUSTEXT")
    assert h.ep.counters["rejected_params"] == 2


def test_param_names_are_c_strings_and_odd_names_are_ignored() -> None:
    h = Harness()
    h.send(M.MAVLink_param_set_message(1, 1, b"WP_RADIUS\x00JUNK", 80.0, 4))
    assert [m.param_id for m in of_type(h.out(), "PARAM_VALUE")] == ["WP_RADIUS"]
    assert h.vehicle.params["WP_RADIUS"] == 80.0
    for name in (b"", b"\xff\xfe", b"A" * 16, b"%s%n"):
        h.send(M.MAVLink_param_set_message(1, 1, name, 1.0, 9))
        h.send(M.MAVLink_param_request_read_message(1, 1, name, -1))
    h.send(M.MAVLink_param_request_read_message(1, 1, b"", 32767))
    assert h.out() == []
    assert h.ep.counters["unknown_params"] == 9


@pytest.mark.parametrize(
    ("command", "params", "result"),
    [
        (Cmd.NAV_WAYPOINT, (0, math.inf, 0, math.nan), M.MAV_MISSION_INVALID_PARAM2),
        (Cmd.NAV_LOITER_TIME, (math.nan, 0, 0, 0), M.MAV_MISSION_INVALID_PARAM1),
        (Cmd.NAV_LOITER_UNLIM, (0, 0, math.nan, 0), M.MAV_MISSION_INVALID_PARAM3),
        (Cmd.NAV_LOITER_TURNS, (2, 0, 1e38, 0), M.MAV_MISSION_INVALID_PARAM3),
        (Cmd.DO_JUMP, (math.nan, 1, 0, 0), M.MAV_MISSION_INVALID_PARAM1),
        (Cmd.DO_JUMP, (1, math.inf, 0, 0), M.MAV_MISSION_INVALID_PARAM2),
        (Cmd.DO_CHANGE_SPEED, (0, math.nan, 0, 0), M.MAV_MISSION_INVALID_PARAM2),
    ],
)
def test_mission_items_with_unusable_parameters_are_refused(
    command: int, params: tuple[float, ...], result: int
) -> None:
    h = Harness()
    h.send(M.MAVLink_mission_count_message(1, 1, 2, 0))
    h.out()
    h.send(M.MAVLink_mission_item_int_message(1, 1, 0, 6, 16, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0))
    h.out()
    frame_ = 2 if command in (Cmd.DO_JUMP, Cmd.DO_CHANGE_SPEED) else 6
    h.send(
        M.MAVLink_mission_item_int_message(
            1, 1, 1, frame_, command, 0, 1, *params, -353600000, 1491600000, 100, 0
        )
    )
    assert [a.type for a in of_type(h.out(), "MISSION_ACK")] == [result]
    assert h.vehicle.mission_items() == []


def test_mission_item_with_nan_altitude_is_invalid_param7_and_yaw_nan_is_kept() -> None:
    h = Harness()
    h.send(M.MAVLink_mission_count_message(1, 1, 2, 0))
    h.send(M.MAVLink_mission_item_int_message(1, 1, 0, 6, 16, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0))
    h.send(
        M.MAVLink_mission_item_int_message(
            1, 1, 1, 6, 16, 0, 1, 0, 0, 0, math.nan, -353600000, 1491600000, math.nan, 0
        )
    )
    assert [a.type for a in of_type(h.out(), "MISSION_ACK")] == [M.MAV_MISSION_INVALID_PARAM7]
    # QGroundControl sends a waypoint's yaw (param4) as NaN: stored as given.
    h.send(M.MAVLink_mission_count_message(1, 1, 2, 0))
    h.send(M.MAVLink_mission_item_int_message(1, 1, 0, 6, 16, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0))
    h.send(
        M.MAVLink_mission_item_int_message(
            1, 1, 1, 6, 16, 0, 1, 0, 0, 0, math.nan, -353600000, 1491600000, 90, 0
        )
    )
    assert [a.type for a in of_type(h.out(), "MISSION_ACK")] == [M.MAV_MISSION_ACCEPTED]
    assert math.isnan(h.vehicle.mission_items()[1].param4)


@pytest.mark.parametrize(
    ("command", "params"),
    [
        (Cmd.DO_SET_MODE, (math.nan, 10)),
        (Cmd.DO_SET_MODE, (1, math.inf)),
        (Cmd.DO_SET_MISSION_CURRENT, (math.nan,)),
        (Cmd.DO_SET_MISSION_CURRENT, (1e38,)),
        (300, (math.inf,)),
        (Cmd.REQUEST_MESSAGE, (math.nan,)),
        (Cmd.REQUEST_MESSAGE, (-1e38,)),
        (Cmd.DO_REPOSITION, (-1, math.inf, 0, 0, -35.36, 149.16, 100)),
        (Cmd.DO_REPOSITION, (-1, 1, 1e38, 0, -35.36, 149.16, 100)),
        (Cmd.DO_REPOSITION, (-1, 1, 0, 0, math.inf, 149.16, 100)),
        (Cmd.DO_REPOSITION, (-1, 1, 0, 0, -35.36, 149.16, -1e38)),
        (186, (math.nan, 3)),
        (186, (100, math.nan)),
        (186, (100, 1)),  # MAV_FRAME_LOCAL_NED: not an altitude frame
        (Cmd.NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, math.inf)),
    ],
)
def test_commands_with_unusable_parameters_are_denied(
    command: int, params: tuple[float, ...]
) -> None:
    h = guided(Harness())
    before = (h.vehicle.mode, h.vehicle.armed, h.vehicle.guided_target, h.vehicle.current_seq())
    assert h.command(command, *params) == DENIED
    after = (h.vehicle.mode, h.vehicle.armed, h.vehicle.guided_target, h.vehicle.current_seq())
    assert after == before
    h.advance(1.0)
    h.assert_finite()


def test_flight_termination_with_nan_terminates_nothing() -> None:
    h = guided(Harness())
    assert h.command(185, math.nan) == ACCEPTED
    assert not h.vehicle.dead
    # A NaN is not the force-disarm magic: a disarm in flight fails, as unforced.
    assert h.command(Cmd.COMPONENT_ARM_DISARM, 0, math.nan) == M.MAV_RESULT_FAILED
    assert h.vehicle.armed


# --- drops, counters, bounds, the log ------------------------------------------------------


def test_a_message_that_cannot_be_packed_is_dropped_and_counted() -> None:
    h = Harness()
    h.ep.queue_now(M.MAVLink_message_interval_message(70000, 1))  # uint16 field overflows
    h.ep.queue_now(M.MAVLink_statustext_message(6, b"still here"))
    out = h.out()
    assert [m.text for m in of_type(out, "STATUSTEXT")] == ["still here"]
    assert not of_type(out, "MESSAGE_INTERVAL")
    assert h.ep.counters["pack_errors"] == 1


def test_a_builder_that_fails_drops_its_message_only(monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(v: Any, now: float) -> Any:
        return M.MAVLink_vfr_hud_message(0, 0, int(math.nan), 0, 0, 0)

    monkeypatch.setitem(telemetry.BUILDERS, M.MAVLINK_MSG_ID_VFR_HUD, broken)
    h = Harness()
    got = h.advance(2.0)
    assert not of_type(got, "VFR_HUD")
    assert of_type(got, "GLOBAL_POSITION_INT")
    assert h.ep.counters["build_errors"] >= 2


def test_garbage_from_many_ports_keeps_the_parser_table_bounded() -> None:
    h = Harness()
    rng = random.Random(3)
    for port in range(5000):
        h.send_bytes(b"\xfd" + rng.randbytes(40), peer=("10.0.0.1", port))
    assert len(h.ep._parsers) <= MAX_PARSERS
    assert h.ep.counters["parsers_evicted"] >= 5000 - MAX_PARSERS
    # Valid frames from many ports: the peers are bounded too, the static GCS kept.
    mav = M.MAVLink(None, srcSystem=9, srcComponent=9)
    for port in range(500):
        hb = M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mav)
        h.send_bytes(hb, peer=("10.0.0.2", port))
    assert len(h.ep.peers) <= MAX_PEERS
    assert h.peer in h.ep.peers
    assert len(h.ep._parsers) <= MAX_PARSERS
    # The ground station's parser survives a garbage flood from many ports.
    h.send(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    gcs_parser = h.ep._parsers[h.peer]
    for port in range(1000):
        h.send_bytes(b"\xfe\x01", peer=("10.0.0.3", port))
    assert h.ep._parsers[h.peer] is gcs_parser


def test_bad_input_is_logged_once_per_decade_without_traceback(
    caplog: pytest.LogCaptureFixture,
) -> None:
    h = Harness()
    with caplog.at_level(logging.DEBUG, logger="fw_sim"):
        for _ in range(1000):
            h.send(M.MAVLink_command_long_message(1, 1, 510, 0, 70000, 0, 0, 0, 0, 0, 0))
        h.out()
    lines = [r.getMessage() for r in caplog.records if r.name == "fw_sim.bad_input"]
    assert len(lines) == 4
    assert all(
        line.endswith(f"[{n} so far]") for line, n in zip(lines, (1, 10, 100, 1000), strict=True)
    )
    assert all(r.exc_info is None for r in caplog.records)
    assert "COMMAND_LONG 510 denied 1000" in h.sim.input_summary()
    assert h.sim.input_counters()["commands_denied"] == 1000


def test_bad_input_log_is_shared_by_the_vehicles_of_a_process() -> None:
    h = Harness(SimConfig(count=3))
    assert len({id(ep.bad_input) for ep in h.sim.endpoints}) == 1
    for k in range(3):
        sysid = h.sim.vehicles[k].sysid
        h.send(M.MAVLink_command_long_message(sysid, 1, 510, 0, 70000, 0, 0, 0, 0, 0, 0), k)
    assert h.sim.bad_input.counts["COMMAND_LONG 510 denied"] == 3


def test_power_of_ten_log_schedule(caplog: pytest.LogCaptureFixture) -> None:
    log = BadInputLog(logging.getLogger("test.bad_input"))
    with caplog.at_level(logging.WARNING, logger="test.bad_input"):
        for _ in range(12345):
            log.report("kind", "detail")
    assert [r.getMessage() for r in caplog.records] == [
        f"bad input (kind): detail [{n} so far]" for n in (1, 10, 100, 1000, 10000)
    ]
    assert log.summary() == "12345 bad inputs: kind 12345"


def test_autopilot_version_capability_name_is_looked_up_guarded() -> None:
    # pymavlink 2.4.50 renamed FLIGHT_INFORMATION to RESERVED2; either way the bit is 65536.
    assert endpoint_module.CAPABILITY_FLIGHT_INFORMATION == 65536
    h = Harness()
    assert h.command(Cmd.REQUEST_AUTOPILOT_CAPABILITIES, 1) == ACCEPTED
    h.send(M.MAVLink_command_long_message(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0))
    out = h.out()
    versions = of_type(out, "AUTOPILOT_VERSION")
    assert len(versions) == 1 and versions[0].capabilities & 65536


# --- fuzzing the whole endpoint ------------------------------------------------------------

_FLOATS = st.one_of(
    st.floats(width=32, allow_nan=True, allow_infinity=True),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e38, -1e38, 3.4e38, 70000.0, 1e15, 0.0]),
)


def _field(ctype: str, length: int, name: str) -> st.SearchStrategy[Any]:
    if name == "target_system":
        return st.sampled_from([0, 1, 2, 3])
    if ctype == "char":
        return st.binary(max_size=length)
    if ctype in ("float", "double"):
        one: st.SearchStrategy[Any] = _FLOATS
    else:
        low, high = INT_LIMITS[ctype]
        one = st.one_of(st.integers(low, high), st.sampled_from([low, high, 0, 1, 2, 3]))
    if length:
        return st.lists(one, min_size=length, max_size=length)
    return one


@st.composite
def hostile_messages(draw: st.DrawFn) -> Any:
    """A message of a type the endpoint handles, each field drawn from hostile values."""
    name = draw(st.sampled_from(HANDLED))
    cls = CLASSES[name]
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    args = []
    for field, ctype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        if field == "command":
            args.append(draw(st.sampled_from([*(int(c) for c in Cmd), 186, 300, 185])))
        elif field == "current" and name.startswith("MISSION_ITEM"):
            args.append(draw(st.sampled_from([0, 1, 2, 3])))
        else:
            args.append(draw(_field(ctype, lengths.get(field, 0), field)))
    return cls(*args)


def _damage(data: bytes, how: int, where: int) -> bytes:
    if how == 0 or not data:
        return data
    if how == 1:
        return data[: where % len(data)]
    k = where % (len(data) * 8)
    flipped = bytearray(data)
    flipped[k // 8] ^= 1 << (k % 8)
    return bytes(flipped)


_FUZZ_SETTINGS = settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)


@_FUZZ_SETTINGS
@given(
    st.lists(
        st.tuples(hostile_messages(), st.integers(0, 2), st.integers(0, 10_000)),
        min_size=1,
        max_size=12,
    ),
    st.sampled_from([None, PlaneMode.GUIDED, PlaneMode.AUTO, PlaneMode.LOITER]),
)
def test_hostile_fields_never_raise_and_state_stays_finite(
    msgs: list[tuple[Any, int, int]], airborne: PlaneMode | None
) -> None:
    h = Harness(SimConfig(count=2, airborne=airborne))
    for k, (msg, how, where) in enumerate(msgs):
        h.send_bytes(_damage(msg.pack(h.mav), how, where), k % 2)
        h.out(k % 2)
        h.advance(0.25)
    h.advance(3.0)
    h.assert_finite()
    assert h.sim.input_counters()["handler_errors"] == 0
    assert h.sim.input_counters()["build_errors"] == 0
    assert h.sim.input_counters()["pack_errors"] == 0


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.booleans())
def test_hostile_traffic_never_raises_and_state_stays_finite(seed: int, lethal: bool) -> None:
    h = Harness(SimConfig(count=3, airborne=PlaneMode.GUIDED))
    traffic = HostileTraffic(random.Random(seed), [1, 2, 3], lethal=lethal)
    kinds = set()
    for n in range(300):
        kind, data = traffic.datagram()
        kinds.add(kind)
        h.send_bytes(data, n % 3, peer=("fuzzer", n % 7))
        if n % 10 == 0:
            h.advance(0.05)
            h.out(1)
            h.out(2)
    h.advance(2.0)
    h.assert_finite()
    counters = h.sim.input_counters()
    assert counters["handler_errors"] == counters["build_errors"] == counters["pack_errors"] == 0
    assert kinds == set(HostileTraffic.KINDS)


@settings(max_examples=100, deadline=None)
@given(st.sampled_from(HANDLED), st.binary(max_size=255), st.integers(0, 255))
def test_checksummed_random_payloads_never_raise(name: str, payload: bytes, seq: int) -> None:
    h = guided(Harness())
    h.send_bytes(frame(CLASSES[name].id, payload, seq=seq))
    h.out()
    h.advance(1.0)
    h.assert_finite()
    assert h.ep.counters["handler_errors"] == 0


# --- a peer cannot make the host spin or fall ever further behind --------------------------


def test_a_1khz_stream_does_not_wake_the_host_between_physics_steps() -> None:
    h = Harness()
    assert h.command(Cmd.SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 1) == ACCEPTED
    got = h.advance(1.0)
    # Once per physics step at most (20 Hz at dt 0.05), as ArduPlane once per main loop.
    assert 19 <= len(of_type(got, "ATTITUDE")) <= 21
    sim = h.sim
    for _ in range(5):
        assert sim.next_deadline() == pytest.approx(sim.time + sim.fleet.dt)
        sim.advance_to(sim.next_deadline())
        h.out()


def test_a_speedup_the_cpu_cannot_follow_lets_time_slip() -> None:
    sim = Simulation(SimConfig())
    # A clock 10,000 simulated seconds ahead of the simulation: as if SIM_SPEEDUP were far
    # beyond what the CPU can step.
    clock = ScaledClock(1.0, start=10_000.0)
    host = UdpHost(sim, clock, base_port=0)
    try:
        host.run(on_tick=lambda t: host.stop())
    finally:
        host.close()
    # One turn steps a bounded amount, then the clock is brought back to the simulation.
    assert 0 < sim.time <= 5.0 + 1e-9
    assert host.counters["clock_slips"] == 1
    # The clock now runs on from where the simulation is.
    assert sim.time <= clock.now() < 1_000.0
