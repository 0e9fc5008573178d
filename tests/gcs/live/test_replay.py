"""The replay file: recorded by a real engine run, read back, and refused when malformed."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import pytest

from gcs.live.replay import (
    FORMAT,
    REPLAY_FILE,
    VERSION,
    ReplayError,
    ReplayRecorder,
    encode_replay,
    read_replay,
)
from tests.gcs.smoke_flow import FLOW, SMOKE
from uav_agent.config import load_scenario


def test_engine_run_writes_a_replay_that_reads_back(flow_run: Path) -> None:
    replay = read_replay(flow_run / REPLAY_FILE)
    h = replay.header
    assert h["format"] == FORMAT and h["version"] == VERSION
    assert h["n_uavs"] == 6 and h["targets"] == [[3000.0, 800.0]]
    # t = 0 and one frame a simulated second.
    assert [f["t"] for f in replay.frames] == [float(k) for k in range(151)]
    assert all(len(f["pos"]) == 6 and len(f["role"]) == 6 for f in replay.frames)
    events = json.loads((flow_run / "metrics.json").read_text())
    assert events["status"] == "ok"
    # The route the run's records report is the route the frames hold.
    ups = [
        json.loads(line)
        for line in (flow_run / "events.jsonl").read_text().splitlines()
        if '"route_up"' in line
    ]
    assert ups, "the flow setting must bring a route up"
    up = ups[0]
    after = [f for f in replay.frames if f["t"] >= up["t"]]
    assert after[0]["routes"][str(up["node"])] == up["route"]
    assert any(e["kind"] == "route_up" for f in replay.frames for e in f["ev"])
    # The UAV on the target circles it; covered cells are never counted twice.
    assert "t" in replay.frames[-1]["role"]
    cells = [c for f in replay.frames for c in f["cov"]]
    assert cells and len(cells) == len(set(cells))
    assert replay.frames[-1]["gen"] >= replay.frames[-1]["dlv"] > 0


def test_round_trip_is_exact(tmp_path: Path) -> None:
    scenario = load_scenario(SMOKE, FLOW)
    header = ReplayRecorder(scenario, 3).header
    frames = [
        {
            "t": 0.0,
            "pos": [[1.5, 2.5]] * 6,
            "hdg": [0, 90, 180, 270, 359, 1],
            "role": "sstrhf",
            "routes": {"1": [1, 2, 0]},
            "pipes": {"1": [0, 1, 2, 3]},
            "masks": [],
            "cov": [5, 7],
            "ev": [{"t": 0.0, "node": 1, "kind": "route_up"}],
            "gen": 3,
            "dlv": 2,
        }
    ]
    path = tmp_path / REPLAY_FILE
    path.write_bytes(encode_replay(header, frames))
    got = read_replay(path)
    assert got.header == header and got.frames == frames
    # Deterministic bytes: the same replay twice is the same file.
    assert encode_replay(header, frames) == path.read_bytes()


def _write(tmp_path: Path, lines: list[str]) -> Path:
    path = tmp_path / REPLAY_FILE
    text = "".join(line + "\n" for line in lines)
    path.write_bytes(gzip.compress(text.encode()))
    return path


GOOD_HEADER = json.dumps(
    {
        "format": FORMAT,
        "version": VERSION,
        "n_uavs": 1,
        "bs": [0, 0],
        "targets": [],
        "radio_range_m": 1000.0,
        "map": {"width_m": 6000.0, "height_m": 6000.0, "cell_m": 100.0},
    }
)
GOOD_FRAME = {
    "t": 0.0,
    "pos": [[0.0, 0.0]],
    "hdg": [0],
    "role": "s",
    "routes": {},
    "pipes": {},
    "masks": [],
    "cov": [],
    "ev": [],
    "gen": 0,
    "dlv": 0,
}


@pytest.mark.parametrize(
    ("lines", "message"),
    [
        ([], "empty"),
        (["{not json"], ":1: not JSON"),
        (['{"format": "other"}'], ":1: format"),
        ([GOOD_HEADER.replace('"version": 1', '"version": 99')], ":1: version"),
        ([GOOD_HEADER, json.dumps({**GOOD_FRAME, "role": "ss"})], ":2: pos, hdg and role"),
        ([GOOD_HEADER, json.dumps({**GOOD_FRAME, "pos": 3})], ":2: pos: missing or not a list"),
        ([GOOD_HEADER, json.dumps(GOOD_FRAME), json.dumps(GOOD_FRAME)], ":3: t: 0.0 does not"),
        ([GOOD_HEADER, "[1, 2]"], ":2: expected a JSON object"),
    ],
)
def test_malformed_replay_is_one_line_error(tmp_path: Path, lines: list[str], message: str) -> None:
    path = _write(tmp_path, lines)
    with pytest.raises(ReplayError) as info:
        read_replay(path)
    text = str(info.value)
    assert message in text and "\n" not in text and str(path) in text


def test_not_gzip_and_missing_file(tmp_path: Path) -> None:
    path = tmp_path / REPLAY_FILE
    path.write_text("plain text")
    with pytest.raises(ReplayError, match="not a gzip file"):
        read_replay(path)
    with pytest.raises(ReplayError, match="cannot read"):
        read_replay(tmp_path / "missing.jsonl.gz")
