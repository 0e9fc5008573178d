"""The lockstep control protocol of ``fw-sim --lockstep-port``, without the sockets.

A launcher that runs many vehicles in step with its own clock drives simulated time with
ASCII datagrams to one UDP control port (``UdpHost.run_lockstep`` does the I/O):

``STEP <t>``
    ``t`` in simulated seconds (a decimal number, at least the time of the last STEP).
    fw-sim applies every MAVLink datagram already waiting on the vehicle sockets, runs the
    simulation to ``t``, sends all the telemetry that is due, and only then answers
    ``DONE <t>`` with ``t`` exactly as it was written.
``STOP``
    answered ``BYE``; fw-sim then exits with status 0.

Anything else is answered ``ERR <reason>`` (one line) and changes nothing. Full description:
docs/fw_sim_lockstep.md.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

MAX_CONTROL_DATAGRAM = 512  # bytes; longer control datagrams are refused
MAX_TIME = 1e7  # seconds (115 days): a STEP beyond it is a typo, not a run to wait for
BYE = b"BYE"

# A plain decimal number: no inf/nan, no underscores or hex that float() would also take.
_NUMBER = re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?")


@dataclass(frozen=True, slots=True)
class Step:
    """Run the simulation to ``t``; ``text`` is ``t`` as written, for the DONE reply."""

    t: float
    text: str


@dataclass(frozen=True, slots=True)
class Stop:
    """End the run."""


class ControlError(ValueError):
    """A control datagram that is refused; ``str()`` is the one-line reason."""


def parse_control(data: bytes, now: float) -> Step | Stop:
    """One control datagram, checked against the current simulated time ``now``."""
    if len(data) > MAX_CONTROL_DATAGRAM:
        raise ControlError(f"datagram too long ({len(data)} bytes)")
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError:
        raise ControlError("not ASCII text") from None
    words = text.split()
    if not words:
        raise ControlError("empty datagram (expected STEP <t> or STOP)")
    command, args = words[0], words[1:]
    if command == "STOP":
        if args:
            raise ControlError("STOP takes no argument")
        return Stop()
    if command != "STEP":
        raise ControlError(f"unknown command {_clip(command)} (expected STEP <t> or STOP)")
    if len(args) != 1:
        raise ControlError(f"STEP takes one time in seconds, got {len(args)} arguments")
    arg = args[0]
    if not _NUMBER.fullmatch(arg):
        raise ControlError(f"STEP time {_clip(arg)} is not a number")
    t = float(arg)
    if not math.isfinite(t):
        raise ControlError(f"STEP time {_clip(arg)} is not finite")
    if t > MAX_TIME:
        raise ControlError(f"STEP {arg} is beyond the longest run ({MAX_TIME:g} s)")
    if t < now:
        raise ControlError(f"time cannot go back: STEP {arg} is before the current time {now!r}")
    return Step(t, arg)


def done_reply(step: Step) -> bytes:
    return f"DONE {step.text}".encode("ascii")


def error_reply(error: ControlError) -> bytes:
    line = " ".join(str(error).split())  # one line, whatever the message
    return f"ERR {line}".encode("ascii", "replace")


def _clip(word: str) -> str:
    """A word of the datagram, quoted and cut short, safe to print on one line."""
    return repr(word if len(word) <= 32 else word[:32] + "...")
