"""What the command line calls: ``gcs view DIR`` and the ``--live`` options of ``gcs simulate``.

Kept apart from :mod:`gcs.cli` (which only parses) and imports aiohttp only when a server
is started, so other commands do not pay for it.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcs.live.feed import FrameQueue
from gcs.live.replay import REPLAY_FILE, ReplayError, read_replay

if TYPE_CHECKING:
    from gcs.live.server import LiveMessage, MapServer

__all__ = [
    "LiveSession",
    "add_live_options",
    "add_view_parser",
    "start_live",
    "view_command",
]

log = logging.getLogger(__name__)

LIVE_QUEUE = 256
"""Frames (simulated seconds) the run may be ahead of the server before the oldest go."""

VIEW_EPILOG = """\
examples:
  gcs view results/smoke
  gcs view results/smoke --port 8765

reads DIR/replay.jsonl.gz (written by `gcs simulate`, its first seed) and, when there,
DIR/metrics.json; serves the map page on http://127.0.0.1:PORT/ until Ctrl-C.
The page and the file format: docs/live.md.

exit status: 0 stopped by Ctrl-C; 2 refused (no or malformed replay, port taken), one line.
"""


def add_view_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """The ``gcs view`` subcommand."""
    view = sub.add_parser(
        "view",
        help="replay a results folder on a map in the browser",
        description="Serve a map page (http://127.0.0.1:PORT/) replaying the run recorded "
        "in RESULTS_DIR: the UAVs and their roles, radio links, routes, pipes, TC-Pipe masks "
        "and coverage, with a time slider.",
        epilog=VIEW_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    view.add_argument("results_dir", type=Path, metavar="RESULTS_DIR", help="a results folder")
    view.add_argument(
        "--port", type=int, default=8765, help="TCP port on 127.0.0.1 (default 8765; 0: any)"
    )


def add_live_options(parser: argparse.ArgumentParser) -> None:
    """``--live``, ``--live-port`` and ``--live-wait`` of ``gcs simulate``."""
    parser.add_argument(
        "--live",
        action="store_true",
        help="show the run on a live map at http://127.0.0.1:PORT/ (one seed only); "
        "the page stays up after the run until Ctrl-C",
    )
    parser.add_argument(
        "--live-port", type=int, default=8765, help="--live: TCP port (default 8765; 0: any)"
    )
    parser.add_argument(
        "--live-wait",
        action="store_true",
        help="--live: start the run only once a page has opened the map",
    )


def _port_problem(port: int, option: str) -> str:
    if not 0 <= port <= 65535:
        return f"{option}: expected a port in [0, 65535], got {port}"
    return ""


def _summary(results_dir: Path) -> dict[str, Any]:
    """The run's status and PDR from metrics.json, for the page's status panel."""
    try:
        doc = json.loads((results_dir / "metrics.json").read_text())
        pdr = doc["summary"]["pdr"]["mean"]
        return {"status": doc.get("status"), "pdr": pdr}
    except (OSError, ValueError, KeyError, TypeError):
        return {}


def view_command(args: argparse.Namespace) -> int:
    """``gcs view RESULTS_DIR [--port N]``: serve the replay until Ctrl-C."""
    from gcs.live.server import MapServer, ServerError

    problem = _port_problem(args.port, "--port")
    if problem:
        return _refuse(problem)
    path = Path(args.results_dir) / REPLAY_FILE
    try:
        replay = read_replay(path)
    except ReplayError as exc:
        return _refuse(str(exc))
    body = json.dumps(
        {"header": replay.header, "frames": replay.frames, "summary": _summary(args.results_dir)},
        separators=(",", ":"),
    ).encode()
    server = MapServer(replay_json=body, port=args.port)
    try:
        url = server.start()
    except ServerError as exc:
        return _refuse(f"--port: {exc}")
    print(f"replay of {path} ({len(replay.frames)} frames): {url}  (Ctrl-C to stop)", flush=True)
    _serve_until_interrupt(server)
    return 0


def _serve_until_interrupt(server: MapServer) -> None:
    try:
        while server.alive():
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
    print("map server stopped", flush=True)


@dataclass
class LiveSession:
    """A live map for one ``gcs simulate`` seed: pass :meth:`sink` to ``simulate``."""

    server: MapServer
    feed: FrameQueue[LiveMessage]
    _headed: bool = False

    def sink(self, obj: dict[str, Any]) -> None:
        """The replay recorder's sink: its first object is the header, then frames."""
        self.feed.put(("frame", obj) if self._headed else ("header", obj))
        self._headed = True

    def finish(self, status: str, results_dir: Path, *, linger: bool = True) -> None:
        """Tell the page the run ended, then serve until Ctrl-C (with ``linger``; a run
        stopped by Ctrl-C does not wait for a second one). A Ctrl-C anywhere in here stops
        the server cleanly."""
        try:
            self._finish(status, results_dir, linger)
        except KeyboardInterrupt:
            self.server.stop()
            print("map server stopped", flush=True)

    def _finish(self, status: str, results_dir: Path, linger: bool) -> None:
        self.feed.put(("end", {"status": status, **_summary(results_dir)}))
        drops = (
            f"{self.feed.dropped} frame(s) dropped on the way to the server, "
            f"{self.server.page_drops} batch(es) from pages' backlogs"
        )
        if not linger:
            # Let the pump hand the end to the pages before the server goes.
            time.sleep(0.5)
            self.server.stop()
            print(f"run stopped ({status}); live map closed ({drops})", flush=True)
            return
        print(
            f"run finished ({status}); live map still at {self.server.url} ({drops}); "
            "Ctrl-C to stop",
            flush=True,
        )
        _serve_until_interrupt(self.server)


def start_live(port: int, wait: bool, n_uavs: int, seed: int) -> LiveSession | str:
    """Start the live map's server (or say in one line why not); with ``wait``, return
    once a page has opened it."""
    from gcs.live.server import MapServer, ServerError

    problem = _port_problem(port, "--live-port")
    if problem:
        return problem
    feed: FrameQueue[LiveMessage] = FrameQueue(LIVE_QUEUE)
    server = MapServer(feed=feed, port=port)
    try:
        url = server.start()
    except ServerError as exc:
        return f"--live-port: {exc}"
    print(f"live map of seed {seed} ({n_uavs} UAVs): {url}", flush=True)
    if wait:
        print("waiting for a page to open the map (--live-wait)", flush=True)
        try:
            while not server.connected.wait(0.5):
                pass
        except KeyboardInterrupt:
            server.stop()
            return "--live-wait: stopped before a page opened the map"
    return LiveSession(server, feed)


def _refuse(message: str) -> int:
    print(f"gcs: error: {' '.join(message.split())}", file=sys.stderr)
    return 2
