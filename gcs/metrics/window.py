"""The metric window and the time weight of a sample.

Samples are treated as sample-and-hold: the state seen at sample time ``t_k`` holds until the
next sample ``t_{k+1}``. A sample's weight in a time average is the length of the overlap of
``[t_k, t_{k+1})`` with the window. With 1 s samples this selects exactly the samples with
``start <= t < end`` (2000 of them for [1000, 3000)), each of weight 1 s; with any other, or
irregular, sample times it is still the exact time average of the held signal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["MetricWindow"]


@dataclass(frozen=True, slots=True)
class MetricWindow:
    """The half-open time window ``[start_s, end_s)`` the metrics cover, seconds."""

    start_s: float
    end_s: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.start_s) and math.isfinite(self.end_s)):
            raise ValueError("MetricWindow: start_s and end_s must be finite")
        if not self.start_s < self.end_s:
            raise ValueError(f"MetricWindow: need start_s < end_s, got {self.start_s, self.end_s}")

    @property
    def length_s(self) -> float:
        """Length of the window, seconds."""
        return self.end_s - self.start_s

    def contains(self, t: float) -> bool:
        """Whether an instantaneous event at ``t`` (a scan) falls in the window."""
        return self.start_s <= t < self.end_s

    def overlap(self, t0: float, t1: float) -> float:
        """Seconds of ``[t0, t1)`` inside the window (0 if they do not meet)."""
        return max(0.0, min(t1, self.end_s) - max(t0, self.start_s))

    def contains_each(self, t: NDArray[np.float64]) -> NDArray[np.bool_]:
        """:meth:`contains` of every time in ``t``."""
        inside: NDArray[np.bool_] = (t >= self.start_s) & (t < self.end_s)
        return inside

    def overlaps(self, t0: NDArray[np.float64], t1: NDArray[np.float64]) -> NDArray[np.float64]:
        """:meth:`overlap` of every interval ``[t0[k], t1[k])``."""
        seconds = np.minimum(t1, self.end_s) - np.maximum(t0, self.start_s)
        held: NDArray[np.float64] = np.maximum(seconds, 0.0)
        return held
