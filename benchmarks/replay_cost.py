"""The cost of recording the replay: one engine run with and without the recorder.

    python benchmarks/replay_cost.py [SCENARIO] [--set KEY=VALUE ...] [--repeat N]

Prints the CPU time (process time) of each run, alternating, the median overhead in %, and
the recorder's own CPU time (its observer calls and the final encoding), which the machine's
load does not blur.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from gcs.engine import run_seed
from gcs.engine.swarm import SwarmEngine
from gcs.live.replay import ReplayRecorder
from uav_agent.config import load_scenario


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("scenario", type=Path, nargs="?", default=Path("scenarios/smoke.yaml"))
    p.add_argument("--set", dest="overrides", action="append", default=[])
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args()
    scenario = load_scenario(args.scenario, args.overrides)
    plain: list[float] = []
    recorded: list[float] = []
    own = 0.0
    for _ in range(args.repeat):
        t0 = time.process_time()
        run_seed(scenario, 1)
        plain.append(time.process_time() - t0)
        t0 = time.process_time()
        rec = ReplayRecorder(scenario, 1)
        spent = [0.0]

        def observe(
            engine: SwarmEngine, t: float, rec: ReplayRecorder = rec, spent: list[float] = spent
        ) -> None:
            c = time.process_time()
            rec.observe(engine, t)
            spent[0] += time.process_time() - c

        run_seed(scenario, 1, observer=observe)
        c = time.process_time()
        size = len(rec.to_bytes())
        spent[0] += time.process_time() - c
        recorded.append(time.process_time() - t0)
        own += spent[0]
    a, b = statistics.median(plain), statistics.median(recorded)
    print(f"plain    CPU s: {' '.join(f'{x:.2f}' for x in plain)}  median {a:.2f}")
    print(f"recorded CPU s: {' '.join(f'{x:.2f}' for x in recorded)}  median {b:.2f}")
    print(f"overhead {100 * (b - a) / a:+.1f} % (medians), replay {size} bytes")
    print(
        f"recorder's own CPU: {own / args.repeat:.3f} s a run = "
        f"{100 * own / (sum(recorded) - own):.1f} % of the engine's"
    )


if __name__ == "__main__":
    main()
