"""``python -m uav_agent.security``: make a run key file, or host an authenticated router.

``new-key PATH`` writes a fresh run key to a new mode-0600 file (for aircraft that fly
outside ``gcs run``: copy it to each one, as privately). ``router ENDPOINT PATH`` hosts a
Zenoh router on ``ENDPOINT`` that admits only the holders of the key in ``PATH``, until
Ctrl-C.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from uav_agent.security.keys import (
    KeyFileError,
    RunKey,
    read_key_file,
    write_key_file,
    write_zenoh_dictionary,
)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m uav_agent.security", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    new = sub.add_parser("new-key", help="write a fresh run key to a new mode-0600 file")
    new.add_argument("path", type=Path)
    router = sub.add_parser("router", help="host a Zenoh router for the key's holders only")
    router.add_argument("endpoint", help="listen endpoint, e.g. tcp/127.0.0.1:7447")
    router.add_argument("path", type=Path, help="the run key file")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, stream=sys.stderr)
    if args.command == "new-key":
        try:
            write_key_file(args.path, RunKey.generate())
        except OSError as err:
            print(f"new-key: {args.path}: {err.strerror}", file=sys.stderr)
            return 2
        return 0
    try:
        key = read_key_file(args.path)
    except KeyFileError as err:
        print(f"router: {err}", file=sys.stderr)
        return 2
    # Imported here: making a key needs no Zenoh.
    from uav_agent.adapters.zenoh_mesh import close_session, open_router

    with tempfile.TemporaryDirectory(prefix="zenoh-auth-") as private:
        dictionary = Path(private) / "users"
        write_zenoh_dictionary(dictionary, key)
        session = open_router(args.endpoint, dictionary_file=dictionary)
        signal.signal(signal.SIGTERM, _interrupt)  # stopped like Ctrl-C: close, clean up
        try:
            while True:
                time.sleep(3600)
        except KeyboardInterrupt:
            return 0
        finally:
            close_session(session)


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


if __name__ == "__main__":
    sys.exit(main())
