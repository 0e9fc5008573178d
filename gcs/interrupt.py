"""Ctrl-C as a request to stop at the next step boundary, never lost.

Python raises ``KeyboardInterrupt`` wherever the main thread happens to be when SIGINT
arrives. Inside a weakref callback or a ``__del__`` (a garbage collection in the middle of
a step) the interpreter prints "Exception ignored" and the interrupt is gone: the run
went on to its end as if nobody had pressed Ctrl-C. And an interrupt that does propagate
can leave a step half done. So while the engine runs, SIGINT only sets a flag, which the
loop reads between steps: the stop is never lost and a step is never cut in two. A second
Ctrl-C raises ``KeyboardInterrupt`` at once, for a user who will not wait for the step.

SIGTERM (a batch scheduler's or a launcher's stop) does what Ctrl-C does where a command
asked for it with :func:`sigterm_as_ctrl_c`: it raises :class:`Terminated` (a
``KeyboardInterrupt``) outside the engine and sets the same flag inside it.
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from types import FrameType

__all__ = [
    "StopRequest",
    "Terminated",
    "ctrl_c_requests_stop",
    "defer_stop_signals",
    "signal_handler",
    "sigterm_as_ctrl_c",
]


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised as Ctrl-C is (so every ``except KeyboardInterrupt`` stops cleanly)."""


def _raise_terminated(_signum: int, _frame: FrameType | None) -> None:
    raise Terminated


@contextmanager
def signal_handler(signum: int, handler: signal.Handlers | Callable[..., object]) -> Iterator[None]:
    """``handler`` for ``signum`` within the block, the previous one after it. Only the main
    thread may set a handler: elsewhere the block runs with whatever is in place."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signum, handler)
    try:
        yield
    finally:
        signal.signal(signum, previous)


def sigterm_as_ctrl_c() -> AbstractContextManager[None]:
    """Within the block, SIGTERM stops the command as Ctrl-C does: partial results written,
    exit 130, instead of the default death that writes nothing. Main thread only."""
    return signal_handler(signal.SIGTERM, _raise_terminated)


_inherited_stop: int | None = None
"""A signal a forked child took with its parent's handler, before it set its own (see
:meth:`StopRequest.handle`); the child's next :func:`ctrl_c_requests_stop` starts with it."""


class StopRequest:
    """Set by the first Ctrl-C (or SIGTERM) while :func:`ctrl_c_requests_stop` is active."""

    def __init__(self) -> None:
        self.requested = False
        self.signum: int | None = None
        """The signal that asked first."""
        self._pid = os.getpid()

    def handle(self, signum: int, _frame: FrameType | None) -> None:
        if os.getpid() != self._pid:
            # A process forked from the one that set this handler (a pool's worker, before
            # its initializer put its own in place): raising here would land in the fork's
            # own handlers ("Exception ignored", a worker dead with a traceback). Keep the
            # request for the engine the worker is about to run.
            _remember_stop(signum, _frame)
            return
        if self.requested:
            raise Terminated if signum == signal.SIGTERM else KeyboardInterrupt
        self.requested = True
        self.signum = signum


def _remember_stop(signum: int, _frame: FrameType | None) -> None:
    global _inherited_stop
    _inherited_stop = signum


def defer_stop_signals() -> None:
    """For a pool worker: SIGINT and SIGTERM outside an engine run are kept for the next
    :func:`ctrl_c_requests_stop` (the worker's engine then starts stopped), never raised.
    A worker waits for its next seed inside the pool's own code, where a raised interrupt
    killed it with a traceback and broke the pool; its parent decides what a stop means.
    Also replaces the copy of the parent's flag handler a forked worker inherits. Main
    thread only."""
    signal.signal(signal.SIGINT, _remember_stop)
    signal.signal(signal.SIGTERM, _remember_stop)


@contextmanager
def ctrl_c_requests_stop() -> Iterator[StopRequest]:
    """Within the block, SIGINT (and SIGTERM under :func:`sigterm_as_ctrl_c`) sets
    ``requested`` instead of raising.

    Only where the handler is one that raises ``KeyboardInterrupt`` (Python's own for SIGINT)
    or a pool worker's (:func:`defer_stop_signals`)
    and only in the main thread (the only one that may set a handler): elsewhere the request
    is never set and whoever installed the other handler (or, off the main thread, nobody)
    decides what the signal does."""
    global _inherited_stop
    request = StopRequest()
    if _inherited_stop is not None:
        request.requested, request.signum = True, _inherited_stop
        _inherited_stop = None
    if threading.current_thread() is not threading.main_thread():
        yield request
        return
    ours = {
        signal.SIGINT: signal.default_int_handler,  # Python's: raises KeyboardInterrupt
        signal.SIGTERM: _raise_terminated,  # sigterm_as_ctrl_c's
    }
    previous = {}
    for signum, raising in ours.items():
        if signal.getsignal(signum) in (raising, _remember_stop):
            previous[signum] = signal.signal(signum, request.handle)
    try:
        yield request
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
