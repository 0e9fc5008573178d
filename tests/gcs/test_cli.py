"""The gcs command line, as a real subprocess."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
GCS = [sys.executable, "-m", "gcs.cli"]


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*GCS, *args], capture_output=True, text=True, timeout=300, check=False)


def test_help_names_the_commands_and_outputs() -> None:
    out = run("simulate", "--help")
    assert out.returncode == 0
    for words in ("--seeds", "--out", "--set", "--scheme", "--rate", "metrics.json"):
        assert words in out.stdout


def test_a_bad_override_is_refused_in_one_line_before_anything_runs(tmp_path: Path) -> None:
    out = run(
        "simulate",
        str(SCENARIOS / "smoke.yaml"),
        "--out",
        str(tmp_path / "r"),
        "--set",
        "swarm.uavs=thirty",
    )
    assert out.returncode == 2
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "swarm.uavs" in lines[0]
    assert not (tmp_path / "r").exists()


def test_a_reader_that_stops_early_gets_no_traceback(tmp_path: Path) -> None:
    # `gcs sweep sweeps/paper.yaml --dry-run | head -1`, with the reader gone before the
    # first write (so that no pipe buffer can take the whole output first).
    sweep = Path(__file__).resolve().parents[2] / "sweeps" / "paper.yaml"
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        proc = subprocess.run(
            [*GCS, "sweep", str(sweep), "--out", str(tmp_path / "p"), "--dry-run"],
            stdout=write_end,
            stderr=subprocess.PIPE,
            text=True,
            timeout=120,
            check=False,
        )
    finally:
        os.close(write_end)
    assert proc.returncode == 141, proc.stderr
    assert "Traceback" not in proc.stderr and "BrokenPipeError" not in proc.stderr, proc.stderr
    assert not (tmp_path / "p").exists()


def test_simulate_writes_a_results_folder(tmp_path: Path) -> None:
    out = run(
        "simulate",
        str(SCENARIOS / "smoke.yaml"),
        "--seeds",
        "2",
        "--quiet",
        "--out",
        str(tmp_path / "r"),
        "--set",
        "run.duration_s=120",
        "--set",
        "run.metrics_start_s=60",
        "--set",
        "run.metrics_end_s=120",
    )
    assert out.returncode == 0, out.stderr
    doc = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert doc["partial"] is False
    assert len(doc["summary"]["coverage"]["per_seed"]) == 2
    assert (tmp_path / "r" / "scenario.yaml").read_text().count("uavs: 10") == 1
