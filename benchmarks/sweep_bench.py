"""Runs per hour through ``gcs sweep`` (Dask) and ``gcs grid`` (a process pool), same points.

Both commands run as a user would start them (a fresh process each, cluster start-up and
all), on the same small points: scenarios/smoke.yaml (10 UAVs, one target) for --duration
simulated seconds, three schemes x one rate, at two seed counts, each --repeat times
(interleaved; the fastest kept). Two sizes give each command a fixed cost (start-up) and a
marginal cost per run, in wall seconds and in CPU seconds (the command and every process it
started and reaped: on a shared, loaded machine the CPU figures are the steadier). The sweep's
overhead per task is the difference of the marginal CPU costs; runs per hour are measured
(wall, larger size) and projected from CPU cost (--workers free cores).

Mind what differs besides the scheduler: a sweep task writes a whole one-seed results folder
(three PNGs included, as `gcs simulate --seeds 1` does), a grid point one folder for all its
seeds; the overhead below includes that.

Usage: python benchmarks/sweep_bench.py [--seeds 2 8] [--duration 120] [--workers 2] [--repeat 2]
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
SMOKE = REPO / "scenarios" / "smoke.yaml"
SCHEMES = ["tc-pipe", "pipe", "aodv"]


def _overrides(duration: float) -> dict[str, float]:
    return {
        "run.duration_s": duration,
        "run.metrics_start_s": duration / 4,
        "run.metrics_end_s": duration,
    }


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _timed(argv: list[str]) -> tuple[float, float]:
    """Wall and CPU seconds of a command (with every descendant it reaped)."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    cpu0 = _children_cpu()
    start = time.perf_counter()
    proc = subprocess.run(argv, cwd=REPO, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        sys.exit(f"{' '.join(argv)} exited {proc.returncode}:\n{proc.stderr[-2000:]}")
    return wall, _children_cpu() - cpu0


def grid_cost(tmp: Path, seeds: int, duration: float, workers: int) -> tuple[float, float]:
    sets = [a for k, v in _overrides(duration).items() for a in ("--set", f"{k}={v}")]
    return _timed(
        [
            *(sys.executable, "-m", "gcs.cli", "grid", str(SMOKE)),
            *("--schemes", ",".join(SCHEMES), "--rates", "2", "--seeds", str(seeds)),
            *("--seed", "1", "--jobs", str(workers), "--quiet", "--out", str(tmp / "grid")),
            *sets,
        ]
    )


def sweep_cost(tmp: Path, seeds: int, duration: float, workers: int) -> tuple[float, float]:
    path = tmp / "bench.yaml"
    body = {
        "name": "bench",
        "scenarios": [str(SMOKE)],
        "schemes": SCHEMES,
        "rates_mbps": [2],
        "seeds": {"count": seeds, "first": 1},
        "set": _overrides(duration),
    }
    path.write_text(yaml.safe_dump(body, sort_keys=False))
    return _timed(
        [
            *(sys.executable, "-m", "gcs.cli", "sweep", str(path)),
            *("--out", str(tmp / "sweep"), "--workers", str(workers), "--quiet"),
        ]
    )


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--seeds", type=int, nargs=2, default=[2, 8], metavar=("SMALL", "LARGE"))
    p.add_argument("--duration", type=float, default=120.0, help="simulated s per run")
    p.add_argument("--workers", type=int, default=2, help="processes of both commands")
    p.add_argument("--repeat", type=int, default=2, help="runs of each case; the fastest kept")
    args = p.parse_args()
    small, large = args.seeds
    if not 1 <= small < large:
        p.error("--seeds: expected SMALL < LARGE, both >= 1")
    fns = {"grid": grid_cost, "sweep": sweep_cost}
    best: dict[tuple[str, int], tuple[float, float]] = {}
    for _ in range(args.repeat):
        for seeds in (small, large):
            for name, fn in fns.items():
                with tempfile.TemporaryDirectory(prefix="sweep-bench-") as tmp:
                    wall, cpu = fn(Path(tmp), seeds, args.duration, args.workers)
                old = best.get((name, seeds))
                best[(name, seeds)] = (min(wall, old[0]), min(cpu, old[1])) if old else (wall, cpu)
    runs = (len(SCHEMES) * small, len(SCHEMES) * large)
    print(
        f"{len(SCHEMES)} schemes x 1 rate x {small} / {large} seeds of smoke.yaml, "
        f"{args.duration:g} simulated s a run, {args.workers} workers, best of {args.repeat}:"
    )
    cpu_per_run: dict[str, float] = {}
    for name in fns:
        (w1, c1), (w2, c2) = best[(name, small)], best[(name, large)]
        wall_run = (w2 - w1) / (runs[1] - runs[0])
        cpu_per_run[name] = (c2 - c1) / (runs[1] - runs[0])
        print(
            f"  gcs {name:5s}: {runs[0]} runs {w1:5.1f} s wall {c1:5.1f} s CPU, {runs[1]} runs "
            f"{w2:5.1f} s wall {c2:5.1f} s CPU; per run {wall_run:.2f} s wall "
            f"{cpu_per_run[name]:.2f} s CPU, fixed {c1 - cpu_per_run[name] * runs[0]:.1f} s CPU; "
            f"{runs[1] / w2 * 3600:.0f} runs/hour measured, "
            f"{3600 * args.workers / cpu_per_run[name]:.0f} projected on {args.workers} free cores"
        )
    over = cpu_per_run["sweep"] - cpu_per_run["grid"]
    print(
        f"  sweep overhead per task: {over:+.2f} CPU s "
        f"({over / cpu_per_run['grid'] * 100:+.0f} % of a grid run's {cpu_per_run['grid']:.2f} s)"
    )


if __name__ == "__main__":
    main()
