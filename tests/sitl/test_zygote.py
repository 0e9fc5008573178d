"""The agents' fork server (gcs.sitl.zygote) through the ground station's end of it
(gcs.sitl.children): forked agents run uav_agent.cli, their exits and signals are reported
as a Popen's would be, and none outlives the zygote or the ground station's stop."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from gcs.sitl.children import ZYGOTE, Children
from uav_agent.adapters.zenoh_mesh import close_session, open_router
from uav_agent.security.keys import RunKey, write_key_file, write_zenoh_dictionary

pytestmark = pytest.mark.timeout(120)

KEY = RunKey(bytes(range(32)))


def _ppid(pid: int) -> int:
    return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])


def _comm(pid: int) -> str:
    return Path(f"/proc/{pid}/comm").read_text().strip()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie is dead too (it waits for its parent to reap it).
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"


@pytest.fixture
def waiting_args(tmp_path: Path) -> Iterator[list[str]]:
    """uav-agent arguments that keep it waiting for an autopilot that never answers: a real
    router (it admits the run's key) and a UDP port nobody answers on."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    write_zenoh_dictionary(tmp_path / "users", KEY)
    write_key_file(tmp_path / "run.key", KEY)
    router = open_router(endpoint, dictionary_file=tmp_path / "users")
    silent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    silent.bind(("127.0.0.1", 0))
    try:
        yield [
            "--sysid", "1", "--mavlink", f"udpout:127.0.0.1:{silent.getsockname()[1]}",
            "--zenoh", endpoint, "--key-file", str(tmp_path / "run.key"),
            "--scenario", "scenarios/sitl-small.yaml", "--connect-timeout", "100",
        ]  # fmt: skip
    finally:
        silent.close()
        close_session(router)


def _wait_up(log: Path) -> None:
    """Until the agent logs its Zenoh session: its SIGTERM handler is in place by then."""
    deadline = time.monotonic() + 60.0
    while "zenoh client session" not in (log.read_text() if log.exists() else ""):
        assert time.monotonic() < deadline, log.read_text()
        time.sleep(0.05)


def _wait_exit(children: Children, name: str) -> int:
    code = children.children[name].popen.wait(timeout=60.0)
    assert code is not None
    return code


def test_a_forked_agent_runs_the_cli_and_its_exit_status_comes_back(tmp_path: Path) -> None:
    children = Children()
    try:
        ok = children.start_agent("uav001", ["--help"], tmp_path / "uav001.log", fork=True)
        bad = children.start_agent("uav002", ["--sysid"], tmp_path / "uav002.log", fork=True)
        assert _wait_exit(children, "uav001") == 0
        assert _wait_exit(children, "uav002") == 2  # argparse's usage error
        assert "--lean-streams" in (tmp_path / "uav001.log").read_text()  # its help
        assert "uav-agent: error" in (tmp_path / "uav002.log").read_text()
        assert ok.popen.pid != bad.popen.pid
        # Both forked from the one zygote, which imported the agent's code once.
        zygote = children.children[ZYGOTE].popen.pid
        assert (tmp_path / "zygote.log").exists()
        assert {c.name for c in children.exited()} == {"uav001", "uav002"}
        assert children.children[ZYGOTE].returncode is None  # still serving
        assert zygote not in (ok.popen.pid, bad.popen.pid)
    finally:
        children.stop_all(grace_s=5.0)
    assert children.children[ZYGOTE].returncode is not None


def test_signals_reach_a_forked_agent_and_its_end_is_reported_as_popen_does(
    tmp_path: Path, waiting_args: list[str]
) -> None:
    children = Children()
    try:
        a = children.start_agent("uav001", waiting_args, tmp_path / "a.log", fork=True)
        b = children.start_agent("uav002", waiting_args, tmp_path / "b.log", fork=True)
        zygote = children.children[ZYGOTE].popen.pid
        for child in (a, b):
            assert _ppid(child.popen.pid) == zygote
        deadline = time.monotonic() + 60.0
        while {_comm(a.popen.pid), _comm(b.popen.pid)} != {"uav001", "uav002"}:
            assert time.monotonic() < deadline
            time.sleep(0.05)
        assert a.returncode is None and b.returncode is None
        with pytest.raises(subprocess.TimeoutExpired):
            a.popen.wait(timeout=0.2)  # it waits for its autopilot
        a.popen.send_signal(signal.SIGKILL)
        assert _wait_exit(children, "uav001") == -signal.SIGKILL
        # SIGTERM is the agent's own clean stop (as for one in its own interpreter).
        _wait_up(tmp_path / "b.log")
        assert children.stop("uav002", grace_s=30.0) == 130
        assert "uav-agent: interrupted" in (tmp_path / "b.log").read_text()
    finally:
        children.stop_all(grace_s=5.0)


def test_stopping_the_zygote_stops_its_agents_and_reports_them(
    tmp_path: Path, waiting_args: list[str]
) -> None:
    children = Children()
    pids = []
    try:
        for k in (1, 2, 3):
            child = children.start_agent(
                f"uav{k:03d}", waiting_args, tmp_path / f"{k}.log", fork=True
            )
            pids.append(child.popen.pid)
        for k in (1, 2, 3):
            _wait_up(tmp_path / f"{k}.log")
        children.children[ZYGOTE].popen.send_signal(signal.SIGTERM)
        for k in (1, 2, 3):
            assert _wait_exit(children, f"uav{k:03d}") == 130  # passed on: a clean stop
        assert children.children[ZYGOTE].popen.wait(timeout=30.0) == 0
        assert not any(_alive(pid) for pid in pids)
    finally:
        children.stop_all(grace_s=5.0)


def test_a_killed_zygote_takes_its_agents_with_it(tmp_path: Path, waiting_args: list[str]) -> None:
    children = Children()
    try:
        child = children.start_agent("uav001", waiting_args, tmp_path / "a.log", fork=True)
        children.children[ZYGOTE].popen.kill()  # no time to pass anything on
        # The kernel sends the agent SIGTERM when its parent dies (PR_SET_PDEATHSIG).
        deadline = time.monotonic() + 60.0
        while _alive(child.popen.pid):
            assert time.monotonic() < deadline, "the agent outlived its zygote"
            time.sleep(0.05)
        assert child.popen.wait(timeout=10.0) == 1  # nobody left to say how it ended
    finally:
        children.stop_all(grace_s=5.0)


def test_stop_all_leaves_no_forked_agent_behind(tmp_path: Path, waiting_args: list[str]) -> None:
    children = Children()
    child = children.start_agent("uav001", waiting_args, tmp_path / "a.log", fork=True)
    pid = child.popen.pid
    zygote = children.children[ZYGOTE].popen.pid
    _wait_up(tmp_path / "a.log")
    children.stop_all(grace_s=10.0)
    assert child.returncode == 130
    assert not _alive(pid) and not _alive(zygote)
