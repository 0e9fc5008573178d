"""Run one benchmark in two checkouts at the same time, each on a core of its own.

This machine's speed drifts by more than most changes move it (the routing benchmark took
113.6, 175.5 and 270.5 CPU s on three days for nearly the same code), so a before/after
figure means something only when both sides run side by side. This script extracts
``--base`` (a commit, with ``git archive``) into a temporary tree, starts the same command
in it and in this checkout at once, each pinned to one of the first two cores and importing
its own tree's code (``PYTHONPATH``, working directory), and prints each side's output with
its CPU seconds (the child's own accounting) and the ratio this/base.

Usage:
    python benchmarks/side_by_side.py --base 9b490b9 -- \
        benchmarks/engine_routing_bench.py --schemes pipe
    python benchmarks/side_by_side.py --base HEAD~3 -- benchmarks/engine_coverage_bench.py

The command is a Python script path relative to the tree's root, then its arguments; it
runs with this interpreter. Nothing else should run meanwhile (the sweep paused: both
sides share the machine's memory bandwidth, but not a core).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Side:
    name: str
    output: str
    cpu_s: float
    wall_s: float
    returncode: int


def extract(commit: str, into: Path, repo: Path = ROOT) -> Path:
    """``commit``'s tree (``git archive``) under ``into``; raises SystemExit naming a bad
    commit in one line."""
    got = subprocess.run(
        ["git", "-C", str(repo), "archive", "--format=tar", commit],
        capture_output=True,
        check=False,
    )
    if got.returncode != 0:
        reason = got.stderr.decode(errors="replace").strip().splitlines()
        raise SystemExit(f"side_by_side: --base {commit}: {reason[-1] if reason else 'git failed'}")
    into.mkdir(parents=True, exist_ok=True)
    subprocess.run(["tar", "-x", "-C", str(into)], input=got.stdout, check=True)
    return into


def _pinned(core: int | None) -> Callable[[], None]:
    def pin() -> None:
        if core is not None:
            os.sched_setaffinity(0, {core})

    return pin


def run_both(
    trees: list[tuple[str, Path]], script: str, args: list[str], cores: list[int | None]
) -> list[Side]:
    """Start ``script args`` in every tree at once (tree ``i`` on ``cores[i]``); wait for all."""
    started = []
    for (name, tree), core in zip(trees, cores, strict=True):
        env = dict(os.environ, PYTHONPATH=str(tree))
        out = tempfile.TemporaryFile()  # noqa: SIM115 - closed once the child is reaped
        proc = subprocess.Popen(
            [sys.executable, str(tree / script), *args],
            cwd=tree,
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
            preexec_fn=_pinned(core),  # only sets the child's affinity
        )
        started.append((name, proc, out, time.monotonic()))
    sides = []
    for name, proc, out, t0 in started:
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.monotonic() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        text = out.read().decode(errors="replace")
        out.close()
        cpu = usage.ru_utime + usage.ru_stime
        sides.append(Side(name, text, cpu, wall, proc.returncode))
    return sides


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--base", required=True, help="commit to compare against (git archive)")
    p.add_argument("command", nargs=argparse.REMAINDER, help="-- SCRIPT.py [ARG ...]")
    a = p.parse_args()
    command = a.command[1:] if a.command[:1] == ["--"] else a.command
    if not command:
        p.error("give the benchmark after --, e.g. -- benchmarks/engine_routing_bench.py")
    script, args = command[0], command[1:]
    if not (ROOT / script).is_file():
        p.error(f"{script}: no such script in {ROOT}")
    cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    pins: list[int | None] = [cores[0], cores[1]] if len(cores) >= 2 else [None, None]
    with tempfile.TemporaryDirectory(prefix="side-by-side-") as tmp:
        base = extract(a.base, Path(tmp))
        if not (base / script).is_file():
            raise SystemExit(f"side_by_side: {script} is not in {a.base}'s tree")
        sides = run_both([("this", ROOT), (a.base, base)], script, args, pins)
    for side in sides:
        print(
            f"== {side.name} (exit {side.returncode}): {side.cpu_s:.1f} CPU s, "
            f"{side.wall_s:.1f} wall s"
        )
        print(side.output.rstrip())
    this, base_side = sides
    if base_side.cpu_s > 0:
        print(f"== this / {a.base}: CPU {this.cpu_s / base_side.cpu_s:.3f}")
    if any(s.returncode != 0 for s in sides):
        sys.exit(1)


if __name__ == "__main__":
    main()
