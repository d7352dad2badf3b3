"""Typed publishers, subscribers and queryables over Zenoh, with the project's QoS.

QoS (issue 4): maps, paths and status are reliable with ``CongestionControl.BLOCK`` (never
dropped under load); odometry, scans and commands are ``DROP`` + express in real time
(``LATEST``) and ``BLOCK`` + express in lockstep (``LOCKSTEP``: every sample is awaited), and
subscribers keep only the latest value (a ``LatestSlot``, the callback equivalent of ``RingChannel(1)``).
"Latched" keys (``agv/map``, ``agv/<robot>/plan``) reach late joiners two ways: a
zenoh-ext AdvancedPublisher caches the last sample for AdvancedSubscribers, and a queryable
``<key>/latest`` answers any plain client's ``get``.

Every decoder runs at the boundary: an invalid sample is counted and logged through
``Rejections`` and dropped; the handler only ever sees valid messages.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

import msgspec
import zenoh
import zenoh.ext as zx

from messages.codec import MessageError, decode, decode_sample, encode, encoding_for
from messages.keys import Keys

from .rejections import Rejections
from .slots import LatestSlot

T = TypeVar("T", bound=msgspec.Struct)
log = logging.getLogger("agv_nav.pubsub")

__all__ = [
    "QoS",
    "RELIABLE",
    "LATEST",
    "BEST_EFFORT",
    "LOCKSTEP",
    "TypedPublisher",
    "declare_publisher",
    "subscribe",
    "subscribe_latest",
    "LatchedPublisher",
    "declare_latched_publisher",
    "subscribe_latched",
    "get_latest",
    "declare_service",
    "query",
]


@dataclass(frozen=True)
class QoS:
    congestion_control: Any
    priority: Any
    express: bool


RELIABLE = QoS(zenoh.CongestionControl.BLOCK, zenoh.Priority.DATA, False)  # maps, paths, status, goals
LATEST = QoS(zenoh.CongestionControl.DROP, zenoh.Priority.REAL_TIME, True)  # odom, scan, cmd_vel
BEST_EFFORT = QoS(zenoh.CongestionControl.DROP, zenoh.Priority.DATA_LOW, False)  # debug
# odom, scan and cmd_vel in lockstep: one sample in flight per robot and step, and every one is
# awaited, so a dropped sample would stall the clock (a loaded router drops DROP samples). Not
# express: a simulator step puts a burst (every robot's scan and odometry) that Zenoh then
# batches into few writes; express put each on its own (about 4x the CPU per put here, and
# 10 lockstep robots ran 2.2-2.5x real time with it against 2.6-2.9x without)
LOCKSTEP = QoS(zenoh.CongestionControl.BLOCK, zenoh.Priority.REAL_TIME, False)


class TypedPublisher(Generic[T]):
    """A Zenoh publisher of one message type: ``put(msg)`` encodes and tags the encoding."""

    def __init__(self, session: zenoh.Session, key: str, cls: type[T], qos: QoS = RELIABLE) -> None:
        self.key = key
        self.cls = cls
        self._pub = session.declare_publisher(
            key,
            encoding=encoding_for(cls),
            congestion_control=qos.congestion_control,
            priority=qos.priority,
            express=qos.express,
        )

    def put(self, msg: T) -> None:
        if not isinstance(msg, self.cls):
            raise TypeError(f"{self.key} carries {self.cls.__name__}, got {type(msg).__name__}")
        self._pub.put(encode(msg))

    def has_subscribers(self) -> bool:
        """True when at least one subscriber matches this key (zenoh matching status)."""
        return bool(self._pub.matching_status.matching)

    def wait_for_subscribers(self, timeout: float, stop: threading.Event | None = None) -> bool:
        """Poll ``has_subscribers`` for up to ``timeout`` [s]: a one-shot put is lost without one."""
        deadline = time.monotonic() + timeout
        while not self.has_subscribers():
            if time.monotonic() >= deadline or (stop is not None and stop.is_set()):
                return False
            time.sleep(0.02)
        return True

    def undeclare(self) -> None:
        self._pub.undeclare()


def declare_publisher(
    session: zenoh.Session, key: str, cls: type[T], qos: QoS = RELIABLE
) -> TypedPublisher[T]:
    return TypedPublisher(session, key, cls, qos)


def _checked_callback(
    cls: type[T], on_msg: Callable[[T], None], rejections: Rejections, keys: Keys | None
) -> Callable[[Any], None]:
    """Decode, check the robot id of the key against the message's, then call ``on_msg``."""

    def callback(sample: Any) -> None:
        try:
            msg = decode_sample(sample, cls)
            if keys is not None:
                key = str(sample.key_expr)
                robot = keys.robot_of(key)
                rid = getattr(msg, "robot_id", None)
                if robot is not None and rid is not None and rid != robot:
                    raise MessageError(
                        "robot_mismatch",
                        f"robot_id {rid!r} does not match the key's {robot!r}",
                        cls.__name__,
                        key,
                    )
        except MessageError as err:
            rejections.reject_error(err)
            return
        try:
            on_msg(msg)
        except Exception as exc:  # a handler bug must not kill the subscription
            # WARNING with the traceback, rate-limited per kind by Rejections
            rejections.reject("handler_error", exc, str(sample.key_expr), traceback=True)

    return callback


def subscribe(
    session: zenoh.Session,
    key: str,
    cls: type[T],
    on_msg: Callable[[T], None],
    rejections: Rejections,
    *,
    keys: Keys | None = None,
    direct: bool = False,
) -> Any:
    """Subscribe with a Python callback; ``on_msg`` gets only valid messages.

    With ``keys``, a per-robot key whose message names another robot is rejected
    (``robot_mismatch``). ``on_msg`` runs on the subscriber's own thread: keep it short.
    ``direct=True`` runs it on Zenoh's receiving thread instead (``Callback(indirect=False)``),
    saving a thread wake-up per sample, for handlers that only store the message and never
    block: while it runs, nothing else arrives on that session.
    """
    cb = _checked_callback(cls, on_msg, rejections, keys)
    if direct:
        return session.declare_subscriber(key, zenoh.handlers.Callback(cb, indirect=False))
    return session.declare_subscriber(key, cb)


def subscribe_latest(
    session: zenoh.Session,
    key: str,
    cls: type[T],
    rejections: Rejections,
    *,
    keys: Keys | None = None,
    slot: LatestSlot[T] | None = None,
    direct: bool = False,
) -> tuple[Any, LatestSlot[T]]:
    """Subscribe keeping only the newest valid message in a ``LatestSlot`` (odometry, commands).

    ``direct``: see ``subscribe`` (a ``put`` into the slot never blocks).
    """
    slot = slot if slot is not None else LatestSlot()
    sub = subscribe(session, key, cls, slot.put, rejections, keys=keys, direct=direct)
    return sub, slot


class LatchedPublisher(Generic[T]):
    """Reliable, blocking publisher whose last message reaches late joiners (see module doc)."""

    def __init__(self, session: zenoh.Session, key: str, cls: type[T]) -> None:
        self.key = key
        self.cls = cls
        self._lock = threading.Lock()
        self._last: bytes | None = None
        self._pub = zx.declare_advanced_publisher(
            session,
            key,
            encoding=encoding_for(cls),
            congestion_control=zenoh.CongestionControl.BLOCK,
            priority=zenoh.Priority.DATA,
            cache=zx.CacheConfig(max_samples=1),
            publisher_detection=True,
            sample_miss_detection=zx.MissDetectionConfig(heartbeat=0.5),
        )
        self._queryable = session.declare_queryable(Keys.latest(key), self._answer, complete=True)

    def _answer(self, query: zenoh.Query) -> None:
        with self._lock:
            last = self._last
        if last is not None:
            query.reply(Keys.latest(self.key), last, encoding=encoding_for(self.cls))

    def put(self, msg: T) -> None:
        if not isinstance(msg, self.cls):
            raise TypeError(f"{self.key} carries {self.cls.__name__}, got {type(msg).__name__}")
        payload = encode(msg)
        with self._lock:
            self._last = payload
        self._pub.put(payload)

    @property
    def last(self) -> T | None:
        with self._lock:
            return None if self._last is None else decode(self._last, self.cls)

    def undeclare(self) -> None:
        self._queryable.undeclare()
        self._pub.undeclare()


def declare_latched_publisher(session: zenoh.Session, key: str, cls: type[T]) -> LatchedPublisher[T]:
    """Publisher for ``agv/map`` and ``agv/<robot>/plan``: late subscribers get the last message."""
    return LatchedPublisher(session, key, cls)


def subscribe_latched(
    session: zenoh.Session,
    key: str,
    cls: type[T],
    on_msg: Callable[[T], None],
    rejections: Rejections,
    *,
    keys: Keys | None = None,
) -> Any:
    """Subscribe to a latched key: ``on_msg`` also gets the message published before we joined.

    Works whichever side starts first (late publishers are detected) and after restarts.
    """
    return zx.declare_advanced_subscriber(
        session,
        key,
        _checked_callback(cls, on_msg, rejections, keys),
        history=zx.HistoryConfig(detect_late_publishers=True, max_samples=1),
        recovery=zx.RecoveryConfig(heartbeat=True),
        subscriber_detection=True,
    )


def get_latest(
    session: zenoh.Session,
    key: str,
    cls: type[T],
    *,
    timeout: float = 1.0,
    rejections: Rejections | None = None,
) -> T | None:
    """One-shot read of a latched key through its ``<key>/latest`` queryable (None if nobody answers)."""
    for reply in session.get(Keys.latest(key), timeout=timeout):
        if reply.ok is None:
            continue
        try:
            return decode_sample(reply.ok, cls)
        except MessageError as err:
            if rejections is not None:
                rejections.reject_error(err)
    return None


def declare_service(
    session: zenoh.Session,
    key: str,
    req_cls: type[T],
    handle: Callable[[T], msgspec.Struct],
    rejections: Rejections,
    on_error: Callable[[str, str], msgspec.Struct],
) -> Any:
    """A queryable answering every query with a reply message, never with silence.

    ``handle(request)`` returns the reply. A request that does not decode is counted, and
    answered with ``on_error("bad_request", reason)``; an exception in ``handle`` with
    ``on_error("internal", reason)``. Replies carry their type's encoding.
    """

    def answer(query: zenoh.Query) -> None:
        qkey = str(query.key_expr)
        try:
            if query.payload is None:
                raise MessageError("truncated", "query has no payload", req_cls.__name__, qkey)
            request = decode_sample(query, req_cls)
        except MessageError as err:
            rejections.reject_error(err)
            reply = on_error("bad_request", err.reason)
        else:
            try:
                reply = handle(request)
            except Exception as exc:  # the requester must get an answer, not a timeout
                # WARNING with the traceback, rate-limited per kind by Rejections
                rejections.reject("handler_error", exc, qkey, traceback=True)
                reply = on_error("internal", f"{type(exc).__name__}: {exc}")
        query.reply(key, encode(reply), encoding=encoding_for(type(reply)))

    return session.declare_queryable(key, answer, complete=True)


def query(
    session: zenoh.Session, key: str, request: msgspec.Struct, reply_cls: type[T], *, timeout: float = 2.0
) -> T | None:
    """Send ``request`` to a queryable and decode the first reply.

    Returns None when no queryable matches (the service is down). A timeout or a reply that
    does not decode raises ``MessageError``.
    """
    replies = list(
        session.get(key, payload=encode(request), encoding=encoding_for(type(request)), timeout=timeout)
    )
    for reply in replies:
        if reply.ok is not None:
            return decode_sample(reply.ok, reply_cls)
        err = reply.err.payload.to_string() if reply.err is not None else "error"
        raise MessageError("timeout" if "Timeout" in err else "error_reply", err, reply_cls.__name__, key)
    return None
