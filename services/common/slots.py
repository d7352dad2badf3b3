"""A thread-safe latest-value slot: callbacks put, the node's loop reads or waits."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Generic, TypeVar

T = TypeVar("T")

__all__ = ["LatestSlot"]


class LatestSlot(Generic[T]):
    """Holds only the newest value (a depth-1 ring) and a version that counts every ``put``."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._value: T | None = None
        self._version = 0

    def put(self, value: T) -> None:
        with self._cond:
            self._value = value
            self._version += 1
            self._cond.notify_all()

    def get(self) -> T | None:
        """The newest value, or None before the first ``put``."""
        with self._cond:
            return self._value

    def get_versioned(self) -> tuple[T | None, int]:
        with self._cond:
            return self._value, self._version

    @property
    def version(self) -> int:
        with self._cond:
            return self._version

    def clear(self) -> None:
        with self._cond:
            self._value = None

    def wait_newer(self, version: int, timeout: float | None = None) -> tuple[T | None, int]:
        """Wait until a value newer than ``version`` arrives; returns ``(value, version)``.

        On timeout the current ``(value, version)`` is returned (the version unchanged).
        """
        with self._cond:
            self._cond.wait_for(lambda: self._version > version, timeout)
            return self._value, self._version

    def wait_for(
        self,
        predicate: Callable[[T], bool],
        timeout: float | None = None,
        stop: threading.Event | None = None,
    ) -> T | None:
        """Wait until the newest value satisfies ``predicate`` (e.g. ``lambda t: t.step == k``).

        Returns that value, or None on timeout or when ``stop`` is set (checked every 50 ms).
        """
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            while True:
                v = self._value
                if v is not None and predicate(v):
                    return v
                if stop is not None and stop.is_set():
                    return None
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return None
                step = 0.05 if stop is not None else remaining
                if remaining is not None and step is not None:
                    step = min(step, remaining)
                self._cond.wait(step)
