"""The message authentication code of every mesh envelope and run-control message."""

from __future__ import annotations

import hashlib
import hmac

TAG_SIZE = 16
"""Bytes of the HMAC-SHA256 tag kept (128 bits: a forger's odds per try are 2**-128)."""


class Mac:
    """HMAC-SHA256 under one key, truncated to :data:`TAG_SIZE` bytes.

    The keyed state is computed once and copied per message (about half the cost of
    ``hmac.digest`` on small messages, which is what the mesh carries).
    """

    __slots__ = ("_base",)

    def __init__(self, key: bytes) -> None:
        if len(key) < 16:
            raise ValueError(f"MAC key of {len(key)} bytes: at least 16 are needed")
        self._base = hmac.new(key, digestmod=hashlib.sha256)

    def tag(self, *parts: bytes) -> bytes:
        """The tag of the concatenation of ``parts``."""
        h = self._base.copy()
        for part in parts:
            h.update(part)
        return h.digest()[:TAG_SIZE]

    def verify(self, tag: bytes, *parts: bytes) -> bool:
        """Whether ``tag`` is the tag of ``parts`` (in constant time)."""
        return hmac.compare_digest(self.tag(*parts), tag)

    def __repr__(self) -> str:
        return "Mac(<key hidden>)"
