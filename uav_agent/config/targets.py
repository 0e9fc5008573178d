"""The paper's target location sets C1-C6, read from its figure "Target locations".

The figure gives positions in km on the 6 km x 6 km map with the BS at [3, 0.2] km; here they
are local (east, north) metres from the map's south-west corner.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

from uav_agent.config.enums import TargetSet

__all__ = ["TARGET_SETS", "Position", "target_set_positions"]

Position = tuple[float, float]
"""A local (east, north) position in metres."""

TARGET_SETS: Mapping[TargetSet, tuple[Position, ...]] = MappingProxyType(
    {
        TargetSet.C1: ((1500.0, 5000.0),),
        TargetSet.C2: ((4000.0, 4000.0),),
        TargetSet.C3: ((2000.0, 2000.0),),
        TargetSet.C4: ((1000.0, 4500.0), (3000.0, 5000.0), (5000.0, 4500.0)),
        TargetSet.C5: ((1000.0, 4000.0), (3600.0, 2500.0), (5000.0, 4800.0)),
        TargetSet.C6: ((1000.0, 1500.0), (3000.0, 2000.0), (5000.0, 1500.0)),
    }
)


def target_set_positions(name: str | TargetSet) -> tuple[Position, ...]:
    """Positions (east, north metres) of a named target set; ``"c4"`` and ``"C4"`` both work.

    Raises ``ValueError`` for a name that is not C1-C6.
    """
    try:
        key = TargetSet(name.upper())
    except ValueError:
        known = ", ".join(s.value for s in TargetSet)
        raise ValueError(f"unknown target set {name!r}; known sets: {known}") from None
    return TARGET_SETS[key]
