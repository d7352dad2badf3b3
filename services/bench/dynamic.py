"""``agv-nav bench dynamic``: the hybrid among walkers (issue #11), in process and through the stack.

The suite: on paper25 (``--seeds``, default 100) and the warehouse map (``--warehouse-seeds``,
default 50), each seed places 5-15 walkers (``--walkers``) at 0.3-1.0 m/s (``--speed``), a third
of them crossing the planned route back and forth, the rest wandering the free space. The
robot does not know any of them; it senses, tracks and predicts them (the DWA's moving-world
perception). paper25 runs corner to corner; on the warehouse map each seed draws a query of
40-90 m from the map's Moving AI scenario file. Every start and goal also runs without
walkers: the time to goal is reported against that obstacle-free run of the same mission.

Reported per map: reached, collisions (with movers and with the static world), the minimum
clearance to any mover, the time-to-goal ratio, replans and the DWA's cycle time (the median
of the missions with 15 walkers against the obstacle-free ones). ``--stack zenoh`` runs every
mission again through the multi-process stack in lockstep and reports whether the two
transports gave the same trace. ``--out docs`` writes ``bench-dynamic.md`` and a figure
(trajectories coloured by time over the walkers' tracks).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import math
import multiprocessing as mp
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import msgspec
import numpy as np

from services.bench.paper import _grid  # one cache of the loaded maps per process

__all__ = ["Mission", "missions", "run_suite", "summarise", "tables", "verdict", "add_arguments", "main"]

MAPS = ("paper25", "warehouse")
PAPER_START, PAPER_GOAL = (1.5, 1.5), (23.5, 23.5)
WAREHOUSE_LENGTH = (40.0, 90.0)  # [m] the octile length of the warehouse queries drawn
CROSS_SHARE = 1 / 3  # of the walkers cross the route, the others wander
FREE = "obstacle-free"
WALKERS = "walkers"


@dataclass(frozen=True)
class Mission:
    """One mission of the suite: a map, a start pose, a goal and the walkers (none: obstacle-free)."""

    map: str
    seed: int
    start: tuple[float, float]
    theta: float
    goal: tuple[float, float]
    walkers: tuple  # sim.obstacles.Walker, ...
    env: str  # FREE or WALKERS

    @property
    def key(self) -> tuple:
        return (self.map, self.env, self.seed)


def _query(map_name: str, seed: int) -> tuple[tuple[float, float], tuple[float, float]]:
    """The start and goal of a seed: paper25's corners, or a warehouse query of 40-90 m."""
    if map_name == "paper25":
        return PAPER_START, PAPER_GOAL
    from services.global_planner.maps import bundled_path, load_scen

    grid = _grid(map_name)
    lo, hi = WAREHOUSE_LENGTH
    scen = [s for s in load_scen(bundled_path(map_name, "scen")) if lo <= s.optimal * grid.resolution <= hi]
    if not scen:
        raise ValueError(f"{map_name}: no scenario query of {lo:g}-{hi:g} m")
    q = scen[int(np.random.default_rng(10_000 + seed).integers(len(scen)))]
    res, ox, oy = grid.resolution, grid.origin_x, grid.origin_y
    return (
        (ox + q.start_xy[0] * res, oy + q.start_xy[1] * res),
        (ox + q.goal_xy[0] * res, oy + q.goal_xy[1] * res),
    )


def missions(
    map_name: str, seeds: int, walkers: tuple[int, int], speed: tuple[float, float]
) -> list[Mission]:
    """The suite's missions on one map: per seed one with walkers, and one obstacle-free run of
    every distinct start and goal."""
    from services.scenario import PLACEMENT, WALKER_RADIUS, heading_along, route
    from sim.obstacles import random_walkers
    from sim.params import SimParams

    grid = _grid(map_name)
    r = SimParams().robot_radius
    out: list[Mission] = []
    free_done: set = set()
    for seed in range(seeds):
        start, goal = _query(map_name, seed)
        path = route(grid, start, goal, r, **PLACEMENT)
        theta = heading_along(path)
        if (start, goal) not in free_done:
            free_done.add((start, goal))
            out.append(Mission(map_name, seed, start, theta, goal, (), FREE))
        rng = np.random.default_rng(seed)
        n = int(rng.integers(walkers[0], walkers[1] + 1))
        n_cross = int(round(n * CROSS_SHARE))
        common = {"start_xy": start, "goal_xy": goal, "speed_range": speed, "radius": WALKER_RADIUS,
                  "robot_radius": r}  # fmt: skip
        cross = random_walkers(grid, [path], n_cross, seed=seed, mode="cross", **common)
        wander = random_walkers(
            grid, [path], n - len(cross), seed=1_000_000 + seed, mode="wander", obstacles=cross, **common
        )
        out.append(Mission(map_name, seed, start, theta, goal, (*cross, *wander), WALKERS))
    return out


# -- running ---------------------------------------------------------------------------------------
def _warm_up() -> None:
    from services.global_planner.improved import WARM_PARTS, warm_up
    from services.runner import run_mission

    warm_up(WARM_PARTS)
    run_mission(_grid("paper25"), PAPER_START, PAPER_GOAL, max_time=0.3, check_reachable=False)


def _record(m: Mission, out: dict) -> dict:
    # ``planner`` names the map: the key (env, planner, seed) of the stack comparison
    return dict(out, map=m.map, env=m.env, seed=m.seed, walkers=len(m.walkers), planner=m.map,
                query=[*m.start, *m.goal])  # fmt: skip


def _run_process(task: tuple) -> tuple:
    """Worker: one mission in process. ``task = (mission_json, max_time)``."""
    from services.runner import run_mission
    from sim.metrics import Trace

    m_json, max_time = task
    m = _decode(m_json)
    tr = Trace()
    try:
        met = run_mission(
            _grid(m.map), m.start, m.goal, obstacles=list(m.walkers), seed=m.seed, theta0=m.theta,
            max_time=max_time, trace=tr,
        )  # fmt: skip
        out = msgspec.to_builtins(met)
    except Exception as exc:  # noqa: BLE001 - a crash is one mission's outcome, not the suite's end
        from services.bench.stack import error_record

        out, tr = error_record(f"{type(exc).__name__}: {exc}", seed=m.seed), None
    return m.key, _record(m, out), _pose(tr)


def _run_stack(task: tuple, folder: Path) -> tuple:
    """One mission through ``agv-nav demo --scenario`` (four processes over Zenoh, lockstep)."""
    from services.bench.stack import error_record, run_scenario
    from sim.obstacles import Scenario

    m_json, max_time = task
    m = _decode(m_json)
    sc = Scenario(
        map=m.map, start=m.start, goal=m.goal, seed=m.seed, obstacles=list(m.walkers), theta=m.theta
    )
    name = f"{m.map}-{m.env}-seed{m.seed}"
    out, tr, why = run_scenario(sc, folder, name, ["--max-time", f"{max_time:g}"])
    if out is None:
        out = error_record(why, seed=m.seed)
    return m.key, _record(m, out), _pose(tr)


def _pose(tr) -> tuple | None:
    return None if tr is None else (tuple(tr.x), tuple(tr.y), tuple(tr.theta))


def _encode(m: Mission) -> bytes:
    return msgspec.json.encode(
        {
            "map": m.map,
            "seed": m.seed,
            "start": m.start,
            "theta": m.theta,
            "goal": m.goal,
            "walkers": list(m.walkers),
            "env": m.env,
        }  # fmt: skip
    )


def _decode(data: bytes) -> Mission:
    from sim.obstacles import Walker

    d = msgspec.json.decode(data)
    walkers = msgspec.convert(d["walkers"], type=list[Walker])
    return Mission(
        d["map"], d["seed"], tuple(d["start"]), d["theta"], tuple(d["goal"]), tuple(walkers), d["env"]
    )


def run_suite(
    ms: list[Mission],
    *,
    workers: int = 2,
    max_time: float = 300.0,
    stack: str = "process",
    progress: bool = True,
) -> list[dict]:
    """Every mission, in process (``stack="process"``) or through the Zenoh stack; one record
    (metrics + map, env, seed, walkers, and the pose trace under ``_pose``) per mission."""
    from services.bench.progress import Progress

    tasks = [(_encode(m), max_time) for m in ms]
    bar = Progress(total=len(tasks), label=f"bench dynamic ({stack})", enabled=progress)
    records = []

    def collect(res) -> None:
        key, rec, pose = res
        if pose is not None:
            rec["_pose"] = pose
        records.append(rec)
        bar.advance(note=f"{key[0]} {key[1]} seed {key[2]}: {rec['status']}")

    if stack == "zenoh":
        import tempfile
        from concurrent.futures import ThreadPoolExecutor

        with tempfile.TemporaryDirectory(prefix="agv-nav-bench-dynamic-") as tmp:
            with ThreadPoolExecutor(max_workers=workers) as pool:
                for res in pool.map(lambda t: _run_stack(t, Path(tmp)), tasks):
                    collect(res)
    elif workers > 1:
        with mp.get_context("spawn").Pool(workers, initializer=_warm_up) as pool:
            for res in pool.imap_unordered(_run_process, tasks, chunksize=1):
                collect(res)
    else:
        _warm_up()
        for t in tasks:
            collect(_run_process(t))
    bar.close()
    records.sort(key=lambda r: (MAPS.index(r["map"]) if r["map"] in MAPS else 9, r["env"], r["seed"]))
    return records


# -- statistics ------------------------------------------------------------------------------------
def _finite(values) -> np.ndarray:
    a = np.array([v for v in values if isinstance(v, int | float) and v is not None], dtype=float)
    return a[np.isfinite(a)]


def summarise(records: list[dict]) -> dict:
    """Per map: the walker missions' outcomes, against the obstacle-free runs of the same queries."""
    out = {}
    for map_name in dict.fromkeys(r["map"] for r in records):
        rows = [r for r in records if r["map"] == map_name and r["env"] == WALKERS]
        free = {tuple(r["query"]): r for r in records if r["map"] == map_name and r["env"] == FREE}
        free_time = {}
        for r in rows:  # the obstacle-free run of the same start and goal
            f = free.get(tuple(r["query"]))
            free_time[r["seed"]] = f.get("time_to_goal") if f else None
        ratios = _finite(
            r["time_to_goal"] / free_time[r["seed"]]
            for r in rows
            if r["reached"] and r.get("time_to_goal") and free_time.get(r["seed"])
        )
        cyc15 = _finite(r.get("dwa_cycle_median_ms") for r in rows if r["walkers"] == max(
            (x["walkers"] for x in rows), default=0))  # fmt: skip
        cyc0 = _finite(r.get("dwa_cycle_median_ms") for r in free.values())
        clear = _finite(r.get("min_clearance_moving") for r in rows)
        static_clear = _finite(r.get("min_clearance") for r in rows)
        fails: dict[str, list[int]] = {}
        for r in rows:
            if not r["reached"]:
                fails.setdefault(f"{r['status']} {r.get('reason', '')}".strip(), []).append(r["seed"])
        out[map_name] = {
            "missions": len(rows),
            "reached": sum(1 for r in rows if r["reached"]),
            "free_reached": sum(1 for r in free.values() if r["reached"]),
            "free_missions": len(free),
            "collisions": sum(int(r.get("collisions", 0)) for r in rows),
            "collided_missions": sorted(r["seed"] for r in rows if r.get("collisions", 0)),
            "free_collisions": sum(int(r.get("collisions", 0)) for r in free.values()),
            "clear_min": float(clear.min()) if len(clear) else math.nan,
            "clear_p5": float(np.percentile(clear, 5)) if len(clear) else math.nan,
            "static_clear_min": float(static_clear.min()) if len(static_clear) else math.nan,
            "ratio_median": float(np.median(ratios)) if len(ratios) else math.nan,
            "ratio_p90": float(np.percentile(ratios, 90)) if len(ratios) else math.nan,
            "ratio_max": float(ratios.max()) if len(ratios) else math.nan,
            "replans_median": float(np.median([r.get("replans", 0) for r in rows])) if rows else math.nan,
            "replans_max": max((int(r.get("replans", 0)) for r in rows), default=0),
            "walkers_max": max((r["walkers"] for r in rows), default=0),
            "cycle_busy": float(np.median(cyc15)) if len(cyc15) else math.nan,
            "cycle_free": float(np.median(cyc0)) if len(cyc0) else math.nan,
            "fails": fails,
        }
    return out


def _f(v: float, fmt: str = ".2f") -> str:
    return "-" if not math.isfinite(v) else format(v, fmt)


def tables(summary: dict, title: str) -> list[str]:
    L = [f"### {title}", "",
         "| map | reached | collisions | min clearance to movers [m] (min / 5th pct) | time / obstacle-free "
         "(median / 90th pct / max) | replans (median / max) | DWA cycle [ms]: most walkers / none (ratio) |",
         "|---|---|---|---|---|---|---|"]  # fmt: skip
    for name, s in summary.items():
        ratio = s["cycle_busy"] / s["cycle_free"] if s["cycle_free"] > 0 else math.nan
        L.append(
            f"| {name} | {s['reached']}/{s['missions']} ({100 * s['reached'] / max(s['missions'], 1):.0f} %)"
            " | "
            f"{s['collisions']} | {_f(s['clear_min'], '.3f')} / {_f(s['clear_p5'], '.3f')} | "
            f"{_f(s['ratio_median'])} / {_f(s['ratio_p90'])} / {_f(s['ratio_max'])} | "
            f"{_f(s['replans_median'], '.0f')} / {s['replans_max']} | "
            f"{_f(s['cycle_busy'])} ({s['walkers_max']}) / {_f(s['cycle_free'])} ({_f(ratio)}x) |"
        )
    L.append("")
    for name, s in summary.items():
        L.append(f"- {name}: obstacle-free runs {s['free_reached']}/{s['free_missions']} reached, "
                 f"{s['free_collisions']} collisions; minimum clearance to the static world among walkers "
                 f"{_f(s['static_clear_min'], '.3f')} m.")  # fmt: skip
        if s["collided_missions"]:
            L.append(f"  Seeds with a collision: {', '.join(map(str, s['collided_missions']))}.")
        for why, seeds in sorted(s["fails"].items()):
            L.append(f"  Not reached ({why}): seeds {', '.join(map(str, seeds))}.")
    return L + [""]


def verdict(summary: dict) -> list[str]:
    """The issue's targets, each with what was measured."""
    miss = sum(s["missions"] for s in summary.values())
    reached = sum(s["reached"] for s in summary.values())
    coll = sum(s["collisions"] for s in summary.values())
    ratio = max(
        (s["ratio_median"] for s in summary.values() if math.isfinite(s["ratio_median"])), default=math.nan
    )
    busy = max(
        (s["cycle_busy"] for s in summary.values() if math.isfinite(s["cycle_busy"])), default=math.nan
    )

    def yes(ok: bool) -> str:
        return "met" if ok else "**not met**"

    share = reached / miss if miss else math.nan
    rows = [
        (
            "at least 98 % of the walker missions reached",
            f"{reached}/{miss} ({100 * share:.1f} %)",
            share >= 0.98,
        ),
        ("0 collisions", str(coll), coll == 0),
        ("median time to goal <= 1.5 x the obstacle-free run (worst map)", f"{_f(ratio)} x", ratio <= 1.5),
        ("DWA cycle median with the most walkers <= 2 ms (worst map)", f"{_f(busy)} ms", busy <= 2.0),
    ]
    return (
        ["## Targets", "", "| target | measured | |", "|---|---|---|"]
        + [f"| {t} | {m} | {yes(ok)} |" for t, m, ok in rows]
        + [""]
    )


# -- the figure ------------------------------------------------------------------------------------
def figure(path: Path, ms: list[Mission], max_time: float) -> Path:
    """Trajectories coloured by time over the walkers' tracks, one panel per mission (in process)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from services.local_dwa import DWAParams
    from services.runner import InProcessStack
    from sim.core import RobotSpec

    fig, axes = plt.subplots(1, len(ms), figsize=(6.0 * len(ms), 5.2), squeeze=False)
    for ax, m in zip(axes[0], ms, strict=True):
        grid = _grid(m.map)
        stack = InProcessStack(
            grid, [RobotSpec("agv1", *m.start, m.theta)], obstacles=list(m.walkers), seed=m.seed,
            max_time=max_time, dwa_params=DWAParams(moving_world=True),
        )  # fmt: skip
        tracks: list[np.ndarray] = []
        stack.goal("agv1", m.goal)
        stack.drive(lambda core, out=tracks: out.append(core.sim.world.movers_state()[:, :2].copy()))
        res = stack.sim.results[-1]
        tr = res.trace
        res_m, x0, y0 = grid.resolution, grid.origin_x, grid.origin_y
        extent = (x0, x0 + grid.width * res_m, y0, y0 + grid.height * res_m)
        ax.imshow(
            np.where(grid.blocked, 0.0, 1.0), cmap="gray", origin="lower", extent=extent, vmin=0, vmax=1
        )
        if tracks:
            w = np.stack(tracks)  # (T, M, 2)
            for k in range(w.shape[1]):
                ax.plot(w[:, k, 0], w[:, k, 1], color="tab:orange", lw=0.7, alpha=0.6)
                ax.plot(w[-1, k, 0], w[-1, k, 1], "o", color="tab:orange", ms=3)
        sc = ax.scatter(tr.x, tr.y, c=tr.t, cmap="viridis", s=4, zorder=3)
        ax.plot(*m.start, "ks", ms=6)
        ax.plot(*m.goal, "k*", ms=10)
        met = res.metrics
        ax.set_title(
            f"{m.map} seed {m.seed}: {len(m.walkers)} walkers, {met.status}"
            + (f" in {met.time_to_goal:.1f} s" if met.time_to_goal else ""),
            fontsize=10,
        )
        ax.set_aspect("equal")
        fig.colorbar(sc, ax=ax, shrink=0.7, label="time [s]")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# -- command line ----------------------------------------------------------------------------------
def _pair(text: str, kind=float) -> tuple:
    lo, _, hi = text.partition("-")
    try:
        a, b = kind(lo), kind(hi or lo)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LO-HI, got {text!r}") from None
    if not 0 <= a <= b:
        raise argparse.ArgumentTypeError(f"expected 0 <= LO <= HI, got {text!r}")
    return a, b


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seeds", type=int, default=100, help="paper25 seeds (default 100)")
    parser.add_argument("--warehouse-seeds", type=int, default=50, help="warehouse seeds (default 50)")
    parser.add_argument("--walkers", type=lambda t: _pair(t, int), default=(5, 15), help="LO-HI per seed")
    parser.add_argument("--speed", type=_pair, default=(0.3, 1.0), help="walker speed LO-HI [m/s]")
    parser.add_argument("--workers", type=int, default=2, help="parallel missions")
    parser.add_argument("--max-time", type=float, default=300.0, help="simulated time limit per mission [s]")
    parser.add_argument(
        "--stack", choices=("process", "zenoh"), default="process",
        help="zenoh: also every mission through the multi-process stack (lockstep)",
    )  # fmt: skip
    parser.add_argument("--out", type=Path, default=None, help="write bench-dynamic.md and its figure here")
    parser.add_argument("--json", action="store_true", help="every mission's metrics as JSON lines")
    parser.add_argument("--no-progress", action="store_true")


def main(args: argparse.Namespace) -> int:
    from services.bench.paper import _revision, agreement, compare_stacks

    if args.seeds < 0 or args.warehouse_seeds < 0 or args.workers < 1 or args.speed[0] <= 0:
        print("agv-nav bench dynamic: seeds >= 0, --workers >= 1 and a positive --speed", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    ms = missions("paper25", args.seeds, args.walkers, args.speed)
    if args.warehouse_seeds:
        ms += missions("warehouse", args.warehouse_seeds, args.walkers, args.speed)
    records = run_suite(ms, workers=args.workers, max_time=args.max_time, progress=not args.no_progress)
    elapsed = time.perf_counter() - t0
    summary = summarise(records)
    command = (
        "agv-nav bench dynamic " + " ".join(sys.argv[3:])
        if sys.argv[1:3] == ["bench", "dynamic"]
        else f"agv-nav bench dynamic --seeds {args.seeds} --warehouse-seeds {args.warehouse_seeds}"
    )
    L = ["# Walkers: the hybrid among moving people (agv-nav bench dynamic)", "",
         f"Measured {_dt.date.today().isoformat()} on {_revision()}, with", "", f"    {command.strip()}", "",
         f"paper25: {args.seeds} seeds corner to corner; warehouse: {args.warehouse_seeds} seeds, each a "
         f"query of {WAREHOUSE_LENGTH[0]:g}-{WAREHOUSE_LENGTH[1]:g} m from the map's scenario file. Per seed "
         f"{args.walkers[0]}-{args.walkers[1]} walkers (r 0.3 m) at {args.speed[0]:g}-{args.speed[1]:g} m/s, "
         "a third crossing the planned route back and forth, the rest wandering between random waypoints; "
         "unknown to the planner and the robot, which senses (180 beams, 8 m), tracks and predicts them. A "
         "walker stops rather than step within 0.25 m of a robot's footprint or its stopping path, so every "
         f"contact is the AGV's. Time limit {args.max_time:g} s simulated. The improved A* (corners) with "
         f"the DWA; in process the suite took {elapsed:.0f} s with {args.workers} workers.", ""]  # fmt: skip
    verdict_at = len(L)
    L += tables(summary, "In process")
    if args.stack == "zenoh":
        t1 = time.perf_counter()
        s_records = run_suite(ms, workers=args.workers, max_time=args.max_time, stack="zenoh",
                              progress=not args.no_progress)  # fmt: skip
        s_elapsed = time.perf_counter() - t1
        L += tables(summarise(s_records), "Through the Zenoh stack (lockstep, four processes per mission)")
        L += [agreement(compare_stacks(records, s_records), elapsed, s_elapsed)]
    L[verdict_at:verdict_at] = verdict(summary)
    if args.out is not None:
        walk = [m for m in ms if m.env == WALKERS]
        pick = walk[:2] + [m for m in walk if m.map == "warehouse"][:1]
        fig = figure(args.out / "figures" / "dynamic_runs.png", pick, args.max_time)
        L += ["## Figure", "", f"![runs among walkers](figures/{fig.name})", "",
              "Each panel: the AGV's trajectory coloured by time (square: start, star: goal), each walker's "
              "track in orange (dot: where it was at the end).", ""]  # fmt: skip
        (args.out / "bench-dynamic.md").write_text("\n".join(L))
    if args.json:
        for r in records:
            print(msgspec.json.encode({k: v for k, v in r.items() if not k.startswith("_")}).decode())
    else:
        print("\n".join(L))
    return 0
