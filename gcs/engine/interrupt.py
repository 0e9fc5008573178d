"""Ctrl-C as a request to stop at the next step boundary, never lost.

Python raises ``KeyboardInterrupt`` wherever the main thread happens to be when SIGINT
arrives. Inside a weakref callback or a ``__del__`` (a garbage collection in the middle of
a step) the interpreter prints "Exception ignored" and the interrupt is gone: the run
went on to its end as if nobody had pressed Ctrl-C. And an interrupt that does propagate
can leave a step half done. So while the engine runs, SIGINT only sets a flag, which the
loop reads between steps: the stop is never lost and a step is never cut in two. A second
Ctrl-C raises ``KeyboardInterrupt`` at once, for a user who will not wait for the step.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

__all__ = ["StopRequest", "ctrl_c_requests_stop"]


class StopRequest:
    """Set by the first Ctrl-C while :func:`ctrl_c_requests_stop` is active."""

    def __init__(self) -> None:
        self.requested = False

    def handle(self, _signum: int, _frame: FrameType | None) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True


@contextmanager
def ctrl_c_requests_stop() -> Iterator[StopRequest]:
    """Within the block, SIGINT sets ``requested`` instead of raising.

    Only where Python's own handler is installed and only in the main thread (the only one
    that may set a handler): elsewhere the request is never set and whoever installed the
    other handler (or, off the main thread, nobody) decides what Ctrl-C does."""
    request = StopRequest()
    if (
        threading.current_thread() is not threading.main_thread()
        or signal.getsignal(signal.SIGINT) is not signal.default_int_handler
    ):
        yield request
        return
    previous = signal.signal(signal.SIGINT, request.handle)
    try:
        yield request
    finally:
        signal.signal(signal.SIGINT, previous)
