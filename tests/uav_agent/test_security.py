"""The run key, the MAC, the replay windows, the seal of run-control messages and the key
file's permission check (``uav_agent.security``, ``docs/security.md``)."""

from __future__ import annotations

import contextlib
import logging
import os
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from uav_agent.adapters.mesh_envelope import Envelope
from uav_agent.security import (
    KeyFileError,
    Mac,
    Rejections,
    ReplayWindow,
    RunKey,
    StrictCounter,
    auth_rejected,
    read_key_file,
    write_key_file,
)
from uav_agent.security.keys import (
    read_signing_key_file,
    write_signing_key_file,
    write_zenoh_dictionary,
)
from uav_agent.sitl.holdback import Holdback
from uav_agent.sitl.protocol import (
    SEAL_SIZE,
    Ack,
    Phase,
    PhaseKind,
    SyncAuthError,
    SyncError,
    seal,
    unseal,
)

REPO = Path(__file__).parents[2]
KEY = RunKey(bytes(range(32)))
MAC = Mac(KEY.mac_key)
DOC = (REPO / "docs" / "sitl.md").read_text()


def _flat(text: str) -> str:
    return "".join(text.split())


# --- the MAC and the key ---------------------------------------------------------------------


def test_mac_is_hmac_sha256_truncated_to_16_bytes() -> None:
    # RFC 4231, test case 1.
    mac = Mac(bytes([0x0B]) * 20)
    assert mac.tag(b"Hi There").hex() == "b0344c61d8db38535ca8afceaf0bf12b"
    assert mac.tag(b"Hi ", b"There") == mac.tag(b"Hi There")
    assert mac.verify(bytes.fromhex("b0344c61d8db38535ca8afceaf0bf12b"), b"Hi There")
    assert not mac.verify(bytes(16), b"Hi There")
    with pytest.raises(ValueError, match="at least 16"):
        Mac(b"short")


def test_mac_tags_each_message_from_a_fresh_copy_of_the_keyed_state() -> None:
    import hashlib
    import hmac

    key = bytes(range(32))
    mac = Mac(key)
    messages = [b"", b"a" * 120, b"b" * 1000, b"a" * 120]
    tags = [mac.tag(m) for m in messages]  # one after another: nothing carries over
    assert tags == [hmac.new(key, m, hashlib.sha256).digest()[:16] for m in messages]
    assert tags[1] == tags[3]
    # The pure-Python wrapper, where OpenSSL's state is not there to copy, tags the same.
    wrapped = Mac(key)
    wrapped._base = hmac.new(key, digestmod=hashlib.sha256)
    assert [wrapped.tag(m) for m in messages] == tags


def test_run_key_derives_distinct_secrets_and_hides_them() -> None:
    assert KEY.mac_key.hex() == "bb432af31b17259122e54c667d6eb0d30614ebd2797ebd213ba1a746c578c6ee"
    assert KEY.zenoh_password == "7215cc70f33ea00b61529942ac7c58e3"
    assert KEY.mac_key[:16].hex() != KEY.zenoh_password
    assert KEY.hex() not in repr(KEY) and "hidden" in repr(KEY)
    assert RunKey.generate() != RunKey.generate()
    assert RunKey.from_hex(KEY.hex()) == KEY
    with pytest.raises(ValueError, match="64 hexadecimal digits"):
        RunKey.from_hex("abcd")


# --- the key file ----------------------------------------------------------------------------


def test_key_file_round_trip_is_mode_0600(tmp_path: Path) -> None:
    path = tmp_path / "run.key"
    write_key_file(path, KEY)
    assert path.stat().st_mode & 0o777 == 0o600
    assert read_key_file(path) == KEY
    with pytest.raises(FileExistsError):
        write_key_file(path, KEY)  # never replaced


@pytest.mark.parametrize("mode", [0o640, 0o604, 0o644, 0o660])
def test_a_key_file_others_may_read_is_refused_in_one_line(tmp_path: Path, mode: int) -> None:
    path = tmp_path / "run.key"
    write_key_file(path, KEY)
    os.chmod(path, mode)
    with pytest.raises(KeyFileError) as info:
        read_key_file(path)
    message = str(info.value)
    assert "\n" not in message and str(path) in message and f"{mode:04o}" in message
    assert "chmod 600" in message


@pytest.mark.parametrize(
    ("content", "match"), [("xyz\n", "hexadecimal"), ("ab" * 16 + "\n", "got 32"), ("", "got 0")]
)
def test_a_key_file_without_a_key_is_refused(tmp_path: Path, content: str, match: str) -> None:
    path = tmp_path / "run.key"
    fd = os.open(path, os.O_WRONLY | os.O_CREAT, 0o600)
    os.write(fd, content.encode())
    os.close(fd)
    with pytest.raises(KeyFileError, match=match):
        read_key_file(path)


def test_a_missing_key_file_or_a_symlink_is_refused(tmp_path: Path) -> None:
    with pytest.raises(KeyFileError, match="No such file"):
        read_key_file(tmp_path / "none")
    real = tmp_path / "real.key"
    write_key_file(real, KEY)
    (tmp_path / "link.key").symlink_to(real)
    with pytest.raises(KeyFileError):
        read_key_file(tmp_path / "link.key")


def test_the_zenoh_dictionary_is_private(tmp_path: Path) -> None:
    path = tmp_path / "users"
    write_zenoh_dictionary(path, KEY)
    assert path.stat().st_mode & 0o777 == 0o600
    assert path.read_text() == f"swarm:{KEY.zenoh_password}\n"


def _uav_agent_refusal(*args: str) -> str:
    """``uav-agent ARGS`` (an autopilot nobody answers on): its one line of refusal."""
    done = subprocess.run(
        [sys.executable, "-m", "uav_agent.cli", "--sysid", "1",
         "--mavlink", "udpout:127.0.0.1:9", "--scenario", "scenarios/smoke.yaml", *args],
        capture_output=True, text=True, timeout=60, cwd=REPO, check=False,
    )  # fmt: skip
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    return lines[0]


def test_uav_agent_refuses_a_readable_key_file_with_one_line(tmp_path: Path) -> None:
    path = tmp_path / "run.key"
    write_key_file(path, KEY)
    os.chmod(path, 0o644)
    line = _uav_agent_refusal("--key-file", str(path))
    assert str(path) in line and "0644" in line


def test_the_signing_key_file_round_trips_and_has_the_key_file_s_checks(tmp_path: Path) -> None:
    path = tmp_path / "mavlink.key"
    write_signing_key_file(path, bytes(range(32)))
    assert path.stat().st_mode & 0o777 == 0o600
    assert read_signing_key_file(path) == bytes(range(32))
    os.chmod(path, 0o644)
    with pytest.raises(KeyFileError, match="chmod 600"):
        read_signing_key_file(path)
    with pytest.raises(ValueError, match="32 bytes"):
        write_signing_key_file(tmp_path / "short.key", bytes(16))


def test_uav_agent_refuses_a_readable_signing_key_file_with_one_line(tmp_path: Path) -> None:
    key_file = tmp_path / "run.key"
    write_key_file(key_file, KEY)
    signing = tmp_path / "mavlink.key"
    write_signing_key_file(signing, bytes(32))
    os.chmod(signing, 0o640)
    line = _uav_agent_refusal("--key-file", str(key_file), "--signing-key-file", str(signing))
    assert str(signing) in line and "0640" in line


def test_the_new_key_command_writes_a_private_key(tmp_path: Path) -> None:
    path = tmp_path / "aircraft.key"
    done = subprocess.run(
        [sys.executable, "-m", "uav_agent.security", "new-key", str(path)],
        capture_output=True,
        timeout=60,
        cwd=REPO,
        check=False,
    )
    assert done.returncode == 0
    assert path.stat().st_mode & 0o777 == 0o600
    assert read_key_file(path) != KEY


# --- replay windows --------------------------------------------------------------------------


def test_replay_window_in_order_and_duplicates() -> None:
    w = ReplayWindow(64)
    assert all(w.accept(c) for c in range(100))
    assert w.highest == 99
    assert not w.accept(99) and not w.accept(50)
    assert w.fresh(100) and not w.fresh(99)


def test_replay_window_takes_reordered_counters_once_within_the_window() -> None:
    w = ReplayWindow(64)
    for c in (10, 5, 12, 11, 6):
        assert w.accept(c)
    for c in (10, 5, 12, 11, 6):
        assert not w.accept(c)
    assert w.accept(7) and w.accept(0)  # unseen, within 64 of 12
    assert w.highest == 12


def test_replay_window_refuses_what_is_older_than_the_window() -> None:
    w = ReplayWindow(64)
    assert w.accept(1000)
    assert not w.fresh(1000 - 64) and not w.accept(936)
    assert w.accept(937)  # the oldest still inside
    assert w.accept(5000)  # a jump past the window forgets the old bits
    assert not w.accept(4936) and w.accept(4937) and not w.accept(1000)


def test_a_refused_counter_leaves_the_window_as_it_was() -> None:
    w = ReplayWindow(8)
    w.accept(20)
    before = (w.highest, w.fresh(19), w.fresh(13))
    assert not w.accept(20) and not w.accept(3)
    assert (w.highest, w.fresh(19), w.fresh(13)) == before


@given(st.lists(st.integers(0, 300), max_size=200), st.integers(1, 70))
def test_replay_window_matches_a_set_model(counters: list[int], size: int) -> None:
    w = ReplayWindow(size)
    seen: set[int] = set()
    highest = -1
    for c in counters:
        expected = c not in seen and c > highest - size
        assert w.accept(c) == expected
        if expected:
            seen.add(c)
            highest = max(highest, c)


def test_strict_counter_takes_only_increasing_counters() -> None:
    s = StrictCounter()
    assert s.accept(0) and s.accept(5)
    assert not s.accept(5) and not s.accept(4)
    assert s.accept(2**64 - 1) and not s.accept(2**64 - 1)


def test_rejections_count_and_log_at_powers_of_ten(caplog: pytest.LogCaptureFixture) -> None:
    counters: Counter[str] = Counter()
    rejections = Rejections(counters, logging.getLogger("test.auth"), "node 1 mesh")
    with caplog.at_level(logging.WARNING, logger="test.auth"):
        for _ in range(150):
            rejections.reject("bad_mac", "x")
        rejections.reject("replay", "y")
    assert counters == {"auth_bad_mac": 150, "auth_replay": 1}
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 4  # bad_mac at 1, 10, 100; replay at 1
    assert all("\n" not in line and line.startswith("node 1 mesh") for line in lines)


def test_auth_rejected_sums_every_receiver_s_counts() -> None:
    counters = {
        "mesh_auth_bad_mac": 3,
        "sync_auth_replay": 2,
        "bs_mesh_auth_unknown_sender": 1,
        "process_auth_late": 4,
        "mesh_own": 100,
        "sync_acks_bad": 7,
    }
    assert auth_rejected(counters) == 10


# --- the seal of run-control messages --------------------------------------------------------

PHASE = Phase(7, 1.5, PhaseKind.SERVE, {3: 12.5, 1: 4.0}, {0: 10, 3: 2}, (1, 3))
ACK = Ack(4, 9, 2, 30, True, (2, 0), 100, True, 55, (7,), True)


def test_sealed_vectors_are_pinned_in_the_docs() -> None:
    from uav_agent.core.agent import Role

    sealed_phase = seal(PHASE.encode(), 0, 41, MAC)
    ack = Ack(4, 9, 2, 30, True, (2, 0), 100, True, 55, (7,), True, Role.RELAY)
    sealed_ack = seal(ack.encode(), 4, 9, MAC)
    ready = seal(Ack(4, 0).encode(), 4, 0, MAC)
    for data in (sealed_phase, sealed_ack, ready):
        assert data.hex() in _flat(DOC)
    assert sealed_phase.hex().endswith("00000000000000000029349cc1516234ee3b71d3ec95bd50d693")
    assert unseal(sealed_phase, MAC) == (PHASE.encode(), 0, 41)
    assert Phase.decode(unseal(sealed_phase, MAC)[0]) == PHASE
    assert Ack.decode(unseal(sealed_ack, MAC)[0]) == ack
    assert KEY.mac_key.hex() in _flat(DOC)


def test_a_tampered_or_short_seal_raises_sync_auth_error() -> None:
    data = seal(ACK.encode(), 4, 9, MAC)
    assert len(data) == len(ACK.encode()) + SEAL_SIZE == len(ACK.encode()) + 26
    for index in (0, 5, len(data) - 27, len(data) - 20, len(data) - 1):
        raw = bytearray(data)
        raw[index] ^= 0x40
        with pytest.raises(SyncAuthError) as info:
            unseal(bytes(raw), MAC)
        assert info.value.reason == "bad_mac"
    with pytest.raises(SyncAuthError) as info:
        unseal(data[:25], MAC)
    assert info.value.reason == "truncated"
    with pytest.raises(SyncAuthError):
        unseal(data, Mac(RunKey(bytes(32)).mac_key))
    with pytest.raises(SyncError, match=r"seal\.counter"):
        seal(b"", 0, 2**64, MAC)


@given(st.binary(max_size=120))
def test_unsealing_garbage_raises_only_sync_auth_error(data: bytes) -> None:
    with contextlib.suppress(SyncAuthError):
        unseal(data, MAC)
        raise AssertionError("garbage verified")


@given(st.binary(max_size=100), st.integers(0, 0xFFFF), st.integers(0, 2**64 - 1))
def test_seal_round_trip(body: bytes, sender: int, counter: int) -> None:
    assert unseal(seal(body, sender, counter, MAC), MAC) == (body, sender, counter)


# --- the lockstep late-frame floor -----------------------------------------------------------


def _env(sender: int, seq: int) -> Envelope:
    return Envelope(sender, None, 0, 0, 0, seq, b"")


def test_holdback_drops_a_frame_played_back_after_its_phase() -> None:
    h = Holdback()
    # Phase 1: node 5 had sent 3 frames; frames 0..2 arrived, 3 is early (held).
    out = h.release({5: 3}, [_env(5, 0), _env(5, 1), _env(5, 2), _env(5, 3)])
    assert [e.seq for e in out] == [0, 1, 2] and h.held == 1
    # Phase 2: a copy of frame 1 turns up (never legitimately possible), and frame 4.
    out = h.release({5: 5}, [_env(5, 1), _env(5, 4)])
    assert [e.seq for e in out] == [3, 4]
    assert h.late == 1
    # A skipped phase's marks do not raise the floor: only a drain proves arrival.
    h.note({5: 9})
    out = h.release({5: 9}, [_env(5, 6), _env(5, 8)])
    assert [e.seq for e in out] == [6, 8] and h.late == 1
