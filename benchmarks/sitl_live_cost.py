"""The cost of ``gcs run --live``: a short SITL run with and without the live map, alternating.

    python benchmarks/sitl_live_cost.py [--repeat N]

Prints, per run, the wall time until the run's results line and the CPU time of the gcs
process with its children (fw-sim, the agents), and the medians' difference in %. (Both
runs record the replay; no page is connected.)
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time

BASE = [
    sys.executable, "-m", "gcs.cli", "run", "scenarios/sitl-small.yaml",
    "--set", "run.duration_s=150", "--set", "run.metrics_end_s=150", "--quiet",
]  # fmt: skip


def one(live: bool) -> tuple[float, float]:
    out = tempfile.mkdtemp()
    args = [*BASE, "--out", out, *(["--live", "--live-port", "0"] if live else [])]
    t0 = time.perf_counter()
    p = subprocess.Popen(args, stdout=subprocess.PIPE, text=True)
    assert p.stdout is not None
    wall = float("nan")
    for line in p.stdout:
        if line.startswith("results of SITL"):
            wall = time.perf_counter() - t0
            if not live:
                break
        if line.startswith("run finished"):
            break
    if live:
        p.send_signal(signal.SIGINT)
    _, _, ru = os.wait4(p.pid, 0)
    return wall, ru.ru_utime + ru.ru_stime


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    n = ap.parse_args().repeat
    rows: dict[bool, list[tuple[float, float]]] = {False: [], True: []}
    for _ in range(n):
        for live in (False, True):
            rows[live].append(one(live))
            wall, cpu = rows[live][-1]
            print(f"live={live!s:5s} wall {wall:.2f} s  CPU {cpu:.2f} s", flush=True)
    w0, w1 = (statistics.median(w for w, _ in rows[k]) for k in (False, True))
    c0, c1 = (statistics.median(c for _, c in rows[k]) for k in (False, True))
    print(f"gcs run --live: wall {100 * (w1 - w0) / w0:+.1f} %, CPU {100 * (c1 - c0) / c0:+.1f} %")


if __name__ == "__main__":
    main()
