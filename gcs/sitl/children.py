"""The child processes of a SITL run: started, watched, stopped; none outlives the run."""

from __future__ import annotations

import contextlib
import json
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Protocol

log = logging.getLogger(__name__)

CHILD_ENV = {**os.environ, "MAVLINK20": "1", "MAVLINK_DIALECT": "ardupilotmega"}
"""Every child speaks MAVLink 2 and ArduPilot's dialect only: pymavlink's mavutil then loads
that one dialect instead of its default "all" ones (MAVLink 1 and 2), and the agent's
adapters skip the MAVLink 1 one mavutil imports for PyInstaller: about 35 MB less per
process, which adds up over 50 agents."""


ZYGOTE = "zygote"
"""The name of the agents' fork server among the children (:mod:`gcs.sitl.zygote`)."""


class Process(Protocol):
    """What is asked of a child process: ``subprocess.Popen``'s, or :class:`ForkedProcess`'s."""

    @property
    def pid(self) -> int: ...

    @property
    def returncode(self) -> int | Any: ...

    def poll(self) -> int | None: ...

    def wait(self, timeout: float | None = None) -> int: ...

    def send_signal(self, sig: int) -> None: ...

    def kill(self) -> None: ...


@dataclass(slots=True)
class Child:
    name: str
    popen: Process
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
        self._zygote: Zygote | None = None

    def start_agent(self, name: str, args: list[str], log_path: Path, *, fork: bool) -> Child:
        """``uav-agent ARGS``: forked from the agents' zygote (started with the first one,
        its log beside this one's), or with ``fork`` False its own interpreter."""
        if not fork:
            return self.start(name, [sys.executable, "-m", "uav_agent.cli", *args], log_path)
        if self._zygote is None:
            zlog = log_path.with_name(f"{ZYGOTE}.log")
            self._zygote = Zygote(zlog)
            self.children[ZYGOTE] = Child(ZYGOTE, self._zygote.popen, zlog, self._zygote.log)
        log_path.parent.mkdir(parents=True, exist_ok=True)
        out = log_path.open("wb")  # created (emptied) here; the child appends to it
        try:
            proc = self._zygote.spawn(name, args, log_path)
        except BaseException:
            out.close()
            raise
        child = Child(name, proc, log_path, out)
        self.children[name] = child
        log.debug("forked %s (pid %d): uav-agent %s", name, proc.pid, " ".join(args))
        return child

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
        # The zygote last: it reports how its children ended.
        _terminate([c for c in self.children.values() if c.name != ZYGOTE], grace_s)
        _terminate([c for c in self.children.values() if c.name == ZYGOTE], grace_s)
        if self._zygote is not None:
            self._zygote.close()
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


class ForkedProcess:
    """A child of the agents' zygote, seen from the ground station: the zygote reports its
    pid and its exit; signals go to it directly (never after its exit was reported)."""

    def __init__(self, zygote: Zygote, name: str, pid: int) -> None:
        self._zygote = zygote
        self.name = name
        self.pid = pid

    @property
    def returncode(self) -> int | None:
        return self.poll()

    def poll(self) -> int | None:
        return self._zygote.exit_code(self.name, self.pid)

    def wait(self, timeout: float | None = None) -> int:
        code = self._zygote.wait_exit(self.name, self.pid, timeout)
        if code is None:
            raise subprocess.TimeoutExpired(f"{self.name} (pid {self.pid})", timeout or 0.0)
        return code

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.pid, sig)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


class Zygote:
    """The ground station's end of :mod:`gcs.sitl.zygote`: started through the shim (it dies
    with this process), its stderr in ``log_path``; a thread reads its replies."""

    def __init__(self, log_path: Path, ready_timeout_s: float = 120.0) -> None:
        # The log's folder (the run's) names it on its command line, for ps and for tests.
        log_path.parent.mkdir(parents=True, exist_ok=True)
        self.log = log_path.open("wb")
        cmd = [
            sys.executable,
            "-m",
            "gcs.sitl.shim",
            str(os.getpid()),
            sys.executable,
            "-m",
            "gcs.sitl.zygote",
            str(log_path.parent),
        ]
        try:
            self.popen = subprocess.Popen(
                cmd,
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=self.log,
                env=CHILD_ENV,
            )
        except BaseException:
            self.log.close()
            raise
        self._cond = threading.Condition()
        self._pids: dict[str, int] = {}
        self._exits: dict[str, int] = {}
        self._ready = False
        self._gone = False
        self._reader = threading.Thread(target=self._read, name="zygote-replies", daemon=True)
        self._reader.start()
        with self._cond:
            if not self._cond.wait_for(lambda: self._ready or self._gone, ready_timeout_s):
                raise RuntimeError(f"the agents' zygote not ready after {ready_timeout_s:.0f} s")
        if not self._ready:
            raise RuntimeError(f"the agents' zygote exited at start-up (log: {log_path})")

    def _read(self) -> None:
        assert self.popen.stdout is not None
        for line in self.popen.stdout:
            try:
                reply = json.loads(line)
            except ValueError:
                log.warning("zygote: not a reply: %r", line[:80])
                continue
            with self._cond:
                if "ready" in reply:
                    self._ready = True
                elif "exit" in reply:
                    self._exits[str(reply["name"])] = int(reply["exit"])
                elif "pid" in reply:
                    self._pids[str(reply["name"])] = int(reply["pid"])
                self._cond.notify_all()
        with self._cond:
            self._gone = True
            self._cond.notify_all()

    def spawn(
        self, name: str, args: list[str], log_path: Path, timeout_s: float = 60.0
    ) -> ForkedProcess:
        """Fork ``uav-agent ARGS`` as ``name``, its output appended to ``log_path``."""
        assert self.popen.stdin is not None
        request = {"name": name, "argv": args, "log": str(log_path)}
        with self._cond:
            self._exits.pop(name, None)
            self._pids.pop(name, None)
        try:
            self.popen.stdin.write((json.dumps(request) + "\n").encode())
            self.popen.stdin.flush()
        except OSError as err:
            raise RuntimeError(f"the agents' zygote is gone: {err}") from None
        with self._cond:
            if not self._cond.wait_for(lambda: name in self._pids or self._gone, timeout_s):
                raise RuntimeError(f"the agents' zygote did not start {name}")
            if name not in self._pids:
                raise RuntimeError(f"the agents' zygote exited before it started {name}")
            return ForkedProcess(self, name, self._pids[name])

    def close(self) -> None:
        """After the zygote has exited: its pipes and its reply reader."""
        assert self.popen.stdin is not None and self.popen.stdout is not None
        with contextlib.suppress(OSError):
            self.popen.stdin.close()
        self._reader.join(timeout=5.0)
        self.popen.stdout.close()

    def exit_code(self, name: str, pid: int) -> int | None:
        """The child's exit as ``Popen.returncode``, or None while it runs. With the zygote
        gone (its children got SIGTERM), a child that no longer exists exited with 1."""
        with self._cond:
            code = self._exits.get(name)
            if code is not None or not self._gone:
                return code
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                self._exits[name] = 1
                return 1
            except PermissionError:
                pass
            return None

    def wait_exit(self, name: str, pid: int, timeout_s: float | None) -> int | None:
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            code = self.exit_code(name, pid)
            if code is not None:
                return code
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                return None
            with self._cond:
                self._cond.wait(0.1 if left is None else min(0.1, left))
