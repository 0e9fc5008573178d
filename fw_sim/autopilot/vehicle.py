"""One simulated ArduPlane-class autopilot: modes, arming, home, guided targets and missions.

It drives plane ``index`` of a shared ``Fleet`` by choosing its guidance law, and it is sans-IO:
callers step the fleet, then call ``update(now)``; whatever the vehicle has to say (items reached,
mode changes, text) is queued in ``events`` for the MAVLink endpoint or the swarm engine.
Positions are local east/north metres; the ``GeoFrame`` converts at the edges only.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from fw_sim.autopilot import events as ev
from fw_sim.autopilot.mission import Cmd, MissionItem, MissionStore, MissionType
from fw_sim.autopilot.modes import SUPPORTED_MODES, WINGS_LEVEL_MODES, PlaneMode
from fw_sim.autopilot.params import ParamTable, plane_param_specs
from fw_sim.geo import GeoFrame
from fw_sim.model.fleet import Fleet

log = logging.getLogger(__name__)

FORCE_DISARM_MAGIC = 21196  # MAV_CMD_COMPONENT_ARM_DISARM param2 that forces a disarm in flight
# MAV_FRAME values whose z is relative to home; the rest are taken as above mean sea level.
FRAME_GLOBAL = 0
FRAME_GLOBAL_RELATIVE_ALT = 3
FRAME_GLOBAL_INT = 5
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
FRAME_GLOBAL_TERRAIN_ALT = 10
FRAME_GLOBAL_TERRAIN_ALT_INT = 11
FRAME_MISSION = 2
ABSOLUTE_FRAMES = frozenset({FRAME_GLOBAL, FRAME_GLOBAL_INT})


@dataclass(frozen=True, slots=True)
class Target:
    """A place to fly to: local metres and altitude above home."""

    east: float
    north: float
    alt: float


@dataclass(slots=True)
class _NavState:
    """What the navigator is doing with the current mission item."""

    seq: int = -1
    reached_circle: bool = False
    loiter_start: float = 0.0
    loiter_angle0: float = 0.0


class SimVehicle:
    """The autopilot of plane ``index`` in ``fleet``; ``sysid`` is its MAVLink system id."""

    def __init__(
        self,
        fleet: Fleet,
        index: int,
        frame: GeoFrame,
        *,
        sysid: int,
        home: tuple[float, float] = (0.0, 0.0),
        home_alt_amsl: float | None = None,
        heading_deg: float = 0.0,
        item0_is_home: bool = True,
        speedup: float = 1.0,
        loiter_radius: float = 100.0,
        wp_radius: float = 50.0,
        mission_capacity: int = 700,
    ) -> None:
        self.fleet = fleet
        self.i = index
        self.frame = frame
        self.sysid = sysid
        self.item0_is_home = item0_is_home
        self.home = Target(home[0], home[1], 0.0)
        self.home_alt_amsl = frame.origin_alt if home_alt_amsl is None else home_alt_amsl
        self.store = MissionStore(capacity=mission_capacity)
        self.events: list[ev.Event] = []
        self.mode = PlaneMode.MANUAL
        self.armed = False
        self.boot_time = 0.0
        # Seconds since the Unix epoch at simulated time 0, set by an adapter (0: unknown).
        self.unix_time_at_boot = 0.0
        self.dead = False
        self.guided_target: Target | None = None
        self._mission_current = 1 if item0_is_home else 0
        # ArduPlane holds the last item as current once a mission ends (AP_Mission::complete
        # leaves _nav_cmd alone); this flag says it ended, so MISSION_CURRENT reads COMPLETE.
        self.mission_complete = False
        self._last_nav_seq = -1
        self._nav = _NavState()
        self._jump_counts: dict[int, int] = {}
        self._prev_wp: tuple[float, float] = home
        af = fleet.airframe
        self.params = ParamTable(
            plane_param_specs(
                sysid=sysid,
                cruise_speed=af.cruise_speed,
                max_bank_deg=af.max_bank_deg,
                l1_period=af.l1_period,
                l1_damping=af.l1_damping,
                capacity_mah=fleet.battery_params.capacity_mah,
                speedup=speedup,
                loiter_radius=loiter_radius,
                wp_radius=wp_radius,
            ),
            on_change=self._param_changed,
        )
        i = index
        fleet.east[i], fleet.north[i] = home
        fleet.heading[i] = math.radians(heading_deg) % (2 * math.pi)
        fleet.alt[i] = 0.0
        fleet.flying[i] = False
        fleet.set_wings_level(i)

    # --- state read-outs ---------------------------------------------------------------------

    @property
    def position(self) -> tuple[float, float]:
        return float(self.fleet.east[self.i]), float(self.fleet.north[self.i])

    @property
    def alive(self) -> bool:
        return bool(self.fleet.alive[self.i])

    @property
    def flying(self) -> bool:
        return bool(self.fleet.flying[self.i])

    @property
    def battery(self) -> float:
        return float(self.fleet.battery[self.i])

    @property
    def loiter_radius(self) -> float:
        r = abs(self.params["WP_LOITER_RAD"])
        return r if r > 0 else 100.0

    @property
    def loiter_clockwise(self) -> bool:
        return self.params["WP_LOITER_RAD"] >= 0

    def mission_items(self) -> list[MissionItem]:
        return self.store.items(MissionType.MISSION)

    # --- MissionHost, for the mission protocol ----------------------------------------------

    def home_item(self) -> MissionItem:
        lat, lon = self.frame.to_global_e7(self.home.east, self.home.north)
        # ArduPilot sends home in MAV_FRAME_GLOBAL (absolute altitude), degE7 in x and y.
        return MissionItem(
            seq=0,
            frame=FRAME_GLOBAL,
            command=Cmd.NAV_WAYPOINT,
            x=lat,
            y=lon,
            z=self.home_alt_amsl,
            current=0,
            autocontinue=1,
        )

    def current_seq(self) -> int:
        return self._mission_current

    def mission_running(self) -> bool:
        return self.mode == PlaneMode.AUTO and self.flying

    def set_current(self, seq: int) -> bool:
        items = self.mission_items()
        if not 0 <= seq < len(items):
            return False
        if self.item0_is_home and seq == 0:
            seq = 1 if len(items) > 1 else 0
        self._jump_counts.clear()
        self.mission_complete = False
        self._set_current(seq)
        if self.mode == PlaneMode.AUTO and self.flying:
            self._prev_wp = self.position
            self._start_item(self.fleet.time)
        return True

    def on_plan_replaced(self, mission_type: MissionType) -> None:
        if mission_type not in (MissionType.MISSION, MissionType.ALL):
            return
        self._jump_counts.clear()
        self.mission_complete = False
        self._last_nav_seq = -1
        self._set_current(1 if self.item0_is_home else 0)
        if self.mode == PlaneMode.AUTO and self.flying:
            self._prev_wp = self.position
            self._start_item(self.fleet.time)

    # --- commands ----------------------------------------------------------------------------

    def set_mode(self, mode: int, now: float) -> bool:
        """Change flight mode; False (and nothing changes) for an unknown or unsupported one."""
        try:
            m = PlaneMode(mode)
        except ValueError:
            return False
        if m not in SUPPORTED_MODES or self.dead:
            return False
        if m == self.mode:
            return True
        self.mode = m
        self.guided_target = None
        self.events.append(ev.ModeChanged(int(m)))
        self._enter_mode(now)
        return True

    def arm(self, now: float) -> bool:
        if self.dead:
            return False
        if self.armed:
            return True
        self.armed = True
        # ArduPilot sets home where the vehicle arms.
        self.home = Target(*self.position, 0.0)
        self.events.append(ev.HomeChanged())
        self.events.append(ev.StatusText(ev.Severity.INFO, "Throttle armed"))
        i = self.i
        self.fleet.flying[i] = True
        # A catapult launch: cruise speed at once, then a climb to cruise altitude.
        self.fleet.speed[i] = self.params["AIRSPEED_CRUISE"]
        self.fleet.speed_target[i] = self.params["AIRSPEED_CRUISE"]
        self.fleet.alt_target[i] = self.fleet.airframe.cruise_altitude
        self._prev_wp = self.position
        self._enter_mode(now)
        return True

    def disarm(self, now: float, *, force: bool = False) -> bool:
        """ArduPlane refuses a disarm in flight unless it is forced."""
        if not self.armed:
            return True
        if self.flying and not force:
            return False
        self.armed = False
        i = self.i
        self.fleet.flying[i] = False
        self.fleet.speed[i] = 0.0
        self.fleet.alt[i] = 0.0
        self.fleet.set_wings_level(i)
        self.events.append(ev.StatusText(ev.Severity.INFO, "Throttle disarmed"))
        return True

    def start_airborne(self, mode: PlaneMode, now: float) -> None:
        """Begin already armed, flying at cruise speed and altitude (swarm runs start so)."""
        self.arm(now)
        self.fleet.alt[self.i] = self.fleet.airframe.cruise_altitude
        self.set_mode(mode, now)

    def guided_goto(
        self,
        target: Target,
        now: float,
        *,
        radius: float | None = None,
        clockwise: bool | None = None,
    ) -> bool:
        """ArduPlane's guided waypoint: fly there and circle it. Only accepted in GUIDED."""
        if self.mode != PlaneMode.GUIDED or self.dead:
            return False
        self.guided_target = target
        r = self.loiter_radius if radius is None or radius <= 0 else radius
        cw = self.loiter_clockwise if clockwise is None else clockwise
        self.fleet.alt_target[self.i] = target.alt
        self.fleet.set_loiter(self.i, (target.east, target.north), r, cw)
        return True

    def takeoff(self, alt: float | None, now: float) -> bool:
        """TAKEOFF mode climbing to ``alt`` metres above home (None: cruise altitude)."""
        if self.dead or not self.armed or not self.set_mode(PlaneMode.TAKEOFF, now):
            return False
        self.fleet.alt_target[self.i] = self.fleet.airframe.cruise_altitude if alt is None else alt
        return True

    def change_altitude(self, alt: float) -> None:
        """A new altitude (metres above home) for the current target, in any mode."""
        self.fleet.alt_target[self.i] = alt
        if self.guided_target is not None:
            t = self.guided_target
            self.guided_target = Target(t.east, t.north, alt)

    def change_speed(self, speed: float) -> bool:
        af = self.fleet.airframe
        if not af.min_speed <= speed <= af.max_speed:
            return False
        self.fleet.speed_target[self.i] = speed
        return True

    def set_home(self, target: Target | None, alt_amsl: float | None = None) -> None:
        self.home = Target(*self.position, 0.0) if target is None else target
        if alt_amsl is not None:
            self.home_alt_amsl = alt_amsl
        self.events.append(ev.HomeChanged())

    def kill(self, reason: str) -> None:
        """Failure injection: the plane dies now and falls silent."""
        self.fleet.alive[self.i] = False
        self._check_dead()
        if self.dead:
            log.info("vehicle %d died: %s", self.sysid, reason)

    # --- the navigator -----------------------------------------------------------------------

    def update(self, now: float) -> None:
        """Act on the state the fleet's last steps left; call after every ``advance_to``."""
        if self.dead:
            return
        if self._check_dead():
            return
        if self.mode == PlaneMode.AUTO and self.flying:
            self._verify_item(now)

    def _check_dead(self) -> bool:
        if self.dead:
            return True
        if not self.fleet.alive[self.i]:
            self.dead = True
            reason = "battery empty" if self.fleet.battery[self.i] <= 0 else "failure"
            self.events.append(ev.Died(reason))
            self.fleet.flying[self.i] = False
            return True
        return False

    def _set_current(self, seq: int) -> None:
        if seq != self._mission_current:
            self._mission_current = seq
            self.events.append(ev.CurrentChanged(seq))
        self._nav = _NavState()

    def _enter_mode(self, now: float) -> None:
        i = self.i
        fleet = self.fleet
        if not self.flying:
            return
        here = self.position
        m = self.mode
        if m in WINGS_LEVEL_MODES:
            fleet.set_wings_level(i)
        elif m in (PlaneMode.LOITER, PlaneMode.CIRCLE, PlaneMode.GUIDED):
            # GUIDED without a target circles where it entered the mode, as ArduPlane does.
            fleet.set_loiter(i, here, self.loiter_radius, self.loiter_clockwise)
        elif m == PlaneMode.TAKEOFF:
            fleet.set_loiter(i, here, self.loiter_radius, self.loiter_clockwise)
        elif m == PlaneMode.RTL:
            self._fly_rtl()
        elif m == PlaneMode.AUTO:
            self._prev_wp = here
            if self.item0_is_home and self._mission_current == 0:
                self._set_current(1)
            self._start_item(now)

    def _fly_rtl(self) -> None:
        radius = abs(self.params["RTL_RADIUS"]) or self.loiter_radius
        clockwise = (
            self.params["RTL_RADIUS"] >= 0 if self.params["RTL_RADIUS"] else (self.loiter_clockwise)
        )
        rally = self.store.items(MissionType.RALLY)
        centre = (self.home.east, self.home.north)
        if rally:
            here = self.position
            points = [self.frame.to_local_e7(r.x, r.y) for r in rally]
            centre = min(points, key=lambda p: math.hypot(p[0] - here[0], p[1] - here[1]))
        self.fleet.set_loiter(self.i, centre, radius, clockwise)

    def place(self, lat_e7: int, lon_e7: int, z: float, frame: int) -> Target:
        """A MAVLink position (degE7; z above home, or above sea level in the absolute
        frames) as local metres and altitude above home."""
        east, north = self.frame.to_local_e7(lat_e7, lon_e7)
        alt = z - self.home_alt_amsl if frame in ABSOLUTE_FRAMES else z
        return Target(east, north, alt)

    def _item_target(self, item: MissionItem) -> Target:
        if item.x == 0 and item.y == 0:
            here = self.place(0, 0, item.z, item.frame)
            return Target(*self.position, here.alt)
        return self.place(item.x, item.y, item.z, item.frame)

    def _start_item(self, now: float) -> None:
        """Begin the current item, running DO items on the spot (bounded against loops)."""
        items = self.mission_items()
        for _ in range(max(4 * len(items), 16)):
            seq = self._mission_current
            if self.mission_complete or seq >= len(items):
                if items:
                    # Hold the last item flown (or the last one there is) as current.
                    last = self._last_nav_seq if 0 <= self._last_nav_seq < len(items) else None
                    self._mission_current = len(items) - 1 if last is None else last
                self._mission_complete(now)
                return
            if self.item0_is_home and seq == 0 and len(items) <= 1:
                self._mission_complete(now)
                return
            if self.item0_is_home and seq == 0:
                self._set_current(1)
                continue
            item = items[seq]
            self._nav = _NavState(seq=seq)
            cmd = item.command
            if cmd == Cmd.DO_JUMP:
                target = int(item.param1)
                repeats = int(item.param2)
                done = self._jump_counts.get(seq, 0)
                if 0 <= target < len(items) and (repeats < 0 or done < repeats):
                    self._jump_counts[seq] = done + 1
                    self._set_current(target)
                else:
                    self._set_current(seq + 1)
                continue
            if cmd == Cmd.DO_CHANGE_SPEED:
                if item.param2 > 0:
                    self.change_speed(item.param2)
                self._set_current(seq + 1)
                continue
            if cmd == Cmd.DO_SET_HOME:
                self.set_home(None if item.param1 == 1 else self._item_target(item))
                self._set_current(seq + 1)
                continue
            self._start_nav(item, now)
            return
        self.events.append(ev.StatusText(ev.Severity.WARNING, "Mission: DO_JUMP loop, stopping"))
        self._mission_complete(now)

    def _start_nav(self, item: MissionItem, now: float) -> None:
        self._last_nav_seq = self._mission_current
        i = self.i
        fleet = self.fleet
        cmd = item.command
        if cmd == Cmd.NAV_RETURN_TO_LAUNCH:
            target = self.home
        elif cmd == Cmd.NAV_TAKEOFF:
            fleet.alt_target[i] = item.z
            fleet.set_loiter(i, self.position, self.loiter_radius, self.loiter_clockwise)
            return
        else:
            target = self._item_target(item)
        fleet.alt_target[i] = target.alt
        if cmd in (Cmd.NAV_LOITER_UNLIM, Cmd.NAV_LOITER_TIME, Cmd.NAV_LOITER_TURNS):
            radius = abs(item.param3) or self.loiter_radius
            clockwise = item.param3 > 0 or (item.param3 == 0 and self.loiter_clockwise)
            fleet.set_loiter(i, (target.east, target.north), radius, clockwise)
        else:
            fleet.set_track(i, self._prev_wp, (target.east, target.north))

    def _verify_item(self, now: float) -> None:
        items = self.mission_items()
        seq = self._mission_current
        if seq >= len(items) or self._nav.seq != seq:
            return
        item = items[seq]
        i = self.i
        fleet = self.fleet
        cmd = item.command
        done = False
        if cmd == Cmd.NAV_TAKEOFF:
            done = abs(fleet.alt[i] - item.z) < 2.0
        elif cmd in (Cmd.NAV_WAYPOINT, Cmd.NAV_RETURN_TO_LAUNCH, Cmd.NAV_LAND):
            accept = (
                item.param2
                if (cmd == Cmd.NAV_WAYPOINT and item.param2 > 0)
                else (self.params["WP_RADIUS"])
            )
            done = bool(fleet.dist_to_target[i] <= accept or fleet.passed_target[i])
        elif cmd in (Cmd.NAV_LOITER_TIME, Cmd.NAV_LOITER_TURNS):
            nav = self._nav
            if not nav.reached_circle:
                if fleet.dist_to_target[i] <= fleet.radius[i] + 0.1 * fleet.radius[i] + 5.0:
                    nav.reached_circle = True
                    nav.loiter_start = now
                    nav.loiter_angle0 = float(fleet.loiter_angle[i])
            elif cmd == Cmd.NAV_LOITER_TIME:
                done = now - nav.loiter_start >= item.param1
            else:
                turns = (fleet.loiter_angle[i] - nav.loiter_angle0) / (2 * math.pi)
                done = bool(turns >= item.param1)
        if not done:
            return
        self.events.append(ev.ItemReached(seq))
        if cmd == Cmd.NAV_LAND:
            self.disarm(now, force=True)
            return
        self._prev_wp = (float(fleet.be[i]), float(fleet.bn[i]))
        self._set_current(seq + 1)
        self._start_item(now)

    def _mission_complete(self, now: float) -> None:
        self.mission_complete = True
        # ArduPlane: "Mission complete, changing mode to RTL".
        self.events.append(
            ev.StatusText(ev.Severity.INFO, "Mission complete, changing mode to RTL")
        )
        self.mode = PlaneMode.RTL
        self.events.append(ev.ModeChanged(int(PlaneMode.RTL)))
        self._fly_rtl()

    # --- parameters --------------------------------------------------------------------------

    def _param_changed(self, name: str, value: float) -> None:
        i = self.i
        fleet = self.fleet
        if name == "AIRSPEED_CRUISE":
            fleet.speed_target[i] = value
        elif name == "ROLL_LIMIT_DEG":
            fleet.max_bank[i] = math.radians(value)
        elif name == "NAVL1_PERIOD":
            fleet.l1_period[i] = value
        elif name == "NAVL1_DAMPING":
            fleet.l1_damping[i] = value
        elif name == "SIM_FAIL_TIME":
            fleet.set_fail_time(i, value if value > 0 else math.inf)
        elif name == "WP_LOITER_RAD" and self.mode in (PlaneMode.LOITER, PlaneMode.CIRCLE):
            self._enter_mode(fleet.time)
