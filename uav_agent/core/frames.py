"""Reading mesh frames: the one place a core turns received bytes into a packet.

Decoding is memoised on the frame's bytes: a broadcast reaches many nodes of the in-process
engine as the very same bytes, and a decoded Hello is an immutable value, so sharing it
changes nothing but the cost.
"""

from __future__ import annotations

import logging
from collections import Counter
from functools import lru_cache

from uav_agent.mesh.hello import Hello
from uav_agent.mesh.packet_types import PacketType, WireFormatError, peek_type

log = logging.getLogger(__name__)


@lru_cache(maxsize=512)
def _decode_hello(data: bytes) -> Hello:
    return Hello.decode(data)


def read_hello(data: bytes, counters: Counter[str], who: str) -> Hello | None:
    """The Hello in ``data``, or None (counted: ignored types, malformed frames)."""
    try:
        if peek_type(data) != PacketType.HELLO:
            counters["frames_ignored"] += 1
            return None
        return _decode_hello(bytes(data))
    except WireFormatError as exc:
        counters["frames_malformed"] += 1
        log.debug("%s: dropped a malformed frame: %s", who, exc)
        return None
