"""The one error a scenario can raise: a single line naming the file and the field."""

from __future__ import annotations

__all__ = ["ScenarioError"]


class ScenarioError(ValueError):
    """A scenario file, override or value was refused.

    ``str(error)`` is one line, ``"<source>: <dotted.path>: <what was expected, what was
    given>"``, e.g. ``scenarios/c1.yaml: swarm.uavs: expected an integer >= 1, got 'thirty'``.
    ``source`` is the file (as the caller named it) or ``--set`` for a command-line override.
    """

    def __init__(self, source: str, path: str, message: str) -> None:
        self.source = source
        self.path = path
        self.message = " ".join(message.split())  # never more than one line
        where = f"{source}: {path}" if path else source
        super().__init__(f"{where}: {self.message}")
