"""What numba's on-disk cache holds, and a watch on the compilations a block of code triggers.

Every kernel is ``numba.njit(cache=True)``: the first process that calls one compiles it (from
a fraction of a second to tens of seconds on a loaded 2-core machine) and saves it; later
processes load it in milliseconds. A fresh clone has no cache, so its first run compiles.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

__all__ = ["CompileWatch", "kernels_cached"]


def kernels_cached(*kernels: Any) -> bool:
    """True when numba's cache holds a valid (fresh) compilation of every kernel given.

    Reads the cache index the way numba does before it loads a kernel (a missing index, another
    numba version or an edited source file all count as not cached). ``None`` entries are
    skipped; a dispatcher of an unknown layout counts as cached, which keeps a caller's old
    behaviour (load, or compile, at warm-up).
    """
    for k in kernels:
        if k is None:
            continue
        index = getattr(getattr(k, "_cache", None), "_cache_file", None)
        load = getattr(index, "_load_index", None)
        if load is None:
            continue
        try:
            if not load():
                return False
        except Exception:  # an unreadable index: numba will recompile, so will we
            return False
    return True


class CompileWatch:
    """Counts the numba compilations (cache misses) made while it is open, on any thread.

    ``on_first`` is called once, at the first compilation, with the name of the kernel.
    ``with CompileWatch() as w: ...; w.count, w.seconds``.
    """

    def __init__(self, on_first: Callable[[str], None] | None = None) -> None:
        self.count = 0
        self.seconds = 0.0
        self._on_first = on_first
        self._depth = 0
        self._t0 = 0.0
        self._cm: Any = None

    def _start(self, name: str) -> None:
        self.count += 1
        if self._depth == 0:
            self._t0 = time.perf_counter()
        self._depth += 1
        if self.count == 1 and self._on_first is not None:
            self._on_first(name)

    def _end(self) -> None:
        self._depth = max(0, self._depth - 1)
        if self._depth == 0:
            self.seconds += time.perf_counter() - self._t0

    def __enter__(self) -> CompileWatch:
        from numba.core import event

        watch = self

        class _Listener(event.Listener):
            def on_start(self, ev: Any) -> None:
                d = ev.data.get("dispatcher") if isinstance(ev.data, dict) else None
                watch._start(getattr(getattr(d, "py_func", None), "__qualname__", "?"))

            def on_end(self, ev: Any) -> None:
                watch._end()

        self._cm = event.install_listener("numba:compile", _Listener())
        self._cm.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self._cm.__exit__(*exc)
