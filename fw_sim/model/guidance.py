"""Vectorised L1 lateral guidance, after ArduPilot's AP_L1_Control.

Two laws, evaluated for every plane at once: ``track`` follows the line from A to B (with the
capture of A when behind it and the return to B when overshot), ``loiter`` holds a circle of a
given radius and direction. Both return a lateral acceleration demand in m/s^2, positive to the
right (clockwise). Vectors are (east, north); ArduPilot's cross product a % b on (north, east)
vectors equals ``_cross`` below on (east, north) components.

The gains depend only on each plane's tuning (period, damping), not on its state: ``l1_gains``
computes them once, and ``track_with`` / ``loiter_with`` take them, so that a caller stepping
many times (``Fleet``) computes them again only when the tuning changes. ``track`` and
``loiter`` are the same laws with the gains computed on the spot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

_NU_LIMIT = 1.5708
_MIN_L1 = 0.1


@dataclass(frozen=True, slots=True, eq=False)
class L1Gains:
    """Per-plane constants of the L1 laws, from the period and damping of each plane."""

    look_ahead: FloatArray
    """L1 distance per m/s of speed, seconds: damping * period / pi."""
    k_l1: FloatArray
    """Lateral acceleration gain, 4 damping^2."""
    kx: FloatArray
    """Loiter: radial position gain, omega^2 with omega = 2 pi / period."""
    kv: FloatArray
    """Loiter: radial velocity gain, 2 damping omega."""


def l1_gains(period: FloatArray, damping: FloatArray) -> L1Gains:
    """The gains of planes with these L1 periods (s) and damping ratios."""
    omega = 2.0 * np.pi / period
    return L1Gains(
        look_ahead=0.3183099 * damping * period,
        k_l1=4.0 * damping * damping,
        kx=omega * omega,
        kv=2.0 * damping * omega,
    )


def _cross(ae: FloatArray, an: FloatArray, be: FloatArray, bn: FloatArray) -> FloatArray:
    result: FloatArray = an * be - ae * bn
    return result


def _l1(gains: L1Gains, speed: FloatArray) -> FloatArray:
    result: FloatArray = np.maximum(gains.look_ahead * speed, _MIN_L1)
    return result


def track(
    pe: FloatArray,
    pn: FloatArray,
    ve: FloatArray,
    vn: FloatArray,
    ae: FloatArray,
    an: FloatArray,
    be: FloatArray,
    bn: FloatArray,
    period: FloatArray,
    damping: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Lateral acceleration to fly the segment A -> B; also the signed cross-track error (m)."""
    return track_with(l1_gains(period, damping), pe, pn, ve, vn, ae, an, be, bn)


def track_with(
    gains: L1Gains,
    pe: FloatArray,
    pn: FloatArray,
    ve: FloatArray,
    vn: FloatArray,
    ae: FloatArray,
    an: FloatArray,
    be: FloatArray,
    bn: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """``track`` with the gains given."""
    speed = np.hypot(ve, vn)
    l1 = _l1(gains, speed)

    abe = be - ae
    abn = bn - an
    ab_len = np.hypot(abe, abn)
    # A degenerate segment: steer straight at B from where we are.
    short = ab_len < 1e-3
    tbe = be - pe
    tbn = bn - pn
    tb_len = np.maximum(np.hypot(tbe, tbn), 1e-9)
    ab_len_safe = np.where(short, 1.0, ab_len)
    ue = np.where(short, tbe / tb_len, abe / ab_len_safe)
    un = np.where(short, tbn / tb_len, abn / ab_len_safe)

    a_air_e = pe - ae
    a_air_n = pn - an
    wp_a_dist = np.hypot(a_air_e, a_air_n)
    along = a_air_e * ue + a_air_n * un

    # Normal case: Nu = Nu1 (cross-track) + Nu2 (velocity angle to the track).
    xtrack_vel = _cross(ve, vn, ue, un)
    ltrack_vel = ve * ue + vn * un
    nu2 = np.arctan2(xtrack_vel, ltrack_vel)
    xtrack_err = _cross(a_air_e, a_air_n, ue, un)
    sine_nu1 = (xtrack_err / np.maximum(l1, _MIN_L1)).clip(-0.7071, 0.7071)
    nu = np.arcsin(sine_nu1) + nu2

    # Behind A and farther than L1 from it: fly to A first.
    behind = (wp_a_dist > l1) & (along / np.maximum(wp_a_dist, 1.0) < -0.7071)
    inv_a = 1.0 / np.maximum(wp_a_dist, 1e-9)
    to_a_e = -a_air_e * inv_a
    to_a_n = -a_air_n * inv_a
    nu_a = np.arctan2(_cross(ve, vn, to_a_e, to_a_n), ve * to_a_e + vn * to_a_n)

    # Past B by more than three seconds of flight: turn back to B.
    past = along > ab_len + speed * 3.0
    to_b_e = tbe / tb_len
    to_b_n = tbn / tb_len
    nu_b = np.arctan2(_cross(ve, vn, to_b_e, to_b_n), ve * to_b_e + vn * to_b_n)

    nu = np.where(behind, nu_a, np.where(past & ~short, nu_b, nu)).clip(-_NU_LIMIT, _NU_LIMIT)
    lat_acc: FloatArray = gains.k_l1 * speed * speed / l1 * np.sin(nu)
    return lat_acc, xtrack_err


def loiter(
    pe: FloatArray,
    pn: FloatArray,
    ve: FloatArray,
    vn: FloatArray,
    ce: FloatArray,
    cn: FloatArray,
    radius: FloatArray,
    direction: FloatArray,
    period: FloatArray,
    damping: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Lateral acceleration to hold a circle (direction +1 clockwise, -1 counter-clockwise).

    Also returns the radial error (distance from the centre minus the radius, metres).
    """
    return loiter_with(l1_gains(period, damping), pe, pn, ve, vn, ce, cn, radius, direction)


def loiter_with(
    gains: L1Gains,
    pe: FloatArray,
    pn: FloatArray,
    ve: FloatArray,
    vn: FloatArray,
    ce: FloatArray,
    cn: FloatArray,
    radius: FloatArray,
    direction: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """``loiter`` with the gains given."""
    speed = np.hypot(ve, vn)
    l1 = _l1(gains, speed)

    a_air_e = pe - ce
    a_air_n = pn - cn
    dist = np.hypot(a_air_e, a_air_n)
    # At the very centre any radial direction will do: take the velocity's.
    at_centre = dist < 0.1
    if at_centre.any():
        speed_safe = np.maximum(speed, 1e-9)
        dist_safe = np.maximum(dist, 1e-9)
        ua_e = np.where(at_centre, ve / speed_safe, a_air_e / dist_safe)
        ua_n = np.where(at_centre, vn / speed_safe, a_air_n / dist_safe)
    else:
        # Every distance is >= 0.1 (or NaN) here: a floor of 1e-9 would leave it as it is.
        ua_e = a_air_e / dist
        ua_n = a_air_n / dist

    xtrack_vel_cap = _cross(ua_e, ua_n, ve, vn)
    # The radial (outward) speed; the capture's along-track speed is its opposite.
    xtrack_vel_circ = ve * ua_e + vn * ua_n
    nu = np.arctan2(xtrack_vel_cap, -xtrack_vel_circ).clip(-_NU_LIMIT, _NU_LIMIT)
    lat_acc_cap = gains.k_l1 * speed * speed / l1 * np.sin(nu)

    xtrack_err_circ = dist - radius
    pd = xtrack_err_circ * gains.kx + xtrack_vel_circ * gains.kv
    vel_tangent = xtrack_vel_cap * direction
    pd = np.where((speed < 0.1) | (vel_tangent < 0.0), np.maximum(pd, 0.0), pd)
    centripetal = vel_tangent * vel_tangent / np.maximum(0.5 * radius, radius + xtrack_err_circ)
    lat_acc_circ = direction * (pd + centripetal)

    capture = (xtrack_err_circ > 0.0) & (direction * lat_acc_cap < direction * lat_acc_circ)
    lat_acc: FloatArray = np.where(capture, lat_acc_cap, lat_acc_circ)
    return lat_acc, xtrack_err_circ
