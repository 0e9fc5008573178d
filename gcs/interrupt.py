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

import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from types import FrameType

__all__ = [
    "StopRequest",
    "Terminated",
    "ctrl_c_requests_stop",
    "restore_raising_handlers",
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


class StopRequest:
    """Set by the first Ctrl-C (or SIGTERM) while :func:`ctrl_c_requests_stop` is active."""

    def __init__(self) -> None:
        self.requested = False
        self.signum: int | None = None
        """The signal that asked first."""

    def handle(self, signum: int, _frame: FrameType | None) -> None:
        if self.requested:
            raise Terminated if signum == signal.SIGTERM else KeyboardInterrupt
        self.requested = True
        self.signum = signum


def restore_raising_handlers() -> None:
    """Python's own SIGINT handler and SIGTERM as Ctrl-C, for a process forked while a
    :func:`ctrl_c_requests_stop` block was active (it inherited a copy of the flag's
    handler, whose flag nobody reads). Main thread only."""
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, _raise_terminated)


@contextmanager
def ctrl_c_requests_stop() -> Iterator[StopRequest]:
    """Within the block, SIGINT (and SIGTERM under :func:`sigterm_as_ctrl_c`) sets
    ``requested`` instead of raising.

    Only where the handler is one that raises ``KeyboardInterrupt`` (Python's own for SIGINT)
    and only in the main thread (the only one that may set a handler): elsewhere the request
    is never set and whoever installed the other handler (or, off the main thread, nobody)
    decides what the signal does."""
    request = StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield request
        return
    ours = {
        signal.SIGINT: signal.default_int_handler,  # Python's: raises KeyboardInterrupt
        signal.SIGTERM: _raise_terminated,  # sigterm_as_ctrl_c's
    }
    previous = {}
    for signum, raising in ours.items():
        if signal.getsignal(signum) is raising:
            previous[signum] = signal.signal(signum, request.handle)
    try:
        yield request
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
