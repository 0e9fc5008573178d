"""Bad inputs to `gcs simulate`, `gcs grid` and `gcs run`, as real subprocesses: each is
refused with exit 2 and one line on stderr naming the file and field, before anything starts
(no results folder, no Zenoh router, no child process)."""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

import pytest

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
SMOKE = str(SCENARIOS / "smoke.yaml")
SITL = str(SCENARIOS / "sitl-small.yaml")
GCS = [sys.executable, "-m", "gcs.cli"]


def refused(*args: str) -> str:
    """Run gcs, check it refused in one line without a traceback; that line."""
    out = subprocess.run([*GCS, *args], capture_output=True, text=True, timeout=120, check=False)
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert out.returncode == 2, out.stderr
    assert "Traceback" not in out.stderr
    assert len(lines) == 1, out.stderr
    assert lines[0].startswith("gcs: error: ")
    return lines[0].removeprefix("gcs: error: ")


@pytest.fixture
def files(tmp_path: Path) -> dict[str, Path]:
    empty = tmp_path / "empty.yaml"
    empty.write_text("# all commented out\n")
    latin = tmp_path / "latin1.yaml"
    latin.write_bytes(
        b"extends: " + str(SCENARIOS / "defaults.yaml").encode() + b"\nname: caf\xe9\n"
    )
    forever = tmp_path / "forever.yaml"
    forever.write_text(f"extends: {SCENARIOS / 'sitl-small.yaml'}\nrun:\n  duration_s: 1e300\n")
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder\n")
    return {"empty": empty, "latin": latin, "forever": forever, "file": a_file}


@pytest.mark.parametrize("command", ["simulate", "run"])
def test_scenario_files_that_are_not_scenarios(
    command: str, files: dict[str, Path], tmp_path: Path
) -> None:
    out = tmp_path / "r"
    assert refused(command, str(files["empty"]), "--out", str(out)) == (
        f"{files['empty']}: empty file: a scenario needs at least `extends: defaults.yaml`"
    )
    assert refused(command, str(files["latin"]), "--out", str(out)).startswith(
        f"{files['latin']}: not UTF-8 text: byte 0xe9 at line 2"
    )
    assert refused(command, str(files["forever"]), "--out", str(out)) == (
        f"{files['forever']}: run.duration_s: expected a number in [0.001, 86400], got 1e+300"
    )
    assert refused(command, SMOKE, "--set", "swarm.speed_mps=.nan", "--out", str(out)) == (
        "--set: swarm.speed_mps: expected a number in [5, 100], got nan"
    )
    assert not out.exists()


def test_gcs_run_names_the_255_vehicle_mavlink_limit_before_anything_starts(
    tmp_path: Path,
) -> None:
    out = tmp_path / "r"
    line = refused("run", SITL, "--set", "swarm.uavs=256", "--out", str(out))
    assert line.startswith("--set: swarm.uavs: at most 255 UAVs")
    assert "MAVLink system id" in line and "got 256" in line
    assert not out.exists()  # no results folder, so no router log, no child log
    wide = tmp_path / "wide.yaml"
    wide.write_text(f"extends: {SITL}\nswarm:\n  uavs: 300\n")
    assert refused("run", str(wide), "--out", str(out)).startswith(f"{wide}: swarm.uavs: ")


@pytest.mark.parametrize("command", ["simulate", "grid", "run"])
def test_an_out_that_cannot_hold_results_is_refused_up_front(
    command: str, files: dict[str, Path]
) -> None:
    scenario = SITL if command == "run" else SMOKE
    extra = ["--schemes", "pipe", "--rates", "1"] if command == "grid" else []
    a_file = files["file"]
    for out, why in (
        (a_file, "exists and is not a folder"),
        (a_file / "sub", "cannot create the folder: Not a directory"),
        (Path("/proc/no-results-here"), "cannot create the folder"),
    ):
        line = refused(command, scenario, *extra, "--out", str(out))
        assert line.startswith(f"--out: {out}: {why}"), line
    assert a_file.read_text() == "not a folder\n"


@pytest.mark.parametrize("command", ["simulate", "grid", "run"])
def test_a_seed_out_of_range_is_refused(command: str, tmp_path: Path) -> None:
    scenario = SITL if command == "run" else SMOKE
    extra = ["--schemes", "pipe", "--rates", "1"] if command == "grid" else []
    line = refused(command, scenario, *extra, "--seed", "-1", "--out", str(tmp_path / "r"))
    assert line.startswith("--seed: expected an integer in [0, ")
    assert not (tmp_path / "r").exists()


def test_gcs_run_refuses_a_base_port_without_room_for_every_vehicle(tmp_path: Path) -> None:
    line = refused("run", SITL, "--base-port", "65533", "--out", str(tmp_path / "r"))
    assert (
        line == "--base-port: expected a port in [1024, 65531] (5 vehicle ports from it), got 65533"
    )
    line = refused("run", SITL, "--speedup", "nan", "--out", str(tmp_path / "r"))
    assert line.startswith("--speedup: expected a positive number")


def test_each_command_s_help_lists_its_exit_codes() -> None:
    for command in ("simulate", "grid", "run"):
        out = subprocess.run(
            [*GCS, command, "--help"], capture_output=True, text=True, timeout=60, check=False
        )
        assert out.returncode == 0
        text = out.stdout
        assert "exit status" in text, command
        for code, status in (("0", "ok"), ("1", "failed"), ("2", "refused"), ("3", "degraded")):
            assert f"  {code}    {status}" in text, (command, code)
        assert "130  partial" in text, command


def test_grid_refuses_a_bad_rate_in_one_line(tmp_path: Path) -> None:
    line = refused("grid", SMOKE, "--schemes", "pipe", "--rates", "1,nan", "--out", str(tmp_path))
    assert line == "--rates: 'nan' is not a finite number"


def test_gcs_run_refuses_a_zenoh_endpoint_it_cannot_listen_on(tmp_path: Path) -> None:
    out = tmp_path / "r"
    assert refused("run", SITL, "--zenoh", "garbage", "--out", str(out)) == (
        "--zenoh: expected an endpoint like tcp/127.0.0.1:7447, got 'garbage'"
    )
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        line = refused("run", SITL, "--zenoh", f"tcp/127.0.0.1:{port}", "--out", str(out))
    assert line.startswith(f"--zenoh: cannot listen on 127.0.0.1:{port}: ")
    assert not out.exists()


def test_gcs_run_refuses_key_files_others_may_read_or_that_hold_no_key(tmp_path: Path) -> None:
    out = tmp_path / "r"
    readable = tmp_path / "run.key"
    readable.write_text("ab" * 32 + "\n")
    readable.chmod(0o644)
    for option in ("--key-file", "--signing-key-file"):
        line = refused("run", SITL, option, str(readable), "--out", str(out))
        assert line.startswith(f"{option}: key file {readable}: mode 0644")
    short = tmp_path / "short.key"
    short.write_text("ab" * 16 + "\n")
    short.chmod(0o600)
    assert refused("run", SITL, "--key-file", str(short), "--out", str(out)).startswith(
        f"--key-file: key file {short}: "
    )
    assert not out.exists()
