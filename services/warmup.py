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
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TextIO

__all__ = ["PROGRESS", "WarmUp", "add_arguments", "main", "precompile", "steps"]

PROGRESS = "compiling kernels, first run only"

Step = tuple[str, Callable[[], None]]


def _simulator() -> None:
    """A simulator step and a scan on paper25: the world's distance and the range sensor's kernels."""
    from services.global_planner import load_map
    from sim.params import SimParams
    from sim.simulator import Simulator
    from sim.world import World

    sim = Simulator(World(load_map("paper25"), []), SimParams(), robots={"agv1": (1.5, 1.5, 0.0)}, seed=0)
    sim.step({"agv1": (0.1, 0.0)})
    sim.scan("agv1")


def _dwa() -> None:
    import services.local_dwa

    services.local_dwa.warm_up()


def _improved(*parts: str) -> Callable[[], None]:
    def run() -> None:
        from services.global_planner.improved import warm_up

        warm_up(parts)

    return run


def _plan(algorithm: str) -> Callable[[], None]:
    """A small plan with the planner service's defaults (the route the simulator plans, too)."""

    def run() -> None:
        import numpy as np

        from services.global_planner import GlobalPlanner
        from services.global_planner.grid import Grid

        blocked = np.zeros((10, 10), dtype=bool)
        blocked[3:6, 4] = True
        GlobalPlanner(Grid(blocked), algorithm=algorithm, robot_radius=0.3).plan_from((1.5, 1.5), (8.5, 8.5))

    return run


def steps(planner: str = "improved", updates: bool = False, landmarks: bool = False) -> list[Step]:
    """The warm-up steps of a mission with ``planner``; ``updates``: the planner's map updates
    (missions with obstacles unknown to the planner); ``landmarks``: the bounds of large maps."""
    out: list[Step] = [("simulator: world and range sensor", _simulator), ("DWA: controller", _dwa)]
    if planner == "improved":
        out += [
            ("planner: key-point graph", _improved("build")),
            ("planner: key-point search", _improved("search")),
        ]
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


def precompile(todo: list[Step], out: TextIO = sys.stderr) -> WarmUp:
    """Run the steps; print the progress line of each step that compiles, and a closing line."""
    from services.jitcache import CompileWatch

    res = WarmUp()
    t0 = time.perf_counter()
    n = len(todo)
    for k, (label, fn) in enumerate(todo, 1):

        def announce(_kernel: str, k: int = k, label: str = label) -> None:
            out.write(f"{PROGRESS}: {k}/{n} {label}\n")
            out.flush()

        with CompileWatch(on_first=announce) as w:
            fn()
        res.compiled += w.count
        res.compile_s += w.seconds
    res.total_s = time.perf_counter() - t0
    if res.compiled:
        out.write(
            f"kernels compiled in {res.total_s:.1f} s ({res.compiled} compilations); "
            "later runs load them from numba's cache\n"
        )
        out.flush()
    return res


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


def main(args: argparse.Namespace) -> int:
    precompile(steps(args.planner, updates=args.updates or args.all, landmarks=args.all))
    return 0
