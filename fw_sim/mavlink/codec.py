"""The MAVLink 2 codec objects of one vehicle: pymavlink's generated class, used without I/O.

pymavlink's ``MAVLink`` packs (``msg.pack(mav)``) and parses (``parse_buffer``) with no file
attached; the endpoint owns one packer (its sequence numbers and signing state) and one parser per
peer, so that datagrams from different ground stations never mix in one parse buffer.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

# 10-microsecond units between the Unix epoch and 1 January 2015, the MAVLink signing epoch.
SIGNING_EPOCH_UNIX = 1420070400


def new_mavlink(sysid: int, compid: int, key: bytes | None = None) -> Any:
    """A pymavlink codec object that never raises on bad input (it yields BAD_DATA instead)."""
    mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.robust_parsing = True
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = 0
    return mav


def signing_key(text: str | None = None, *, file: str | Path | None = None) -> bytes | None:
    """The 32-byte secret key from a hex string, a passphrase, or a file holding either.

    A 64-character hex string is the key itself; anything else is a passphrase hashed with
    SHA-256, which is how MAVProxy's ``signing setup`` turns a passphrase into a key.
    """
    if file is not None:
        try:
            text = Path(file).read_text(encoding="utf-8").strip()
        except OSError as exc:
            raise ValueError(f"signing key file {file}: {exc.strerror}") from exc
    if text is None:
        return None
    if not text:
        raise ValueError("signing key is empty")
    if len(text) == 64:
        try:
            return bytes.fromhex(text)
        except ValueError:
            pass
    return hashlib.sha256(text.encode("utf-8")).digest()
