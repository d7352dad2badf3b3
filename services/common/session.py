"""Session lifecycle of a node: logging, signals, open with retry, health token, clean close.

```python
from services.common import Service, add_zenoh_arguments
def main(args):
    with Service("planner", args) as svc:          # waits for the router, SIGTERM-safe
        sub = subscribe(svc.session, svc.keys.map(), OccupancyGrid, on_map, svc.rejections)
        while svc.running:                          # False after SIGTERM / SIGINT
            svc.stop.wait(0.1)
    return 0
```
SIGTERM and SIGINT set ``svc.stop`` and raise ``SystemExit(0)`` in the main thread, so
``with`` blocks and ``finally`` clauses run and the process leaves within a second; the
session is always closed on the way out (without that, zenoh callback threads hang the
interpreter at exit, STACK_NOTES 1.8).
"""

from __future__ import annotations

import argparse
import gc
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from types import FrameType, TracebackType
from typing import Any

from messages.keys import Keys

from .config import ConfigError, ZenohSettings, build_config, settings_from_args
from .rejections import Rejections

log = logging.getLogger("agv_nav.session")

__all__ = [
    "Service",
    "open_session",
    "install_signal_handlers",
    "setup_logging",
    "SessionTimeout",
    "run_service",
    "settle_heap",
    "warm_up_in_background",
]


class SessionTimeout(SystemExit):
    """No router answered within ``--connect-timeout``.

    A ``SystemExit`` whose code is the readable message: uncaught, the command ends with that
    one line on stderr and exit status 1, no traceback.
    """

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message

    def __str__(self) -> str:
        return self.message


def setup_logging(service: str, level: int | str = logging.INFO) -> None:
    """One readable stderr format for our logs; zenoh's own logs at error level, no colours.

    Zenoh logs to stdout; ``NO_COLOR`` keeps ANSI codes out of anything that parses it.
    """
    os.environ.setdefault("NO_COLOR", "1")
    import zenoh

    zenoh.init_log_from_env_or("error")
    root = logging.getLogger("agv_nav")
    if not root.handlers:
        h = logging.StreamHandler(sys.stderr)
        h.setFormatter(
            logging.Formatter(f"%(asctime)s agv-nav {service} %(levelname)s %(message)s", "%H:%M:%S")
        )
        root.addHandler(h)
        root.setLevel(level)
        root.propagate = False


def install_signal_handlers(stop: threading.Event, *, raise_exit: bool = True) -> bool:
    """SIGTERM/SIGINT -> set ``stop`` (and raise ``SystemExit(0)`` once, when ``raise_exit``).

    Further signals while shutting down are ignored, except that a third one exits at once.
    Returns False (and installs nothing) outside the main thread.
    """
    if threading.current_thread() is not threading.main_thread():
        return False
    hits = [0]

    def handler(signum: int, frame: FrameType | None) -> None:
        hits[0] += 1
        stop.set()
        if hits[0] >= 3:
            os._exit(128 + signum)
        if hits[0] == 1 and raise_exit:
            raise SystemExit(0)

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)
    return True


def open_session(
    conf: Any, *, stop: threading.Event | None = None, timeout: float | None = None, what: str = "router"
) -> Any:
    """``zenoh.open`` retried until it connects, ``stop`` is set or ``timeout`` [s] passes.

    Each attempt is bounded (``connect/timeout_ms`` of ``build_config``), so signals are
    handled between attempts. The first failure is logged once.
    """
    import zenoh

    deadline = None if timeout is None else time.monotonic() + timeout
    logged = False
    while True:
        try:
            return zenoh.open(conf)
        except zenoh.ZError as exc:
            if not logged:
                log.warning("waiting for the %s: %s", what, str(exc).split(" at ", 1)[0])
                logged = True
            if deadline is not None and time.monotonic() >= deadline:
                reason = str(exc).split(" at ", 1)[0]
                raise SessionTimeout(f"no {what} answered within {timeout:g} s: {reason}") from exc
            if stop is not None and stop.wait(0.05):
                raise SystemExit(0) from None


_HEAP_SETTLED = False


def settle_heap(force: bool = False) -> None:
    """Collect once and move every object alive now (the imported libraries, compiled kernels,
    warm-up results: a few hundred thousand objects) out of the garbage collector's reach.

    Without it a full collection walks all of them: in a DWA process that was a pause of up
    to 190 ms (generation 2) and 6 ms (generation 1) in the middle of a control cycle, the
    tail of the odometry-to-command latency. With ``gc.freeze()`` the collections of the
    running service only see what it allocated since (at most about 2 ms measured). Once per
    process (later calls do nothing) unless ``force``: a warm-up that ran after it calls it again.
    """
    global _HEAP_SETTLED
    if _HEAP_SETTLED and not force:
        return
    _HEAP_SETTLED = True
    gc.collect()
    gc.freeze()


def _watched(name: str, fn: Callable[..., Any], *args: Any) -> None:
    """``fn(*args)``, saying so in the log when it compiles kernels (numba's cache lacks them:
    a fresh clone's first run; ``agv-nav warm-up`` compiles them up front, with progress)."""
    from services.core.jitcache import CompileWatch

    def first(kernel: str) -> None:
        log.info("%s: compiling kernels, first run only (numba's cache lacks %s)", name, kernel)

    t0 = time.monotonic()
    with CompileWatch(on_first=first) as w:
        fn(*args)
    if w.count:
        took = time.monotonic() - t0
        log.info("%s: %d kernel compilations in %.1f s, cached for the next runs", name, w.count, took)


def warm_up_in_background(name: str, fn: Callable[..., Any], *args: Any) -> threading.Thread:
    """Run a service's warm-up ``fn(*args)`` (compiled kernels loaded by one small run) on a
    thread while the session opens, then settle the heap again; returns the started thread,
    which the first real job joins. A failing warm-up is logged, never fatal: the real input
    will say what is wrong. The heap is then collected once, after the warm-up, not also when
    the service opens its session."""

    def run() -> None:
        try:
            _watched(name, fn, *args)
        except Exception as exc:  # once per process: no rate limit needed
            log.warning("%s failed (the service starts anyway): %s", name, exc, exc_info=True)
        settle_heap(force=True)

    global _HEAP_SETTLED
    _HEAP_SETTLED = True  # the warm-up settles it when done: Service need not collect before
    t = threading.Thread(target=run, name=name, daemon=True)
    t.start()
    return t


class Service:
    """Context manager owning a node's session, health token, stop event and rejection counters."""

    def __init__(
        self,
        name: str,
        args: argparse.Namespace | None = None,
        *,
        settings: ZenohSettings | None = None,
        health: bool = True,
        signals: bool = True,
        raise_exit: bool = True,
        log_level: int | str = logging.INFO,
    ) -> None:
        self.name = name
        self.settings = settings if settings is not None else settings_from_args(args or argparse.Namespace())
        self.keys = Keys(self.settings.prefix)
        self.stop = threading.Event()
        self.rejections = Rejections(name)
        self.session: Any = None
        self.token: Any = None
        self._stats: Any = None
        self._health = health
        self._signals = signals
        self._raise_exit = raise_exit
        self._log_level = log_level
        self.started = time.monotonic()

    @property
    def running(self) -> bool:
        return not self.stop.is_set()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until stopped (True) or ``timeout`` (False)."""
        return self.stop.wait(timeout)

    def __enter__(self) -> Service:
        setup_logging(self.name, self._log_level)
        settle_heap()
        if self._signals:
            install_signal_handlers(self.stop, raise_exit=self._raise_exit)
        try:
            conf = build_config(self.settings)
        except ConfigError as exc:
            raise SystemExit(f"agv-nav {self.name}: {exc}") from exc
        try:
            self.session = open_session(conf, stop=self.stop, timeout=self.settings.connect_timeout)
        except SessionTimeout as exc:
            raise SessionTimeout(f"agv-nav {self.name}: {exc.message}") from exc.__cause__
        try:
            if self._health:
                from .health import declare_health_token

                self._stats = self.session.declare_queryable(self.keys.stats(self.name), self._answer_stats)
                self.token = declare_health_token(self.session, self.keys, self.name)
        except BaseException:
            self.session.close()
            raise
        log.info("%s up (zid %s) in %.2f s", self.name, self.session.zid(), time.monotonic() - self.started)
        return self

    def stats(self) -> Any:
        """This service's ``ServiceStats`` (what ``agv/stats/<service>`` answers)."""
        from messages import ServiceStats

        counts = self.rejections.counts()
        return ServiceStats(
            stamp_ns=time.time_ns(),
            service=self.name,
            pid=os.getpid(),
            uptime_s=time.monotonic() - self.started,
            rejected=counts,
            rejected_total=sum(counts.values()),
            zid=str(self.session.zid()) if self.session is not None else "",
        )

    def _answer_stats(self, query: Any) -> None:
        from messages import encode, encoding_for

        stats = self.stats()
        query.reply(self.keys.stats(self.name), encode(stats), encoding=encoding_for(type(stats)))

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop.set()
        if self.session is not None:
            try:
                if self.token is not None:
                    self.token.undeclare()
            finally:
                self.session.close()
                self.session = None


def run_service(body: Callable[[argparse.Namespace], int], args: argparse.Namespace) -> int:
    """Run a service's ``body(args)``; once it has shut down cleanly, leave at once.

    SIGTERM and Ctrl-C raise ``SystemExit(0)`` (see ``install_signal_handlers``); by the time it
    gets here the session is closed (and a recording finalized). The interpreter's own teardown of
    the native libraries then takes about a second on a loaded machine, which would break
    "SIGTERM exits within a second": it is skipped. Failed start-ups (``SystemExit("...")``)
    still end the normal way, with their message.
    """
    try:
        code = body(args)
    except SystemExit as exc:
        if exc.code not in (None, 0):
            raise
        code = 0
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(int(code or 0))
