"""benchmarks/side_by_side.py: the base commit's tree is extracted, and both sides run at once,
each importing its own tree's code."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "side_by_side.py"


def _module() -> ModuleType:
    spec = importlib.util.spec_from_file_location("side_by_side", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["side_by_side"] = module  # dataclasses look their module up by name
    spec.loader.exec_module(module)
    return module


def _git(repo: Path, *args: str) -> str:
    return subprocess.run(
        ["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@t", *args],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()


PROBE = (
    "import os, sys, probe_mod\n"
    "here = os.environ['PYTHONPATH'] == os.getcwd()\n"
    "print(probe_mod.VERSION, here, sorted(os.sched_getaffinity(0)))\n"
    "sys.exit(int(sys.argv[1]))\n"
)


def test_both_sides_run_their_own_tree_and_the_base_is_extracted(tmp_path: Path) -> None:
    sbs = _module()
    repo = tmp_path / "repo"
    repo.mkdir()
    _git(repo, "init", "-q")
    (repo / "probe.py").write_text(PROBE)
    (repo / "probe_mod.py").write_text("VERSION = 'old'\n")
    _git(repo, "add", ".")
    _git(repo, "commit", "-q", "-m", "old")
    old = _git(repo, "rev-parse", "HEAD")
    (repo / "probe_mod.py").write_text("VERSION = 'new'\n")

    base = sbs.extract(old, tmp_path / "base", repo=repo)
    assert (base / "probe_mod.py").read_text() == "VERSION = 'old'\n"
    cores = sorted(os.sched_getaffinity(0))
    pins = [cores[0], cores[-1]]
    this, before = sbs.run_both([("this", repo), ("base", base)], "probe.py", ["0"], pins)
    assert this.output.split()[:2] == ["new", "True"]
    assert before.output.split()[:2] == ["old", "True"]
    assert f"[{pins[0]}]" in this.output and f"[{pins[1]}]" in before.output
    assert this.returncode == before.returncode == 0
    assert this.cpu_s >= 0 and before.cpu_s >= 0
    (failed,) = sbs.run_both([("this", repo)], "probe.py", ["3"], [None])
    assert failed.returncode == 3


def test_a_bad_base_commit_is_refused_in_one_line(tmp_path: Path) -> None:
    sbs = _module()
    repo = tmp_path / "repo"
    repo.mkdir()
    _git(repo, "init", "-q")
    with pytest.raises(SystemExit, match=r"^side_by_side: --base nosuch: .+$"):
        sbs.extract("nosuch", tmp_path / "base", repo=repo)
