"""The kinematic plane model: bank-limited turns, loiter radius, waypoint tracking, battery."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fw_sim.model import guidance
from fw_sim.model.fleet import Fleet, Guidance
from fw_sim.model.params import STANDARD_GRAVITY, AirframeParams, BatteryParams


def flying_fleet(speeds: list[float], max_bank_deg: float = 60.0, dt: float = 0.05) -> Fleet:
    fleet = Fleet(len(speeds), AirframeParams(max_bank_deg=max_bank_deg), dt=dt)
    fleet.flying[:] = True
    fleet.speed[:] = speeds
    fleet.speed_target[:] = speeds
    return fleet


@pytest.mark.parametrize("max_bank", [30.0, 45.0, 60.0])
def test_turn_rate_never_exceeds_the_bank_limit(max_bank: float) -> None:
    fleet = flying_fleet([20.0, 40.0], max_bank_deg=max_bank)
    # A target straight behind asks for the hardest possible turn.
    for i in range(2):
        fleet.set_track(i, (0.0, 0.0), (0.0, -3000.0))
    limit = STANDARD_GRAVITY * math.tan(math.radians(max_bank)) / np.array([20.0, 40.0])
    peak = np.zeros(2)
    for _ in range(2000):
        fleet.step()
        peak = np.maximum(peak, np.abs(fleet.yaw_rate))
        assert np.all(np.abs(fleet.yaw_rate) <= limit + 1e-9)
        assert np.all(np.abs(fleet.bank) <= math.radians(max_bank) + 1e-12)
    # The limit is actually reached, so the check above is not vacuous (at 20 m/s the L1 demand
    # of a reversal, 4 zeta^2 v^2 / L1, is about 48 degrees of bank: under a 60 degree limit).
    assert peak[1] > 0.99 * limit[1]
    if max_bank <= 45.0:
        assert peak[0] > 0.99 * limit[0]


@pytest.mark.parametrize(
    ("speed", "radius", "clockwise"),
    [(20.0, 100.0, True), (20.0, 150.0, False), (40.0, 200.0, True), (40.0, 150.0, False)],
)
def test_loiter_holds_the_commanded_radius(speed: float, radius: float, clockwise: bool) -> None:
    fleet = flying_fleet([speed])
    fleet.set_loiter(0, (800.0, 300.0), radius, clockwise)
    fleet.advance_to(400.0)  # capture
    distances = []
    headings_change = []
    for _ in range(1200):
        h0 = fleet.heading[0]
        fleet.step()
        distances.append(math.hypot(fleet.east[0] - 800.0, fleet.north[0] - 300.0))
        headings_change.append((fleet.heading[0] - h0 + math.pi) % (2 * math.pi) - math.pi)
    assert max(abs(d - radius) for d in distances) < 3.0
    turning = np.sign(np.mean(headings_change))
    assert turning == (1.0 if clockwise else -1.0)


def test_loiter_tighter_than_the_plane_can_turn_flies_its_tightest_circle() -> None:
    fleet = flying_fleet([40.0], max_bank_deg=45.0)
    fleet.set_loiter(0, (0.0, 500.0), 50.0, True)
    fleet.advance_to(300.0)
    d = []
    curvature_radius = []
    for _ in range(400):
        fleet.step()
        d.append(math.hypot(fleet.east[0], fleet.north[0] - 500.0))
        curvature_radius.append(40.0 / max(abs(fleet.yaw_rate[0]), 1e-9))
    min_radius = 40.0**2 / (STANDARD_GRAVITY * math.tan(math.radians(45.0)))
    # It circles at its tightest turn, so it never holds the 50 m circle.
    assert min(curvature_radius) == pytest.approx(min_radius, rel=1e-6)
    assert max(d) > 2 * 50.0


def test_track_passes_close_to_each_waypoint_at_the_commanded_speed() -> None:
    fleet = flying_fleet([20.0, 40.0])
    wps = [(0.0, 0.0), (1500.0, 0.0), (1500.0, 1500.0), (0.0, 1500.0)]
    seg = [0, 0]
    closest = np.full((2, len(wps)), np.inf)
    for i in range(2):
        fleet.set_track(i, wps[0], wps[1])
    for _ in range(40000):
        fleet.step()
        assert np.allclose(fleet.speed, [20.0, 40.0])
        for i in range(2):
            s = seg[i]
            if s >= len(wps) - 1:
                continue
            d = math.hypot(fleet.east[i] - wps[s + 1][0], fleet.north[i] - wps[s + 1][1])
            closest[i, s + 1] = min(closest[i, s + 1], d)
            if d < 50.0 or fleet.passed_target[i]:
                seg[i] += 1
                if seg[i] < len(wps) - 1:
                    fleet.set_track(i, wps[seg[i]], wps[seg[i] + 1])
        if min(seg) >= len(wps) - 1:
            break
    assert min(seg) == len(wps) - 1
    assert np.all(closest[:, 1:] < 50.0)


def test_battery_energy_is_monotone_and_bank_costs_more() -> None:
    params = BatteryParams(idle_rate=0.01, speed_rate=0.001, bank_rate=0.05)
    fleet = Fleet(2, AirframeParams(), params)
    fleet.flying[:] = True
    fleet.speed[:] = 20.0
    fleet.set_wings_level(0)
    fleet.set_loiter(1, (0.0, 100.0), 60.0, True)
    previous = fleet.battery.copy()
    for _ in range(4000):
        fleet.step()
        assert np.all(fleet.battery <= previous)
        previous = fleet.battery.copy()
    level_drain = 100.0 - fleet.battery[0]
    assert level_drain == pytest.approx((0.01 + 0.001 * 20.0) * 200.0, rel=1e-6)
    assert fleet.battery[1] < fleet.battery[0]


def test_empty_battery_and_failure_time_stop_the_plane() -> None:
    fleet = flying_fleet([20.0, 20.0])
    fleet.battery[0] = 0.01
    fleet.fail_time[1] = 10.0
    fleet.advance_to(20.0)
    assert not fleet.alive[0] and not fleet.alive[1]
    e, n = fleet.east.copy(), fleet.north.copy()
    fleet.advance_to(30.0)
    assert np.array_equal(e, fleet.east) and np.array_equal(n, fleet.north)


def test_advance_to_runs_whole_steps_and_is_deterministic() -> None:
    a = flying_fleet([20.0, 35.0])
    b = flying_fleet([20.0, 35.0])
    for f in (a, b):
        f.set_loiter(0, (300.0, 300.0), 120.0, False)
        f.set_track(1, (0.0, 0.0), (-2000.0, 900.0))
    a.advance_to(100.0)
    for t in np.arange(0.013, 100.0, 0.37):
        b.advance_to(float(t))
    b.advance_to(100.0)
    assert a.steps == b.steps == 2000
    assert np.array_equal(a.east, b.east) and np.array_equal(a.heading, b.heading)


def _state(fleet: Fleet) -> tuple[np.ndarray, ...]:
    return tuple(a.copy() for a in (fleet.east, fleet.north, fleet.heading, fleet.speed))


def test_each_law_gives_what_guidance_asks_and_mixed_laws_do_not_leak() -> None:
    # One plane per law, then every plane on one law: the step's demand is the law's own
    # result, whatever the other planes fly (the step evaluates a law only for its planes).
    fleet = flying_fleet([20.0, 25.0, 30.0])
    fleet.set_wings_level(0)
    fleet.set_track(1, (0.0, 0.0), (2000.0, 500.0))
    fleet.set_loiter(2, (400.0, -300.0), 150.0, False)
    for layout in ("mixed", "all loiter", "all track"):
        if layout == "all loiter":
            for i in range(3):
                fleet.set_loiter(i, (100.0 * i, 200.0), 120.0, i != 1)
        elif layout == "all track":
            for i in range(3):
                fleet.set_track(i, (0.0, 0.0), (-1500.0, 800.0 * i))
        for _ in range(50):
            e, n, h, v = _state(fleet)
            ve, vn = v * np.sin(h), v * np.cos(h)
            p, d = fleet.l1_period, fleet.l1_damping
            lat_t, xt_t = guidance.track(e, n, ve, vn, fleet.ae, fleet.an, fleet.be, fleet.bn, p, d)
            lat_l, xt_l = guidance.loiter(
                e, n, ve, vn, fleet.be, fleet.bn, fleet.radius, fleet.direction, p, d
            )
            law = fleet.law.copy()
            fleet.step()
            expected = np.select([law == Guidance.TRACK, law == Guidance.LOITER], [lat_t, lat_l])
            assert np.array_equal(fleet.lat_acc, expected), layout
            expected = np.select([law == Guidance.TRACK, law == Guidance.LOITER], [xt_t, xt_l])
            assert np.array_equal(fleet.xtrack_error, expected), layout


def test_a_tuning_written_in_place_takes_effect_at_the_next_step() -> None:
    # Parameter changes write l1_period / l1_damping element-wise (PARAM_SET): the step's
    # cached gains must follow them at once.
    fleet = flying_fleet([20.0, 20.0])
    for i in range(2):
        fleet.set_loiter(i, (500.0, 500.0), 100.0, True)
    fleet.advance_to(20.0)
    for period, damping in ((25.0, 0.75), (25.0, 0.9), (17.0, 0.6)):
        fleet.l1_period[1] = period
        fleet.l1_damping[1] = damping
        e, n, h, v = _state(fleet)
        ve, vn = v * np.sin(h), v * np.cos(h)
        circle = (fleet.be, fleet.bn, fleet.radius, fleet.direction)
        expected, _ = guidance.loiter(e, n, ve, vn, *circle, fleet.l1_period, fleet.l1_damping)
        fleet.step()
        assert np.array_equal(fleet.lat_acc, expected)
