"""The run key: one secret per run, from which every credential of the run is derived.

``gcs run`` makes a fresh one (:meth:`RunKey.generate`) and writes it to a mode-0600 file
in a private directory only its children are told about (by path: the key itself never
appears on a command line). A real aircraft reads it from a key file the operator put
there (``uav-agent --key-file``); :func:`read_key_file` refuses a file that group or
others may read. The file holds the key as 64 hexadecimal digits and a newline.

Derived with HMAC-SHA256 under the run key, one label each, so that no two uses share a
key: the MAC key of the mesh and the run control (:attr:`RunKey.mac_key`) and the Zenoh
router's user password (:attr:`RunKey.zenoh_password`).

The MAVLink 2 signing key between an agent and its autopilot is a separate secret in the
same file format (:func:`read_signing_key_file`): ``gcs run`` writes it beside the run key.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import secrets
import stat
from pathlib import Path

KEY_SIZE = 32
ZENOH_USER = "swarm"
"""The one Zenoh user of a run (the password is what only key holders can compute)."""
_MAC_LABEL = b"uav-swarm/mac/v1"
_ZENOH_LABEL = b"uav-swarm/zenoh-usrpwd/v1"


class KeyFileError(ValueError):
    """A key file that cannot be used: missing, readable by others, or not a key."""


class RunKey:
    """A run's secret (32 bytes); its repr never shows it."""

    __slots__ = ("_secret",)

    def __init__(self, secret: bytes) -> None:
        if len(secret) != KEY_SIZE:
            raise ValueError(f"a run key is {KEY_SIZE} bytes, got {len(secret)}")
        self._secret = bytes(secret)

    @classmethod
    def generate(cls) -> RunKey:
        """A fresh key from the operating system's CSPRNG."""
        return cls(secrets.token_bytes(KEY_SIZE))

    @classmethod
    def from_hex(cls, text: str) -> RunKey:
        try:
            secret = bytes.fromhex(text.strip())
        except ValueError:
            raise ValueError(f"expected {2 * KEY_SIZE} hexadecimal digits") from None
        if len(secret) != KEY_SIZE:
            raise ValueError(f"expected {2 * KEY_SIZE} hexadecimal digits, got {2 * len(secret)}")
        return cls(secret)

    def hex(self) -> str:
        return self._secret.hex()

    def _derive(self, label: bytes) -> bytes:
        return hmac.digest(self._secret, label, hashlib.sha256)

    @property
    def mac_key(self) -> bytes:
        """The key of every envelope's and run-control message's tag."""
        return self._derive(_MAC_LABEL)

    @property
    def zenoh_password(self) -> str:
        """The Zenoh router's password for :data:`ZENOH_USER` (hex, 32 digits)."""
        return self._derive(_ZENOH_LABEL)[:16].hex()

    def __eq__(self, other: object) -> bool:
        return isinstance(other, RunKey) and hmac.compare_digest(self._secret, other._secret)

    def __hash__(self) -> int:
        return hash(self.mac_key)

    def __repr__(self) -> str:
        return "RunKey(<hidden>)"


def _write_private(path: Path, text: str) -> None:
    """Write ``text`` to a new file readable by its owner only (never a moment wider)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600)
    with os.fdopen(fd, "w", encoding="ascii") as f:
        f.write(text)


def write_key_file(path: Path, key: RunKey) -> None:
    """A new mode-0600 key file at ``path`` (an existing file is an error, not replaced)."""
    _write_private(path, key.hex() + "\n")


def write_zenoh_dictionary(path: Path, key: RunKey) -> None:
    """The router's user-password dictionary (``transport.auth.usrpwd.dictionary_file``),
    mode 0600: the run's one user and its derived password."""
    _write_private(path, f"{ZENOH_USER}:{key.zenoh_password}\n")


def read_key_file(path: Path) -> RunKey:
    """The key in ``path``; :class:`KeyFileError` (one line) if it is missing, readable by
    group or others, or not 64 hexadecimal digits."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW)
    except OSError as err:
        raise KeyFileError(f"key file {path}: {err.strerror}") from None
    with os.fdopen(fd, "r", encoding="ascii", errors="replace") as f:
        mode = os.fstat(f.fileno()).st_mode
        if not stat.S_ISREG(mode):
            raise KeyFileError(f"key file {path}: not a regular file")
        if mode & 0o077:
            raise KeyFileError(
                f"key file {path}: mode {stat.S_IMODE(mode):04o} lets group or others read "
                f"it; refused (chmod 600 {path})"
            )
        text = f.read(4 * KEY_SIZE)
    try:
        return RunKey.from_hex(text)
    except ValueError as err:
        raise KeyFileError(f"key file {path}: {err}") from None


def write_signing_key_file(path: Path, key: bytes) -> None:
    """A new mode-0600 file holding a MAVLink 2 signing key (32 bytes) as 64 hex digits,
    the format :func:`read_signing_key_file` and ``fw-sim --signing-key-file`` read."""
    if len(key) != KEY_SIZE:
        raise ValueError(f"signing key must be {KEY_SIZE} bytes, got {len(key)}")
    _write_private(path, key.hex() + "\n")


def read_signing_key_file(path: Path) -> bytes:
    """The MAVLink 2 signing key in ``path``, with the run key file's checks (mode 0600, a
    regular file, 64 hexadecimal digits): a key on a command line is visible to every
    process on the host (``/proc/PID/cmdline``), a key in such a file is not."""
    return bytes.fromhex(read_key_file(path).hex())
