"""``agv-nav warm-up``: compile the numba kernels of a mission once, in one process, with progress.

Every kernel is ``numba.njit(cache=True)``: the first process to call it compiles it and saves
it to numba's cache, later ones load it in milliseconds. A fresh clone has no cache, so its
first run compiles; without this step the planner and the simulator (which plans the route to
place its obstacles) compiled the same key-point kernels side by side, on a 2-core machine
for about a minute, silently. ``agv-nav demo`` runs this step first and starts the services
once it is done, so that they only load kernels; readiness limits then count no compiling.

Each step runs the same code the services run at start-up (their warm-ups, a simulator step,
a small plan), so it compiles exactly the signatures they will look up. A step that compiles
prints ``compiling kernels, first run only: k/N <step>`` when it starts compiling; on a warm
cache nothing is printed at all.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TextIO

__all__ = ["PROGRESS", "WarmUp", "add_arguments", "main", "precompile", "precompile_parallel", "steps"]

PROGRESS = "compiling kernels, first run only"

Step = tuple[str, Callable[[], None]]


def _simulator() -> None:
    """A simulator step and a scan on paper25: the world's distance and the range sensor's kernels."""
    from services.global_planner import load_map
    from sim.params import SimParams
    from sim.simulator import Simulator
    from sim.world import World

    # two robots: each one's scan meets the other's disc (the disc cast's kernel)
    robots = {"agv1": (1.5, 1.5, 0.0), "agv2": (1.5, 3.5, 0.0)}
    sim = Simulator(World(load_map("paper25"), []), SimParams(), robots=robots, seed=0)
    sim.step({"agv1": (0.1, 0.0), "agv2": (0.0, 0.0)})
    sim.scan("agv1")


def _dwa() -> None:
    import services.local_dwa

    services.local_dwa.warm_up()


def _improved(*parts: str) -> Callable[[], None]:
    def run() -> None:
        from services.global_planner.improved import warm_up

        warm_up(parts)

    return run


@contextlib.contextmanager
def _planner_kernels_as_python() -> Iterator[None]:
    """For a moment, the global planner's kernels run as the plain Python they are written in:
    every numba dispatcher in the ``services.global_planner`` and ``services.core`` modules is
    swapped for the
    function it wraps (and put back after). A graph of the warm-up's 4 x 5 grid builds so in
    about 20 ms without compiling the build kernels, which another process is compiling."""
    from numba.core.dispatcher import Dispatcher

    swapped = []
    for name, mod in list(sys.modules.items()):
        if mod is None or not name.startswith(("services.global_planner", "services.core")):
            continue
        for attr, obj in list(vars(mod).items()):
            if isinstance(obj, Dispatcher):
                setattr(mod, attr, obj.py_func)
                swapped.append((mod, attr, obj))
    try:
        yield
    finally:
        for mod, attr, obj in swapped:
            setattr(mod, attr, obj)


def _search_on_python_graphs() -> None:
    """The key-point search's kernels compiled on graphs built as plain Python (see above), so
    that they compile beside the graph build instead of after it."""
    from services.global_planner import improved

    with _planner_kernels_as_python():
        improved._WARM = True  # these graphs run no warm-up of their own
        try:
            grid = improved._WARM_GRID
            graphs = [improved.KeyPointGraph(grid.copy(), m, landmarks=0) for m in improved.MODES]
        finally:
            improved._WARM = False
    for g in graphs:
        improved.warm_search(g)


def _plan(algorithm: str) -> Callable[[], None]:
    """A small plan with the planner service's defaults (the route the simulator plans, too)."""

    def run() -> None:
        import numpy as np

        from services.core.grid import Grid
        from services.global_planner import GlobalPlanner

        blocked = np.zeros((10, 10), dtype=bool)
        blocked[3:6, 4] = True
        GlobalPlanner(Grid(blocked), algorithm=algorithm, robot_radius=0.3).plan_from((1.5, 1.5), (8.5, 8.5))

    return run


_SIM = "simulator: world and range sensor"
_DWA = "DWA: controller"
_GRAPH = "planner: key-point graph"
_SEARCH = "planner: key-point search"


def steps(planner: str = "improved", updates: bool = False, landmarks: bool = False) -> list[Step]:
    """The warm-up steps of a mission with ``planner``; ``updates``: the planner's map updates
    (missions with obstacles unknown to the planner); ``landmarks``: the bounds of large maps."""
    out: list[Step] = [(_SIM, _simulator), (_DWA, _dwa)]
    if planner == "improved":
        out += [(_GRAPH, _improved("build")), (_SEARCH, _improved("search"))]
        if updates:
            out.append(("planner: map updates", _improved("update")))
        if landmarks:
            out.append(("planner: landmarks", _improved("landmarks")))
    out.append((f"planner: {planner} paths", _plan(planner)))
    return out


@dataclass
class WarmUp:
    """What a warm-up did: compilations (numba cache misses) and the seconds spent on them."""

    compiled: int = 0
    compile_s: float = 0.0
    total_s: float = 0.0


class _Progress:
    """``compiling kernels, first run only: k/N <step>``, once per step, from any thread."""

    def __init__(self, n: int, out: TextIO) -> None:
        self.n, self.out = n, out
        self.seen: list[str] = []
        self.lock = threading.Lock()

    def announce(self, label: str) -> None:
        """The step starts compiling: its line, numbered after the steps seen so far."""
        with self.lock:
            if label in self.seen:
                return
            self.seen.append(label)
            self.out.write(f"{PROGRESS}: {len(self.seen)}/{self.n} {label}\n")
            self.out.flush()

    def done(self, label: str) -> None:
        """The step ran; if it compiled nothing (cached), it is counted without a line."""
        with self.lock:
            if label not in self.seen:
                self.seen.append(label)


def _run(
    todo: list[Step], progress: _Progress, res: WarmUp, on_compile: Callable[[], None] | None = None
) -> None:
    from services.core.jitcache import CompileWatch

    def first(label: str) -> None:
        progress.announce(label)
        if on_compile is not None:
            on_compile()

    for label, fn in todo:
        with CompileWatch(on_first=lambda _kernel, label=label: first(label)) as w:
            fn()
        progress.done(label)
        res.compiled += w.count
        res.compile_s += w.seconds


def _close(res: WarmUp, t0: float, out: TextIO) -> WarmUp:
    res.total_s = time.perf_counter() - t0
    if res.compiled:
        out.write(
            f"kernels compiled in {res.total_s:.1f} s ({res.compiled} compilations); "
            "later runs load them from numba's cache\n"
        )
        out.flush()
    return res


def precompile(todo: list[Step], out: TextIO = sys.stderr) -> WarmUp:
    """Run the steps; print the progress line of each step that compiles, and a closing line."""
    res, t0 = WarmUp(), time.perf_counter()
    _run(todo, _Progress(len(todo), out), res)
    return _close(res, t0, out)


_CLOSING = re.compile(r"^kernels compiled in [0-9.]+ s \((\d+) compilations\)")


def precompile_parallel(
    planner: str = "improved", updates: bool = False, landmarks: bool = False, out: TextIO = sys.stderr
) -> WarmUp:
    """``precompile(steps(...))`` on two cores: a child process compiles the simulator's, the
    DWA's and (improved planner) the key-point search's kernels while this one compiles the
    planner's first step (the key-point graph, or the whole plan), then this process runs every
    step, which loads what the child saved and compiles whatever it did not (nothing, unless the
    child failed). numba compiles one kernel at a time per process, so one process leaves a
    core idle. The child starts at the first compilation: on a warm cache there is none.
    Measured on a clean cache, 2 shared cores (load 5-6): 66-77 s against 102-115 s in one
    process, for 10 % more CPU (kernels both sides call compile in both)."""
    todo = steps(planner, updates, landmarks)
    res, t0 = WarmUp(), time.perf_counter()
    progress = _Progress(len(todo), out)
    child: list[subprocess.Popen] = []  # started at the first compilation: none on a warm cache
    relays: list[threading.Thread] = []
    child_compiled = [0]

    def relay(p: subprocess.Popen) -> None:
        assert p.stdout is not None
        for raw in p.stdout:
            line = raw.decode(errors="replace").rstrip("\n")
            closing = _CLOSING.match(line)
            if line.startswith(f"{PROGRESS}: "):
                progress.announce(line[len(PROGRESS) + 2 :].split(" ", 1)[-1])  # "k/N <step>"
            elif closing:
                child_compiled[0] = int(closing.group(1))
            elif line:
                out.write(f"warm-up helper: {line}\n")
                out.flush()

    def start_child() -> None:
        if child:
            return
        p = subprocess.Popen(
            [sys.executable, "-m", "services.cli", "warm-up", "--planner", planner, "--child"],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            env=dict(os.environ, PYTHONUNBUFFERED="1"),
            start_new_session=True,
        )
        child.append(p)
        relays.append(threading.Thread(target=relay, args=(p,), name="warm-up-relay", daemon=True))
        relays[0].start()

    try:
        first = [s for s in todo if s[0] == (_GRAPH if planner == "improved" else todo[-1][0])]
        _run(first, progress, res, on_compile=start_child)
        if child:
            code = child[0].wait()
            relays[0].join(5.0)  # its last lines (the count of its compilations)
            if code != 0:
                out.write(f"warm-up helper failed (exit {code}): compiling its part here\n")
        _run([s for s in todo if s not in first], progress, res)
    finally:
        for p in child:
            if p.poll() is None:
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.killpg(p.pid, 9)
                p.wait()
            if p.stdout is not None:
                p.stdout.close()
    res.compiled += child_compiled[0]
    return _close(res, t0, out)


def _child_steps(planner: str) -> list[Step]:
    """The helper's part of ``precompile_parallel``."""
    todo = [(_SIM, _simulator), (_DWA, _dwa)]
    if planner == "improved":
        todo.append((_SEARCH, _search_on_python_graphs))
    return todo


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--planner",
        choices=("improved", "astar", "theta"),
        default="improved",
        help="global planner whose kernels to compile (default: improved)",
    )
    parser.add_argument(
        "--updates",
        action="store_true",
        help="also the planner's map-update kernels (missions with obstacles unknown to the planner)",
    )
    parser.add_argument(
        "--all", action="store_true", help="every kernel a service may use: map updates and landmarks too"
    )
    parser.add_argument(
        "--jobs",
        type=int,
        choices=(1, 2),
        default=2 if (os.cpu_count() or 1) > 1 else 1,
        help="processes that compile (default 2 where there are 2 cores)",
    )
    # the helper process of precompile_parallel
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)


def main(args: argparse.Namespace) -> int:
    if args.child:
        precompile(_child_steps(args.planner), sys.stdout)
        return 0
    updates, landmarks = args.updates or args.all, args.all
    if args.jobs > 1:
        precompile_parallel(args.planner, updates, landmarks)
    else:
        precompile(steps(args.planner, updates=updates, landmarks=landmarks))
    return 0
