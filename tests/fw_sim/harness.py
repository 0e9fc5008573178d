"""An in-process ground station for the sans-IO endpoint: send messages, step, read replies."""

from __future__ import annotations

from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as M

from fw_sim.simulation import SimConfig, Simulation

GCS = ("gcs", 14550)

# Every fleet array that positions, guidance or telemetry reads: all must stay finite.
FLEET_ARRAYS = (
    "east",
    "north",
    "alt",
    "alt_target",
    "heading",
    "bank",
    "yaw_rate",
    "speed",
    "speed_target",
    "climb",
    "max_bank",
    "l1_period",
    "l1_damping",
    "battery",
    "drain",
    "ae",
    "an",
    "be",
    "bn",
    "radius",
    "direction",
)


class Harness:
    """One simulation under a manual clock and a GCS (system 255, component 190) talking to it."""

    def __init__(self, config: SimConfig | None = None, peer: Any = GCS) -> None:
        self.sim = Simulation(config or SimConfig())
        self.peer = peer
        self.mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self.parser = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self.parser.robust_parsing = True
        for ep in self.sim.endpoints:
            ep.add_peer(peer, static=True)

    @property
    def ep(self) -> Any:
        return self.sim.endpoints[0]

    @property
    def vehicle(self) -> Any:
        return self.sim.vehicles[0]

    def send(self, msg: Any, k: int = 0) -> None:
        self.sim.endpoints[k].receive_datagram(msg.pack(self.mav), self.peer, self.sim.time)

    def send_bytes(self, data: bytes, k: int = 0, peer: Any = None) -> None:
        self.sim.endpoints[k].receive_datagram(data, peer or self.peer, self.sim.time)

    def out(self, k: int = 0) -> list[Any]:
        """Everything endpoint ``k`` sends now, decoded; a frame that does not parse fails."""
        got: list[Any] = []
        for data, _ in self.sim.endpoints[k].datagrams_to_send(self.sim.time):
            for m in self.parser.parse_buffer(data) or []:
                assert m.get_type() != "BAD_DATA", m
                got.append(m)
        return got

    def advance(self, seconds: float) -> list[Any]:
        """Run ``seconds`` in 0.05 s steps, collecting what vehicle 0 sends."""
        got: list[Any] = []
        steps = round(seconds / 0.05)
        base = self.sim.time
        for n in range(1, steps + 1):
            self.sim.advance_to(base + n * 0.05)
            got += self.out()
        return got

    def command(self, command: int, *params: float, k: int = 0) -> int:
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        sysid = self.sim.vehicles[k].sysid
        self.send(M.MAVLink_command_long_message(sysid, 1, command, 0, *p), k)
        return ack_of(self.out(k), command)

    def command_int(
        self, command: int, frame: int, params: list[float], x: int, y: int, z: float
    ) -> int:
        p = [float(v) for v in params] + [0.0] * (4 - len(params))
        self.send(M.MAVLink_command_int_message(1, 1, frame, command, 0, 0, *p, x, y, z))
        return ack_of(self.out(), command)

    def assert_finite(self) -> None:
        fleet = self.sim.fleet
        for name in FLEET_ARRAYS:
            values = getattr(fleet, name)
            assert np.all(np.isfinite(values)), (name, values)
        for v in self.sim.vehicles:
            assert np.isfinite([v.home.east, v.home.north, v.home.alt, v.home_alt_amsl]).all()
            if v.guided_target is not None:
                t = v.guided_target
                assert np.isfinite([t.east, t.north, t.alt]).all()
            for name in v.params:
                assert np.isfinite(v.params[name]), name


def ack_of(msgs: list[Any], command: int) -> int:
    acks = [m for m in msgs if m.get_type() == "COMMAND_ACK" and m.command == command]
    assert len(acks) == 1, msgs
    return int(acks[0].result)


def of_type(msgs: list[Any], kind: str) -> list[Any]:
    return [m for m in msgs if m.get_type() == kind]
