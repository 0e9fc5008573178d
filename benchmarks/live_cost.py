"""The cost of ``--live``: ``simulate`` of one seed with and without the live map's server.

    python benchmarks/live_cost.py [SCENARIO] [--set KEY=VALUE ...] [--repeat N] [--page]

Both runs record the replay (as ``gcs simulate`` does); the live one also starts the map
server and feeds it every frame; with ``--page`` a headless Chromium page follows it.
Prints this process's CPU time (both threads) and the wall time of each run, alternating,
and the median overheads in %.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from gcs.live.command import LIVE_QUEUE, LiveSession
from gcs.live.feed import FrameQueue
from gcs.live.server import LiveMessage, MapServer
from gcs.simulate import simulate
from uav_agent.config import load_scenario

ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("scenario", type=Path, nargs="?", default=Path("scenarios/smoke.yaml"))
    p.add_argument("--set", dest="overrides", action="append", default=[])
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--page", action="store_true", help="a headless Chromium page follows")
    args = p.parse_args()
    scenario = load_scenario(args.scenario, args.overrides)
    out = Path(tempfile.mkdtemp())
    browser: Any = None
    play: Any = None
    if args.page:
        from playwright.sync_api import sync_playwright

        play = sync_playwright().start()
        browser = play.chromium.launch(executable_path="/usr/bin/chromium", args=ARGS)
    rows: dict[str, list[tuple[float, float]]] = {"plain": [], "live": []}
    drops = 0
    server_cpu = 0.0
    for _ in range(args.repeat):
        c0, w0 = time.process_time(), time.perf_counter()
        simulate(scenario, [1], out / "plain", jobs=1, show_progress=False)
        rows["plain"].append((time.process_time() - c0, time.perf_counter() - w0))
        feed: FrameQueue[LiveMessage] = FrameQueue(LIVE_QUEUE)
        server = MapServer(feed=feed, port=0)
        url = server.start()
        page = None
        if browser is not None:
            page = browser.new_page()
            page.goto(url)
            server.connected.wait(60)
        session = LiveSession(server, feed)
        c0, w0 = time.process_time(), time.perf_counter()
        simulate(scenario, [1], out / "live", jobs=1, show_progress=False, live=session.sink)
        rows["live"].append((time.process_time() - c0, time.perf_counter() - w0))
        drops += feed.dropped + server.page_drops
        if page is not None:
            page.close()
        server.stop()
        server_cpu += server.cpu_s
    if browser is not None:
        browser.close()
        play.stop()
    med = {
        k: (statistics.median(c for c, _ in v), statistics.median(w for _, w in v))
        for k, v in rows.items()
    }
    for k, v in rows.items():
        cpu = " ".join(f"{c:.2f}" for c, _ in v)
        wall = " ".join(f"{w:.2f}" for _, w in v)
        print(f"{k:5s} CPU s {cpu}  wall s {wall}")
    (pc, pw), (lc, lw) = med["plain"], med["live"]
    print(
        f"--live overhead: CPU {100 * (lc - pc) / pc:+.1f} %, wall {100 * (lw - pw) / pw:+.1f} %"
        f" (medians); the server thread's own CPU: {server_cpu:.3f} s over {args.repeat} runs"
        f" = {100 * server_cpu / sum(c for c, _ in rows['live']):.1f} % of the live runs' CPU;"
        f" frames dropped: {drops}; page: {bool(args.page)}"
    )


if __name__ == "__main__":
    main()
