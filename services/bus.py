"""An in-memory bus: the transport of the in-process runner (``services/runner.py``).

The same cores that the Zenoh nodes run (``PlannerCore``, ``DWACore``, ``SimCore``) meet here
on the same key expressions, with synchronous delivery: ``publish`` hands the message to
every matching subscriber, in subscription order, before it returns, and ``query`` calls the
one queryable and returns its answer. Every message makes a msgpack round trip through the
wire codec on the way, so a core receives exactly what Zenoh would deliver (the same types,
the same floats) and a message the codec refuses fails here as it would on the wire.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

from messages.codec import decode, encode

__all__ = ["InMemoryBus", "key_matches"]

T = TypeVar("T")


def key_matches(expr: str, key: str) -> bool:
    """Zenoh's matching for the forms the project uses: ``*`` is one chunk, ``**`` any number."""
    e, k = expr.split("/"), key.split("/")

    def match(i: int, j: int) -> bool:
        if i == len(e):
            return j == len(k)
        if e[i] == "**":
            return any(match(i + 1, jj) for jj in range(j, len(k) + 1))
        if j == len(k):
            return False
        return (e[i] == "*" or e[i] == k[j]) and match(i + 1, j + 1)

    return match(0, 0)


class InMemoryBus:
    """Synchronous publish/subscribe and query/reply between cores in one process."""

    def __init__(self, round_trip: bool = True) -> None:
        self.round_trip = round_trip
        self._subs: list[tuple[str, type, Callable[[Any], None]]] = []
        self._services: dict[str, tuple[type, Callable[[Any], Any], type]] = {}
        self._latched: dict[str, Any] = {}
        self._routes: dict[str, list[tuple[type, Callable[[Any], None]]]] = {}  # key -> matching subs
        self.published = 0

    def _wire(self, msg: Any, cls: type[T]) -> T:
        return decode(encode(msg), cls) if self.round_trip else msg

    def subscribe(self, expr: str, cls: type[T], handler: Callable[[T], None], latched: bool = False) -> None:
        """Deliver messages on keys matching ``expr``; ``latched``: also the newest one already sent."""
        self._subs.append((expr, cls, handler))
        self._routes.clear()
        if latched:
            for key, msg in list(self._latched.items()):
                if key_matches(expr, key):
                    handler(self._wire(msg, cls))

    def publish(self, key: str, msg: Any, latched: bool = False) -> None:
        """Send ``msg`` on ``key`` to every matching subscriber, now (``latched``: kept for late ones)."""
        self.published += 1
        if latched:
            self._latched[key] = msg
        route = self._routes.get(key)
        if route is None:
            route = self._routes[key] = [(c, h) for e, c, h in self._subs if key_matches(e, key)]
        for cls, handler in route:
            handler(self._wire(msg, cls))

    def publisher(self, key: str, latched: bool = False) -> Callable[[Any], None]:
        """A ``put`` for one key."""
        return lambda msg: self.publish(key, msg, latched)

    def serve(self, key: str, req_cls: type, handler: Callable[[Any], Any], reply_cls: type) -> None:
        """Declare the queryable of ``key``."""
        self._services[key] = (req_cls, handler, reply_cls)

    def query(self, key: str, request: Any) -> Any:
        """Ask the queryable of ``key``; its reply, or None when nobody serves the key."""
        svc = self._services.get(key)
        if svc is None:
            return None
        req_cls, handler, reply_cls = svc
        return self._wire(handler(self._wire(request, req_cls)), reply_cls)
