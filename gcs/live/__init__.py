"""The live map and the replay viewer (``gcs view``, ``gcs simulate --live``).

* :mod:`gcs.live.replay`: the replay file (``replay.jsonl.gz``), its recorder and reader.
* :mod:`gcs.live.feed`: the bounded, drop-oldest queue from the engine to the server.
* :mod:`gcs.live.server`: the aiohttp server of the page (``gcs/live/static/``).
* :mod:`gcs.live.command`: what the command line calls.

See docs/live.md.
"""
