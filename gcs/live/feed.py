"""The bounded queue between a run and the live page's server.

The run (the producer) must never wait for the page: :meth:`FrameQueue.put` never blocks,
and when the queue is full the oldest item goes, counted in :attr:`FrameQueue.dropped`.
The server thread (the consumer) takes everything queued with :meth:`FrameQueue.take_all`.
"""

from __future__ import annotations

import threading
from collections import deque
from typing import Generic, TypeVar

__all__ = ["FrameQueue"]

T = TypeVar("T")


class FrameQueue(Generic[T]):
    """A thread-safe, bounded, drop-oldest queue; ``maxlen`` items at most."""

    def __init__(self, maxlen: int = 256) -> None:
        if maxlen < 1:
            raise ValueError(f"maxlen must be >= 1, got {maxlen}")
        self._items: deque[T] = deque()
        self._maxlen = maxlen
        self._lock = threading.Lock()
        self.dropped = 0
        """Items dropped because the consumer did not keep up."""
        self.put_count = 0

    def put(self, item: T) -> None:
        """Queue ``item``; never blocks (a full queue loses its oldest item)."""
        with self._lock:
            if len(self._items) >= self._maxlen:
                self._items.popleft()
                self.dropped += 1
            self._items.append(item)
            self.put_count += 1

    def take_all(self) -> list[T]:
        """Everything queued, oldest first (empty if nothing is)."""
        with self._lock:
            items = list(self._items)
            self._items.clear()
        return items

    def __len__(self) -> int:
        with self._lock:
            return len(self._items)
