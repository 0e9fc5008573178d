"""The message authentication code of every mesh envelope and run-control message."""

from __future__ import annotations

import hashlib
import hmac
from typing import Any

TAG_SIZE = 16
"""Bytes of the HMAC-SHA256 tag kept (128 bits: a forger's odds per try are 2**-128)."""


class Mac:
    """HMAC-SHA256 under one key, truncated to :data:`TAG_SIZE` bytes.

    The keyed state is computed once and copied per message (about half the cost of
    ``hmac.digest`` on small messages, which is what the mesh carries). Where ``hmac`` is
    OpenSSL's (CPython's usual build), the copy is of OpenSSL's own state, without the
    pure-Python ``hmac.HMAC`` wrapper around it: 1.9 instead of 2.8 us per 120-byte tag.
    """

    __slots__ = ("_base",)

    def __init__(self, key: bytes) -> None:
        if len(key) < 16:
            raise ValueError(f"MAC key of {len(key)} bytes: at least 16 are needed")
        base = hmac.new(key, digestmod=hashlib.sha256)
        # The same HMAC either way; copy(), update() and digest() alike.
        self._base: Any = getattr(base, "_hmac", None) or base

    def tag(self, *parts: bytes) -> bytes:
        """The tag of the concatenation of ``parts``."""
        h = self._base.copy()
        for part in parts:
            h.update(part)
        tag: bytes = h.digest()[:TAG_SIZE]
        return tag

    def verify(self, tag: bytes, *parts: bytes) -> bool:
        """Whether ``tag`` is the tag of ``parts`` (in constant time)."""
        return hmac.compare_digest(self.tag(*parts), tag)

    def __repr__(self) -> str:
        return "Mac(<key hidden>)"
