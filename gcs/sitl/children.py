"""The child processes of a SITL run: started, watched, stopped; none outlives the run."""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO

log = logging.getLogger(__name__)

CHILD_ENV = {**os.environ, "MAVLINK20": "1", "MAVLINK_DIALECT": "ardupilotmega"}
"""Every child speaks MAVLink 2 and ArduPilot's dialect only: pymavlink's mavutil then loads
that one dialect instead of its default "all" ones (MAVLink 1 and 2), and the agent's
adapters skip the MAVLink 1 one mavutil imports for PyInstaller: about 35 MB less per
process, which adds up over 50 agents."""


@dataclass(slots=True)
class Child:
    name: str
    popen: subprocess.Popen[bytes]
    log_path: Path
    log_file: IO[bytes]
    reported: bool = False
    """Its exit has been reported by :meth:`Children.exited`."""

    @property
    def returncode(self) -> int | None:
        return self.popen.poll()


class Children:
    """Starts commands through :mod:`gcs.sitl.shim` (they die with this process), their
    output in one log file each; :meth:`stop_all` ends every one of them."""

    def __init__(self) -> None:
        self.children: dict[str, Child] = {}

    def start(self, name: str, argv: list[str], log_path: Path) -> Child:
        log_path.parent.mkdir(parents=True, exist_ok=True)
        out = log_path.open("wb")
        cmd = [sys.executable, "-m", "gcs.sitl.shim", str(os.getpid()), *argv]
        try:
            popen = subprocess.Popen(
                cmd, stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT, env=CHILD_ENV
            )
        except BaseException:
            out.close()
            raise
        child = Child(name, popen, log_path, out)
        self.children[name] = child
        log.debug("started %s (pid %d): %s", name, popen.pid, " ".join(argv))
        return child

    def exited(self) -> list[Child]:
        """Children that have exited since the last call."""
        out = []
        for child in self.children.values():
            if not child.reported and child.popen.poll() is not None:
                child.reported = True
                out.append(child)
        return out

    def stop(self, name: str, grace_s: float = 5.0) -> int | None:
        """SIGTERM, then SIGKILL after ``grace_s`` wall seconds; the exit status."""
        child = self.children.get(name)
        if child is None:
            return None
        _terminate([child], grace_s)
        child.reported = True
        return child.popen.returncode

    def stop_all(self, grace_s: float = 5.0) -> None:
        _terminate(list(self.children.values()), grace_s)
        for child in self.children.values():
            child.log_file.close()

    def tail(self, name: str, lines: int = 5) -> str:
        """The last lines of a child's log, for an error message."""
        child = self.children.get(name)
        if child is None:
            return ""
        child.log_file.flush()
        try:
            text = child.log_path.read_text(errors="replace")
        except OSError:
            return ""
        return "\n".join(text.strip().splitlines()[-lines:])


def _terminate(children: list[Child], grace_s: float) -> None:
    running = [c for c in children if c.popen.poll() is None]
    for c in running:
        with contextlib.suppress(ProcessLookupError):
            c.popen.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + grace_s
    for c in running:
        try:
            c.popen.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            log.warning("%s did not stop within %.0f s: killed", c.name, grace_s)
            c.popen.kill()
            c.popen.wait()
