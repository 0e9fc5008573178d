"""The link-expiration formula (``algorithms.md``, "Link lifetime, route metrics"): how
long two nodes on straight lines stay within range. Routing's route metrics and ConCov's
cohesion both use it; it lives here, below both, because routing already depends on
mobility and not the other way round."""

from __future__ import annotations

import math

from uav_agent.mobility.grid import Vec2

__all__ = ["REL_SPEED_SQ_EPS", "link_lifetime"]

#: Relative speeds with ``a^2 + c^2`` at or below this, (m/s)^2, count as "not moving
#: apart": the link lifetime is the cap. 1e-9 (m/s)^2 is ~3e-5 m/s; at that speed a link
#: in range lasts far longer than any sensible cap, so the cap is the exact answer.
REL_SPEED_SQ_EPS = 1e-9


def link_lifetime(
    p_i: Vec2, v_i: Vec2, p_j: Vec2, v_j: Vec2, radius: float, cap: float = 300.0
) -> float:
    """Estimated time, seconds, until nodes i and j are more than ``radius`` apart.

    With ``a = ux_i - ux_j``, ``b = x_i - x_j``, ``c = uy_i - uy_j``, ``d = y_i - y_j``::

        LLT = (-(a b + c d) + sqrt((a^2 + c^2) R^2 - (a d - b c)^2)) / (a^2 + c^2)

    The result is always finite and in ``[0, cap]``:

    * nodes already out of range (distance ``> radius``) give ``0.0`` (decision: the link
      does not exist now, so it has no lifetime, even if the nodes are approaching);
      at exactly ``radius`` the formula applies (0 if separating, > 0 if approaching);
    * ``a^2 + c^2 <= REL_SPEED_SQ_EPS`` (no relative motion) gives ``cap``;
    * otherwise the formula, clamped to ``[0, cap]``; the square root's argument is clamped
      at 0 against rounding (for nodes in range it is mathematically ``>= 0``).

    Raises:
        ValueError: if an input is not finite, ``radius <= 0`` or ``cap < 0``.
    """
    values = (*p_i, *v_i, *p_j, *v_j, radius, cap)
    if not all(math.isfinite(x) for x in values):
        raise ValueError(f"link_lifetime: non-finite input {values}")
    if radius <= 0.0 or cap < 0.0:
        raise ValueError(f"link_lifetime: need radius > 0 and cap >= 0, got {radius}, {cap}")
    a = v_i[0] - v_j[0]
    b = p_i[0] - p_j[0]
    c = v_i[1] - v_j[1]
    d = p_i[1] - p_j[1]
    if b * b + d * d > radius * radius:
        return 0.0
    speed_sq = a * a + c * c
    if speed_sq <= REL_SPEED_SQ_EPS:
        return cap
    disc = max(0.0, speed_sq * radius * radius - (a * d - b * c) ** 2)
    llt = (-(a * b + c * d) + math.sqrt(disc)) / speed_sq
    return min(cap, max(0.0, llt))
