"""Sans-IO tests of the mission protocol: a manual clock, no sockets.

Every message a test GCS sends goes through a real pymavlink pack/parse round trip (so fields
have the wire's types and the source ids are real), and every reply is packed too, so a reply
pymavlink could not encode fails the test.
"""

from __future__ import annotations

import struct
from collections.abc import Hashable
from dataclasses import dataclass, field, replace
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from fw_sim.autopilot.mission import ACCEPTED_COMMANDS, Cmd, MissionItem, MissionStore, MissionType
from fw_sim.mavlink.mission_protocol import (
    ARDUPILOT,
    BROADCAST,
    GENERIC,
    TRANSITIONS,
    Action,
    Frame,
    Idle,
    MissionFlavour,
    MissionProtocol,
    MissionResult,
    Outgoing,
    Receiving,
    TxEvent,
    TxState,
)

VEH_SYS, VEH_COMP = 1, 1
GCS_SYS, GCS_COMP = 255, 190
MISSION, FENCE, RALLY = MissionType.MISSION, MissionType.FENCE, MissionType.RALLY
REL_ALT_INT = int(Frame.GLOBAL_RELATIVE_ALT_INT)

HOME = MissionItem(
    seq=0,
    frame=int(Frame.GLOBAL_INT),
    command=Cmd.NAV_WAYPOINT,
    x=-353632610,
    y=1491652300,
    z=584.0,
)
_PACKER = mavlink2.MAVLink(None, srcSystem=VEH_SYS, srcComponent=VEH_COMP)


class FakeHost:
    """A MissionHost that records what the protocol told it."""

    def __init__(self, store: MissionStore) -> None:
        self.store = store
        self.replaced: list[MissionType] = []
        self.current = 0

    def home_item(self) -> MissionItem:
        return HOME

    def on_plan_replaced(self, mission_type: MissionType) -> None:
        self.replaced.append(mission_type)

    def set_current(self, seq: int) -> bool:
        if 0 <= seq < len(self.store.items(MISSION)):
            self.current = seq
            return True
        return False

    def current_seq(self) -> int:
        return self.current


class RunningHost(FakeHost):
    """A host with the optional mission_running() extension."""

    running = True

    def mission_running(self) -> bool:
        return self.running


def wire(msg: Any, sysid: int = GCS_SYS, compid: int = GCS_COMP) -> Any:
    """``msg`` as the vehicle would receive it: packed by a GCS, parsed by pymavlink."""
    tx = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    decoded = mavlink2.MAVLink(None).parse_buffer(msg.pack(tx))
    assert decoded is not None and len(decoded) == 1
    return decoded[0]


def assert_encodable(out: list[Outgoing]) -> None:
    for msg, _dest in out:
        msg.pack(_PACKER)


@dataclass
class Gcs:
    proto: MissionProtocol
    link: Hashable = ("127.0.0.1", 14550)
    sysid: int = GCS_SYS
    compid: int = GCS_COMP

    def send(self, msg: Any, now: float) -> list[Outgoing]:
        out = self.proto.handle_message(wire(msg, self.sysid, self.compid), self.link, now)
        assert_encodable(out)
        return out


@dataclass
class Rig:
    flavour: MissionFlavour
    capacity: int = 700
    running_host: bool = False
    store: MissionStore = field(init=False)
    host: FakeHost = field(init=False)
    proto: MissionProtocol = field(init=False)
    gcs: Gcs = field(init=False)

    def __post_init__(self) -> None:
        self.store = MissionStore(capacity=self.capacity)
        self.host = RunningHost(self.store) if self.running_host else FakeHost(self.store)
        self.proto = MissionProtocol(self.store, self.host, self.flavour, VEH_SYS, VEH_COMP)
        self.gcs = Gcs(self.proto)

    def timer(self, now: float) -> list[Outgoing]:
        out = self.proto.handle_timer(now)
        assert_encodable(out)
        return out


# --- message builders (what a GCS sends) ---------------------------------------------------


def count_msg(n: int, mt: int = 0, target: int = VEH_SYS) -> Any:
    return mavlink2.MAVLink_mission_count_message(target, VEH_COMP, n, mt)


def item_int_msg(item: MissionItem, mt: int | None = None, seq: int | None = None) -> Any:
    return mavlink2.MAVLink_mission_item_int_message(
        VEH_SYS, VEH_COMP, item.seq if seq is None else seq, item.frame, item.command,
        item.current, item.autocontinue, item.param1, item.param2, item.param3, item.param4,
        item.x, item.y, item.z, item.mission_type if mt is None else mt,
    )  # fmt: skip


def item_float_msg(seq: int, lat: float, lon: float, alt: float, frame: int = 3) -> Any:
    return mavlink2.MAVLink_mission_item_message(
        VEH_SYS, VEH_COMP, seq, frame, Cmd.NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0, 0.0, lat, lon, alt, 0
    )


def request_list_msg(mt: int = 0) -> Any:
    return mavlink2.MAVLink_mission_request_list_message(VEH_SYS, VEH_COMP, mt)


def request_int_msg(seq: int, mt: int = 0) -> Any:
    return mavlink2.MAVLink_mission_request_int_message(VEH_SYS, VEH_COMP, seq, mt)


def request_msg(seq: int, mt: int = 0) -> Any:
    return mavlink2.MAVLink_mission_request_message(VEH_SYS, VEH_COMP, seq, mt)


def ack_msg(result: int = 0, mt: int = 0) -> Any:
    return mavlink2.MAVLink_mission_ack_message(VEH_SYS, VEH_COMP, result, mt)


def clear_msg(mt: int = 0) -> Any:
    return mavlink2.MAVLink_mission_clear_all_message(VEH_SYS, VEH_COMP, mt)


def set_current_msg(seq: int) -> Any:
    return mavlink2.MAVLink_mission_set_current_message(VEH_SYS, VEH_COMP, seq)


def wp(seq: int, lat_e7: int, lon_e7: int, alt: float = 100.0, cmd: int = Cmd.NAV_WAYPOINT,
       mt: MissionType = MISSION, frame: int = REL_ALT_INT) -> MissionItem:  # fmt: skip
    return MissionItem(seq=seq, frame=frame, command=cmd, x=lat_e7, y=lon_e7, z=alt,
                       mission_type=int(mt))  # fmt: skip


def five_items() -> list[MissionItem]:
    return [
        wp(0, -353632610, 1491652300, 0.0),  # a GCS's home placeholder under ArduPilot
        wp(1, -353621474, 1491651746, 30.0, cmd=Cmd.NAV_TAKEOFF),
        wp(2, -353640000, 1491660000, 100.0),
        replace(wp(3, -353650000, 1491670000, 100.0, cmd=Cmd.NAV_LOITER_TIME), param1=30.0),
        wp(4, 0, 0, 0.0, cmd=Cmd.NAV_RETURN_TO_LAUNCH, frame=int(Frame.MISSION)),
    ]


def fence_items() -> list[MissionItem]:
    corners = [(-353600000, 1491600000), (-353600000, 1491700000), (-353700000, 1491700000)]
    return [
        replace(wp(i, lat, lon, 0.0, cmd=Cmd.FENCE_POLYGON_VERTEX_INCLUSION, mt=FENCE,
                   frame=int(Frame.GLOBAL)), param1=3.0)
        for i, (lat, lon) in enumerate(corners)
    ]  # fmt: skip


def rally_items() -> list[MissionItem]:
    return [wp(i, -353650000 + i, 1491650000, 80.0, cmd=Cmd.NAV_RALLY_POINT, mt=RALLY)
            for i in range(2)]  # fmt: skip


def from_wire(m: Any) -> MissionItem:
    return MissionItem(
        seq=m.seq, frame=m.frame, command=m.command, current=m.current,
        autocontinue=m.autocontinue, param1=m.param1, param2=m.param2, param3=m.param3,
        param4=m.param4, x=m.x, y=m.y, z=m.z, mission_type=m.mission_type,
    )  # fmt: skip


def one(out: list[Outgoing]) -> tuple[Any, Hashable | None]:
    assert len(out) == 1, [m.get_type() for m, _ in out]
    return out[0]


def assert_ack(out: list[Outgoing], result: MissionResult, mt: int, gcs: Gcs) -> None:
    msg, dest = one(out)
    assert msg.get_type() == "MISSION_ACK"
    assert (MissionResult(msg.type), msg.mission_type) == (result, mt)
    assert (msg.target_system, msg.target_component, dest) == (gcs.sysid, gcs.compid, gcs.link)


def assert_request(out: list[Outgoing], seq: int, mt: int, gcs: Gcs,
                   kind: str = "MISSION_REQUEST_INT") -> None:  # fmt: skip
    msg, dest = one(out)
    assert (msg.get_type(), msg.seq, msg.mission_type) == (kind, seq, mt)
    assert (msg.target_system, msg.target_component, dest) == (gcs.sysid, gcs.compid, gcs.link)


def upload(gcs: Gcs, items: list[MissionItem], mt: MissionType = MISSION, now: float = 0.0) -> Any:
    """Upload ``items`` the way QGC does; returns the vehicle's final MISSION_ACK."""
    out = gcs.send(count_msg(len(items), int(mt)), now)
    for seq, item in enumerate(items):
        assert_request(out, seq, int(mt), gcs)
        out = gcs.send(item_int_msg(item), now)
    msg, _ = one(out)
    assert msg.get_type() == "MISSION_ACK"
    return msg


def download(gcs: Gcs, mt: MissionType = MISSION, now: float = 0.0) -> list[MissionItem]:
    msg, dest = one(gcs.send(request_list_msg(int(mt)), now))
    assert (msg.get_type(), msg.mission_type, dest) == ("MISSION_COUNT", int(mt), gcs.link)
    items = []
    for seq in range(msg.count):
        m, _ = one(gcs.send(request_int_msg(seq, int(mt)), now))
        assert (m.get_type(), m.seq, m.mission_type) == ("MISSION_ITEM_INT", seq, int(mt))
        items.append(from_wire(m))
    assert gcs.send(ack_msg(0, int(mt)), now) == []
    return items


def no_current(items: list[MissionItem]) -> list[MissionItem]:
    return [replace(i, current=0) for i in items]


# --- upload ------------------------------------------------------------------------------


@pytest.mark.parametrize("flavour", [GENERIC, ARDUPILOT], ids=lambda f: f.name)
def test_upload_of_five_items_is_accepted_and_replaces_the_plan(flavour: MissionFlavour) -> None:
    rig = Rig(flavour)
    items = five_items()
    ack = upload(rig.gcs, items)
    assert MissionResult(ack.type) is MissionResult.ACCEPTED
    assert ack.mission_type == 0
    # Stored exactly as uploaded, item 0 included (ArduPilot's home placeholder is kept as given).
    assert rig.store.items(MISSION) == items
    assert rig.host.replaced == [MISSION]
    assert rig.proto.idle and rig.proto.get_timer() is None
    assert (rig.proto.stats.uploads_started, rig.proto.stats.uploads_completed) == (1, 1)


def test_upload_keeps_the_old_plan_until_the_last_item_arrives() -> None:
    rig = Rig(GENERIC)
    old = five_items()[:2]
    upload(rig.gcs, old)
    rig.gcs.send(count_msg(5), 1.0)
    rig.gcs.send(item_int_msg(five_items()[0]), 1.0)
    rig.gcs.send(item_int_msg(five_items()[1]), 1.0)
    assert rig.store.items(MISSION) == old
    assert rig.proto.state(MISSION) is TxState.RECEIVING
    assert rig.host.replaced == [MISSION]


def test_dropped_item_is_requested_again_exactly_at_the_timeout() -> None:
    rig = Rig(GENERIC)
    items = five_items()
    assert_request(rig.gcs.send(count_msg(5), 100.0), 0, 0, rig.gcs)
    assert rig.proto.get_timer() == 100.25  # the spec's 250 ms mission-item timeout
    assert_request(rig.gcs.send(item_int_msg(items[0]), 100.5), 1, 0, rig.gcs)
    # Item 1 is lost on the way.
    assert rig.proto.get_timer() == 100.75
    assert rig.timer(100.7499) == []
    assert_request(rig.timer(100.75), 1, 0, rig.gcs)
    assert rig.proto.stats.rerequests == 1
    assert rig.proto.get_timer() == 101.0
    for seq in range(1, 5):
        out = rig.gcs.send(item_int_msg(items[seq]), 100.8)
    assert_ack(out, MissionResult.ACCEPTED, 0, rig.gcs)
    assert rig.store.items(MISSION) == items


def test_ardupilot_requests_again_after_one_second() -> None:
    rig = Rig(ARDUPILOT)
    rig.gcs.send(count_msg(3), 10.0)
    assert rig.proto.get_timer() == 11.0
    assert rig.timer(10.999) == []
    assert_request(rig.timer(11.0), 0, 0, rig.gcs)


@pytest.mark.parametrize("flavour", [GENERIC, ARDUPILOT], ids=lambda f: f.name)
def test_retry_limit_gives_up_with_cancelled_and_keeps_the_old_mission(
    flavour: MissionFlavour,
) -> None:
    rig = Rig(flavour)
    old = five_items()[:3]
    upload(rig.gcs, old)
    t0 = 50.0
    rig.gcs.send(count_msg(4), t0)
    rig.gcs.send(item_int_msg(five_items()[0]), t0)  # then the GCS goes silent
    step = flavour.item_timeout
    for retry in range(1, flavour.max_retries + 1):
        due = t0 + retry * step
        assert rig.proto.get_timer() == pytest.approx(due)
        assert rig.timer(due - 1e-6) == []
        assert_request(rig.timer(due), 1, 0, rig.gcs)
    give_up = t0 + flavour.upload_give_up_after
    assert rig.proto.get_timer() == pytest.approx(give_up)
    assert rig.timer(give_up - 1e-6) == []
    assert_ack(rig.timer(give_up), MissionResult.OPERATION_CANCELLED, 0, rig.gcs)
    assert rig.proto.stats.rerequests == flavour.max_retries
    assert rig.proto.stats.uploads_timed_out == 1
    assert rig.store.items(MISSION) == old
    assert rig.host.replaced == [MISSION]  # only the first upload
    assert rig.proto.idle and rig.proto.get_timer() is None
    # ArduPilot: 7 re-requests at 1 s, cancelled 8 s after the last item (MissionItemProtocol).
    if flavour is ARDUPILOT:
        assert give_up - t0 == 8.0


def test_out_of_sequence_item_rerequests_the_expected_one_and_ignores_received_ones() -> None:
    rig = Rig(GENERIC)
    items = five_items()[:3]
    rig.gcs.send(count_msg(3), 0.0)
    assert_request(rig.gcs.send(item_int_msg(items[0]), 0.0), 1, 0, rig.gcs)
    # Item 2 overtakes item 1: dropped, item 1 asked for again.
    assert_request(rig.gcs.send(item_int_msg(items[2]), 0.1), 1, 0, rig.gcs)
    # A late duplicate of item 0 with different content: already received, ignored.
    assert_request(rig.gcs.send(item_int_msg(replace(items[0], z=999.0)), 0.1), 1, 0, rig.gcs)
    assert rig.proto.stats.out_of_sequence == 2
    assert rig.proto.get_timer() == pytest.approx(0.35)
    assert_request(rig.gcs.send(item_int_msg(items[1]), 0.2), 2, 0, rig.gcs)
    assert_ack(rig.gcs.send(item_int_msg(items[2]), 0.2), MissionResult.ACCEPTED, 0, rig.gcs)
    assert rig.store.items(MISSION) == items


def test_ardupilot_nacks_out_of_sequence_items_and_keeps_the_upload_open() -> None:
    rig = Rig(ARDUPILOT)
    items = five_items()[:3]
    rig.gcs.send(count_msg(3), 0.0)
    rig.gcs.send(item_int_msg(items[0]), 0.0)
    out = rig.gcs.send(item_int_msg(items[2]), 0.1)
    assert_ack(out, MissionResult.INVALID_SEQUENCE, 0, rig.gcs)
    assert rig.proto.state(MISSION) is TxState.RECEIVING
    assert rig.proto.get_timer() == 1.0  # the NACK does not move the re-request timer
    rig.gcs.send(item_int_msg(items[1]), 0.2)
    assert_ack(rig.gcs.send(item_int_msg(items[2]), 0.2), MissionResult.ACCEPTED, 0, rig.gcs)
    assert rig.store.items(MISSION) == items


def test_item_beyond_count_is_invalid_sequence_and_aborts_the_upload() -> None:
    rig = Rig(GENERIC)
    old = five_items()[:1]
    upload(rig.gcs, old)
    rig.gcs.send(count_msg(2), 1.0)
    out = rig.gcs.send(item_int_msg(five_items()[0], seq=7), 1.0)
    assert_ack(out, MissionResult.INVALID_SEQUENCE, 0, rig.gcs)
    assert rig.proto.idle and rig.store.items(MISSION) == old


@pytest.mark.parametrize("flavour", [GENERIC, ARDUPILOT], ids=lambda f: f.name)
def test_count_above_capacity_is_no_space(flavour: MissionFlavour) -> None:
    rig = Rig(flavour, capacity=4)
    out = rig.gcs.send(count_msg(5), 0.0)
    assert_ack(out, MissionResult.NO_SPACE, 0, rig.gcs)
    assert rig.proto.idle and rig.proto.stats.uploads_rejected == 1
    ack = upload(rig.gcs, five_items()[:4], now=1.0)
    assert MissionResult(ack.type) is MissionResult.ACCEPTED


@pytest.mark.parametrize(
    ("item", "result"),
    [
        (wp(1, 0, 0, cmd=183), MissionResult.UNSUPPORTED),  # DO_SET_SERVO: not flown here
        (wp(1, 0, 0, cmd=Cmd.NAV_RALLY_POINT), MissionResult.UNSUPPORTED),  # rally cmd in a plan
        (wp(1, 0, 0, frame=int(Frame.LOCAL_NED)), MissionResult.UNSUPPORTED_FRAME),
        (wp(1, 900_000_001, 0), MissionResult.INVALID_PARAM5_X),
        (wp(1, 0, -1_800_000_001), MissionResult.INVALID_PARAM6_Y),
    ],
    ids=["command", "wrong-type-command", "frame", "lat", "lon"],
)
def test_invalid_item_is_rejected_and_leaves_the_old_plan(
    item: MissionItem, result: MissionResult
) -> None:
    rig = Rig(GENERIC)
    old = five_items()
    upload(rig.gcs, old)
    rig.gcs.send(count_msg(3), 1.0)
    rig.gcs.send(item_int_msg(five_items()[0]), 1.0)
    assert_ack(rig.gcs.send(item_int_msg(item), 1.0), result, 0, rig.gcs)
    assert rig.store.items(MISSION) == old
    assert rig.proto.idle and rig.proto.get_timer() is None
    assert rig.host.replaced == [MISSION]


def test_large_coordinates_are_fine_for_non_positional_commands() -> None:
    rig = Rig(GENERIC)
    jump = replace(wp(0, 2_000_000_000, 2_000_000_000, cmd=Cmd.DO_JUMP), param1=1.0, param2=3.0)
    ack = upload(rig.gcs, [jump])
    assert MissionResult(ack.type) is MissionResult.ACCEPTED


def test_new_count_from_the_same_peer_restarts_the_upload() -> None:
    rig = Rig(GENERIC)
    items = five_items()
    rig.gcs.send(count_msg(3), 0.0)
    rig.gcs.send(item_int_msg(items[0]), 0.0)
    assert_request(rig.gcs.send(count_msg(2), 0.1), 0, 0, rig.gcs)
    rig.gcs.send(item_int_msg(items[3], seq=0), 0.1)
    assert_ack(rig.gcs.send(item_int_msg(items[4], seq=1), 0.1), MissionResult.ACCEPTED, 0,
               rig.gcs)  # fmt: skip
    assert [i.command for i in rig.store.items(MISSION)] == [items[3].command, items[4].command]
    assert rig.proto.stats.uploads_started == 2


def test_other_peer_is_denied_while_an_upload_runs() -> None:
    rig = Rig(GENERIC)
    other = Gcs(rig.proto, link=("10.0.0.9", 14551), sysid=254, compid=191)
    items = five_items()[:2]
    rig.gcs.send(count_msg(2), 0.0)
    for msg in (count_msg(1), request_list_msg(), request_int_msg(0), clear_msg()):
        assert_ack(other.send(msg, 0.05), MissionResult.DENIED, 0, other)
    assert_ack(other.send(item_int_msg(items[0]), 0.05), MissionResult.DENIED, 0, other)
    assert rig.proto.stats.denied == 5
    transaction = rig.proto.transaction(MISSION)
    assert isinstance(transaction, Receiving) and transaction.peer.link == rig.gcs.link
    rig.gcs.send(item_int_msg(items[0]), 0.1)
    assert_ack(rig.gcs.send(item_int_msg(items[1]), 0.1), MissionResult.ACCEPTED, 0, rig.gcs)
    assert rig.store.items(MISSION) == items
    # Once idle again, the other GCS may upload.
    assert_request(other.send(count_msg(1), 0.2), 0, 0, other)


def test_generic_uploader_can_cancel_but_ardupilot_ignores_it() -> None:
    generic, ardupilot = Rig(GENERIC), Rig(ARDUPILOT)
    for rig in (generic, ardupilot):
        rig.gcs.send(count_msg(3), 0.0)
        assert rig.gcs.send(ack_msg(int(MissionResult.OPERATION_CANCELLED)), 0.1) == []
    assert generic.proto.idle and generic.proto.get_timer() is None
    assert generic.proto.stats.uploads_cancelled == 1
    assert ardupilot.proto.state(MISSION) is TxState.RECEIVING
    assert ardupilot.proto.stats.stray == 1
    assert_request(ardupilot.timer(1.0), 0, 0, ardupilot.gcs)


def test_resent_final_item_after_a_lost_ack_is_acked_again() -> None:
    rig = Rig(GENERIC)
    items = five_items()
    upload(rig.gcs, items)
    # The GCS never saw the ACCEPTED and sends its last item again.
    assert_ack(rig.gcs.send(item_int_msg(items[4]), 1.0), MissionResult.ACCEPTED, 0, rig.gcs)
    assert rig.host.replaced == [MISSION] and rig.proto.stats.reacks == 1
    # Any other item with no upload in progress is an error.
    assert_ack(rig.gcs.send(item_int_msg(items[2]), 1.1), MissionResult.ERROR, 0, rig.gcs)


def test_count_zero_clears_the_plan() -> None:
    rig = Rig(GENERIC)
    upload(rig.gcs, five_items())
    assert_ack(rig.gcs.send(count_msg(0), 1.0), MissionResult.ACCEPTED, 0, rig.gcs)
    assert rig.store.items(MISSION) == []
    assert rig.host.replaced == [MISSION, MISSION]


# --- legacy MISSION_ITEM / MISSION_REQUEST -------------------------------------------------


def test_legacy_mission_item_upload_is_converted_to_dege7() -> None:
    rig = Rig(GENERIC)
    rig.gcs.send(count_msg(2), 0.0)
    # A float GCS answers MISSION_REQUEST_INT with MISSION_ITEM: from then on it is asked with
    # MISSION_REQUEST.
    out = rig.gcs.send(item_float_msg(0, 47.25, 8.5, 120.0), 0.0)
    assert_request(out, 1, 0, rig.gcs, kind="MISSION_REQUEST")
    assert_request(rig.timer(0.25), 1, 0, rig.gcs, kind="MISSION_REQUEST")
    lat, lon = 47.3977419, 8.5455938
    out = rig.gcs.send(item_float_msg(1, lat, lon, 50.0, frame=int(Frame.MISSION)), 0.3)
    assert_ack(out, MissionResult.ACCEPTED, 0, rig.gcs)
    first, second = rig.store.items(MISSION)
    assert (first.x, first.y, first.z, first.frame) == (472500000, 85000000, 120.0, 3)
    # MAV_FRAME_MISSION carries x/y as-is (not positions); float32 on the wire, then rounded.
    assert (second.x, second.y) == (round(lat), round(lon))


def test_legacy_item_coordinates_are_scaled_from_the_float32_on_the_wire() -> None:
    rig = Rig(GENERIC)
    lat, lon = 47.3977419, 8.5455938
    rig.gcs.send(count_msg(1), 0.0)
    rig.gcs.send(item_float_msg(0, lat, lon, 50.0), 0.0)
    f32 = struct.unpack("<ff", struct.pack("<ff", lat, lon))
    (item,) = rig.store.items(MISSION)
    assert (item.x, item.y) == (round(f32[0] * 1e7), round(f32[1] * 1e7))
    assert abs(item.x - 473977419) < 20  # float32 keeps about 1e-6 degree


def test_legacy_item_with_a_nan_latitude_is_invalid_param5() -> None:
    rig = Rig(GENERIC)
    rig.gcs.send(count_msg(1), 0.0)
    out = rig.gcs.send(item_float_msg(0, float("nan"), 8.5, 50.0), 0.0)
    assert_ack(out, MissionResult.INVALID_PARAM5_X, 0, rig.gcs)
    assert rig.store.items(MISSION) == []


def test_legacy_request_gets_mission_item_int_generic_and_mission_item_ardupilot() -> None:
    for flavour, kind in ((GENERIC, "MISSION_ITEM_INT"), (ARDUPILOT, "MISSION_ITEM")):
        rig = Rig(flavour)
        upload(rig.gcs, five_items())
        msg, _ = one(rig.gcs.send(request_msg(2), 1.0))
        assert (msg.get_type(), msg.seq) == (kind, 2)
        if kind == "MISSION_ITEM":
            assert msg.x == pytest.approx(-35.364, abs=1e-5)
            assert msg.y == pytest.approx(149.166, abs=1e-5)
        else:
            assert (msg.x, msg.y) == (-353640000, 1491660000)


# --- download ----------------------------------------------------------------------------


def test_generic_download_equals_upload() -> None:
    rig = Rig(GENERIC)
    items = five_items()
    upload(rig.gcs, items)
    rig.host.current = 2
    got = download(rig.gcs, now=1.0)
    assert no_current(got) == items
    assert [i.current for i in got] == [0, 0, 1, 0, 0]  # "whether the item is the current one"
    assert rig.proto.idle and rig.proto.stats.downloads_completed == 1


def test_ardupilot_download_returns_home_as_item_zero() -> None:
    rig = Rig(ARDUPILOT)
    items = five_items()
    upload(rig.gcs, items)
    got = no_current(download(rig.gcs, now=1.0))
    assert len(got) == 5
    assert got[0] == HOME
    assert got[0] != items[0]  # the uploaded placeholder is stored, but home is what reads back
    assert got[1:] == items[1:]
    assert rig.store.items(MISSION)[0] == items[0]


def test_empty_plan_downloads_as_zero_items_generic_and_home_only_ardupilot() -> None:
    generic, ardupilot = Rig(GENERIC), Rig(ARDUPILOT)
    assert download(generic.gcs) == []
    assert no_current(download(ardupilot.gcs)) == [HOME]
    # ArduPilot's fence and rally plans have no home item.
    assert download(ardupilot.gcs, FENCE) == []


def test_download_of_a_missing_seq_is_invalid_sequence() -> None:
    rig = Rig(GENERIC)
    upload(rig.gcs, five_items()[:2])
    rig.gcs.send(request_list_msg(), 1.0)
    assert rig.proto.state(MISSION) is TxState.SENDING
    assert_ack(rig.gcs.send(request_int_msg(2), 1.0), MissionResult.INVALID_SEQUENCE, 0, rig.gcs)
    assert rig.proto.idle  # an error ends the operation
    assert rig.proto.stats.bad_requests == 1


def test_two_gcs_can_download_at_once_and_an_abandoned_download_is_forgotten() -> None:
    rig = Rig(GENERIC)
    other = Gcs(rig.proto, link=("10.0.0.9", 14551), sysid=254, compid=191)
    upload(rig.gcs, five_items())
    rig.gcs.send(request_list_msg(), 1.0)
    msg, dest = one(other.send(request_list_msg(), 1.0))
    assert (msg.count, dest) == (5, other.link)
    msg, dest = one(rig.gcs.send(request_int_msg(3), 1.1))
    assert (msg.get_type(), msg.seq, dest) == ("MISSION_ITEM_INT", 3, rig.gcs.link)
    # Nobody ACKs: the bookkeeping lapses after the download timeout.
    assert rig.proto.get_timer() == pytest.approx(1.0 + GENERIC.download_timeout)
    assert rig.timer(1.0 + GENERIC.download_timeout) == []
    assert rig.proto.idle and rig.proto.stats.downloads_abandoned == 1


# --- fence and rally ---------------------------------------------------------------------


def test_fence_and_rally_are_stored_and_transferred_separately() -> None:
    rig = Rig(ARDUPILOT)
    mission, fence, rally = five_items(), fence_items(), rally_items()
    upload(rig.gcs, mission)
    assert MissionResult(upload(rig.gcs, fence, FENCE).type) is MissionResult.ACCEPTED
    assert MissionResult(upload(rig.gcs, rally, RALLY).type) is MissionResult.ACCEPTED
    assert rig.store.items(MISSION) == mission
    assert rig.store.items(FENCE) == fence
    assert rig.store.items(RALLY) == rally
    assert rig.host.replaced == [MISSION, FENCE, RALLY]
    assert no_current(download(rig.gcs, FENCE)) == fence
    assert no_current(download(rig.gcs, RALLY)) == rally


def test_fence_upload_does_not_block_a_mission_upload() -> None:
    rig = Rig(GENERIC)
    rig.gcs.send(count_msg(3, int(FENCE)), 0.0)
    upload(rig.gcs, five_items()[:2], now=0.1)
    assert rig.proto.state(FENCE) is TxState.RECEIVING
    assert rig.proto.state(MISSION) is TxState.IDLE


def test_waypoint_in_a_fence_upload_is_unsupported() -> None:
    rig = Rig(GENERIC)
    rig.gcs.send(count_msg(1, int(FENCE)), 0.0)
    out = rig.gcs.send(item_int_msg(wp(0, 0, 0, mt=FENCE)), 0.0)
    assert_ack(out, MissionResult.UNSUPPORTED, int(FENCE), rig.gcs)
    assert rig.store.items(FENCE) == []


def test_unknown_mission_type_is_unsupported() -> None:
    rig = Rig(GENERIC)
    assert_ack(rig.gcs.send(count_msg(3, 7), 0.0), MissionResult.UNSUPPORTED, 7, rig.gcs)
    # MAV_MISSION_TYPE_ALL means something only to MISSION_CLEAR_ALL.
    assert_ack(rig.gcs.send(request_list_msg(255), 0.0), MissionResult.UNSUPPORTED, 255, rig.gcs)
    assert rig.proto.idle and rig.proto.stats.unsupported_type == 2


# --- clear -------------------------------------------------------------------------------


def loaded_rig(flavour: MissionFlavour = GENERIC, running_host: bool = False) -> Rig:
    rig = Rig(flavour, running_host=running_host)
    upload(rig.gcs, five_items())
    upload(rig.gcs, fence_items(), FENCE)
    upload(rig.gcs, rally_items(), RALLY)
    rig.host.replaced.clear()
    return rig


def test_clear_empties_one_plan_and_tells_the_host() -> None:
    rig = loaded_rig()
    assert_ack(rig.gcs.send(clear_msg(0), 1.0), MissionResult.ACCEPTED, 0, rig.gcs)
    assert rig.store.items(MISSION) == []
    assert rig.store.items(FENCE) == fence_items()
    assert rig.host.replaced == [MISSION]


def test_clear_all_types_answers_once() -> None:
    rig = loaded_rig()
    assert_ack(rig.gcs.send(clear_msg(255), 1.0), MissionResult.ACCEPTED, 255, rig.gcs)
    assert all(rig.store.items(t) == [] for t in (MISSION, FENCE, RALLY))
    assert rig.host.replaced == [MISSION, FENCE, RALLY]


def test_clear_during_an_upload_is_denied_and_changes_nothing() -> None:
    rig = loaded_rig()
    rig.gcs.send(count_msg(2, int(FENCE)), 1.0)
    assert_ack(rig.gcs.send(clear_msg(255), 1.1), MissionResult.DENIED, 255, rig.gcs)
    assert rig.store.items(MISSION) == five_items()
    assert rig.host.replaced == []
    assert rig.proto.state(FENCE) is TxState.RECEIVING


def test_ardupilot_refuses_to_clear_a_running_mission_generic_does_not() -> None:
    ardupilot = loaded_rig(ARDUPILOT, running_host=True)
    assert_ack(ardupilot.gcs.send(clear_msg(0), 1.0), MissionResult.ERROR, 0, ardupilot.gcs)
    assert ardupilot.store.items(MISSION) == five_items()
    # ... but an empty upload still replaces it, as the page says.
    assert_ack(ardupilot.gcs.send(count_msg(0), 1.1), MissionResult.ACCEPTED, 0, ardupilot.gcs)
    assert ardupilot.store.items(MISSION) == []
    generic = loaded_rig(GENERIC, running_host=True)
    assert_ack(generic.gcs.send(clear_msg(0), 1.0), MissionResult.ACCEPTED, 0, generic.gcs)


# --- set current -------------------------------------------------------------------------


@pytest.mark.parametrize(("flavour", "total"), [(GENERIC, 5), (ARDUPILOT, 4)], ids=["g", "ap"])
def test_set_current_valid_broadcasts_mission_current(flavour: MissionFlavour, total: int) -> None:
    rig = Rig(flavour)
    upload(rig.gcs, five_items())
    msg, dest = one(rig.gcs.send(set_current_msg(3), 1.0))
    assert dest is BROADCAST
    assert (msg.get_type(), msg.seq, msg.total, msg.mission_state) == (
        "MISSION_CURRENT", 3, total, 0,
    )  # fmt: skip
    assert rig.host.current == 3 and rig.proto.stats.set_current_ok == 1


def test_set_current_invalid_broadcasts_a_statustext_and_changes_nothing() -> None:
    rig = Rig(GENERIC)
    upload(rig.gcs, five_items())
    rig.host.current = 1
    msg, dest = one(rig.gcs.send(set_current_msg(9), 1.0))
    assert dest is BROADCAST
    assert msg.get_type() == "STATUSTEXT"
    assert msg.severity == mavlink2.MAV_SEVERITY_WARNING and "9" in msg.text
    assert rig.host.current == 1 and rig.proto.stats.set_current_failed == 1


def test_mission_total_is_uint16_max_without_a_mission() -> None:
    assert Rig(GENERIC).proto.mission_total() == 0xFFFF
    rig = Rig(ARDUPILOT)
    upload(rig.gcs, five_items()[:1])  # only home
    assert rig.proto.mission_total() == 0xFFFF


# --- addressing and junk -----------------------------------------------------------------


def test_messages_for_another_system_are_ignored_broadcast_is_accepted() -> None:
    rig = Rig(GENERIC)
    assert rig.gcs.send(count_msg(2, target=7), 0.0) == []
    assert rig.proto.stats.not_for_us == 1 and rig.proto.idle
    assert_request(rig.gcs.send(count_msg(2, target=0), 0.0), 0, 0, rig.gcs)


def test_stray_ack_is_never_answered() -> None:
    rig = Rig(GENERIC)
    assert rig.gcs.send(ack_msg(0), 0.0) == []
    assert rig.gcs.send(ack_msg(0, 9), 0.0) == []
    assert rig.proto.stats.stray == 2


class _NoType:
    pass


class _BadType:
    def get_type(self) -> int:
        return 3


@pytest.mark.parametrize(
    "junk",
    [
        None,
        _NoType(),
        _BadType(),
        mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3),
        mavlink2.MAVLink_mission_count_message(VEH_SYS, VEH_COMP, -1, 0),
        mavlink2.MAVLink_mission_count_message(VEH_SYS, VEH_COMP, "five", 0),
        mavlink2.MAVLink_mission_count_message(None, VEH_COMP, 5, 0),
        mavlink2.MAVLink_mission_request_int_message(VEH_SYS, VEH_COMP, 2**20, 0),
        mavlink2.MAVLink_mission_item_int_message(
            VEH_SYS, VEH_COMP, 0, 6, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, 2**40, 0, 10.0, 0
        ),
        mavlink2.MAVLink_mission_item_message(
            VEH_SYS, VEH_COMP, 0, 6, 16, 0, 1, "p1", 0.0, 0.0, 0.0, 1.0, 2.0, 10.0, 0
        ),
        mavlink2.MAVLink_mission_ack_message(VEH_SYS, VEH_COMP, True, 0),
        mavlink2.MAVLink_mission_set_current_message(VEH_SYS, VEH_COMP, -3),
    ],
    ids=lambda j: type(j).__name__,
)
def test_malformed_input_is_counted_and_ignored(junk: Any) -> None:
    rig = Rig(GENERIC)
    upload(rig.gcs, five_items())
    rig.gcs.send(count_msg(2), 1.0)
    before = rig.proto.transaction(MISSION)
    assert rig.proto.handle_message(junk, rig.gcs.link, 1.1) == []
    assert rig.proto.stats.malformed + rig.proto.stats.ignored == 1
    assert rig.proto.transaction(MISSION) == before
    assert rig.store.items(MISSION) == five_items()


# --- the table ---------------------------------------------------------------------------


def test_transition_table_is_consistent() -> None:
    assert {action for action, _ in TRANSITIONS.values()} == set(Action)
    assert {state for state, _ in TRANSITIONS} == set(TxState)
    timers = {TxEvent.TIMER_RETRY, TxEvent.TIMER_GIVE_UP, TxEvent.TIMER_EXPIRE}
    assert not any(s is TxState.IDLE and e in timers for s, e in TRANSITIONS)
    # The only ways into RECEIVING are a MISSION_COUNT and the upload's own progress.
    into_receiving = {e for (s, e), (_, nxt) in TRANSITIONS.items() if nxt is TxState.RECEIVING}
    assert into_receiving == {
        TxEvent.UPLOAD_COUNT, TxEvent.ITEM_NEXT, TxEvent.ITEM_OUT_OF_SEQUENCE,
        TxEvent.ITEM_FOREIGN, TxEvent.BUSY, TxEvent.STRAY_ACK, TxEvent.TIMER_RETRY,
    }  # fmt: skip
    # The plan is only written on the way out of RECEIVING, by a completed upload.
    commits = [key for key, (action, _) in TRANSITIONS.items() if action is Action.COMMIT_UPLOAD]
    assert commits == [(TxState.RECEIVING, TxEvent.ITEM_LAST)]


def test_result_and_frame_values_match_the_dialect() -> None:
    for r in MissionResult:
        assert getattr(mavlink2, f"MAV_MISSION_{r.name}") == r.value
    for f in Frame:
        assert getattr(mavlink2, f"MAV_FRAME_{f.name}") == f.value


def test_flavours_are_reachable_from_the_class() -> None:
    assert MissionFlavour.ARDUPILOT is ARDUPILOT and MissionFlavour.GENERIC is GENERIC
    assert GENERIC.upload_give_up_after == pytest.approx(1.5)


# --- property: random traffic never raises and always ends idle -------------------------

_COMMANDS = [16, 20, 22, 177, 183, 5001, 5003, 5100, 9999]
_FRAMES = [0, 1, 2, 3, 5, 6, 10]
_TYPES = st.sampled_from([0, 0, 0, 1, 2, 7, 255])
_SEQ = st.integers(0, 6)
_F32 = st.floats(width=32, allow_nan=True, allow_infinity=True)
_LAT = st.sampled_from([0, 473977419, -900000000, 900000001, -(2**31), 2**31 - 1])


@st.composite
def _message(draw: st.DrawFn) -> Any:
    t = draw(st.sampled_from([VEH_SYS] * 6 + [0, 9]))
    c = draw(st.sampled_from([VEH_COMP] * 6 + [0, 42]))
    kind = draw(st.integers(0, 9))
    if kind == 0:
        return mavlink2.MAVLink_mission_count_message(
            t, c, draw(st.sampled_from([0, 1, 2, 3, 5, 6, 701])), draw(_TYPES)
        )
    if kind in (1, 2):
        return mavlink2.MAVLink_mission_item_int_message(
            t, c, draw(_SEQ), draw(st.sampled_from(_FRAMES)), draw(st.sampled_from(_COMMANDS)),
            draw(st.integers(0, 3)), 1, draw(_F32), 0.0, 0.0, 0.0, draw(_LAT), draw(_LAT),
            draw(_F32), draw(_TYPES),
        )  # fmt: skip
    if kind == 3:
        return mavlink2.MAVLink_mission_item_message(
            t, c, draw(_SEQ), draw(st.sampled_from(_FRAMES)), draw(st.sampled_from(_COMMANDS)),
            0, 1, 0.0, 0.0, 0.0, 0.0, draw(_F32), draw(_F32), draw(_F32), draw(_TYPES),
        )  # fmt: skip
    if kind == 4:
        return mavlink2.MAVLink_mission_request_list_message(t, c, draw(_TYPES))
    if kind == 5:
        return mavlink2.MAVLink_mission_request_int_message(t, c, draw(_SEQ), draw(_TYPES))
    if kind == 6:
        return mavlink2.MAVLink_mission_request_message(t, c, draw(_SEQ), draw(_TYPES))
    if kind == 7:
        return mavlink2.MAVLink_mission_ack_message(t, c, draw(st.integers(0, 16)), draw(_TYPES))
    if kind == 8:
        return mavlink2.MAVLink_mission_clear_all_message(t, c, draw(_TYPES))
    return mavlink2.MAVLink_mission_set_current_message(t, c, draw(_SEQ))


_PEERS = [(("a", 1), 255, 190), (("b", 2), 254, 191)]
_STEP = st.tuples(_message(), st.integers(0, 1), st.sampled_from([0.0, 0.1, 0.26, 1.0, 3.0]))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    flavour=st.sampled_from([GENERIC, ARDUPILOT]),
    steps=st.lists(_STEP, max_size=40),
    running=st.booleans(),
)
def test_random_traffic_never_raises_and_always_ends_idle(
    flavour: MissionFlavour, steps: list[tuple[Any, int, float]], running: bool
) -> None:
    store = MissionStore(capacity=700)
    host = RunningHost(store)
    host.running = running
    proto = MissionProtocol(store, host, flavour, VEH_SYS, VEH_COMP)
    now = 0.0
    for msg, who, dt in steps:
        now += dt
        deadline = proto.get_timer()
        if deadline is not None and deadline <= now:
            assert_encodable(proto.handle_timer(now))
        link, sysid, compid = _PEERS[who]
        assert_encodable(proto.handle_message(wire(msg, sysid, compid), link, now))
    for _ in range(100):
        deadline = proto.get_timer()
        if deadline is None:
            break
        assert deadline >= now  # deadlines never lie in the past of the last call
        now = deadline
        assert_encodable(proto.handle_timer(now))
    assert proto.get_timer() is None
    assert proto.idle
    # Every pair the classifier produced is in the table.
    assert proto.stats.unexpected == 0
    # The host heard of every change to a plan, and plans hold only accepted items in order.
    assert len(host.replaced) == store.generation
    for t in (MISSION, FENCE, RALLY):
        plan = store.items(t)
        assert len(plan) <= store.capacity
        assert [i.seq for i in plan] == list(range(len(plan)))
        assert all(i.command in ACCEPTED_COMMANDS[t] and i.mission_type == t for i in plan)
    assert all(isinstance(proto.transaction(t), Idle) for t in (MISSION, FENCE, RALLY))
