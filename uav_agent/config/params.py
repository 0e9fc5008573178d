"""Field metadata for the scenario schema: unit, meaning and valid range of each parameter.

Every leaf field of the schema is declared as ``Annotated[<type>, Param(unit, doc, ...)]``.
The loader reads the bounds to validate values; the renderer reads unit, doc and bounds to
write ``scenarios/defaults.yaml`` and the field table of ``docs/scenarios.md``. Bounds of a
tuple field apply to each of its numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Param", "Problem", "fmt_number"]


def fmt_number(x: float) -> str:
    """A number as a person writes it: ``3000``, ``0.006``, ``2.5e-05``."""
    return f"{x:g}"


@dataclass(frozen=True, slots=True)
class Param:
    """Unit, one-paragraph meaning and bounds of one scenario parameter.

    ``unit`` is an SI unit (``m``, ``s``, ``m/s``, ``deg``, ``%``, ``Mbit/s``, ``B``) or ``1``
    for a dimensionless value; ``ge``/``gt``/``le``/``lt`` are inclusive/exclusive bounds.
    """

    unit: str
    doc: str
    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None

    def admits(self, x: float) -> bool:
        """Whether ``x`` lies within the bounds."""
        return not (
            (self.ge is not None and x < self.ge)
            or (self.gt is not None and x <= self.gt)
            or (self.le is not None and x > self.le)
            or (self.lt is not None and x >= self.lt)
        )

    def range_text(self) -> str:
        """The bounds in words: ``">= 1"``, ``"in [0, 1]"``, ``"in (0, 100]"``, or ``""``."""
        low = self.ge if self.ge is not None else self.gt
        high = self.le if self.le is not None else self.lt
        if low is not None and high is not None:
            left = "[" if self.ge is not None else "("
            right = "]" if self.le is not None else ")"
            return f"in {left}{fmt_number(low)}, {fmt_number(high)}{right}"
        if low is not None:
            return f"{'>=' if self.ge is not None else '>'} {fmt_number(low)}"
        if high is not None:
            return f"{'<=' if self.le is not None else '<'} {fmt_number(high)}"
        return ""


@dataclass(frozen=True, slots=True)
class Problem:
    """A constraint between fields that a resolved scenario breaks.

    ``paths`` are the dotted fields involved, the one the message is about first; the loader
    blames whichever of them was set last (a file or ``--set``).
    """

    paths: tuple[str, ...]
    message: str
