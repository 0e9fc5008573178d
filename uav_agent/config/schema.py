"""The scenario: one frozen tree of sections, its derived values and its cross-field checks.

``Scenario()`` is the paper's default setting (C1, 30 UAVs at 20 m/s, TC-Pipe, no failures);
``scenarios/defaults.yaml`` is the same tree written out with units. Derived values are
properties, so they follow the fields they come from.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Annotated

from uav_agent.config.enums import MobilityModel, RoutingScheme
from uav_agent.config.params import Param, Problem, fmt_number
from uav_agent.config.protocols import HelloConfig, MobilityConfig, RadioConfig, RoutingConfig
from uav_agent.config.sections import (
    EnergyConfig,
    FailuresConfig,
    RunConfig,
    SwarmConfig,
    TargetsConfig,
    WorldConfig,
)
from uav_agent.config.targets import Position

__all__ = ["MAX_MAP_CELLS", "MAX_UAVS", "SCHEME_MOBILITY", "Scenario"]

MAX_UAVS = 255
"""UAVs a scenario can have: each is a MAVLink system id, 1..255 (0 is broadcast), in the
engine's vehicle models (fw_sim's SYSID_THISMAV) as in a `gcs run`."""

MAX_MAP_CELLS = 1_000_000
"""Cells of the map grid at most (the paper's map has 3600): every UAV holds a pheromone map
of them, so a map of 1e12 cells is refused here rather than by a failed allocation."""

SCHEME_MOBILITY: dict[RoutingScheme, MobilityModel] = {
    RoutingScheme.AODV: MobilityModel.BS_CAP,
    RoutingScheme.PIPE: MobilityModel.BS_CAP,
    RoutingScheme.TC_PIPE: MobilityModel.BS_CAP,
    RoutingScheme.RELAY: MobilityModel.BS_CAP,
    RoutingScheme.CONCOV_PIPE: MobilityModel.CONCOV,
}
"""The mobility model each scheme is defined with (paper); ``mobility.model: auto`` takes it."""

# Schemes that only make sense with one mobility model: TC-Pipe's mask acts on the pheromone
# map, and ConCov-Pipe is by definition Pipe under ConCov.
_REQUIRED_MOBILITY = {
    RoutingScheme.TC_PIPE: MobilityModel.BS_CAP,
    RoutingScheme.CONCOV_PIPE: MobilityModel.CONCOV,
}


@dataclass(frozen=True, slots=True, kw_only=True)
class Scenario:
    """A complete, validated simulation scenario (build it with ``load_scenario``)."""

    name: Annotated[str, Param("", "Scenario name, used for results folders; non-empty.")] = (
        "defaults"
    )
    description: Annotated[str, Param("", "Free text describing the scenario.")] = ""
    world: WorldConfig = field(default_factory=WorldConfig)
    swarm: SwarmConfig = field(default_factory=SwarmConfig)
    targets: TargetsConfig = field(default_factory=TargetsConfig)
    failures: FailuresConfig = field(default_factory=FailuresConfig)
    run: RunConfig = field(default_factory=RunConfig)
    mobility: MobilityConfig = field(default_factory=MobilityConfig)
    hello: HelloConfig = field(default_factory=HelloConfig)
    routing: RoutingConfig = field(default_factory=RoutingConfig)
    radio: RadioConfig = field(default_factory=RadioConfig)
    energy: EnergyConfig = field(default_factory=EnergyConfig)

    # -- derived values -----------------------------------------------------------------------

    @property
    def mobility_model(self) -> MobilityModel:
        """The mobility model in effect (``auto`` resolved through the routing scheme)."""
        if self.mobility.model is MobilityModel.AUTO:
            return SCHEME_MOBILITY[self.routing.scheme]
        return self.mobility.model

    @property
    def target_positions(self) -> tuple[Position, ...]:
        """Target (east, north) positions in metres."""
        return self.targets.positions

    @property
    def failed_uavs(self) -> int:
        """Number of UAVs that fail: fraction * uavs, rounded (6 of 30 at 20 %)."""
        return round(self.failures.fraction * self.swarm.uavs)

    @property
    def delta_e_pct(self) -> float:
        """delta_e of the energy condition En_R > En_th + delta_e, in percent."""
        drain = self.energy.drain_pct_per_s(self.swarm.speed_mps)
        return self.routing.delta_e_factor * drain

    @property
    def link_stability_llt_s(self) -> float:
        """An RREQ is forwarded only over a link whose LLT exceeds this (the data TTL)."""
        return self.radio.ttl_s

    @property
    def mask_half_cells(self) -> tuple[int, int]:
        """Cells each side of the centre cell along the mask's long and short sides (10, 5)."""
        side = self.routing.mask_range_factor * self.world.radio_range_m
        long_half = round(side / self.world.cell_m)
        return long_half, long_half // 2

    @property
    def mask_cells(self) -> tuple[int, int]:
        """TC-Pipe mask size in cells, (long side, short side): 2L x L with L = R, (21, 11)."""
        long_half, short_half = self.mask_half_cells
        return 2 * long_half + 1, 2 * short_half + 1

    # -- checks -------------------------------------------------------------------------------

    def problems(self) -> Iterator[Problem]:
        """Every constraint between fields that this scenario breaks (none when valid)."""
        yield from self._world_problems()
        yield from self._time_problems()
        yield from self._protocol_problems()

    def warnings(self) -> list[str]:
        """Legal but doubtful settings, logged by the loader."""
        out: list[str] = []
        turn = self.swarm.min_turn_radius_m
        if self.swarm.loiter_radius_m < turn:
            out.append(
                f"swarm.loiter_radius_m ({fmt_number(self.swarm.loiter_radius_m)} m) is tighter "
                f"than the {turn:.0f} m turn radius at {fmt_number(self.swarm.speed_mps)} m/s "
                f"and {fmt_number(self.swarm.max_bank_deg)} deg bank"
            )
        return out

    def _world_problems(self) -> Iterator[Problem]:
        world = self.world
        if self.swarm.uavs > MAX_UAVS:
            yield Problem(
                ("swarm.uavs",),
                f"at most {MAX_UAVS} UAVs, one MAVLink system id each (1..{MAX_UAVS}), "
                f"got {self.swarm.uavs}",
            )
        cells = (world.width_m / world.cell_m) * (world.height_m / world.cell_m)
        if cells > MAX_MAP_CELLS:
            yield Problem(
                ("world.cell_m", "world.width_m", "world.height_m"),
                f"the map would have {cells:.3g} cells, more than {MAX_MAP_CELLS}: "
                "larger cells or a smaller map",
            )
            return
        for axis, extent in (("width_m", world.width_m), ("height_m", world.height_m)):
            cells = extent / world.cell_m
            if not math.isclose(cells, round(cells), abs_tol=1e-9):
                yield Problem(
                    (f"world.{axis}", "world.cell_m"),
                    f"must be a whole number of cells of {fmt_number(world.cell_m)} m, "
                    f"got {fmt_number(extent)}",
                )
        if not world.contains(world.bs_position_m):
            yield _outside("world.bs_position_m", world.bs_position_m)
        (ce, cn), (he, hn) = self.swarm.launch_center_m, self.swarm.launch_half_extent_m
        if not (world.contains((ce - he, cn - hn)) and world.contains((ce + he, cn + hn))):
            yield Problem(
                ("swarm.launch_center_m", "swarm.launch_half_extent_m", "world.width_m"),
                "the launch box must lie on the map",
            )
        if self.targets.set is not None and self.targets.positions_m:
            yield Problem(
                ("targets.positions_m", "targets.set"),
                "give either targets.set or targets.positions_m; set targets.set to null "
                "to use explicit positions",
            )
        for i, pos in enumerate(self.targets.positions):
            if not world.contains(pos):
                yield _outside(f"targets.positions_m[{i}]", pos, "targets.set")

    def _time_problems(self) -> Iterator[Problem]:
        run, fail = self.run, self.failures
        if run.metrics_start_s >= run.metrics_end_s:
            yield Problem(
                ("run.metrics_start_s", "run.metrics_end_s"),
                f"must be < run.metrics_end_s ({fmt_number(run.metrics_end_s)}), "
                f"got {fmt_number(run.metrics_start_s)}",
            )
        if run.metrics_end_s > run.duration_s:
            yield Problem(
                ("run.metrics_end_s", "run.duration_s"),
                f"must be <= run.duration_s ({fmt_number(run.duration_s)}), "
                f"got {fmt_number(run.metrics_end_s)}",
            )
        if fail.window_start_s > fail.window_end_s:
            yield Problem(
                ("failures.window_start_s", "failures.window_end_s"),
                f"must be <= failures.window_end_s ({fmt_number(fail.window_end_s)}), "
                f"got {fmt_number(fail.window_start_s)}",
            )
        if fail.fraction > 0 and fail.window_end_s > run.duration_s:
            yield Problem(
                ("failures.window_end_s", "run.duration_s", "failures.fraction"),
                f"must be <= run.duration_s ({fmt_number(run.duration_s)}) when failures "
                f"are on, got {fmt_number(fail.window_end_s)}",
            )
        if self.hello.jitter_s >= self.hello.period_s:
            yield Problem(
                ("hello.jitter_s", "hello.period_s"),
                f"must be < hello.period_s ({fmt_number(self.hello.period_s)}), "
                f"got {fmt_number(self.hello.jitter_s)}",
            )
        if self.energy.initial_min_pct > self.energy.initial_max_pct:
            yield Problem(
                ("energy.initial_min_pct", "energy.initial_max_pct"),
                f"must be <= energy.initial_max_pct ({fmt_number(self.energy.initial_max_pct)}),"
                f" got {fmt_number(self.energy.initial_min_pct)}",
            )

    def _protocol_problems(self) -> Iterator[Problem]:
        routing, mobility = self.routing, self.mobility
        if not math.isclose(routing.w1 + routing.w2, 1.0, abs_tol=1e-9):
            yield Problem(
                ("routing.w1", "routing.w2"),
                f"routing.w1 + routing.w2 must be 1, got {fmt_number(routing.w1 + routing.w2)}",
            )
        if routing.rrep_window_s <= routing.bs_answer_window_s:
            yield Problem(
                ("routing.rrep_window_s", "routing.bs_answer_window_s"),
                f"must be > routing.bs_answer_window_s ({fmt_number(routing.bs_answer_window_s)})"
                f", got {fmt_number(routing.rrep_window_s)}",
            )
        required = _REQUIRED_MOBILITY.get(routing.scheme)
        if required is not None and self.mobility_model is not required:
            yield Problem(
                ("mobility.model", "routing.scheme"),
                f"routing.scheme {routing.scheme.value} needs mobility.model {required.value} "
                f"or auto, got {mobility.model.value}",
            )
        if mobility.map_share_bits not in (6, 8, 16):
            yield Problem(
                ("mobility.map_share_bits",), f"must be 6, 8 or 16, got {mobility.map_share_bits}"
            )
        if mobility.patch_cells % 2 == 0:
            yield Problem(("mobility.patch_cells",), f"must be odd, got {mobility.patch_cells}")
        if not mobility.candidate_turns_deg:
            yield Problem(("mobility.candidate_turns_deg",), "needs at least one direction")
        if self.radio.data_rate_mbps > self.radio.channel_rate_mbps:
            yield Problem(
                ("radio.data_rate_mbps", "radio.channel_rate_mbps"),
                f"must be <= radio.channel_rate_mbps ({fmt_number(self.radio.channel_rate_mbps)})"
                f", got {fmt_number(self.radio.data_rate_mbps)}",
            )
        if not self.name.strip():
            yield Problem(("name",), "must not be empty")


def _outside(path: str, pos: Position, *related: str) -> Problem:
    return Problem(
        (path, *related, "world.width_m", "world.height_m"),
        f"({fmt_number(pos[0])}, {fmt_number(pos[1])}) is off the map",
    )
