"""``gcs simulate``: run a scenario in the in-process engine over several seeds, in parallel.

``main(config)``-style entry point kept apart from argument parsing: ``simulate(...)`` is what
scripts call. Seeds run in worker processes (one per core by default); a progress bar shows
simulated seconds done over all seeds. Ctrl-C stops every seed where it is and writes what
was measured, marked partial.
"""

from __future__ import annotations

import contextlib
import json
import logging
import multiprocessing as mp
import os
import queue
import signal
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from gcs.engine import EngineResult, run_seed
from gcs.interrupt import Terminated, ctrl_c_requests_stop, defer_stop_signals
from gcs.live.replay import REPLAY_FILE, FrameSink, ReplayRecorder, write_replay
from gcs.results import write_results
from gcs.results.atomic import atomic_write_text
from gcs.results.status import Reason, RunStatus, run_status
from uav_agent.config import Scenario, dump_scenario_yaml, scenario_to_dict

log = logging.getLogger(__name__)

_progress_queue: Any = None


@dataclass(frozen=True, slots=True)
class SimulateOutcome:
    out_dir: Path
    results: list[EngineResult]
    partial: bool
    reasons: tuple[Reason, ...] = ()
    """What went wrong (an interrupt, a seed that raised): see :mod:`gcs.results.status`."""

    @property
    def status(self) -> RunStatus:
        return run_status(self.partial, self.reasons)


def _init_worker(q: Any) -> None:
    global _progress_queue
    _progress_queue = q
    # A worker's stop signals are its engine's business (kept until it runs), and never
    # raised while it waits in the pool's code.
    defer_stop_signals()


def _run_reporting(
    scenario: Scenario,
    seed: int,
    sink: Callable[[float], object],
    record: bool = False,
    live: FrameSink | None = None,
) -> EngineResult:
    """Run one seed, telling ``sink`` how many simulated seconds passed since last told;
    with ``record``, keep its replay (``live`` also gets every frame as it is made)."""
    last = [0.0]

    def report(t: float) -> None:
        sink(t - last[0])
        last[0] = t

    recorder = ReplayRecorder(scenario, seed, live) if record or live is not None else None
    observer = None if recorder is None else recorder.observe
    result = run_seed(scenario, seed, progress=report, observer=observer)
    report(result.sim_time_s)
    if recorder is not None:
        result.replay = recorder.to_bytes()
    return result


def _worker(scenario: Scenario, seed: int, record: bool = False) -> EngineResult:
    return _run_reporting(scenario, seed, _progress_queue.put, record)


def seeds_for(scenario: Scenario, count: int, first: int | None = None) -> list[int]:
    start = scenario.run.seed if first is None else first
    return [start + k for k in range(count)]


def simulate(
    scenario: Scenario,
    seeds: Sequence[int],
    out_dir: Path,
    *,
    jobs: int | None = None,
    show_progress: bool = True,
    replay: bool = True,
    live: FrameSink | None = None,
) -> SimulateOutcome:
    """Run every seed, write the results folder, return what was run.

    ``replay``: record the first seed's replay (``replay.jsonl.gz``, docs/live.md); ``live``
    gets that seed's frames as they are made (``gcs simulate --live``)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    total = scenario.run.duration_s * len(seeds)
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(seeds)))
    results: dict[int, EngineResult] = {}
    errors: dict[int, str] = {}
    interrupted = False
    bar = tqdm(
        total=total,
        unit="sim s",
        disable=not show_progress,
        dynamic_ncols=True,
        desc=f"{scenario.name} x{len(seeds)} seeds",
        bar_format=(
            "{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total:.0f} sim s [{elapsed}<{remaining}]"
        ),
    )
    try:
        # From here on a Ctrl-C or SIGTERM ends in the results folder, marked partial.
        atomic_write_text(out_dir / "scenario.yaml", dump_scenario_yaml(scenario))
        if jobs == 1:
            for seed in seeds:
                first = seed == seeds[0]
                try:
                    r = _run_reporting(
                        scenario,
                        seed,
                        bar.update,
                        record=replay and first,
                        live=live if first else None,
                    )
                except Exception as err:  # one seed's bug must not lose the others' results
                    errors[seed] = _error_line(err)
                    log.error(
                        "seed %d failed: %s",
                        seed,
                        errors[seed],
                        exc_info=log.isEnabledFor(logging.DEBUG),
                    )
                    continue
                results[seed] = r
                if r.partial:
                    interrupted = True
                    break
        else:
            interrupted = _run_pool(scenario, seeds, jobs, bar, results, errors, replay)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
    ordered = [results[s] for s in seeds if s in results]
    reasons = _reasons(seeds, ordered, errors, interrupted)
    partial = interrupted or len(ordered) + len(errors) < len(seeds)
    partial |= any(r.partial for r in ordered)
    write_run(out_dir, scenario, ordered, partial, reasons=reasons)
    return SimulateOutcome(out_dir, ordered, partial, reasons)


def _error_line(err: BaseException) -> str:
    """An exception on one line: ``ValueError: ...``."""
    return " ".join(f"{type(err).__name__}: {err}".split())


def engine_reasons(results: Sequence[EngineResult]) -> list[Reason]:
    """What went wrong inside seeds that ran to their end: control frames that kept answering
    each other past the round limit (a protocol loop whose frames were cut)."""
    return [
        Reason(
            "echo_limit",
            f"seed {r.seed}: control frames still echoing after the round limit at "
            f"{r.counters['echo_limit_hits']} instant(s), "
            f"first at t = {r.echo_limit_first_s:.1f} s",
        )
        for r in results
        if r.counters.get("echo_limit_hits", 0)
    ]


def _reasons(
    seeds: Sequence[int],
    done: list[EngineResult],
    errors: dict[int, str],
    interrupted: bool,
) -> tuple[Reason, ...]:
    """What went wrong with a set of seeds, in seed order."""
    out: list[Reason] = []
    if interrupted or any(r.partial for r in done):
        out.append(
            Reason(
                "interrupted", f"stopped early: {len(done)} of {len(seeds)} seed(s) have results"
            )
        )
    out += [
        Reason("seed_error", f"seed {seed}: {errors[seed]}") for seed in seeds if seed in errors
    ]
    out += engine_reasons(done)
    if errors and not done:
        out.append(Reason("no_result", f"none of the {len(seeds)} seed(s) gave a result"))
    return tuple(out)


def _run_pool(
    scenario: Scenario,
    seeds: Sequence[int],
    jobs: int,
    bar: Any,
    results: dict[int, EngineResult],
    errors: dict[int, str],
    replay: bool = False,
) -> bool:
    ctx = mp.get_context()
    q = ctx.Queue()
    interrupted = False
    # A signal here only sets a flag, read every 0.2 s: raised, it could land in a fork
    # handler or a finaliser, where Python prints "Exception ignored" and loses it.
    with (
        ctrl_c_requests_stop() as stop,
        ProcessPoolExecutor(
            max_workers=jobs, mp_context=ctx, initializer=_init_worker, initargs=(q,)
        ) as pool,
    ):
        futures: dict[Future[EngineResult], int] = {
            pool.submit(_worker, scenario, seed, replay and seed == seeds[0]): seed
            for seed in seeds
        }
        pending = set(futures)
        stopping = False
        while pending:
            try:
                if stop.requested and not stopping:
                    stopping = interrupted = True
                    _stop_pool(pool, pending, terminated=stop.signum == signal.SIGTERM)
                done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                for f in done:
                    if f.cancelled():
                        continue
                    seed = futures[f]
                    try:
                        r = f.result()
                    except Exception as err:  # the seed's error, or a worker that died
                        errors[seed] = _error_line(err)
                        log.error("seed %d failed: %s", seed, errors[seed])
                        continue
                    results[seed] = r
                    interrupted |= r.partial
                _drain_progress(q, bar)
            except KeyboardInterrupt as exc:  # a second signal: Python's raising again
                interrupted = True
                _stop_pool(pool, pending, terminated=isinstance(exc, Terminated))
    _drain_progress(q, bar)
    q.close()
    return interrupted


def _stop_pool(
    pool: ProcessPoolExecutor, pending: set[Future[EngineResult]], terminated: bool
) -> None:
    """Seeds not yet started are dropped; the running ones stop and return what they
    measured. A Ctrl-C reached the workers too (the terminal's process group); a SIGTERM
    came to this process alone: pass it on as the Ctrl-C it stands for."""
    for f in pending:
        f.cancel()
    if terminated:
        _interrupt_workers(pool)


def _interrupt_workers(pool: ProcessPoolExecutor) -> None:
    # ProcessPoolExecutor keeps its worker processes in _processes (since Python 3.2); no
    # public way to signal them.
    processes = getattr(pool, "_processes", None) or {}
    for proc in list(processes.values()):
        if proc.pid is not None and proc.is_alive():
            with contextlib.suppress(OSError):
                os.kill(proc.pid, signal.SIGINT)


def _drain_progress(q: Any, bar: Any) -> None:
    while True:
        try:
            dt = q.get_nowait()
        except (queue.Empty, EOFError, OSError):
            return
        bar.update(dt)


def write_run(
    out_dir: Path,
    scenario: Scenario,
    results: list[EngineResult],
    partial: bool,
    more: dict[str, Any] | None = None,
    reasons: Sequence[Reason] = (),
) -> None:
    """The results folder of a run (``gcs simulate`` or ``gcs run``); ``more`` joins
    metrics.json's ``extra``, ``reasons`` give its ``status``."""
    extra: dict[str, Any] = {
        "seeds_run": [r.seed for r in results],
        "sim_time_s": {str(r.seed): r.sim_time_s for r in results},
        "failures": {str(r.seed): {str(k): v for k, v in r.failures.items()} for r in results},
        "counters": {str(r.seed): r.counters for r in results},
        "routing_counters": {str(r.seed): r.routing_counters for r in results},
        **(more or {}),
    }
    write_results(
        out_dir,
        scenario=scenario_to_dict(scenario),
        seeds=[r.metrics for r in results],
        partial=partial,
        extra=extra,
        flows=[(r.seed, r.flows) for r in results],
        # The route map shows the first seed's snapshot.
        snapshot=results[0].snapshot if results else None,
        reasons=reasons,
    )
    lines = []
    for r in results:
        for rec in r.records:
            lines.append(
                json.dumps(
                    {
                        "seed": r.seed,
                        "t": round(rec.time_s, 3),
                        "node": rec.node_id,
                        "kind": rec.kind,
                        **rec.details,
                    },
                    sort_keys=True,
                )
            )
    atomic_write_text(out_dir / "events.jsonl", "\n".join(lines) + ("\n" if lines else ""))
    # The first seed's replay, next to the route map of the same seed.
    if results and results[0].replay is not None:
        write_replay(out_dir / REPLAY_FILE, results[0].replay)
