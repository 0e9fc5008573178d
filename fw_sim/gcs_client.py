"""A minimal scripted ground station over pymavlink: what the demo and the tests fly with.

It is an adapter (real sockets, wall-clock timeouts) and deliberately plain: connect, wait for
the heartbeat, upload and download missions with the mission protocol, send commands and wait
for their acknowledgements. Anything fancier belongs to a real GCS.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

M = mavlink2


class GcsError(RuntimeError):
    pass


class GcsClient:
    """One pymavlink connection to one vehicle (``udpout:127.0.0.1:PORT``)."""

    def __init__(
        self, url: str, *, sysid: int = 255, compid: int = 190, signing_key: bytes | None = None
    ) -> None:
        self.conn: Any = mavutil.mavlink_connection(
            url, source_system=sysid, source_component=compid, dialect="ardupilotmega"
        )
        # mavutil speaks MAVLink 1 until it hears MAVLink 2 (a process-wide switch): give
        # this connection a MAVLink 2 codec from the first byte, or signing cannot start.
        self.conn.mav = M.MAVLink(self.conn, srcSystem=sysid, srcComponent=compid)
        self.conn.WIRE_PROTOCOL_VERSION = "2.0"
        self.conn.first_byte = False
        self.conn.mav.robust_parsing = True
        if signing_key is not None:
            self.conn.setup_signing(signing_key, sign_outgoing=True)
        self.target_system = 0
        self.target_component = 1

    def close(self) -> None:
        self.conn.close()

    def __enter__(self) -> GcsClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def mav(self) -> Any:
        return self.conn.mav

    def send_heartbeat(self) -> None:
        self.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def connect(self, timeout: float = 10.0) -> Any:
        """Say hello until the vehicle's heartbeat arrives; returns it."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.send_heartbeat()
            hb = self.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            if hb is not None and hb.get_srcSystem() != 255:
                self.target_system = hb.get_srcSystem()
                self.target_component = hb.get_srcComponent()
                return hb
        raise GcsError("no HEARTBEAT from the vehicle")

    def drain(self) -> int:
        """Throw away everything already received; returns how many messages that was."""
        n = 0
        while self.conn.recv_match(blocking=False) is not None:
            n += 1
        return n

    def recv(
        self,
        types: str | Sequence[str],
        timeout: float = 5.0,
        condition: Callable[[Any], bool] | None = None,
    ) -> Any:
        """The next message of one of ``types`` (and meeting ``condition``), or None."""
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            msg = self.conn.recv_match(type=types, blocking=True, timeout=min(left, 0.5))
            if (
                msg is not None
                and msg.get_srcSystem() == self.target_system
                and (condition is None or condition(msg))
            ):
                return msg

    def command_long(self, command: int, *params: float, timeout: float = 5.0) -> int:
        """Send a COMMAND_LONG and return the MAV_RESULT of its COMMAND_ACK."""
        p = list(params) + [0.0] * (7 - len(params))
        self.mav.command_long_send(self.target_system, self.target_component, command, 0, *p)
        ack = self.recv("COMMAND_ACK", timeout, lambda m: m.command == command)
        if ack is None:
            raise GcsError(f"no COMMAND_ACK for command {command}")
        return int(ack.result)

    def command_int(
        self,
        command: int,
        frame: int,
        params: Sequence[float],
        x: int,
        y: int,
        z: float,
        timeout: float = 5.0,
    ) -> int:
        p = list(params) + [0.0] * (4 - len(params))
        self.mav.command_int_send(
            self.target_system, self.target_component, frame, command, 0, 0, *p, x, y, z
        )
        ack = self.recv("COMMAND_ACK", timeout, lambda m: m.command == command)
        if ack is None:
            raise GcsError(f"no COMMAND_ACK for command {command}")
        return int(ack.result)

    def set_mode(self, mode: int) -> int:
        return self.command_long(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)

    def arm(self) -> int:
        return self.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)

    def upload_mission(
        self,
        items: Sequence[Any],
        mission_type: int = 0,
        timeout: float = 10.0,
        drop: Callable[[int], bool] | None = None,
    ) -> int:
        """Upload MISSION_ITEM_INT messages; returns the MISSION_ACK type.

        ``drop(seq)`` returning True skips sending that item once (a lost packet).
        """
        self.mav.mission_count_send(
            self.target_system, self.target_component, len(items), mission_type
        )
        deadline = time.monotonic() + timeout
        dropped: set[int] = set()
        while time.monotonic() < deadline:
            msg = self.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 2.0)
            if msg is None:
                continue
            if msg.get_type() == "MISSION_ACK":
                return int(msg.type)
            seq = msg.seq
            if drop is not None and seq not in dropped and drop(seq):
                dropped.add(seq)
                continue
            item = items[seq]
            item.target_system = self.target_system
            item.target_component = self.target_component
            self.mav.send(item)
        raise GcsError("mission upload timed out")

    def download_mission(self, mission_type: int = 0, timeout: float = 10.0) -> list[Any]:
        self.mav.mission_request_list_send(self.target_system, self.target_component, mission_type)
        count = self.recv("MISSION_COUNT", timeout)
        if count is None:
            raise GcsError("no MISSION_COUNT")
        items = []
        for seq in range(count.count):
            self.mav.mission_request_int_send(
                self.target_system, self.target_component, seq, mission_type
            )
            item = self.recv("MISSION_ITEM_INT", timeout, _has_seq(seq))
            if item is None:
                raise GcsError(f"no MISSION_ITEM_INT {seq}")
            items.append(item)
        self.mav.mission_ack_send(
            self.target_system, self.target_component, M.MAV_MISSION_ACCEPTED, mission_type
        )
        return items


def _has_seq(seq: int) -> Callable[[Any], bool]:
    return lambda m: bool(m.seq == seq)


def waypoint(
    seq: int,
    lat: float,
    lon: float,
    alt: float,
    *,
    command: int = 16,
    params: Sequence[float] = (0, 0, 0, 0),
    frame: int = 6,
) -> Any:
    """A MISSION_ITEM_INT (frame 6: global, altitude relative to home)."""
    p = list(params) + [0.0] * (4 - len(params))
    return M.MAVLink_mission_item_int_message(
        0, 0, seq, frame, command, 0, 1, *p, round(lat * 1e7), round(lon * 1e7), alt, 0
    )
