"""Start a SITL child so that it dies with the ground station, whatever ends it.

``python -m gcs.sitl.shim PARENT_PID COMMAND [ARG ...]`` asks the kernel (Linux
``PR_SET_PDEATHSIG``) to send SIGTERM to this process when its parent dies, checks that the
parent is still ``PARENT_PID`` (it may have died already), then becomes ``COMMAND``: the
setting survives ``exec``. Elsewhere than Linux it only execs (the launcher's own shutdown
then stops its children). A ``preexec_fn`` could do the same without the extra exec, but is
unsafe in a parent that runs threads, as the ground station does (Zenoh's).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import os
import signal
import sys

PR_SET_PDEATHSIG = 1
PR_SET_NAME = 15


@functools.cache
def _libc() -> ctypes.CDLL:
    # Looked up once: find_library runs ldconfig, which a fork server's children need not.
    return ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)


def die_with_parent() -> bool:
    """Ask for SIGTERM on the parent's death; False where the kernel cannot."""
    if not sys.platform.startswith("linux"):
        return False
    return int(_libc().prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)) == 0


def set_name(name: str) -> bool:
    """Name this process (``/proc/PID/comm``, what ps and top show: at most 15 bytes);
    False where the kernel cannot."""
    if not sys.platform.startswith("linux"):
        return False
    return int(_libc().prctl(PR_SET_NAME, name.encode()[:15], 0, 0, 0)) == 0


def main(argv: list[str]) -> int:
    if len(argv) < 2 or not argv[0].isdigit():
        print("usage: python -m gcs.sitl.shim PARENT_PID COMMAND [ARG ...]", file=sys.stderr)
        return 2
    die_with_parent()
    if os.getppid() != int(argv[0]):
        return 1  # the launcher is gone already
    os.execvp(argv[1], argv[1:])
    return 1  # pragma: no cover - execvp does not return


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
