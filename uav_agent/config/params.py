"""Field metadata for the scenario schema: unit, meaning and valid range of each parameter.

Every leaf field of the schema is declared as ``Annotated[<type>, Param(unit, doc, ...)]``.
The loader reads the bounds to validate values; the renderer reads unit, doc and bounds to
write ``scenarios/defaults.yaml`` and the field table of ``docs/scenarios.md``. Bounds of a
tuple field apply to each of its numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["MAX_MAGNITUDE", "UNIT_CEILING", "UNIT_RESOLUTION", "Param", "Problem", "fmt_number"]

MAX_MAGNITUDE = 1e9
"""No number in a scenario is larger than this in magnitude, whatever its field: a value
beyond it is a typo (``1e300``), and would make the engine allocate or loop without end."""

UNIT_CEILING: dict[str, float] = {
    "s": 86_400.0,  # a day: longer than any battery-powered fixed-wing flight
    "m": 1_000_000.0,  # 1000 km: beyond any radio swarm's map
}
"""The upper bound of a field, by unit, when the field declares none (else MAX_MAGNITUDE)."""

UNIT_RESOLUTION: dict[str, float] = {"s": 1e-3}
"""The smallest positive value of a field declared ``gt=0``, by unit: a time step, period or
window under 1 ms is a typo, and at ``1e-300`` the clock would never move."""


def fmt_number(x: float) -> str:
    """A number as a person writes it: ``3000``, ``0.006``, ``2.5e-05``."""
    return f"{x:g}"


def _bound(x: float) -> str:
    """A bound exactly: ``1000000000``, ``4294967295`` (``:g`` would round them), ``0.001``."""
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e16 else fmt_number(x)


@dataclass(frozen=True, slots=True)
class Param:
    """Unit, one-paragraph meaning and bounds of one scenario parameter.

    ``unit`` is an SI unit (``m``, ``s``, ``m/s``, ``deg``, ``%``, ``Mbit/s``, ``B``) or ``1``
    for a dimensionless value; ``ge``/``gt``/``le``/``lt`` are inclusive/exclusive bounds.
    A field without an upper bound has its unit's ceiling (:data:`UNIT_CEILING`, else
    :data:`MAX_MAGNITUDE`), one without a lower bound ``-MAX_MAGNITUDE``: every number of the
    schema is bounded, by this one rule rather than field by field.
    """

    unit: str
    doc: str
    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None

    def _low(self) -> tuple[float, bool]:
        """The lower bound and whether it is inclusive."""
        if self.ge is not None:
            return self.ge, True
        if self.gt == 0 and self.unit in UNIT_RESOLUTION:
            return UNIT_RESOLUTION[self.unit], True
        if self.gt is not None:
            return self.gt, False
        return -MAX_MAGNITUDE, True

    def _high(self) -> tuple[float, bool]:
        """The upper bound and whether it is inclusive."""
        if self.le is not None:
            return self.le, True
        if self.lt is not None:
            return self.lt, False
        return UNIT_CEILING.get(self.unit, MAX_MAGNITUDE), True

    def admits(self, x: float) -> bool:
        """Whether ``x`` is a finite number within the bounds (NaN never is)."""
        (low, low_in), (high, high_in) = self._low(), self._high()
        above = x >= low if low_in else x > low
        below = x <= high if high_in else x < high
        # An int is compared exactly: math.isfinite(10**400) would raise OverflowError.
        finite = isinstance(x, int) or math.isfinite(x)
        return finite and above and below

    def range_text(self) -> str:
        """The bounds in words: ``"in [1, 1e+09]"``, ``"in (0, 86400]"``, ``"in [0, 1]"``."""
        (low, low_in), (high, high_in) = self._low(), self._high()
        left = "[" if low_in else "("
        right = "]" if high_in else ")"
        return f"in {left}{_bound(low)}, {_bound(high)}{right}"


@dataclass(frozen=True, slots=True)
class Problem:
    """A constraint between fields that a resolved scenario breaks.

    ``paths`` are the dotted fields involved, the one the message is about first; the loader
    blames whichever of them was set last (a file or ``--set``).
    """

    paths: tuple[str, ...]
    message: str
