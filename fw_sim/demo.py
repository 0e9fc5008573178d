"""``fw-sim demo``: start one simulated plane, fly a five-waypoint mission over real UDP with a
scripted ground station, and print what happened. It is the README's first command."""

from __future__ import annotations

import dataclasses
import logging
import math
import threading
import time

from fw_sim.autopilot.modes import PlaneMode
from fw_sim.clock import ScaledClock
from fw_sim.gcs_client import GcsClient, waypoint
from fw_sim.simulation import SimConfig, Simulation
from fw_sim.udp import UdpHost

SQUARE = [
    (0.0, 0.0),
    (600.0, 600.0),
    (1200.0, 600.0),
    (1200.0, -200.0),
    (600.0, -600.0),
    (0.0, -200.0),
]


def run_demo(config: SimConfig, *, speedup: float = 20.0, timeout: float = 60.0) -> int:
    if config.speedup == 1.0:
        config = dataclasses.replace(config, speedup=speedup)
    config = dataclasses.replace(config, count=1, vehicles=config.vehicles[:1])
    # The demo prints its own story; the protocol's INFO lines would only interleave with it.
    logging.getLogger("fw_sim").setLevel(max(logging.WARNING, logging.getLogger().level))
    clock = ScaledClock(config.speedup)
    sim = Simulation(config, unix_time_at_start=time.time())
    host = UdpHost(sim, clock, base_port=0)
    port = host.ports[0]
    thread = threading.Thread(target=host.run, name="fw-sim", daemon=True)
    thread.start()
    print(
        f"fw-sim: one {config.flavour.name} plane on udp 127.0.0.1:{port}, "
        f"{config.airframe.cruise_speed:g} m/s, speed-up {config.speedup:g}x"
    )
    frame = config.frame
    try:
        with GcsClient(f"udpout:127.0.0.1:{port}") as gcs:
            hb = gcs.connect()
            print(
                f"connected: system {gcs.target_system}, type {hb.type}, autopilot "
                f"{hb.autopilot}, mode {PlaneMode(hb.custom_mode).name}"
            )
            hx, hy = config.home
            items = []
            for seq, (e, n) in enumerate(SQUARE):
                lat, lon = frame.to_global(hx + e, hy + n)
                items.append(waypoint(seq, lat, lon, 100.0))
            result = gcs.upload_mission(items)
            print(f"uploaded {len(items) - 1} waypoints (item 0 is home): MISSION_ACK {result}")
            print(f"arm: result {gcs.arm()}; AUTO: result {gcs.set_mode(PlaneMode.AUTO)}")
            reached = 0
            deadline = time.monotonic() + timeout
            while reached < len(items) - 1 and time.monotonic() < deadline:
                msg = gcs.recv("MISSION_ITEM_REACHED", 2.0)
                if msg is None:
                    continue
                pos = gcs.recv("GLOBAL_POSITION_INT", 2.0)
                where = ""
                if pos is not None:
                    e, n = frame.to_local_e7(pos.lat, pos.lon)
                    te, tn = SQUARE[msg.seq]
                    miss = math.hypot(e - hx - te, n - hy - tn)
                    where = f" at t={pos.time_boot_ms / 1000:.1f} s, {miss:.0f} m from the waypoint"
                print(f"reached waypoint {msg.seq}{where}")
                reached += 1
            mode = gcs.recv("HEARTBEAT", 5.0, lambda m: m.custom_mode == PlaneMode.RTL)
            status = gcs.recv("SYS_STATUS", 3.0)
            battery = f", battery {status.battery_remaining} %" if status is not None else ""
            print(
                f"mission complete: {reached} waypoints reached, now "
                f"{'RTL' if mode is not None else 'not RTL'}{battery}"
            )
            ok = reached == len(items) - 1 and mode is not None
    finally:
        host.stop()
        thread.join(timeout=5.0)
        host.close()
    print("demo " + ("succeeded" if ok else "FAILED"))
    return 0 if ok else 1
