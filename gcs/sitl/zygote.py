"""A fork server for a run's agents: the interpreter and the imports paid once, not per UAV.

``python -m gcs.sitl.zygote [LABEL]`` (the label, the run's folder, only shows in ``ps``)
imports ``uav_agent.cli`` (numpy, pymavlink's dialect, Zenoh's bindings, the agent core:
about 0.5 CPU seconds, most of an agent's start-up) and then forks
one child per request, which runs ``uav_agent.cli.main`` on its arguments, its stdout and
stderr in its own log file. Nothing of Zenoh runs before the fork (sessions open in the
child), and the zygote runs no thread, so a fork copies no held lock.

The protocol, one JSON object per line (the ground station's side is
:class:`gcs.sitl.children.Zygote`):

- on stdin, a request: ``{"name": "uav001", "argv": ["--sysid", "1", ...], "log": PATH}``;
- on stdout, ``{"name": ..., "pid": N}`` when the child is started, and
  ``{"name": ..., "exit": CODE}`` when it has exited (``CODE`` as ``Popen.returncode``: the
  exit status, or minus the signal that ended it).

Lifetime: each child asks for SIGTERM when the zygote dies (``PR_SET_PDEATHSIG``), as the
zygote does when the ground station dies (it is started through :mod:`gcs.sitl.shim`). On
SIGTERM, or when its stdin closes, the zygote passes SIGTERM to every live child, reports
their exits as they come (SIGKILL after :data:`STOP_GRACE_S`), and exits. It ignores SIGINT:
a Ctrl-C reaches the agents from the terminal themselves, and the zygote must outlive them
to report how they ended.
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import signal
import sys
import time
import traceback
from typing import Any

from gcs.sitl.shim import die_with_parent, set_name

STOP_GRACE_S = 10.0
"""Wall seconds the children get to stop on SIGTERM before they are killed."""


def _write(fd: int, obj: dict[str, Any]) -> None:
    """One reply line, written whole with ``os.write`` (no buffered stream to fork with)."""
    data = (json.dumps(obj) + "\n").encode()
    with contextlib.suppress(OSError):  # the ground station is gone: nobody to tell
        while data:
            data = data[os.write(fd, data) :]


def _child(request: dict[str, Any], close_fds: list[int]) -> None:
    """The forked child: becomes the agent, never returns."""
    code = 1
    try:
        signal.set_wakeup_fd(-1)
        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.signal(signal.SIGINT, _INITIAL_SIGINT)
        for fd in close_fds:
            os.close(fd)
        die_with_parent()
        set_name(str(request["name"]))
        if os.getppid() != _ZYGOTE_PID:
            os._exit(1)  # the zygote died between the fork and the request for SIGTERM
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.close(null)
        out = os.open(request["log"], os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        os.dup2(out, 1)
        os.dup2(out, 2)
        os.close(out)
        from uav_agent import cli

        sys.argv = ["uav-agent", *request["argv"]]
        code = cli.main(list(request["argv"]))
    except SystemExit as exc:  # argparse refusing an argument
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except BaseException:
        traceback.print_exc()
        code = 1
    finally:
        with contextlib.suppress(BaseException):
            sys.stdout.flush()
            sys.stderr.flush()
        os._exit(code)


_ZYGOTE_PID = 0
_INITIAL_SIGINT: Any = signal.default_int_handler
"""SIGINT's handler as the zygote found it: each child gets it back, as an agent started on
its own would have had it (ignored, for one started ignoring SIGINT)."""


class _Server:
    def __init__(self) -> None:
        self.children: dict[int, str] = {}
        self.stopping: float | None = None
        """Wall time SIGTERM was passed on (None: still serving)."""
        self.killed = False
        self.wake_r, self.wake_w = os.pipe()
        os.set_blocking(self.wake_w, False)
        os.set_blocking(self.wake_r, False)
        signal.set_wakeup_fd(self.wake_w)
        # The handlers only have to exist: the wakeup fd says a signal came.
        signal.signal(signal.SIGCHLD, lambda *_: None)
        signal.signal(signal.SIGTERM, lambda *_: self.stop())
        signal.signal(signal.SIGINT, signal.SIG_IGN)

    def spawn(self, request: dict[str, Any]) -> None:
        pid = os.fork()
        if pid == 0:
            _child(request, [0, 1, self.wake_r, self.wake_w])
        self.children[pid] = str(request["name"])
        _write(1, {"name": request["name"], "pid": pid})

    def reap(self) -> None:
        while self.children:
            try:
                pid, status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                return
            if pid == 0:
                return
            name = self.children.pop(pid, None)
            if name is not None:
                _write(1, {"name": name, "exit": os.waitstatus_to_exitcode(status)})

    def stop(self) -> None:
        if self.stopping is None:
            self.stopping = time.monotonic()
            for pid in self.children:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGTERM)

    def serve(self) -> None:
        buf = b""
        stdin_open = True
        while True:
            self.reap()
            if self.stopping is not None:
                if not self.children:
                    return
                if not self.killed and time.monotonic() - self.stopping > STOP_GRACE_S:
                    self.killed = True
                    for pid in self.children:
                        with contextlib.suppress(ProcessLookupError):
                            os.kill(pid, signal.SIGKILL)
            fds = [self.wake_r] + ([0] if stdin_open else [])
            ready, _, _ = select.select(fds, [], [], 0.5)
            if self.wake_r in ready:
                with contextlib.suppress(BlockingIOError):
                    os.read(self.wake_r, 4096)
            if 0 in ready:
                chunk = os.read(0, 65536)
                if not chunk:
                    stdin_open = False
                    self.stop()  # the ground station is done with us
                    continue
                buf += chunk
                *lines, buf = buf.split(b"\n")
                for line in lines:
                    if line.strip() and self.stopping is None:
                        self.spawn(json.loads(line))


def main() -> int:
    global _ZYGOTE_PID, _INITIAL_SIGINT
    _ZYGOTE_PID = os.getpid()
    _INITIAL_SIGINT = signal.getsignal(signal.SIGINT)
    import gc

    import uav_agent.cli  # noqa: F401  (the point: imported once, shared by every fork)

    # What the children share stays shared: no collection of the zygote's objects touches
    # (and so copies) their pages.
    set_name("zygote")
    gc.freeze()
    server = _Server()
    _write(1, {"ready": os.getpid()})
    server.serve()
    return 0


if __name__ == "__main__":
    sys.exit(main())
