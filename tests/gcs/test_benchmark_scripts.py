"""The benchmark scripts start (their imports resolve when run as ``python benchmarks/X.py``)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"


@pytest.mark.parametrize(
    "script",
    ["sitl_bench.py", "engine_coverage_bench.py", "engine_routing_bench.py"],
)
def test_help_runs(script: str) -> None:
    got = subprocess.run(
        [sys.executable, str(BENCHMARKS / script), "--help"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert got.returncode == 0, got.stderr
    assert "usage:" in got.stdout
    if script.startswith("engine_"):  # to time a newer version on an older one's work
        assert "--set KEY=VALUE" in got.stdout
