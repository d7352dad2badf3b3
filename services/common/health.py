"""Liveliness: each service holds a token ``agv/health/<service>``; monitors track who is up.

A token disappears when its session closes or its process dies (the TCP link drops: about
2 ms on loopback after SIGKILL). The monitor follows one ``history=True`` liveliness
subscriber and never mixes it with ``liveliness().get()`` on the same session, which
STACK_NOTES 1.6 measured to be flaky.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterable
from typing import Any

import zenoh

from messages.keys import Keys

__all__ = ["declare_health_token", "HealthMonitor", "alive_services"]


def declare_health_token(session: zenoh.Session, keys: Keys, service: str) -> Any:
    """Declare ``<prefix>/health/<service>``; it lives until undeclared or the session closes."""
    return session.liveliness().declare_token(keys.health(service))


class HealthMonitor:
    """The set of services whose health token is up, kept current by a liveliness subscriber."""

    def __init__(self, session: zenoh.Session, keys: Keys) -> None:
        self._prefix = f"{keys.prefix}/health/"
        self._cond = threading.Condition()
        self._alive: set[str] = set()
        self._sub = session.liveliness().declare_subscriber(keys.health("**"), self._on_change, history=True)

    def _on_change(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr)[len(self._prefix) :]
        with self._cond:
            if sample.kind == zenoh.SampleKind.PUT:
                self._alive.add(name)
            else:
                self._alive.discard(name)
            self._cond.notify_all()

    def alive(self) -> set[str]:
        with self._cond:
            return set(self._alive)

    def is_alive(self, service: str) -> bool:
        with self._cond:
            return service in self._alive

    def wait_for(
        self, services: Iterable[str], timeout: float | None = None, stop: threading.Event | None = None
    ) -> bool:
        """Block until every named service is up; False on timeout or when ``stop`` is set."""
        wanted = set(services)
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            while not wanted <= self._alive:
                if stop is not None and stop.is_set():
                    return False
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return False
                self._cond.wait(0.05 if remaining is None else min(0.05, remaining))
            return True

    def wait_gone(self, service: str, timeout: float | None = None) -> bool:
        """Block until ``service`` is down; False on timeout."""
        with self._cond:
            return self._cond.wait_for(lambda: service not in self._alive, timeout)

    def undeclare(self) -> None:
        self._sub.undeclare()


def alive_services(session: zenoh.Session, keys: Keys, timeout: float = 1.0) -> set[str]:
    """One-shot liveliness query (use on a session without a liveliness subscriber)."""
    prefix = f"{keys.prefix}/health/"
    return {
        str(r.ok.key_expr)[len(prefix) :]
        for r in session.liveliness().get(keys.health("**"), timeout=timeout)
        if r.ok is not None
    }
