"""The replay file: what the map page needs to redraw a run, one frame per simulated second.

``replay.jsonl.gz`` in a results folder is gzip-compressed newline-delimited JSON (layout in
docs/live.md): a header line, then one frame a sample (``sample_period_s``, 1 s). A frame
holds every UAV's position, heading and role (``f`` for a failed UAV: the alive flags), the
active route and pipe of every flow and the TC-Pipe masks as the nodes hold them, the cells
newly covered by searching UAVs since the previous frame, the route/mask/target/failure
records of that interval and the data packets generated and delivered so far. Radio links
are not stored: the page draws them from the positions and the range R in the header.

The recorder only reads the engine (no clock, no random draw, no state change), so a run
with a recording gives the same results as one without.
"""

from __future__ import annotations

import gzip
import json
import math
import zlib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcs.results.atomic import atomic_write_bytes
from uav_agent.config import Scenario
from uav_agent.core.agent import Role
from uav_agent.core.route_map import route_map_part

if TYPE_CHECKING:
    from gcs.engine.swarm import SwarmEngine

__all__ = [
    "EVENT_KINDS",
    "FORMAT",
    "REPLAY_FILE",
    "ROLE_CODES",
    "VERSION",
    "Replay",
    "ReplayError",
    "ReplayRecorder",
    "read_replay",
    "write_replay",
]

FORMAT = "gcs-replay"
VERSION = 1
REPLAY_FILE = "replay.jsonl.gz"
"""The replay's name in a results folder (the first seed's run)."""

ROLE_CODES: dict[Role, str] = {
    Role.SEARCH: "s",
    Role.TARGET: "t",
    Role.RELAY: "r",
    Role.HOME: "h",
}
FAILED = "f"
"""The role code of a UAV that is no longer alive."""

EVENT_KINDS = frozenset(
    {
        "route_up",
        "route_switch",
        "route_break",
        "mask_on",
        "mask_off",
        "flow_started",
        "target_found",
        "uav_failed",
    }
)
"""The records a frame carries (the rest, e.g. waypoints, are in events.jsonl)."""

FrameSink = Callable[[dict[str, Any]], None]


class ReplayError(ValueError):
    """A malformed replay file; the message is one line naming the file, line and field."""


class ReplayRecorder:
    """Builds the replay of one engine run: pass :meth:`observe` as the engine's observer.

    ``sink``, when given, also gets the header and every frame as it is made (the live page).
    """

    def __init__(self, scenario: Scenario, seed: int, sink: FrameSink | None = None) -> None:
        w = scenario.world
        self.header: dict[str, Any] = {
            "format": FORMAT,
            "version": VERSION,
            "scenario": scenario.name,
            "seed": seed,
            "scheme": str(scenario.routing.scheme),
            "n_uavs": scenario.swarm.uavs,
            "bs": [float(w.bs_position_m[0]), float(w.bs_position_m[1])],
            "targets": [[float(e), float(n)] for e, n in scenario.target_positions],
            "radio_range_m": float(w.radio_range_m),
            "map": {
                "width_m": float(w.width_m),
                "height_m": float(w.height_m),
                "cell_m": float(w.cell_m),
            },
            "duration_s": float(scenario.run.duration_s),
        }
        self.frames: list[dict[str, Any]] = []
        self._sink = sink
        self._covered: bytearray | None = None
        self._records_seen = 0
        if sink is not None:
            sink(self.header)

    def observe(self, engine: SwarmEngine, t: float) -> None:
        """One frame of ``engine`` at sample instant ``t`` (reads only)."""
        fleet = engine.fleet
        grid = engine.params.grid
        nx, ny, cell = grid.nx, grid.ny, grid.cell_m
        if self._covered is None:
            self._covered = bytearray(nx * ny)
        covered = self._covered
        alive = engine.alive[1:].tolist()
        east = fleet.east.tolist()
        north = fleet.north.tolist()
        roles = "".join(
            ROLE_CODES.get(a.role, "s") if alive[i] else FAILED for i, a in enumerate(engine.agents)
        )
        # Plain Python over a few dozen UAVs beats numpy's per-call overhead here. Cells as
        # gcs.metrics.coverage.cells_of: floor(position / cell), off the map skipped.
        fresh: list[int] = []
        width, height = nx * cell, ny * cell
        for i, code in enumerate(roles):
            e, n = east[i], north[i]
            if code == "s" and 0.0 <= e < width and 0.0 <= n < height:
                k = math.floor(n / cell) * nx + math.floor(e / cell)
                if not covered[k]:
                    covered[k] = 1
                    fresh.append(k)
        fresh.sort()
        routes: dict[str, list[int]] = {}
        pipes: dict[str, list[int]] = {}
        masks: list[dict[str, Any]] = []
        for k, node in enumerate(engine.nodes):
            if k > 0 and not alive[k - 1]:
                continue
            part = route_map_part(node, t)
            if "route" in part:
                routes[str(k)] = [int(x) for x in part["route"]]
            if "pipe" in part:
                pipes[str(k)] = [int(x) for x in part["pipe"]]
            if "mask" in part:
                masks.append({"node": k, **part["mask"]})
        records = engine.records
        events = [
            {"t": round(r.time_s, 3), "node": r.node_id, "kind": r.kind, **r.details}
            for r in records[self._records_seen :]
            if r.kind in EVENT_KINDS
        ]
        self._records_seen = len(records)
        generated = delivered = 0
        for node in engine.nodes:
            generated += node.radio.counters.get("data_packets_generated", 0)
            delivered += node.radio.counters.get("data_packets_delivered", 0)
        frame: dict[str, Any] = {
            "t": round(float(t), 3),
            "pos": [[round(e, 1), round(n, 1)] for e, n in zip(east, north, strict=True)],
            "hdg": [round(math.degrees(h)) % 360 for h in fleet.heading.tolist()],
            "role": roles,
            "routes": routes,
            "pipes": pipes,
            "masks": masks,
            "cov": fresh,
            "ev": events,
            "gen": generated,
            "dlv": delivered,
        }
        self.frames.append(frame)
        if self._sink is not None:
            self._sink(frame)

    def to_bytes(self) -> bytes:
        """The replay file's bytes (gzip, deterministic: no name or time in its header)."""
        return encode_replay(self.header, self.frames)


def encode_replay(header: Mapping[str, Any], frames: Iterable[Mapping[str, Any]]) -> bytes:
    """Header and frames as the replay file's bytes."""
    lines = [json.dumps(header, separators=(",", ":"), sort_keys=True)]
    lines += [json.dumps(f, separators=(",", ":"), sort_keys=True) for f in frames]
    return gzip.compress(("\n".join(lines) + "\n").encode(), compresslevel=6, mtime=0)


def write_replay(path: Path, data: bytes) -> None:
    """Write replay bytes atomically, like every file of a results folder."""
    atomic_write_bytes(path, data)


@dataclass(frozen=True, slots=True)
class Replay:
    """A read replay file: its header and frames, as JSON-ready data."""

    header: dict[str, Any]
    frames: list[dict[str, Any]]


_FRAME_KEYS: dict[str, type | tuple[type, ...]] = {
    "t": (int, float),
    "pos": list,
    "hdg": list,
    "role": str,
    "routes": dict,
    "pipes": dict,
    "masks": list,
    "cov": list,
    "ev": list,
    "gen": int,
    "dlv": int,
}


def read_replay(path: Path) -> Replay:
    """Read and check a replay file; :class:`ReplayError` (one line) if it is malformed."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ReplayError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        text = gzip.decompress(raw).decode()
    except (OSError, EOFError, zlib.error) as exc:
        raise ReplayError(f"{path}: not a gzip file ({' '.join(str(exc).split())})") from None
    except UnicodeDecodeError:
        raise ReplayError(f"{path}: not UTF-8 text") from None
    lines = text.splitlines()
    if not lines:
        raise ReplayError(f"{path}: empty, no header line")
    header = _json_line(path, 1, lines[0])
    if header.get("format") != FORMAT:
        raise ReplayError(f"{path}:1: format: expected {FORMAT!r}, got {header.get('format')!r}")
    if header.get("version") != VERSION:
        raise ReplayError(
            f"{path}:1: version: this reader knows {VERSION}, got {header.get('version')!r}"
        )
    n = header.get("n_uavs")
    if not isinstance(n, int) or isinstance(n, bool) or n < 0:
        raise ReplayError(f"{path}:1: n_uavs: expected an integer >= 0, got {n!r}")
    for key in ("bs", "targets", "radio_range_m", "map"):
        if key not in header:
            raise ReplayError(f"{path}:1: missing field {key!r}")
    frames: list[dict[str, Any]] = []
    last_t = -math.inf
    for no, line in enumerate(lines[1:], start=2):
        frame = _json_line(path, no, line)
        for key, kind in _FRAME_KEYS.items():
            value = frame.get(key)
            if value is None or not isinstance(value, kind) or isinstance(value, bool):
                raise ReplayError(f"{path}:{no}: {key}: missing or not a {_kind_name(kind)}")
        if len(frame["pos"]) != n or len(frame["hdg"]) != n or len(frame["role"]) != n:
            raise ReplayError(f"{path}:{no}: pos, hdg and role must have n_uavs = {n} entries")
        t = float(frame["t"])
        if not t > last_t:
            raise ReplayError(f"{path}:{no}: t: {t} does not follow {last_t}")
        last_t = t
        frames.append(frame)
    return Replay(header, frames)


def _json_line(path: Path, no: int, line: str) -> dict[str, Any]:
    try:
        value = json.loads(line)
    except json.JSONDecodeError as exc:
        raise ReplayError(f"{path}:{no}: not JSON ({exc.msg} at column {exc.colno})") from None
    if not isinstance(value, dict):
        raise ReplayError(f"{path}:{no}: expected a JSON object")
    return value


def _kind_name(kind: type | tuple[type, ...]) -> str:
    if isinstance(kind, tuple):
        return "number"
    return {list: "list", dict: "object", str: "string", int: "integer"}.get(kind, kind.__name__)
