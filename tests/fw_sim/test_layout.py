"""fw-sim --layout: parsing, refusals, and the initial fleet it builds (as the swarm engine's)."""

from __future__ import annotations

import copy
import json
import math
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fw_sim.autopilot.modes import PlaneMode
from fw_sim.autopilot.vehicle import SimVehicle
from fw_sim.cli import build_parser, config_from_args, main
from fw_sim.gcs_client import GcsClient
from fw_sim.geo import GeoFrame
from fw_sim.layout import LayoutError, load_layout
from fw_sim.model.fleet import Fleet
from fw_sim.model.params import AirframeParams, BatteryParams
from fw_sim.simulation import Simulation, VehicleInit

FW_SIM = [sys.executable, "-m", "fw_sim.cli"]

EXAMPLE: dict[str, Any] = {
    "version": 1,
    "airframe": {
        "cruise_speed": 20.0,
        "min_speed": 10.0,
        "max_speed": 50.0,
        "max_bank_deg": 30.0,
        "cruise_altitude": 100.0,
    },
    "battery": {"idle_rate": 0.0, "speed_rate": 0.00075, "bank_rate": 0.0},
    "loiter_radius": 150.0,
    "vehicles": [
        {
            "sysid": 5,
            "east": 1234.5,
            "north": 987.0,
            "heading_deg": 45.0,
            "battery_pct": 80.0,
            "fail_time_s": None,
        },
        {
            "sysid": 6,
            "east": -20.25,
            "north": 3000.0,
            "heading_deg": 270.0,
            "battery_pct": 61.5,
            "fail_time_s": 12.5,
        },
        {"sysid": 7, "east": 0.0, "north": 0.0, "heading_deg": 359.0, "battery_pct": 100.0},
        {"sysid": 8, "east": 500.0, "north": 10.0},
    ],
}


def write(tmp_path: Path, doc: object, name: str = "layout.json") -> Path:
    path = tmp_path / name
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return path


def config_for(path: Path, *extra: str) -> Any:
    return config_from_args(build_parser().parse_args(["--layout", str(path), *extra]))


def test_example_parses(tmp_path: Path) -> None:
    layout = load_layout(write(tmp_path, EXAMPLE))
    assert layout.airframe == AirframeParams(max_bank_deg=30.0)
    assert layout.battery == BatteryParams(idle_rate=0.0, speed_rate=0.00075, bank_rate=0.0)
    assert layout.loiter_radius == 150.0
    assert layout.first_sysid == 5
    assert layout.vehicles[1] == VehicleInit(6, -20.25, 3000.0, 270.0, 61.5, 12.5)
    assert layout.vehicles[3] == VehicleInit(8, 500.0, 10.0)  # heading 0, 100 %, never fails


def test_simulation_starts_each_vehicle_where_the_layout_says(tmp_path: Path) -> None:
    path = write(tmp_path, EXAMPLE)
    config = config_for(path, "--airborne", "GUIDED", "--origin", "47.0,8.0,400")
    assert (config.count, config.first_sysid) == (4, 5)
    assert config.frame == GeoFrame(47.0, 8.0, 400.0)
    sim = Simulation(config)
    fleet = sim.fleet
    for i, v in enumerate(EXAMPLE["vehicles"]):
        assert fleet.east[i] == v["east"] and fleet.north[i] == v["north"]
        assert math.degrees(fleet.heading[i]) == pytest.approx(v.get("heading_deg", 0.0))
        assert fleet.battery[i] == v.get("battery_pct", 100.0)
        assert fleet.alt[i] == 100.0 and fleet.alt_target[i] == 100.0  # cruise altitude
        assert fleet.speed[i] == 20.0 and bool(fleet.flying[i])
        fail = v.get("fail_time_s")
        assert fleet.fail_time[i] == (math.inf if fail is None else fail)
        vehicle = sim.vehicles[i]
        assert vehicle.sysid == 5 + i and vehicle.mode == PlaneMode.GUIDED and vehicle.armed
        assert (vehicle.home.east, vehicle.home.north) == (v["east"], v["north"])
        assert vehicle.params["WP_LOITER_RAD"] == 150.0
        assert vehicle.home_alt_amsl == 400.0
    assert fleet.max_bank[0] == pytest.approx(math.radians(30.0))
    assert fleet.battery_params.speed_rate == 0.00075
    # Vehicle 6 dies at 12.5 s, as --fail 6:12.5 would make it.
    sim.advance_to(13.0)
    assert [v.dead for v in sim.vehicles] == [False, True, False, False]


FLEET_ARRAYS = (
    "east",
    "north",
    "alt",
    "alt_target",
    "heading",
    "bank",
    "speed",
    "speed_target",
    "climb",
    "max_bank",
    "l1_period",
    "l1_damping",
    "flying",
    "alive",
    "fail_time",
    "battery",
    "law",
    "be",
    "bn",
    "radius",
    "direction",
)


def assert_same_fleet(a: Fleet, b: Fleet) -> None:
    assert a.airframe == b.airframe and a.battery_params == b.battery_params and a.dt == b.dt
    for name in FLEET_ARRAYS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_layout_fleet_is_the_swarm_engines_fleet(tmp_path: Path) -> None:
    # The recipe of gcs/engine/swarm.py, applied to the layout's numbers by hand.
    layout = load_layout(write(tmp_path, EXAMPLE))
    frame = GeoFrame(47.0, 8.0, 400.0)
    n = len(layout.vehicles)
    fleet = Fleet(n, layout.airframe, layout.battery, dt=0.2)
    fleet.battery[:] = [v.battery_pct for v in layout.vehicles]
    for i, v in enumerate(layout.vehicles):
        if v.fail_time_s is not None:
            fleet.set_fail_time(i, v.fail_time_s)
    vehicles = []
    for i, v in enumerate(layout.vehicles):
        sv = SimVehicle(
            fleet,
            i,
            frame,
            sysid=v.sysid,
            home=(v.east, v.north),
            heading_deg=v.heading_deg,
            loiter_radius=layout.loiter_radius,
        )
        sv.start_airborne(PlaneMode.GUIDED, 0.0)
        vehicles.append(sv)
    sim = Simulation(
        config_for(
            write(tmp_path, EXAMPLE), "--airborne", "GUIDED", "--dt", "0.2", "--origin", "47,8,400"
        )
    )
    assert_same_fleet(sim.fleet, fleet)
    # And they fly the same: 30 s, through vehicle 6's failure.
    for k in range(1, 151):
        fleet.step()
        for sv in vehicles:
            sv.update(fleet.time)
        sim.advance_to(k * 0.2)
    assert_same_fleet(sim.fleet, fleet)


def test_layout_written_from_a_swarm_engine_reproduces_its_fleet(tmp_path: Path) -> None:
    from gcs.engine import SwarmEngine
    from uav_agent.config import load_scenario

    scenarios = Path(__file__).resolve().parents[2] / "scenarios"
    s = load_scenario(
        scenarios / "defaults.yaml",
        [
            "swarm.uavs=6",
            "failures.fraction=0.5",
            "failures.window_start_s=5",
            "failures.window_end_s=25",
        ],
    )
    engine = SwarmEngine(s, 7)
    ef = engine.fleet
    doc = {
        "version": 1,
        "airframe": {
            k: getattr(ef.airframe, k)
            for k in ("cruise_speed", "min_speed", "max_speed", "max_bank_deg", "cruise_altitude")
        },
        "battery": {
            k: getattr(ef.battery_params, k) for k in ("idle_rate", "speed_rate", "bank_rate")
        },
        "loiter_radius": s.swarm.loiter_radius_m,
        "vehicles": [
            {
                "sysid": i + 1,
                "east": float(ef.east[i]),
                "north": float(ef.north[i]),
                "heading_deg": math.degrees(float(ef.heading[i])),
                "battery_pct": float(ef.battery[i]),
                "fail_time_s": engine.failures.get(i + 1),
            }
            for i in range(engine.n)
        ],
    }
    w = s.world
    sim = Simulation(
        config_for(
            write(tmp_path, doc),
            "--airborne",
            "GUIDED",
            "--dt",
            repr(s.run.physics_dt_s),
            "--origin",
            f"{w.origin_lat_deg!r},{w.origin_lon_deg!r},{w.origin_alt_m!r}",
        )
    )
    assert sim.config.frame == engine.vehicles[0].frame
    # Headings went through degrees and back: equal to the last bit or two.
    np.testing.assert_allclose(sim.fleet.heading, ef.heading, rtol=0, atol=1e-12)
    sim.fleet.heading[:] = ef.heading
    assert_same_fleet(sim.fleet, ef)
    for a, b in zip(sim.vehicles, engine.vehicles, strict=True):
        assert (a.home, a.mode, a.armed, a.home_alt_amsl) == (
            b.home,
            b.mode,
            b.armed,
            b.home_alt_amsl,
        )
        assert a.params["WP_LOITER_RAD"] == b.params["WP_LOITER_RAD"]
    # Then they fly the same, failures included (at 5..25 s).
    for k in range(1, 151):
        ef.step()
        for v in engine.vehicles:
            v.update(ef.time)
        sim.advance_to(k * s.run.physics_dt_s)
    assert_same_fleet(sim.fleet, ef)
    assert [a.dead for a in sim.vehicles] == [b.dead for b in engine.vehicles]
    assert sum(a.dead for a in sim.vehicles) == 3


def test_left_out_parameters_come_from_the_command_line(tmp_path: Path) -> None:
    doc = {"version": 1, "vehicles": [{"sysid": 1, "east": 0, "north": 0}]}
    config = config_for(write(tmp_path, doc), "--speed", "25", "--max-bank", "45")
    assert config.airframe == AirframeParams(cruise_speed=25.0, max_bank_deg=45.0)
    assert config.battery == BatteryParams() and config.loiter_radius == 100.0
    fast = {"version": 1, "airframe": {"cruise_speed": 60}, "vehicles": doc["vehicles"]}
    config = config_for(write(tmp_path, fast, "fast.json"))
    assert (config.airframe.min_speed, config.airframe.max_speed) == (10.0, 60.0)


def _set(path: str, value: Any) -> Any:
    """A copy of EXAMPLE with one field set (value ... deletes it)."""
    doc = copy.deepcopy(EXAMPLE)
    *parents, last = path.split("/")
    node: Any = doc
    for p in parents:
        node = node[int(p)] if isinstance(node, list) else node[p]
    if value is ...:
        del node[int(last) if isinstance(node, list) else last]
    elif isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value
    return doc


BAD_LAYOUTS = [
    (
        _set("vehicles/3/heading_deg", "east"),
        "vehicles[3].heading_deg",
        'expected a number, got "east"',
    ),
    (_set("version", ...), "version", "missing"),
    (_set("version", 2), "version", "unsupported version 2 (expected 1)"),
    (_set("version", True), "version", "unsupported version true"),
    (_set("colour", "red"), "colour", "unknown key (expected one of version, airframe"),
    (_set("airframe/wingspan", 3.0), "airframe.wingspan", "unknown key"),
    (_set("airframe/cruise_speed", True), "airframe.cruise_speed", "expected a number, got true"),
    (_set("airframe/max_bank_deg", 95), "airframe.max_bank_deg", "must be in [1, 89), got 95"),
    (_set("airframe/min_speed", 30), "airframe", "speeds must satisfy"),
    (_set("airframe", [1, 2]), "airframe", "expected an object of airframe parameters, got a list"),
    (_set("battery/idle_rate", -1), "battery.idle_rate", "must be >= 0, got -1"),
    (_set("battery/capacity", 5000), "battery.capacity", "unknown key"),
    (_set("loiter_radius", "big"), "loiter_radius", 'expected a number, got "big"'),
    (_set("loiter_radius", 0), "loiter_radius", "must be in [1, 32767], got 0"),
    (_set("vehicles", ...), "vehicles", "missing"),
    (_set("vehicles", []), "vehicles", "expected at least one vehicle"),
    (_set("vehicles", {"sysid": 1}), "vehicles", "expected a list of vehicles, got an object"),
    (_set("vehicles/0", 5), "vehicles[0]", "expected an object with sysid, east and north"),
    (_set("vehicles/0/sysid", 1.5), "vehicles[0].sysid", "expected an integer, got 1.5"),
    (_set("vehicles/0/sysid", 252), "vehicles[0].sysid", "system ids 252..255 do not fit"),
    (_set("vehicles/1/sysid", 9), "vehicles[1].sysid", "expected 6: system ids are consecutive"),
    (_set("vehicles/2/east", ...), "vehicles[2].east", "missing"),
    (_set("vehicles/2/north", None), "vehicles[2].north", "expected a number, got null"),
    (_set("vehicles/0/battery_pct", 0), "vehicles[0].battery_pct", "must be in (0, 100], got 0"),
    (_set("vehicles/0/battery_pct", 101), "vehicles[0].battery_pct", "must be in (0, 100]"),
    (_set("vehicles/1/fail_time_s", "never"), "vehicles[1].fail_time_s", "null or a number"),
    (_set("vehicles/1/fail_time_s", 0), "vehicles[1].fail_time_s", "must be in (0, 1e+07]"),
    (_set("vehicles/0/colour", "red"), "vehicles[0].colour", "unknown key"),
    (_set("vehicles/0/a\nb", 1), "vehicles[0].'a\\nb'", "unknown key"),
    (
        '{"version": 1, "vehicles": [{"sysid": 1, "east": NaN, "north": 0}]}',
        "vehicles[0].east",
        "expected a finite number, got nan",
    ),
]


@pytest.mark.parametrize(("doc", "field", "reason"), BAD_LAYOUTS)
def test_a_bad_layout_is_refused_with_one_line_naming_file_and_field(
    tmp_path: Path, doc: Any, field: str, reason: str
) -> None:
    path = write(tmp_path, doc)
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: {field}: "), message
    assert reason in message


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("[1, 2]", "expected a JSON object with version and vehicles, got a list"),
        ('{"version": 1,\n "vehicles": [}', "not valid JSON: Expecting value at line 2 column 15"),
        ('{"version": 1, "version": 1}', "duplicate key version"),
        (b"\xff\xfe{}", "not UTF-8 text"),
    ],
)
def test_a_file_that_is_no_layout_is_refused(
    tmp_path: Path, text: str | bytes, reason: str
) -> None:
    path = tmp_path / "layout.json"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    message = str(err.value)
    assert message.startswith(f"{path}: ") and reason in message and "\n" not in message


def test_a_missing_layout_file_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "nope.json"
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    assert str(err.value).startswith(f"{path}: cannot read: No such file")


def test_fw_sim_refuses_a_bad_layout_with_one_line_and_status_2(tmp_path: Path) -> None:
    path = write(tmp_path, _set("vehicles/3/heading_deg", "east"))
    out = subprocess.run(
        [*FW_SIM, "--layout", str(path), "--lockstep-port", "0"],
        capture_output=True,
        text=True,
        timeout=30,
        check=False,
    )
    assert out.returncode == 2
    assert out.stderr.splitlines() == [
        f'fw-sim: {path}: vehicles[3].heading_deg: expected a number, got "east"'
    ]


@pytest.mark.parametrize("flag", [["--count", "3"], ["--fail", "5:10"]])
def test_layout_with_count_or_fail_is_refused(
    tmp_path: Path, flag: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    path = write(tmp_path, EXAMPLE)
    with pytest.raises(SystemExit) as exc:
        main(["--layout", str(path), *flag])
    assert exc.value.code == 2
    assert f"--layout lists the vehicles, so {flag[0]} cannot be used" in capsys.readouterr().err


def test_fw_sim_layout_over_mavlink(tmp_path: Path) -> None:
    """The initial state as a GCS sees it: lockstep STEP 0, before anything moves."""
    path = write(tmp_path, EXAMPLE)
    ready = tmp_path / "ready.json"
    proc = subprocess.Popen(
        [
            *FW_SIM,
            "--layout",
            str(path),
            "--origin",
            "47.0,8.0,400",
            "--airborne",
            "GUIDED",
            "--base-port",
            "0",
            "--lockstep-port",
            "0",
            "--ready-file",
            str(ready),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 10
        while not ready.exists():
            assert proc.poll() is None and time.monotonic() < deadline, "fw-sim did not start"
            time.sleep(0.02)
        info = json.loads(ready.read_text())
        assert len(info["ports"]) == 4
        frame = GeoFrame(47.0, 8.0, 400.0)
        with (
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as ctl,
            GcsClient(f"udpout:127.0.0.1:{info['ports'][1]}") as gcs,
        ):
            ctl.settimeout(5)
            ctl.connect(("127.0.0.1", info["lockstep_port"]))
            gcs.target_system = 6
            gcs.send_heartbeat()
            ctl.send(b"STEP 0")
            assert ctl.recv(64) == b"DONE 0"
            got: dict[str, Any] = {}
            while (m := gcs.conn.recv_match(blocking=False)) is not None:
                got.setdefault(m.get_type(), m)
            hb, gpi, sys_status = got["HEARTBEAT"], got["GLOBAL_POSITION_INT"], got["SYS_STATUS"]
            assert hb.get_srcSystem() == 6 and hb.custom_mode == PlaneMode.GUIDED
            assert gpi.time_boot_ms == 0
            east, north = frame.to_local_e7(gpi.lat, gpi.lon)
            assert east == pytest.approx(-20.25, abs=0.02)
            assert north == pytest.approx(3000.0, abs=0.02)
            assert gpi.hdg == 27000
            assert gpi.relative_alt == 100_000 and gpi.alt == 500_000
            assert sys_status.battery_remaining == 62  # 61.5 % rounds to even
            ctl.send(b"STOP")
            assert ctl.recv(64) == b"BYE"
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate(timeout=10)
