"""The map frames of a SITL run (``gcs run --live`` and its ``replay.jsonl.gz``).

The same frames as the engine's (:mod:`gcs.live.replay`), built from what the ground station
knows: the vehicles' true positions (the telemetry monitor), each UAV's role (its latest
Ack), which UAVs are alive, and the records the agents stream. Routes and TC-Pipe masks
follow the ``route_up`` / ``route_switch`` / ``route_break`` and ``mask_on`` / ``mask_off``
records; pipes follow the sources' ``pipe`` records (shown while the source's route is);
headings are those of the last move.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcs.live.replay import (
    EVENT_KINDS,
    FAILED,
    REPLAY_FILE,
    ROLE_CODES,
    FrameSink,
    ReplayRecorder,
    write_replay,
)
from uav_agent.config import Scenario
from uav_agent.core.agent import Role

if TYPE_CHECKING:
    from gcs.live.command import LiveSession

__all__ = ["SitlFrameBuilder", "start_feed"]


def start_feed(
    args: argparse.Namespace, scenario: Scenario, seed: int
) -> tuple[SitlFrameBuilder, LiveSession | None] | str:
    """The run's frame builder and, with ``--live``, its map (or why not, in one line)."""
    live = None
    if args.live:
        from gcs.live.command import start_live

        started = start_live(args.live_port, args.live_wait, scenario.swarm.uavs, seed)
        if isinstance(started, str):
            return started
        live = started
    sink = None if live is None else live.sink
    return SitlFrameBuilder(scenario, seed, sink), live


def _ints(value: Any) -> list[int] | None:
    """``value`` if it is a list of ints (node ids, a cell), else None: the records come from
    the agents' processes, and a malformed one is no route, mask or pipe, never a crash."""
    if isinstance(value, list) and all(type(x) is int for x in value):
        return list(value)
    return None


class SitlFrameBuilder:
    """Pass :meth:`observe` as ``SitlOptions.observer``; ``to_bytes()`` is the replay."""

    def __init__(self, scenario: Scenario, seed: int, sink: FrameSink | None = None) -> None:
        self._replay = ReplayRecorder(scenario, seed, sink)
        self._sink = sink
        self._grid = (
            round(scenario.world.width_m / scenario.world.cell_m),
            round(scenario.world.height_m / scenario.world.cell_m),
            scenario.world.cell_m,
        )
        self._covered = bytearray(self._grid[0] * self._grid[1])
        self._seen = 0
        self._routes: dict[str, list[int]] = {}
        self._pipes: dict[str, list[int]] = {}
        self._masks: dict[int, dict[str, Any]] = {}
        self._last: list[tuple[float, float]] | None = None
        self._heading: list[int] = [0] * scenario.swarm.uavs
        self._half = self._half_cells(scenario)

    @staticmethod
    def _half_cells(scenario: Scenario) -> tuple[int, int]:
        from uav_agent.core.params import agent_params_from_scenario

        return agent_params_from_scenario(scenario).mask_half_cells

    @property
    def frames(self) -> list[dict[str, Any]]:
        return self._replay.frames

    def observe(self, runner: Any, t: float) -> None:
        """One frame at sample instant ``t`` of a ``gcs.sitl.run._Runner`` (reads only)."""
        n: int = runner.n
        pos = runner._positions()
        points = [(float(pos[k, 0]), float(pos[k, 1])) for k in range(1, n + 1)]
        alive = [bool(runner.uavs[k].live) if k in runner.uavs else False for k in range(1, n + 1)]
        roles_now: list[Role] = runner.roles
        roles = "".join(ROLE_CODES.get(roles_now[i], "s") if alive[i] else FAILED for i in range(n))
        if self._last is not None:
            for i, ((e0, n0), (e1, n1)) in enumerate(zip(self._last, points, strict=True)):
                if (e1 - e0) ** 2 + (n1 - n0) ** 2 > 1e-6:
                    self._heading[i] = round(math.degrees(math.atan2(e1 - e0, n1 - n0))) % 360
        self._last = points
        nx, ny, cell = self._grid
        fresh: list[int] = []
        for i, code in enumerate(roles):
            e, m = points[i]
            if code == "s" and 0.0 <= e < nx * cell and 0.0 <= m < ny * cell:
                c = math.floor(m / cell) * nx + math.floor(e / cell)
                if not self._covered[c]:
                    self._covered[c] = 1
                    fresh.append(c)
        records = runner.records
        events = []
        for r in records[self._seen :]:
            if r.kind == "pipe":
                self._follow_pipe(r.node_id, r.details)
                continue
            if r.kind not in EVENT_KINDS:
                continue
            events.append({"t": round(r.time_s, 3), "node": r.node_id, "kind": r.kind, **r.details})
            self._follow(r.node_id, r.kind, r.details)
        self._seen = len(records)
        for k, up in enumerate(alive, start=1):
            if not up:
                self._masks.pop(k, None)
                self._routes.pop(str(k), None)
        live = {0} | {k for k, up in enumerate(alive, start=1) if up}
        routes = {k: v for k, v in sorted(self._routes.items()) if set(v) <= live}
        frame: dict[str, Any] = {
            "t": round(float(t), 3),
            "pos": [[round(e, 1), round(m, 1)] for e, m in points],
            "hdg": list(self._heading),
            "role": roles,
            "routes": routes,
            # As the engine's frames: a source's pipe while its route is shown.
            "pipes": {k: v for k, v in sorted(self._pipes.items()) if k in routes},
            "masks": [{"node": k, **m} for k, m in sorted(self._masks.items())],
            "cov": sorted(fresh),
            "ev": events,
            "gen": int(sum(runner.generated.values())),
            "dlv": int(runner.bs.radio.ledger.totals(window=False)["delivered"]),
        }
        self._replay.frames.append(frame)
        if self._sink is not None:
            self._sink(frame)

    def _follow_pipe(self, node: int, details: dict[str, Any]) -> None:
        pipe = _ints(details.get("pipe"))
        if pipe:
            self._pipes[str(node)] = sorted(pipe)
        else:
            self._pipes.pop(str(node), None)

    def _follow(self, node: int, kind: str, details: dict[str, Any]) -> None:
        if kind in ("route_up", "route_switch"):
            route = _ints(details.get("route" if kind == "route_up" else "new"))
            if route is not None:
                self._routes[str(node)] = route
        elif kind == "route_break":
            self._routes.pop(str(node), None)
        elif kind == "mask_on":
            cell = _ints(details.get("cell"))
            if cell is not None:
                east_west = str(details.get("orientation", "")).replace("_", "-") == "east-west"
                self._masks[node] = {
                    "cell": cell,
                    "orientation": "east-west" if east_west else "north-south",
                    "half_long": self._half[0],
                    "half_short": self._half[1],
                }
        elif kind == "mask_off":
            self._masks.pop(node, None)

    def to_bytes(self) -> bytes:
        return self._replay.to_bytes()

    def finish(self, out: Path, live: LiveSession | None, status: str, partial: bool) -> None:
        """Write the replay into the results folder; with a live map, end it (see
        :meth:`gcs.live.command.LiveSession.finish`)."""
        if self.frames:
            write_replay(out / REPLAY_FILE, self.to_bytes())
        if live is not None:
            live.finish(status, out, linger=not partial)
