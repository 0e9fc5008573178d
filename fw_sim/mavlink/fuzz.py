"""Hostile MAVLink datagrams for fuzzing fw_sim, from a seeded generator (no global RNG).

``HostileTraffic(rng, sysids).datagram()`` returns ``(kind, bytes)``: random bytes, frames with a
correct checksum around a random payload, well-formed messages of every type the endpoint
handles with hostile field values (NaN, infinities, 1e38, type limits, odd parameter names,
guided items with current 2 or 3), the known minimal killers, and truncated or bit-flipped
copies of those. The test suite and ``benchmarks/fw_sim_fuzz.py`` share it.
"""

from __future__ import annotations

import math
import random
import struct
from collections.abc import Callable, Sequence
from typing import Any, Final

from pymavlink.dialects.v20 import ardupilotmega as M

from fw_sim.autopilot.mission import Cmd

# Every message type the endpoint acts on, plus a few it ignores but a GCS may send.
HANDLED: Final[tuple[str, ...]] = (
    "HEARTBEAT",
    "COMMAND_LONG",
    "COMMAND_INT",
    "SET_MODE",
    "PARAM_REQUEST_LIST",
    "PARAM_REQUEST_READ",
    "PARAM_SET",
    "REQUEST_DATA_STREAM",
    "TIMESYNC",
    "MISSION_COUNT",
    "MISSION_ITEM_INT",
    "MISSION_ITEM",
    "MISSION_REQUEST_LIST",
    "MISSION_REQUEST_INT",
    "MISSION_REQUEST",
    "MISSION_ACK",
    "MISSION_CLEAR_ALL",
    "MISSION_SET_CURRENT",
    "SET_POSITION_TARGET_GLOBAL_INT",
    "SET_POSITION_TARGET_LOCAL_NED",
    "RC_CHANNELS_OVERRIDE",
)
CLASSES: Final[dict[str, Any]] = {
    name: getattr(M, f"MAVLink_{name.lower()}_message") for name in HANDLED
}

HOSTILE_FLOATS: Final[tuple[float, ...]] = (
    math.nan,
    math.inf,
    -math.inf,
    1e38,
    -1e38,
    3.4e38,
    1e15,
    -1e15,
    70000.0,
    65536.0,
    2.0**31,
    -(2.0**31),
    0.0,
    -0.0,
    1.0,
    -1.0,
    2.0,
    3.0,
    0.5,
    1e-45,
)
COMMANDS: Final[tuple[int, ...]] = (
    *(int(c) for c in Cmd),
    186,  # DO_CHANGE_ALTITUDE
    300,  # MISSION_START
    0,
    65535,
)
# Inputs that legitimately kill a vehicle; a dead vehicle hears nothing, which would end the
# fuzzing of it, so they are only sent when asked for.
LETHAL_COMMANDS: Final[tuple[int, ...]] = (185,)  # DO_FLIGHTTERMINATION
LETHAL_PARAMS: Final[tuple[bytes, ...]] = (b"SIM_FAIL_TIME",)
PARAM_NAMES: Final[tuple[bytes, ...]] = (
    b"SYSID_THISMAV",
    b"WP_LOITER_RAD",
    b"WP_RADIUS",
    b"AIRSPEED_CRUISE",
    b"ROLL_LIMIT_DEG",
    b"NAVL1_PERIOD",
    b"NAVL1_DAMPING",
    b"BATT_CAPACITY",
    b"SIM_SPEEDUP",
    b"RTL_RADIUS",
    b"",
    b"\xff\xfe\xfd",
    b"WP_RADIUS\x00JUNK",
    b"A" * 16,
    b"%s%n%x",
    b"\x00" * 16,
)
INT_LIMITS: Final[dict[str, tuple[int, int]]] = {
    "uint8_t": (0, 0xFF),
    "int8_t": (-0x80, 0x7F),
    "uint16_t": (0, 0xFFFF),
    "int16_t": (-0x8000, 0x7FFF),
    "uint32_t": (0, 0xFFFFFFFF),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint64_t": (0, 2**64 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
}


def frame(
    msg_id: int, payload: bytes, *, seq: int = 0, sysid: int = 255, compid: int = 190
) -> bytes:
    """A MAVLink 2 frame around ``payload`` with a correct checksum (unsigned). Message ids
    the dialect does not know get a CRC_EXTRA of 0, so the parser rejects them as it should."""
    cls = M.mavlink_map.get(msg_id)
    crc_extra = cls.crc_extra if cls is not None else 0
    header = struct.pack(
        "<BBBBBBBHB",
        M.PROTOCOL_MARKER_V2,
        len(payload),
        0,
        0,
        seq & 0xFF,
        sysid & 0xFF,
        compid & 0xFF,
        msg_id & 0xFFFF,
        (msg_id >> 16) & 0xFF,
    )
    crc = M.x25crc(header[1:] + payload)
    crc.accumulate(bytes([crc_extra]))
    return header + payload + struct.pack("<H", crc.crc)


class HostileTraffic:
    """Datagrams a hostile or broken sender might send to vehicles ``sysids``."""

    KINDS: Final = (
        "random_bytes",
        "random_payload_frame",
        "hostile_command",
        "hostile_mission",
        "hostile_param",
        "hostile_message",
        "killer",
        "truncated",
        "bit_flipped",
    )

    def __init__(self, rng: random.Random, sysids: Sequence[int], *, lethal: bool = False) -> None:
        self.rng = rng
        self.sysids = list(sysids)
        self.commands = COMMANDS + LETHAL_COMMANDS if lethal else COMMANDS
        self.param_names = PARAM_NAMES + LETHAL_PARAMS if lethal else PARAM_NAMES
        self.mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self._makers: dict[str, Callable[[], bytes]] = {
            "random_bytes": self.random_bytes,
            "random_payload_frame": self.random_payload_frame,
            "hostile_command": lambda: self.pack(self.hostile_command()),
            "hostile_mission": lambda: self.pack(self.hostile_mission()),
            "hostile_param": lambda: self.pack(self.hostile_param()),
            "hostile_message": lambda: self.pack(self.hostile_message()),
            "killer": self.killer,
            "truncated": self.truncated,
            "bit_flipped": self.bit_flipped,
        }

    def datagram(self) -> tuple[str, bytes]:
        kind = self.rng.choice(self.KINDS)
        return kind, self._makers[kind]()

    # --- values ---------------------------------------------------------------------------

    def target(self) -> int:
        r = self.rng.random()
        if r < 0.8:
            return self.rng.choice(self.sysids)
        return 0 if r < 0.9 else self.rng.randrange(256)

    def float_value(self) -> float:
        if self.rng.random() < 0.7:
            return self.rng.choice(HOSTILE_FLOATS)
        return self.rng.uniform(-1e4, 1e4)

    def int_value(self, ctype: str) -> int:
        low, high = INT_LIMITS[ctype]
        r = self.rng.random()
        if r < 0.3:
            return self.rng.choice((low, high, 0, 1, 2, 3))
        if r < 0.5:
            return self.rng.randrange(low, high + 1)
        return max(low, min(high, self.rng.randrange(-10, 1000)))

    def field_value(self, ctype: str, length: int) -> Any:
        if ctype == "char":
            return self.rng.choice(self.param_names)[:length] if length else b"x"
        base = ctype
        if length:
            if base == "float":
                return [self.float_value() for _ in range(length)]
            return [self.int_value(base) for _ in range(length)]
        if base in ("float", "double"):
            return self.float_value()
        return self.int_value(base)

    # --- messages -------------------------------------------------------------------------

    def random_fields(self, name: str, **fixed: Any) -> Any:
        cls = CLASSES[name]
        lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
        args = []
        for field, ctype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
            if field in fixed:
                args.append(fixed[field])
            elif field == "target_system":
                args.append(self.target())
            elif field == "target_component":
                args.append(self.rng.choice((0, 1, 1, 1, 190)))
            else:
                args.append(self.field_value(ctype, lengths.get(field, 0)))
        return cls(*args)

    def hostile_command(self) -> Any:
        name = self.rng.choice(("COMMAND_LONG", "COMMAND_INT"))
        fixed: dict[str, Any] = {"command": self.rng.choice(self.commands)}
        if name == "COMMAND_INT":
            fixed["frame"] = self.rng.choice((0, 3, 5, 6, 10, 11, 2, 1, 255))
        return self.random_fields(name, **fixed)

    def hostile_mission(self) -> Any:
        name = self.rng.choice([n for n in HANDLED if n.startswith("MISSION_")])
        fixed: dict[str, Any] = {}
        if name in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            fixed["current"] = self.rng.choice((0, 1, 2, 3, 2, 3, 255))
            fixed["command"] = self.rng.choice(self.commands)
            fixed["frame"] = self.rng.choice((0, 2, 3, 5, 6, 10, 11, 1, 255))
            fixed["mission_type"] = self.rng.choice((0, 0, 1, 2, 255, 7))
        if name == "MISSION_COUNT":
            fixed["count"] = self.rng.choice((0, 1, 2, 5, 700, 701, 65535))
        if "seq" in CLASSES[name].fieldnames and self.rng.random() < 0.7:
            fixed["seq"] = self.rng.randrange(8)
        return self.random_fields(name, **fixed)

    def hostile_param(self) -> Any:
        name = self.rng.choice(("PARAM_SET", "PARAM_SET", "PARAM_REQUEST_READ"))
        return self.random_fields(name, param_id=self.rng.choice(self.param_names))

    def hostile_message(self) -> Any:
        return self.random_fields(self.rng.choice(HANDLED))

    def killer(self) -> bytes:
        """The minimal inputs that killed fw-sim before it validated its input (issue 13)."""
        t = self.rng.choice(self.sysids)
        which = self.rng.randrange(5)
        if which == 0:  # GET_MESSAGE_INTERVAL for an id beyond uint16: struct.error on pack
            msgs = [M.MAVLink_command_long_message(t, 1, 510, 0, 70000, 0, 0, 0, 0, 0, 0)]
        elif which == 1:  # an interval beyond int32, then read back
            msgs = [
                M.MAVLink_command_long_message(t, 1, 511, 0, 33, 1e15, 0, 0, 0, 0, 0),
                M.MAVLink_command_long_message(t, 1, 510, 0, 33, 0, 0, 0, 0, 0, 0),
            ]
        elif which == 2:  # a guided item with a NaN altitude
            msgs = [
                M.MAVLink_mission_item_int_message(
                    t, 1, 0, 6, 16, self.rng.choice((2, 3)), 1, 0, 0, 0, 0, 0, 0, math.nan, 0
                )
            ]
        elif which == 3:  # home far beyond the globe
            msgs = [
                M.MAVLink_command_long_message(t, 1, 179, 0, 0, 0, 0, 0, 1e38, -1e38, 1e38),
                M.MAVLink_command_int_message(
                    t, 1, 0, 179, 0, 0, 0, 0, 0, 0, 2**31 - 1, -(2**31), 3e38
                ),
            ]
        else:  # a parameter set to infinity
            msgs = [M.MAVLink_param_set_message(t, 1, b"WP_RADIUS", math.inf, 4)]
        return b"".join(self.pack(m) for m in msgs)

    def pack(self, msg: Any) -> bytes:
        data: bytes = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return data

    # --- frames ---------------------------------------------------------------------------

    def random_bytes(self) -> bytes:
        n = self.rng.randrange(0, 300)
        head = self.rng.choice((b"", b"\xfd", b"\xfe"))
        return head + self.rng.randbytes(n)

    def random_payload_frame(self) -> bytes:
        r = self.rng.random()
        if r < 0.8:
            cls = CLASSES[self.rng.choice(HANDLED)]
            msg_id = cls.id
            size = self.rng.randrange(0, 256) if self.rng.random() < 0.1 else cls.unpacker.size
        else:
            msg_id = self.rng.randrange(1 << 24)
            size = self.rng.randrange(0, 256)
        size = max(0, min(size, 255))
        payload = self.rng.randbytes(size)
        return frame(msg_id, payload, seq=self.rng.randrange(256))

    def _valid(self) -> bytes:
        pick = self.rng.randrange(3)
        if pick == 0:
            return self.pack(self.hostile_command())
        if pick == 1:
            return self.pack(self.hostile_mission())
        return self.pack(self.hostile_param())

    def truncated(self) -> bytes:
        data = self._valid()
        return data[: self.rng.randrange(len(data))]

    def bit_flipped(self) -> bytes:
        data = bytearray(self._valid())
        for _ in range(self.rng.randrange(1, 4)):
            k = self.rng.randrange(len(data) * 8)
            data[k // 8] ^= 1 << (k % 8)
        return bytes(data)
