"""``gcs simulate --live`` in a real headless Chromium: the page follows the running engine."""

from __future__ import annotations

import asyncio
import json
import re
import signal
from pathlib import Path
from typing import Any

import aiohttp

from gcs.live.replay import REPLAY_FILE, read_replay
from tests.gcs.live.conftest import WAIT_MS, gcs_process, keep_shot, live_url, stop
from tests.gcs.smoke_flow import FLOW, SMOKE


def test_live_page_follows_the_run(page: Any, tmp_path: Path) -> None:
    out = tmp_path / "run"
    sets = [a for kv in FLOW for a in ("--set", kv)]
    # --live-wait: the run starts once the page is open, so the page sees it running.
    proc = gcs_process(
        "simulate", str(SMOKE), *sets, "--out", str(out), "--quiet",
        "--live", "--live-port", "0", "--live-wait",
    )  # fmt: skip
    try:
        reported, url = live_url(proc)
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(url)
        page.wait_for_function(
            "n => window.__liveState.ready && window.__liveState.mode === 'live'"
            " && window.__liveState.uavsDrawn === n && window.__liveState.aliveDrawn === n"
            " && window.__liveState.framesWhileRunning > 0",
            arg=reported,
            timeout=WAIT_MS,
        )
        # The run goes on to its end; the page hears it and has had frames with the route.
        page.wait_for_function(
            "window.__liveState.ended && window.__liveState.lastRouteIndex >= 0",
            timeout=WAIT_MS,
        )
        state = page.evaluate("window.__liveState")
        page.evaluate(
            "i => { const s = document.getElementById('slider'); s.value = String(i);"
            " s.dispatchEvent(new Event('input')); }",
            state["lastRouteIndex"],
        )
        page.wait_for_function("window.__liveState.routesDrawn >= 1", timeout=WAIT_MS)
        assert page.evaluate("window.__liveState.uavsDrawn") == reported
        assert "finished (ok)" in page.inner_text("#st-run")
        shot = tmp_path / "live.png"
        page.screenshot(path=str(shot))
        assert shot.stat().st_size > 10_000
        keep_shot(shot)
        assert errors == []
        # The page stays up after the run until Ctrl-C; the results folder is complete.
        assert proc.poll() is None
        assert json.loads((out / "metrics.json").read_text())["status"] == "ok"
        assert read_replay(out / REPLAY_FILE).header["n_uavs"] == reported
    finally:
        stop(proc)
    assert proc.returncode == 0


def test_live_refuses_several_seeds_in_one_line(tmp_path: Path) -> None:
    proc = gcs_process(
        "simulate", str(SMOKE), "--seeds", "2", "--live", "--out", str(tmp_path / "x")
    )
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 2
    assert err.count("\n") == 1 and "--live shows one seed" in err
    assert not (tmp_path / "x" / "metrics.json").exists()


def test_ctrl_c_during_a_live_run_stops_it_partial_without_lingering(tmp_path: Path) -> None:
    out = tmp_path / "run"
    # A long run (3000 s simulated): Ctrl-C comes as soon as its first frame is out.
    proc = gcs_process(
        "simulate", str(SMOKE), "--set", "run.duration_s=3000", "--set", "run.metrics_end_s=3000",
        "--out", str(out), "--quiet", "--live", "--live-port", "0", "--live-wait",
    )  # fmt: skip
    try:
        assert proc.stdout is not None
        match = re.search(r"(http://127\.0\.0\.1:\d+/)", proc.stdout.readline())
        assert match

        async def first_frame() -> None:
            async with (
                aiohttp.ClientSession() as session,
                session.ws_connect(match.group(1) + "ws", max_msg_size=0) as ws,
            ):
                while True:
                    msg = json.loads((await ws.receive(timeout=120)).data)
                    items = msg.get("items", [])
                    if msg["type"] == "sync" or any(kind == "frame" for kind, _ in items):
                        return

        asyncio.run(first_frame())
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=120)
    finally:
        stop(proc)
    assert proc.returncode == 130
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["partial"] is True
    replay = read_replay(out / REPLAY_FILE)
    assert 0 < len(replay.frames) < 3001
    assert proc.stdout is not None and "live map closed" in proc.stdout.read()
