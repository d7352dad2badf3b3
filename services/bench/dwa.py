"""``agv-nav bench dwa``: DWA control-cycle time against a plain-loop baseline, same run.

States are recorded reproducibly by driving the controller on the bundled paper25 map with
seeded random obstacle cells (unknown to it, seen through a simple ray-cast range sensor),
keeping every few cycles: pose, velocities, dynamic window, path leg and the sensed points
remembered at that moment. Nothing is stored on disk. Each state is then evaluated by
``evaluate.evaluate`` (vectorised numpy + a numba clearance kernel) and by
``baseline.evaluate_loops`` (the same algorithm as textbook nested loops); both must choose
the same command. Prints medians and p95 of both and their ratio.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from typing import NamedTuple

import numpy as np

__all__ = ["add_arguments", "main", "record_states"]

START, GOAL = (1.5, 1.5), (23.5, 23.5)
# a key-point path on paper25 (start, turning points, goal) clear of its obstacles
PATH = np.array([[1.5, 1.5], [12.5, 2.5], [19.5, 7.5], [19.5, 15.5], [23.5, 19.5], [23.5, 23.5]])


class Recorded(NamedTuple):
    x: float
    y: float
    theta: float
    v: float
    w: float
    window: tuple
    leg: tuple
    points: np.ndarray  # (K, 2) sensed points remembered at that cycle


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--states", type=int, default=200, metavar="N",
                        help="recorded states (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the random obstacles (default: %(default)s)")
    parser.add_argument("--baseline-states", type=int, default=None, metavar="N",
                        help="time the slow baseline on the first N states only (default: all)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")


def sampled_scan(blocked: np.ndarray, x: float, y: float, beams: int = 180, rmax: float = 5.0) -> np.ndarray:
    """Hits of a sampled 2D range sensor on a 1 m grid (first sample inside a blocked cell)."""
    ang = np.linspace(-math.pi, math.pi, beams, endpoint=False)
    r = np.arange(0.02, rmax, 0.02)
    px = x + np.cos(ang)[:, None] * r
    py = y + np.sin(ang)[:, None] * r
    i, j = np.floor(px).astype(int), np.floor(py).astype(int)
    off = (i < 0) | (j < 0) | (i >= blocked.shape[1]) | (j >= blocked.shape[0])
    hit = off.copy()
    hit[~off] = blocked[j[~off], i[~off]]
    k = hit.argmax(axis=1)
    got = hit.any(axis=1) & ~off[np.arange(beams), k]
    return np.stack([px[got, k[got]], py[got, k[got]]], axis=1)


def _obstacles(blocked: np.ndarray, rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` free cells within 1.5 m of PATH, 2.5 m or more from start and goal."""
    free = np.argwhere(~blocked)[:, ::-1]
    c = free + 0.5
    d = np.full(len(c), np.inf)
    for a, b in zip(PATH[:-1], PATH[1:], strict=True):
        ab = b - a
        t = np.clip(((c - a) @ ab) / (ab @ ab), 0.0, 1.0)
        d = np.minimum(d, np.hypot(*(c - (a + t[:, None] * ab)).T))
    ok = (d < 1.5) & (np.hypot(*(c - START).T) > 2.5) & (np.hypot(*(c - GOAL).T) > 2.5)
    cand = free[ok]
    return cand[rng.choice(len(cand), size=min(n, len(cand)), replace=False)]


def record_states(n: int, seed: int = 0, every: int = 3) -> tuple[list[Recorded], list[float]]:
    """Drive on paper25 (seeded obstacles, replanning by A* on the known cells) and keep states.

    Returns the states and the wall time [ms] of every full ``DWAController.step`` of the drive.
    """
    from services.core.limits import ROBOT_RADIUS
    from services.core.motion import propagate
    from services.global_planner.astar import astar, compress_path
    from services.global_planner.errors import PlanningError
    from services.global_planner.maps import load_map
    from services.local_dwa import DWAController, RobotState

    grid = load_map("paper25")
    rng = np.random.default_rng(seed)
    states: list[Recorded] = []
    steps_ms: list[float] = []
    drive = 0
    while len(states) < n and drive < 50:
        world = grid.blocked.copy()
        cells = _obstacles(grid.blocked, rng, int(rng.integers(5, 21)))
        world[cells[:, 1], cells[:, 0]] = True
        known = grid.blocked.copy()
        ctrl = DWAController(grid, robot_radius=ROBOT_RADIUS)
        ctrl.set_path(PATH)
        x, y, th, v, w = START[0], START[1], math.atan2(PATH[1, 1] - 1.5, PATH[1, 0] - 1.5), 0.0, 0.0
        for k in range(1500):
            t0 = time.perf_counter()
            out = ctrl.step(RobotState(x, y, th, v, w), sampled_scan(world, x, y))
            steps_ms.append((time.perf_counter() - t0) * 1e3)
            ev = ctrl.last_eval
            if ev is not None and k % every == 0 and ctrl.sub is not None and len(states) < n:
                from services.local_dwa.window import dynamic_window
                win = dynamic_window(v, w, ctrl.p, ctrl.sub.speed_cap(x, y))
                states.append(Recorded(x, y, th, v, w, tuple(win), tuple(ctrl.sub.leg()),
                                       ctrl.obstacles.points.copy()))
            if out.state in ("reached", "failed") or len(states) >= n:
                break
            if len(out.obstacle_cells):
                known[out.obstacle_cells[:, 1], out.obstacle_cells[:, 0]] = True
            if out.replan:
                try:
                    path, _ = astar(known, (int(x), int(y)), (23, 23), "octile")
                    pts = compress_path(path + 0.5)
                    ctrl.set_path(np.vstack([[x, y], pts[1:-1], [GOAL]]))
                except PlanningError:
                    ctrl.fail("no_path")
            x, y, th = propagate(x, y, th, out.v, out.w, ctrl.p.dt)
            v, w = out.v, out.w
        drive += 1
    return states, steps_ms


def _pct(a: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(a), q)) if a else math.nan


def main(args: argparse.Namespace) -> int:
    from services.core.limits import ROBOT_RADIUS
    from services.global_planner.maps import load_map
    from services.local_dwa import DWAParams
    from services.local_dwa.baseline import evaluate_loops
    from services.local_dwa.critics import Leg
    from services.local_dwa.evaluate import evaluate
    from services.local_dwa.rollout import ObstacleModel, StaticField
    from services.local_dwa.window import Window

    if args.states < 1:
        print("agv-nav bench dwa: --states must be >= 1", file=sys.stderr)
        return 2
    p = DWAParams()
    print(f"recording {args.states} states on paper25 (seed {args.seed}) ...", file=sys.stderr)
    states, step_ms = record_states(args.states, args.seed)
    grid = load_map("paper25")
    static = StaticField(grid)
    fast_ms: list[float] = []
    base_ms: list[float] = []
    agree = 0
    n_base = len(states) if args.baseline_states is None else min(args.baseline_states, len(states))
    for k, s in enumerate(states):
        model = ObstacleModel(grid, p.sensed_spacing, static=static)
        model.add_points(s.points)
        win, leg = Window(*s.window), Leg(*s.leg)
        t0 = time.perf_counter()
        ev = evaluate(s.x, s.y, s.theta, s.v, s.w, win, leg, model, ROBOT_RADIUS, p)
        fast_ms.append((time.perf_counter() - t0) * 1e3)
        if k < n_base:
            t0 = time.perf_counter()
            bv, bw, bt = evaluate_loops(s.x, s.y, s.theta, s.v, s.w, win, leg, model, ROBOT_RADIUS, p)
            base_ms.append((time.perf_counter() - t0) * 1e3)
            if ev.best < 0:
                agree += int(bt == -math.inf)
            else:
                agree += int(abs(ev.v[ev.best] - bv) < 1e-9 and abs(ev.w[ev.best] - bw) < 1e-9)
    pts = [len(s.points) for s in states]
    res = {
        "date": time.strftime("%Y-%m-%d"),
        "states": len(states),
        "candidates_per_state": f"up to 55 (Table 2 resolutions), horizon {p.horizon:g} s = {p.steps} steps",
        "sensed_points_median": float(statistics.median(pts)),
        "sensed_points_max": int(max(pts)),
        "vectorised_median_ms": statistics.median(fast_ms),
        "vectorised_p95_ms": _pct(fast_ms, 95),
        "baseline_states": n_base,
        "baseline_median_ms": statistics.median(base_ms) if base_ms else math.nan,
        "baseline_p95_ms": _pct(base_ms, 95),
        "speedup_median": (statistics.median(base_ms) / statistics.median(fast_ms[:n_base]))
        if base_ms else math.nan,
        "same_command": f"{agree}/{n_base}",
        "controller_step_median_ms": statistics.median(step_ms),
        "controller_step_p95_ms": _pct(step_ms, 95),
    }
    if args.json:
        print(json.dumps(res))
        return 0
    print(f"agv-nav bench dwa  {res['date']}  {res['states']} states on paper25, seed {args.seed}, "
          f"{res['candidates_per_state']}")
    print(f"sensed points per state: median {res['sensed_points_median']:.0f}, "
          f"max {res['sensed_points_max']}")
    print(f"{'':28s}{'median ms':>12s}{'p95 ms':>10s}")
    for label, key in (("vectorised (evaluate)", "vectorised"), ("plain loops (baseline)", "baseline"),
                       ("full controller step", "controller_step")):
        print(f"{label:28s}{res[key + '_median_ms']:12.3f}{res[key + '_p95_ms']:10.3f}")
    print(f"speed-up (median, same states): {res['speedup_median']:.1f}x   "
          f"same command: {res['same_command']}")
    return 0 if agree == n_base else 1
