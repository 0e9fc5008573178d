"""The map page's HTTP server: aiohttp on 127.0.0.1, in a thread with its own event loop.

Two modes. *View*: the page fetches a finished run's replay from ``/api/replay``. *Live*:
the page opens the ``/ws`` websocket; a run puts its header and frames into a
:class:`~gcs.live.feed.FrameQueue`, which this server's loop drains every ``poll_s``
seconds and fans out to the pages. The run never waits for the server, and the server
never waits for a page: each page has its own small drop-oldest backlog, and a page that
fell behind gets a ``sync`` message (the latest frame and every cell covered so far)
before the messages after it. What one drain brought goes out as one ``batch`` message, so
the cost per page does not grow with the run's speed. Messages (JSON): ``{"type": "batch",
"items": [[kind, payload], ...]}`` with kind ``header``, ``frame`` or ``end``, and ``{"type":
"sync", ...}`` (docs/live.md).
"""

from __future__ import annotations

import asyncio
import json
import logging
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from aiohttp import WSMsgType, web

from gcs.live.feed import FrameQueue

__all__ = ["STATIC_DIR", "LiveMessage", "MapServer", "ServerError"]

log = logging.getLogger(__name__)

STATIC_DIR = Path(__file__).resolve().parent / "static"
"""The page: plain HTML, JS and CSS shipped in the package (no CDN, no tiles)."""

LiveMessage = tuple[str, dict[str, Any]]
"""What a run queues: ``("header", header)``, ``("frame", frame)`` or ``("end", info)``."""

CLIENT_BACKLOG = 16
"""Batches a page may lag behind before its oldest are dropped (it then gets a sync)."""


class ServerError(RuntimeError):
    """The server could not start (one line: e.g. the port is taken)."""


@dataclass(eq=False)
class _Page:
    ws: web.WebSocketResponse
    pending: deque[str] = field(default_factory=deque)
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    resync: bool = True
    dropped: int = 0


class MapServer:
    """Serves the page, and either a replay (``replay_json``) or a live ``feed``."""

    def __init__(
        self,
        *,
        replay_json: bytes | None = None,
        feed: FrameQueue[LiveMessage] | None = None,
        port: int = 0,
        poll_s: float = 0.2,
    ) -> None:
        if (replay_json is None) == (feed is None):
            raise ValueError("MapServer: give exactly one of replay_json and feed")
        self.host = "127.0.0.1"
        self.port = port
        self.mode = "view" if replay_json is not None else "live"
        self._replay_json = replay_json
        self._feed = feed
        self._poll_s = poll_s
        self.connected = threading.Event()
        """Set when the first page opens the websocket (``--live-wait``)."""
        self.page_drops = 0
        """Batches dropped from pages' backlogs, over all pages."""
        self.cpu_s = 0.0
        """The server thread's CPU time, seconds (known once it stopped)."""
        self._ready = threading.Event()
        self._error = ""
        self._thread: threading.Thread | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop: asyncio.Event | None = None
        self._pages: set[_Page] = set()
        self._header: dict[str, Any] | None = None
        self._latest: dict[str, Any] | None = None
        self._covered: set[int] = set()
        self._events: deque[dict[str, Any]] = deque(maxlen=200)
        self._end: dict[str, Any] | None = None

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}/"

    def start(self) -> str:
        """Start the server thread; return the page's URL once it listens."""
        self._thread = threading.Thread(target=self._main, name="gcs-live-server", daemon=True)
        self._thread.start()
        self._ready.wait()
        if self._error:
            raise ServerError(self._error)
        return self.url

    def stop(self) -> None:
        """Close the pages' websockets and the server; wait for its thread."""
        loop, stop = self._loop, self._stop
        if loop is not None and stop is not None and not loop.is_closed():
            loop.call_soon_threadsafe(stop.set)
        if self._thread is not None:
            self._thread.join(timeout=10.0)

    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    # --- the server thread ------------------------------------------------------------------

    def _main(self) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        try:
            loop.run_until_complete(self._serve())
        except Exception as exc:  # the run must go on whatever the page's server does
            log.error("live map server stopped: %s", " ".join(str(exc).split()))
        finally:
            self._ready.set()
            loop.close()
            self.cpu_s = time.thread_time()
            log.info("live map server: %.3f s of CPU", self.cpu_s)

    def _app(self) -> web.Application:
        app = web.Application()
        app.router.add_get("/", self._index)
        app.router.add_get("/api/info", self._info)
        if self.mode == "view":
            app.router.add_get("/api/replay", self._replay)
        else:
            app.router.add_get("/ws", self._websocket)
        app.router.add_static("/static/", STATIC_DIR)
        return app

    async def _serve(self) -> None:
        self._stop = asyncio.Event()
        runner = web.AppRunner(self._app(), access_log=None, handle_signals=False)
        await runner.setup()
        site = web.TCPSite(runner, self.host, self.port)
        try:
            await site.start()
        except OSError as exc:
            self._error = f"cannot listen on {self.host}:{self.port}: {exc.strerror or exc}"
            await runner.cleanup()
            return
        address = runner.addresses[0]
        self.port = int(address[1])
        self._ready.set()
        pump = asyncio.create_task(self._pump()) if self._feed is not None else None
        await self._stop.wait()
        if pump is not None:
            pump.cancel()
        for page in list(self._pages):
            await page.ws.close()
        await runner.cleanup()

    async def _index(self, _request: web.Request) -> web.StreamResponse:
        return web.FileResponse(STATIC_DIR / "index.html")

    async def _info(self, _request: web.Request) -> web.Response:
        return web.json_response({"mode": self.mode})

    async def _replay(self, _request: web.Request) -> web.Response:
        assert self._replay_json is not None
        response = web.Response(body=self._replay_json, content_type="application/json")
        response.enable_compression()
        return response

    # --- live -------------------------------------------------------------------------------

    async def _pump(self) -> None:
        """Drain the run's queue into the pages' backlogs, every ``poll_s`` seconds."""
        assert self._feed is not None
        while True:
            items = [(k, p) for k, p in self._feed.take_all() if self._absorb(k, p)]
            if items:
                self._fan_out(json.dumps({"type": "batch", "items": items}, separators=(",", ":")))
            await asyncio.sleep(self._poll_s)

    def _absorb(self, kind: str, payload: dict[str, Any]) -> bool:
        """Keep what a late page needs; False for an unknown kind (dropped)."""
        if kind == "header":
            self._header = payload
        elif kind == "frame":
            self._latest = payload
            self._covered.update(payload["cov"])
            self._events.extend(payload["ev"])
        elif kind == "end":
            self._end = payload
        else:
            log.warning("live map: unknown message kind %r dropped", kind)
            return False
        return True

    def _fan_out(self, text: str) -> None:
        for page in self._pages:
            if len(page.pending) >= CLIENT_BACKLOG:
                page.pending.popleft()
                page.dropped += 1
                self.page_drops += 1
                page.resync = True
            page.pending.append(text)
            page.wake.set()

    def _sync_text(self) -> str | None:
        """Where the run is now, for a page that opened late or fell behind."""
        if self._header is None:
            return None
        return json.dumps(
            {
                "type": "sync",
                "header": self._header,
                "frame": self._latest,
                "covered": sorted(self._covered),
                "events": list(self._events),
                "end": self._end,
            },
            separators=(",", ":"),
        )

    async def _websocket(self, request: web.Request) -> web.WebSocketResponse:
        ws = web.WebSocketResponse(heartbeat=30.0)
        await ws.prepare(request)
        page = _Page(ws)
        page.wake.set()
        self._pages.add(page)
        self.connected.set()
        sender = asyncio.create_task(self._send(page))
        try:
            async for msg in ws:  # the page sends nothing the server needs
                if msg.type == WSMsgType.ERROR:
                    break
        finally:
            sender.cancel()
            self._pages.discard(page)
        return ws

    async def _send(self, page: _Page) -> None:
        try:
            while not page.ws.closed:
                await page.wake.wait()
                page.wake.clear()
                if page.resync:
                    page.resync = False
                    page.pending.clear()  # the sync is newer than all of them
                    sync = self._sync_text()
                    if sync is not None:
                        await page.ws.send_str(sync)
                while page.pending and not page.resync:
                    await page.ws.send_str(page.pending.popleft())
        except (ConnectionError, RuntimeError) as exc:
            log.info("live map: a page went away: %s", exc)
