"""A run's status: whether its results can be trusted, why not, and the exit code it gives.

``partial`` (in metrics.json since format 1) only says a run was stopped before its end. The
status says more: a run can reach its end and still have gone wrong (an agent process died, a
UAV stopped answering the run clock, an outsider's frames were refused), and such results
must not pass for a clean measurement. Statuses, from best to worst:

- ``ok``: ran to its end; nothing failed but what the scenario's failure draw chose. Exit 0.
- ``degraded``: ran to its end, but something outside the scenario went wrong (see the
  reasons): the metrics are of a different experiment than the scenario describes. Exit 3.
- ``partial``: stopped before its end by Ctrl-C or SIGTERM (``partial: true``). Exit 130.
- ``failed``: stopped by an error (fw-sim died, every seed raised); what was measured up to
  it is written, marked partial. Exit 1.

A run has the worst status among its reasons (``ok`` without any). Each reason is a
``{code, detail}`` pair: ``code`` from :data:`REASON_STATUS`, ``detail`` one line for a person.
"""

from __future__ import annotations

import signal
from collections.abc import Iterable
from dataclasses import dataclass
from enum import StrEnum

__all__ = [
    "EXIT_CODES",
    "REASON_STATUS",
    "Reason",
    "RunStatus",
    "describe_exit",
    "exit_code",
    "reasons_to_json",
    "run_status",
    "status_of",
]


class RunStatus(StrEnum):
    """How a run ended, best first (the order :func:`status_of` ranks them by)."""

    OK = "ok"
    DEGRADED = "degraded"
    PARTIAL = "partial"
    FAILED = "failed"


EXIT_CODES: dict[RunStatus, int] = {
    RunStatus.OK: 0,
    RunStatus.DEGRADED: 3,
    RunStatus.PARTIAL: 130,
    RunStatus.FAILED: 1,
}
"""The command's exit code for each status (2 is a refused input: nothing ran)."""

REASON_STATUS: dict[str, RunStatus] = {
    "interrupted": RunStatus.PARTIAL,
    "uav_crashed": RunStatus.DEGRADED,
    "uav_hung": RunStatus.DEGRADED,
    "uav_not_ready": RunStatus.DEGRADED,
    "reports_missing": RunStatus.DEGRADED,
    "auth_rejected": RunStatus.DEGRADED,
    "echo_limit": RunStatus.DEGRADED,
    "seed_error": RunStatus.DEGRADED,
    "fw_sim_exited": RunStatus.FAILED,
    "sim_error": RunStatus.FAILED,
    "no_result": RunStatus.FAILED,
}
"""Every reason code and the status it gives a run (documented in docs/results.md)."""

_RANK = list(RunStatus)


@dataclass(frozen=True, slots=True)
class Reason:
    """One thing that went wrong: a code of :data:`REASON_STATUS` and a line of detail."""

    code: str
    detail: str

    def __post_init__(self) -> None:
        if self.code not in REASON_STATUS:
            raise ValueError(f"unknown reason code {self.code!r}")

    @property
    def status(self) -> RunStatus:
        return REASON_STATUS[self.code]


def status_of(reasons: Iterable[Reason]) -> RunStatus:
    """The worst status among ``reasons``; ``ok`` when there are none."""
    return max((r.status for r in reasons), key=_RANK.index, default=RunStatus.OK)


def run_status(partial: bool, reasons: Iterable[Reason]) -> RunStatus:
    """A run's status: :func:`status_of` its reasons, and at least ``partial`` if stopped."""
    status = status_of(reasons)
    if partial and _RANK.index(status) < _RANK.index(RunStatus.PARTIAL):
        return RunStatus.PARTIAL
    return status


def exit_code(status: RunStatus) -> int:
    """The exit code a command gives for ``status``."""
    return EXIT_CODES[status]


def reasons_to_json(reasons: Iterable[Reason]) -> list[dict[str, str]]:
    """The ``reasons`` list of metrics.json."""
    return [{"code": r.code, "detail": r.detail} for r in reasons]


def describe_exit(returncode: int | None) -> str:
    """A process's end in words: ``"status 1"``, ``"signal 9 (SIGKILL)"``, ``"still running"``."""
    if returncode is None:
        return "still running"
    if returncode >= 0:
        return f"status {returncode}"
    try:
        name = signal.Signals(-returncode).name
    except ValueError:
        return f"signal {-returncode}"
    return f"signal {-returncode} ({name})"
