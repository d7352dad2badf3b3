"""Counting and rate-limited logging of rejected input (issue 5: bad input at the boundary).

Every subscriber and queryable of a service reports each dropped message here: it is
counted by kind (``messages.codec.KINDS`` plus node-level kinds such as ``unknown_robot``
or ``goal_out_of_bounds``) and logged as one readable line, at most once per ``interval``
per kind, with the number suppressed since the last line.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

from messages.codec import MessageError

__all__ = ["Rejections"]


class Rejections:
    """Per-service rejection counters with a rate-limited log line per kind."""

    def __init__(
        self,
        service: str,
        *,
        interval: float = 5.0,
        logger: logging.Logger | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.service = service
        self.interval = interval  # [s] between two log lines of one kind
        self.log = logger or logging.getLogger(f"agv_nav.{service}")
        self._clock = clock
        self._lock = threading.Lock()
        self._counts: dict[str, int] = {}
        self._last_log: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}

    def reject(
        self, kind: str, reason: str | BaseException, key: str = "", *, traceback: bool = False
    ) -> None:
        """Count one dropped message of ``kind``; log it unless this kind logged recently.

        ``reason`` may be an exception (a ``MessageError`` gives its own reason and key).
        ``traceback``: the line carries ``reason``'s traceback (a handler's bug, not bad input),
        rate-limited like the line itself so that a handler failing on every sample cannot flood.
        """
        exc_info = reason if traceback and isinstance(reason, BaseException) else None
        if isinstance(reason, MessageError):
            key = key or reason.key
            reason = f"{reason.type_name}: {reason.reason}" if reason.type_name else reason.reason
        elif isinstance(reason, BaseException):
            reason = f"{type(reason).__name__}: {reason}"
        now = self._clock()
        with self._lock:
            self._counts[kind] = self._counts.get(kind, 0) + 1
            last = self._last_log.get(kind)
            if last is not None and now - last < self.interval:
                self._suppressed[kind] = self._suppressed.get(kind, 0) + 1
                return
            suppressed = self._suppressed.pop(kind, 0)
            self._last_log[kind] = now
            total = self._counts[kind]
        where = f" on {key}" if key else ""
        more = f" (+{suppressed} more of this kind since the last report)" if suppressed else ""
        self.log.warning(
            "%s: rejected %s message%s: %s [%d so far]%s",
            self.service, kind, where, reason, total, more, exc_info=exc_info,
        )  # fmt: skip

    def reject_error(self, err: MessageError, key: str = "") -> None:
        """Count a ``MessageError`` under its kind."""
        self.reject(
            err.kind, f"{err.type_name}: {err.reason}" if err.type_name else err.reason, key or err.key
        )

    def counts(self) -> dict[str, int]:
        """A copy of the counters, kind -> count (what NavStatus.rejected carries)."""
        with self._lock:
            return dict(self._counts)

    @property
    def total(self) -> int:
        with self._lock:
            return sum(self._counts.values())
