"""``gcs view`` in a real headless Chromium: the replay of a real engine run, drawn."""

from __future__ import annotations

import json
import re
import socket
from pathlib import Path
from typing import Any

from gcs.live.replay import REPLAY_FILE, read_replay
from tests.gcs.live.conftest import WAIT_MS, gcs_process, keep_shot, stop


def _slide_to(page: Any, index: int) -> None:
    page.evaluate(
        "i => { const s = document.getElementById('slider'); s.value = String(i);"
        " s.dispatchEvent(new Event('input')); }",
        index,
    )


def test_view_draws_the_replay_and_the_slider_moves_time(
    flow_run: Path, page: Any, tmp_path: Path
) -> None:
    replay = read_replay(flow_run / REPLAY_FILE)
    n = replay.header["n_uavs"]
    with_route = [i for i, f in enumerate(replay.frames) if f["routes"]]
    assert with_route, "the flow setting must bring a route up"
    proc = gcs_process("view", str(flow_run), "--port", "0")
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        match = re.search(r"http://127\.0\.0\.1:\d+/", line)
        assert match, f"no URL in {line!r}"
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(match.group(0))
        page.wait_for_function("window.__liveState && window.__liveState.ready", timeout=WAIT_MS)
        state = page.evaluate("window.__liveState")
        assert state["mode"] == "view"
        assert state["frames"] == len(replay.frames)
        assert state["uavsDrawn"] == n
        assert state["t"] == replay.frames[0]["t"]
        shown = page.inner_text("#st-time")
        # To a frame with the route up: the time shown and the route drawn follow.
        index = with_route[len(with_route) // 2]
        _slide_to(page, index)
        page.wait_for_function(
            "t => window.__liveState.t === t", arg=replay.frames[index]["t"], timeout=WAIT_MS
        )
        state = page.evaluate("window.__liveState")
        assert state["routesDrawn"] == len(replay.frames[index]["routes"]) >= 1
        assert state["uavsDrawn"] == n
        assert page.inner_text("#st-time") != shown
        assert page.inner_text("#st-flows") == str(len(replay.frames[index]["routes"]))
        # Layers go off: no route drawn.
        page.click("#layer-routes")
        page.wait_for_function("window.__liveState.routesDrawn === 0", timeout=WAIT_MS)
        page.click("#layer-routes")
        page.wait_for_function("window.__liveState.routesDrawn >= 1", timeout=WAIT_MS)
        shot = tmp_path / "view.png"
        page.screenshot(path=str(shot))
        assert shot.stat().st_size > 10_000
        keep_shot(shot)
        assert errors == []
        status = json.loads((flow_run / "metrics.json").read_text())["status"]
        assert status in page.inner_text("#st-run")
    finally:
        stop(proc)
    assert proc.returncode == 0
    assert proc.stdout is not None and "map server stopped" in proc.stdout.read()


def test_view_refuses_a_folder_without_replay_in_one_line(tmp_path: Path) -> None:
    proc = gcs_process("view", str(tmp_path), "--port", "0")
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 2
    assert err.count("\n") == 1 and REPLAY_FILE in err and "cannot read" in err


def test_view_refuses_a_taken_port_in_one_line(flow_run: Path) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        proc = gcs_process("view", str(flow_run), "--port", str(port))
        _, err = proc.communicate(timeout=120)
    assert proc.returncode == 2
    assert err.count("\n") == 1 and f"--port: cannot listen on 127.0.0.1:{port}" in err
