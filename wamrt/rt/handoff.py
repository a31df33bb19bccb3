"""Thread hand-offs between the real-time loop and everything else.

- ``DropOldestQueue``: telemetry out of the loop; bounded, the loop never blocks, the oldest item is
  dropped (and counted) when the consumer falls behind.
"""

from __future__ import annotations

import collections
import threading
from typing import Generic, TypeVar

T = TypeVar("T")


class DropOldestQueue(Generic[T]):
    def __init__(self, maxlen: int) -> None:
        self._dq: collections.deque[T] = collections.deque(maxlen=maxlen)
        self.dropped = 0
        self._event = threading.Event()

    def put(self, item: T) -> None:
        if len(self._dq) == self._dq.maxlen:
            self.dropped += 1
        self._dq.append(item)
        self._event.set()

    def get_all(self, timeout: float) -> list[T]:
        """Everything queued, waiting up to ``timeout`` s for the first item."""
        if not self._dq:
            self._event.wait(timeout)
        self._event.clear()
        out = []
        while True:
            try:
                out.append(self._dq.popleft())
            except IndexError:
                return out
