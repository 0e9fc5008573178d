"""``gcs run --live`` in a real headless Chromium: the page follows a multiprocess SITL run."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from gcs.live.replay import REPLAY_FILE, read_replay
from tests.gcs.live.conftest import WAIT_MS, gcs_process, keep_shot, live_url, stop

SITL_SMALL = Path(__file__).resolve().parents[3] / "scenarios" / "sitl-small.yaml"


def test_live_page_follows_a_sitl_run(page: Any, tmp_path: Path) -> None:
    out = tmp_path / "sitl"
    # 5 UAVs, targets near the BS: a route is up within the first minute.
    proc = gcs_process(
        "run", str(SITL_SMALL), "--set", "run.duration_s=90", "--set", "run.metrics_end_s=90",
        "--out", str(out), "--quiet", "--live", "--live-port", "0", "--live-wait",
    )  # fmt: skip
    try:
        reported, url = live_url(proc)
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(url)
        page.wait_for_function(
            "n => window.__liveState.ready && window.__liveState.uavsDrawn === n"
            " && window.__liveState.aliveDrawn === n && window.__liveState.framesWhileRunning > 0",
            arg=reported,
            timeout=WAIT_MS,
        )
        # TC-Pipe: the page draws a route and its pipe (from the source's pipe records).
        page.wait_for_function(
            "window.__liveState.ended && window.__liveState.lastPipeIndex >= 0",
            timeout=WAIT_MS * 3,
        )
        index = page.evaluate("window.__liveState.lastPipeIndex")
        page.evaluate(
            "i => { const s = document.getElementById('slider'); s.value = String(i);"
            " s.dispatchEvent(new Event('input')); }",
            index,
        )
        page.wait_for_function(
            "window.__liveState.routesDrawn >= 1 && window.__liveState.pipesDrawn >= 1",
            timeout=WAIT_MS,
        )
        shot = tmp_path / "sitl_live.png"
        page.screenshot(path=str(shot))
        keep_shot(shot)
        assert errors == []
        assert proc.poll() is None  # the page stays up after the run until Ctrl-C
        assert json.loads((out / "metrics.json").read_text())["status"] == "ok"
        replay = read_replay(out / REPLAY_FILE)
        assert replay.header["n_uavs"] == reported
        assert any(f["routes"] for f in replay.frames)
        piped = [f for f in replay.frames if any(f["pipes"].values())]
        assert piped and all(set(f["pipes"]) <= set(f["routes"]) for f in piped)
    finally:
        stop(proc)
    assert proc.returncode == 0
