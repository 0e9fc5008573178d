"""Shared by the live-map tests: a short real engine run with a flow, and headless Chromium."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from gcs.simulate import simulate
from tests.gcs.smoke_flow import FLOW, SMOKE
from uav_agent.config import load_scenario

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
WAIT_MS = 120_000
"""Generous: the machine is shared; the tests wait for conditions, never for a duration."""


@pytest.fixture(scope="session")
def flow_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The results folder of a 150 s smoke run in which a route comes up."""
    out = tmp_path_factory.mktemp("flow-run")
    simulate(load_scenario(SMOKE, FLOW), [1], out, jobs=1, show_progress=False)
    return out


@pytest.fixture
def page(tmp_path: Path) -> Iterator[Any]:
    """A page of a fresh headless Chromium (Debian's), driven by Playwright."""
    if not Path(CHROMIUM).is_file():
        # CI installs it (.ci/run); a developer machine may not have the browser yet.
        pytest.skip(f"browser test: {CHROMIUM} missing (apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        context = p.chromium.launch_persistent_context(
            str(tmp_path / "chromium-profile"),
            executable_path=CHROMIUM,
            args=CHROMIUM_ARGS,
            headless=True,
            viewport={"width": 1150, "height": 800},
        )
        try:
            yield context.new_page()
        finally:
            context.close()


def gcs_process(*args: str) -> subprocess.Popen[str]:
    """``gcs ARGS`` as a real subprocess (this checkout's code first on the path)."""
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parents[3])
    env["PYTHONPATH"] = os.pathsep.join([root, env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return subprocess.Popen(
        [sys.executable, "-m", "gcs.cli", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )


def stop(proc: subprocess.Popen[str]) -> None:
    """Ctrl-C, then a kill if it does not go."""
    if proc.poll() is None:
        proc.send_signal(2)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def keep_shot(path: Path) -> None:
    """Also copy a screenshot to ``$GCS_LIVE_SHOTS`` when set (for a person to look at)."""
    where = os.environ.get("GCS_LIVE_SHOTS")
    if where:
        Path(where).mkdir(parents=True, exist_ok=True)
        shutil.copy(path, Path(where) / path.name)


def live_url(proc: subprocess.Popen[str]) -> tuple[int, str]:
    """The UAV count and page URL a ``--live`` run prints on its first line."""
    assert proc.stdout is not None
    line = proc.stdout.readline()
    match = re.search(r"\((\d+) UAVs\): (http://127\.0\.0\.1:\d+/)", line)
    assert match, f"no URL in {line!r}"
    return int(match.group(1)), match.group(2)
