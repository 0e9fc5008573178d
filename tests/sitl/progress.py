"""Watching a `gcs run` subprocess from outside: its children and how far its clock got.

The run's progress is read from what it writes (its live line shows its simulated clock),
never guessed from wall time, so a loaded machine only makes the wait longer.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import threading
import time
from pathlib import Path

WALL_GUARD_S = 240.0
"""Generous: only a run that never gets there hits it."""


class RunWatcher:
    """A `gcs run` subprocess with its progress line read as it is written.

    The live line (stderr, without ``--quiet``) shows ``t=<seconds>s``: the run's own
    simulated clock, so waiting for it asks nothing of the machine's speed. (The tlogs are
    written buffered: they only show the clock late.)
    """

    def __init__(self, argv: list[str], *, new_session: bool = False) -> None:
        # new_session: a signal sent to the run goes to the ground station alone.
        # SIGINT back to its default in the child: a suite started as a background job of a
        # non-interactive shell inherits SIGINT ignored, and Python then never raises
        # KeyboardInterrupt, so a Ctrl-C test would see the run carry on to its end.
        self.proc = subprocess.Popen(
            argv,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            start_new_session=new_session,
            preexec_fn=_default_sigint,
        )
        self._err = bytearray()
        self._lock = threading.Lock()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        fd = self.proc.stderr.fileno()
        while chunk := os.read(fd, 4096):
            with self._lock:
                self._err += chunk

    @property
    def stderr(self) -> str:
        with self._lock:
            return self._err.decode(errors="replace")

    def sim_time_s(self) -> float:
        """The latest simulated time the live line showed (0 before any)."""
        times = _CLOCK.findall(self.stderr)
        return float(times[-1]) if times else 0.0

    def wait_for_sim_time(self, t_s: float) -> float:
        """Wait until the run's clock has shown ``t_s`` simulated seconds; the time shown."""
        deadline = time.monotonic() + WALL_GUARD_S
        while time.monotonic() < deadline:
            seen = self.sim_time_s()
            if seen >= t_s:
                return seen
            if self.proc.poll() is not None:
                raise AssertionError(f"the run ended before t = {t_s} s: {self.stderr[-500:]}")
            time.sleep(0.05)
        raise AssertionError(f"guard: the run's clock never reached t = {t_s} s")

    def finish(self) -> tuple[int, str, str]:
        """Wait for the run to end (killed after the guard); exit code, stdout, stderr."""
        try:
            self.proc.wait(timeout=WALL_GUARD_S)  # stdout is a line or two: no pipe fills
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()
        self._reader.join(timeout=10)
        assert self.proc.stdout is not None
        stdout = self.proc.stdout.read().decode(errors="replace")
        self.proc.stdout.close()
        assert self.proc.stderr is not None
        self.proc.stderr.close()
        return self.proc.returncode, stdout, self.stderr


_CLOCK = re.compile(r"t=(\d+)s ")


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def pid_of(marker: str, *fragments: str, comm: str | None = None) -> int | None:
    """The process whose command line mentions ``marker`` (the run's folder) and every one
    of ``fragments`` (e.g. ``"fw_sim.cli"``), and with ``comm`` its name is that (an agent
    forked from the zygote, ``comm="uav002"``, has the zygote's command line)."""
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            argv = (entry / "cmdline").read_bytes().decode(errors="replace").split("\0")
            name = (entry / "comm").read_text().strip()
        except OSError:
            continue
        line = " ".join(argv)
        if marker in line and all(f in line for f in fragments) and comm in (None, name):
            return int(entry.name)
    return None
