"""The fw-sim command line, run as a real subprocess."""

from __future__ import annotations

import socket
import subprocess
import sys

import pytest

from fw_sim.cli import build_parser, config_from_args
from fw_sim.gcs_client import GcsClient

FW_SIM = [sys.executable, "-m", "fw_sim.cli"]


def run(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*FW_SIM, *args], capture_output=True, text=True, timeout=timeout, check=False
    )


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_help_explains_how_to_connect() -> None:
    out = run("--help")
    assert out.returncode == 0
    for words in (
        "--count",
        "--base-port",
        "--home",
        "--speed",
        "--speedup",
        "udpout:",
        "--autopilot",
        "--signing-key",
        "--gcs",
    ):
        assert words in out.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--home", "91,0,0"], "latitude/longitude out of range"),
        (["--speed", "-3"], "must be positive"),
        (["--gcs", "nowhere"], "expected udp:HOST:PORT"),
        (["--airborne", "HOVER"], "unknown flight mode"),
        (["--count", "0"], "count must be in [1, 254]"),
    ],
)
def test_bad_arguments_get_one_clear_line(args: list[str], message: str) -> None:
    out = run(*args)
    assert out.returncode == 2
    assert message in out.stderr
    assert "Traceback" not in out.stderr


def test_port_in_use_is_reported() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        out = run("--base-port", str(port), "--duration", "1")
    assert out.returncode == 2
    assert f"127.0.0.1:{port}" in out.stderr and "already in use" in out.stderr


def test_serve_runs_for_its_duration_and_answers() -> None:
    port = free_port()
    proc = subprocess.Popen(
        [
            *FW_SIM,
            "--base-port",
            str(port),
            "--count",
            "2",
            "--speedup",
            "10",
            "--duration",
            "60",
            "--airborne",
            "LOITER",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        with GcsClient(f"udpout:127.0.0.1:{port + 10}") as gcs:
            hb = gcs.connect(timeout=60.0)  # a loaded machine may start Python slowly
            assert gcs.target_system == 2 and hb.base_mode & 128  # armed
        assert proc.wait(timeout=120) == 0
    finally:
        proc.kill()
        proc.wait()


def test_origin_and_home_place_the_vehicle_in_the_local_frame() -> None:
    args = build_parser().parse_args(["--origin", "47.0,8.0", "--home", "47.001,8.002,400"])
    config = config_from_args(args)
    east, north = config.home
    assert north == pytest.approx(111.3, abs=0.5)
    assert east == pytest.approx(151.8, abs=0.5)
    assert config.frame.origin_alt == 400.0


def test_signing_key_passphrase_and_hex() -> None:
    a = config_from_args(build_parser().parse_args(["--signing-key", "secret"]))
    b = config_from_args(build_parser().parse_args(["--signing-key", "ab" * 32]))
    assert a.signing_key is not None and len(a.signing_key) == 32
    assert b.signing_key == bytes.fromhex("ab" * 32)
