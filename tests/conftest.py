"""Suite-wide set-up: what every test may take for granted, however the suite was started."""

from __future__ import annotations

import signal

import pytest


def pytest_configure(config: pytest.Config) -> None:
    # A shell starts a background job (`cmd &`, nohup) with SIGINT ignored, and an ignored
    # signal stays ignored across fork and exec: then neither Python's KeyboardInterrupt nor
    # the runs' Ctrl-C handling that the tests exercise would ever see one. Restore Python's
    # own handler in this process (the controller and each xdist worker), so that the
    # processes the tests start get the default disposition, as from a terminal.
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
