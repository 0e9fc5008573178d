"""The ``--set KEY=VALUE`` option the engine benchmarks share (run as scripts, they import
this file from their own folder)."""

from __future__ import annotations

import argparse


def add_set_option(parser: argparse.ArgumentParser) -> None:
    """``--set KEY=VALUE`` (repeatable) into ``args.set``: scenario overrides applied after
    the benchmark's own, e.g. to time a newer version on the work an older one did."""
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a scenario override after the benchmark's own (repeatable), e.g. to run the "
        "same work as an older version: --set mobility.connectivity=one-hop",
    )
