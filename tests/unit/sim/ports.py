"""Loopback ports for the recorder's server tests."""

from __future__ import annotations

import socket
import time


def free_port() -> int:
    """A port nobody listens on now (the OS's choice)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_port_free(port: int, timeout: float = 20.0) -> None:
    """Return once ``port`` can be bound again (a closed server has shut down: it does so on its
    own thread, which under load takes a moment); raise ``OSError`` after ``timeout`` [s].
    SO_REUSEADDR: closed connections in TIME_WAIT do not count, a listener does."""
    deadline = time.monotonic() + timeout
    while True:
        with socket.socket() as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind(("127.0.0.1", port))
                return
            except OSError:
                if time.monotonic() > deadline:
                    raise
        time.sleep(0.1)
