"""Per-call cost of the Hello codec and the pheromone-map operations the swarm engine runs.

Prints microseconds per call (the best of several repeats of many calls, timed with
``time.perf_counter``) for Hello.encode / Hello.decode, the patch helpers, and
PheromoneMap.extract_patch / merge_patch / evaporate_and_diffuse on the default 60 x 60 map.
The last two lines are what one UAV does per Hello sent and per Hello heard.

Usage: python benchmarks/codec_bench.py [--number 20000] [--repeat 5]

It uses only public API, so it also times another checkout of ``uav_agent``: put that
checkout's root first on PYTHONPATH (run from outside this tree) to compare before and after.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
from collections.abc import Callable

import numpy as np

from uav_agent.mesh.hello import (
    Hello,
    MaskAnnouncement,
    NeighbourEntry,
    pack_patch,
    patch_from_array,
    unpack_patch,
)
from uav_agent.mobility.grid import Grid
from uav_agent.mobility.mask import MaskOrientation
from uav_agent.mobility.pheromone import PheromoneMap


def per_call_us(fn: Callable[[], object], number: int, repeat: int) -> float:
    """Best-of-``repeat`` mean wall time of ``fn()`` over ``number`` calls, microseconds."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, time.perf_counter() - t0)
    return best / number * 1e6


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--number", type=int, default=20000, help="calls per repeat")
    p.add_argument("--repeat", type=int, default=5)
    args = p.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core
    n, r = args.number, args.repeat

    rng = np.random.default_rng(1)
    grid = Grid()
    pmap = PheromoneMap(grid, values=rng.random(grid.shape) ** 4)
    centre = (30, 15)
    patch_arr = pmap.extract_patch(centre)
    patch = patch_from_array(patch_arr)
    typical = Hello(  # what a UAV sends while searching: no mask, no neighbour list
        node_id=7,
        send_time_s=123.456,
        position=(3012.34, 1500.5),
        velocity=(-20.0, 0.25),
        patch_centre_cell=centre,
        patch=patch,
        hop_count=3,
        energy_pct=87.65,
        il=0,
        next_waypoint_cell=(32, 17),
        bs_seq=1234,
    )
    full = dataclasses.replace(  # next to an active route: mask and 4 neighbour entries
        typical,
        il=4,
        mask=MaskAnnouncement(centre, MaskOrientation.NORTH_SOUTH),
        neighbours=tuple(NeighbourEntry(k, 45.6, 55.5, 2, k % 2 == 0) for k in range(4)),
        bs_seq=16909060,
    )
    typical_bytes, full_bytes = typical.encode(), full.encode()
    packed = pack_patch(patch)
    receiver = PheromoneMap(grid, values=rng.random(grid.shape) ** 4)

    def send() -> bytes:
        h = Hello(
            node_id=7,
            send_time_s=123.456,
            position=(3012.34, 1500.5),
            velocity=(-20.0, 0.25),
            patch_centre_cell=centre,
            patch=patch_from_array(pmap.extract_patch(centre)),
            hop_count=3,
            energy_pct=87.65,
            il=0,
            next_waypoint_cell=(32, 17),
            bs_seq=1234,
        )
        return h.encode()

    def hear() -> None:
        h = Hello.decode(typical_bytes)
        receiver.merge_patch(h.patch_centre_cell, h.patch_array())

    cases: list[tuple[str, Callable[[], object], int]] = [
        ("Hello.encode (typical, 0 neighbours)", typical.encode, n),
        ("Hello.encode (mask, 4 neighbours)", full.encode, n),
        ("Hello.decode (typical, 0 neighbours)", lambda: Hello.decode(typical_bytes), n),
        ("Hello.decode (mask, 4 neighbours)", lambda: Hello.decode(full_bytes), n),
        ("pack_patch", lambda: pack_patch(patch), n),
        ("unpack_patch", lambda: unpack_patch(packed), n),
        ("patch_from_array", lambda: patch_from_array(patch_arr), n),
        ("Hello.patch_array", typical.patch_array, n),
        ("PheromoneMap.extract_patch (interior)", lambda: pmap.extract_patch(centre), n),
        ("PheromoneMap.extract_patch (corner)", lambda: pmap.extract_patch((0, 59)), n),
        ("PheromoneMap.merge_patch (interior)", lambda: receiver.merge_patch(centre, patch_arr), n),
        ("PheromoneMap.merge_patch (corner)", lambda: receiver.merge_patch((0, 0), patch_arr), n),
        ("PheromoneMap.evaporate_and_diffuse 60x60", lambda: pmap.evaporate_and_diffuse(centre), n),
        ("send: extract + patch_from_array + encode", send, n),
        ("hear: decode + patch_array + merge_patch", hear, n),
    ]
    width = max(len(name) for name, _, _ in cases)
    for name, fn, number in cases:
        print(f"{name:<{width}}  {per_call_us(fn, number, r):8.2f} us")


if __name__ == "__main__":
    main()
