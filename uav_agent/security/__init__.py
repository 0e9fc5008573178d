"""Authentication of the mesh and of the run-control channel (``docs/security.md``).

A run has one secret, its :class:`~uav_agent.security.keys.RunKey` (32 random bytes that
``gcs run`` makes, or a key file on a real aircraft). Every mesh envelope and every
run-control message carries a truncated HMAC-SHA256 tag (:class:`~uav_agent.security.mac.Mac`)
over its bytes, its sender's id and a per-sender counter; receivers keep a replay window per
sender (:mod:`uav_agent.security.replay`). The router admits only sessions that present the
user and password derived from the same key. Everything here is sans-IO except the key file.
"""

from uav_agent.security.keys import KeyFileError, RunKey, read_key_file, write_key_file
from uav_agent.security.mac import TAG_SIZE, Mac
from uav_agent.security.replay import (
    REJECT_REASONS,
    Rejections,
    ReplayWindow,
    StrictCounter,
    auth_rejected,
)

__all__ = [
    "REJECT_REASONS",
    "TAG_SIZE",
    "KeyFileError",
    "Mac",
    "Rejections",
    "ReplayWindow",
    "RunKey",
    "StrictCounter",
    "auth_rejected",
    "read_key_file",
    "write_key_file",
]
