"""The run-to-server queue and the live server's fan-out: nothing a page does stalls the run."""

from __future__ import annotations

import asyncio
import json
import threading
from typing import Any

import aiohttp
import pytest

from gcs.live.feed import FrameQueue
from gcs.live.server import LiveMessage, MapServer


def test_a_consumer_that_never_reads_never_blocks_the_producer() -> None:
    q: FrameQueue[int] = FrameQueue(maxlen=8)
    done = threading.Event()

    def produce() -> None:
        for k in range(10_000):
            q.put(k)
        done.set()

    t = threading.Thread(target=produce)
    t.start()
    t.join(timeout=120)
    assert done.is_set()
    assert q.dropped == 10_000 - 8 and q.put_count == 10_000 and len(q) == 8
    # The newest survive, oldest first.
    assert q.take_all() == list(range(9_992, 10_000))
    assert q.take_all() == [] and len(q) == 0


def test_queue_keeps_everything_within_its_bound() -> None:
    q: FrameQueue[str] = FrameQueue(maxlen=3)
    q.put("a")
    q.put("b")
    assert q.take_all() == ["a", "b"] and q.dropped == 0
    with pytest.raises(ValueError, match="maxlen"):
        FrameQueue(maxlen=0)


def _frame(t: float, pad: int = 0) -> dict[str, Any]:
    return {
        "t": t, "pos": [[0.0, 0.0]], "hdg": [0], "role": "s", "routes": {}, "pipes": {},
        "masks": [], "cov": [int(t)], "ev": [], "gen": 0, "dlv": 0, "pad": "x" * pad,
    }  # fmt: skip


HEADER = {"format": "gcs-replay", "version": 1, "n_uavs": 1, "seed": 1}


def test_a_page_that_never_reads_is_dropped_from_not_waited_for() -> None:
    feed: FrameQueue[LiveMessage] = FrameQueue(maxlen=100_000)
    server = MapServer(feed=feed, port=0, poll_s=0.01)
    url = server.start()
    try:

        async def scenario() -> tuple[dict[str, Any], set[int], int]:
            async with aiohttp.ClientSession() as session:
                # A page that connects and then never reads a message.
                stuck = await session.ws_connect(url + "ws", max_msg_size=0)
                while not server.connected.is_set():
                    await asyncio.sleep(0.01)
                feed.put(("header", HEADER))
                # Far more than the sockets' buffers hold: the server must drop, not wait.
                k = 0
                while server.page_drops == 0:
                    for _ in range(20):
                        feed.put(("frame", _frame(float(k), pad=50_000)))
                        k += 1
                    await asyncio.sleep(0.05)
                last = float(k)
                feed.put(("frame", _frame(last)))
                # A second page still gets the run's state: a sync first (the newest frame
                # and every covered cell so far, even of frames it never saw), then frames.
                covered: set[int] = set()
                async with session.ws_connect(url + "ws", max_msg_size=0) as fresh:
                    first = json.loads((await fresh.receive(timeout=120)).data)
                    msg = first
                    while True:
                        if msg["type"] == "sync":
                            covered |= set(msg["covered"])
                            times = [msg["frame"]["t"]]
                        else:
                            frames = [p for kind, p in msg["items"] if kind == "frame"]
                            covered |= {c for f in frames for c in f["cov"]}
                            times = [f["t"] for f in frames]
                        if last in times:
                            break
                        msg = json.loads((await fresh.receive(timeout=120)).data)
                await stuck.close()
                return first, covered, k

        first, covered, k = asyncio.run(scenario())
        assert first["type"] == "sync" and first["header"] == HEADER
        assert covered == set(range(k + 1))
        assert server.page_drops > 0 and feed.dropped == 0
    finally:
        server.stop()
    assert not server.alive()
