"""``agv-nav bench fleet``: fleets on one map, with the traffic layer (issue #12).

Two suites, both in process (the stack's cores on the in-memory bus, the traffic layer
included), and optionally the multi-process stack for its speed:

* **paper25 swaps**: 2, 4 and 6 robots (``--swap-robots``) on cells drawn per seed, each sent to
  the cell mirrored through the map's centre, so that every robot crosses the map and the
  others' paths (``--swap-seeds`` sets per fleet size). Each robot's mission is also run alone:
  the reference for its time.
* **warehouse tasks**: 1, 5, 10 and 20 robots (``--warehouse-robots``) on the Moving AI
  warehouse map working the simulator's pick-and-drop task stream for ``--duration`` simulated
  seconds (one hour by default). The one-robot run is the solo reference of throughput and
  task time.

Per run: missions or tasks finished, throughput, time over solo, collisions (robot-robot and
robot-obstacle), deadlocks (a robot with a mission that moved less than 0.5 m in 60 s),
traffic waits, cycles found and broken, replans, and the real-time factor.
``--stack zenoh`` also runs the warehouse fleets through ``agv-nav fleet`` (router, planner,
traffic layer, DWA processes, simulator) for ``--stack-duration`` seconds, for the real-time
factor of the lockstep multi-process stack. ``--out DIR`` writes ``bench-fleet.md`` and its figure.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import multiprocessing as mp
import sys
import time
from pathlib import Path

import numpy as np

from messages.traffic import is_move_mission

__all__ = ["swap_sets", "run_swap", "run_tasks", "Stall", "add_arguments", "main"]

_STALL_TIME = 60.0  # [s] simulated: a robot on a mission that moved less than _STALL_DIST in this long
_STALL_DIST = 0.5  # [m]
_SPACING = 2.0  # [m] between the starts (and between the goals) of one swap set
_SWAP_TIME = 300.0  # [s] a swap mission's time limit


class Stall:
    """Counts deadlocks by the issue's measure: a robot with a mission that made no progress
    (moved less than 0.5 m) for 60 s. Called after every step (``InProcessStack.drive``)."""

    def __init__(self, dt: float = 0.1) -> None:
        self.dt = dt
        self.anchor: dict[str, tuple[float, float, int]] = {}  # robot -> (x, y, step) it was last there
        self.events: list[tuple[str, float]] = []  # (robot, time [s]) a stall began
        self._stalled: set[str] = set()

    def __call__(self, core) -> None:
        k = core.k
        active = set(core.active())
        for r in core.ids:
            st = core.sim.state(r)
            a = self.anchor.get(r)
            if r not in active or a is None or math.hypot(st.x - a[0], st.y - a[1]) >= _STALL_DIST:
                self.anchor[r] = (st.x, st.y, k)
                self._stalled.discard(r)
                continue
            if (k - a[2]) * self.dt >= _STALL_TIME - 1e-9 and r not in self._stalled:
                self._stalled.add(r)
                self.events.append((r, k * self.dt))


# -- paper25 swaps -----------------------------------------------------------------------------------
def swap_sets(
    grid, n: int, seed: int, radius: float = 0.3
) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """``n`` (start, goal) pairs: cells where the robot fits, whose mirror through the map's
    centre fits too, starts and goals each at least 2 m apart (and from each other's goals)."""
    from services.core.grid import inflate

    free = ~inflate(grid.blocked, radius + 0.2, grid.resolution)
    H, W = free.shape
    cells = [(i, j) for j in range(H) for i in range(W) if free[j, i] and free[H - 1 - j, W - 1 - i]]
    rng = np.random.default_rng(seed)
    rng.shuffle(cells)
    res = grid.resolution
    picked: list[tuple[tuple[float, float], tuple[float, float]]] = []
    for i, j in cells:
        s = (grid.origin_x + (i + 0.5) * res, grid.origin_y + (j + 0.5) * res)
        g = (grid.origin_x + (W - 1 - i + 0.5) * res, grid.origin_y + (H - 1 - j + 0.5) * res)
        if math.dist(s, g) < 8.0:
            continue  # a swap crosses the map
        pts = [p for pair in picked for p in pair]
        if all(math.dist(s, p) >= _SPACING and math.dist(g, p) >= _SPACING for p in pts):
            picked.append((s, g))
        if len(picked) == n:
            return picked
    raise ValueError(f"{grid.name}: no {n} swap pairs for seed {seed}")


def _heading(grid, s, g) -> float:
    from services.global_planner import PlanningError
    from services.scenario import heading_along, route

    try:
        return float(heading_along(route(grid, s, g, 0.3)))
    except PlanningError:  # the heading is a courtesy; the planner decides the route
        return math.atan2(g[1] - s[1], g[0] - s[0])


def _fleet_counts(stack, stall: Stall) -> dict:
    """What every fleet run reports: contacts by kind, stalls, and the traffic layer's work."""
    coll = stack.sim.sim.collisions
    c = stack.traffic.core.counters
    return {
        "robot_collisions": sum(1 for x in coll if x.other != "world"),
        "obstacle_collisions": sum(1 for x in coll if x.other == "world"),
        "deadlocks": len(stall.events), "waits": c.waits, "cycles": c.deadlocks, "broken": c.resolved,
        "bays": c.bays, "detours": c.detours + c.standing, "moves": c.moves,
    }  # fmt: skip


def run_swap(task: tuple) -> dict:
    """One swap set (``(n, seed)``): the fleet run, then every mission alone."""
    from services.global_planner import load_map
    from services.runner import InProcessStack
    from sim.core import RobotSpec

    n, seed = task
    grid = load_map("paper25")
    pairs = swap_sets(grid, n, seed)
    ids = [f"agv{k + 1}" for k in range(n)]
    robots = [RobotSpec(r, s[0], s[1], _heading(grid, s, g)) for r, (s, g) in zip(ids, pairs, strict=True)]
    t0 = time.perf_counter()
    stack = InProcessStack(grid, robots, traffic=True, max_time=_SWAP_TIME, seed=seed)
    for r, (_, g) in zip(ids, pairs, strict=True):
        stack.goal(r, g, f"{r}-swap")
    stall = Stall()
    stack.drive(stall)
    wall = time.perf_counter() - t0
    # each robot's swap mission (not the moves the traffic layer asked of it once it stood idle)
    res = {m.robot_id: m.metrics for m in stack.sim.results if not is_move_mission(m.summary.mission_id)}
    sim_t = stack.sim.k * 0.1
    solo = {}
    for spec, (_, g) in zip(robots, pairs, strict=True):
        alone = InProcessStack(grid, [spec], traffic=True, max_time=_SWAP_TIME, seed=seed)
        alone.goal(spec.robot_id, g, "solo")
        alone.drive()
        m = alone.sim.results[-1].metrics
        solo[spec.robot_id] = m.time_to_goal if m.reached else math.nan
    ratios = [res[r].time_to_goal / solo[r] for r in ids
              if res[r].reached and math.isfinite(solo[r]) and solo[r] > 0]  # fmt: skip
    return {
        "suite": "swap", "robots": n, "seed": seed, "missions": n,
        "reached": sum(1 for r in ids if res[r].reached),
        "fails": {r: f"{res[r].status} {res[r].reason}"[:80] for r in ids if not res[r].reached},
        **_fleet_counts(stack, stall),
        "replans": int(sum(res[r].replans for r in ids)),
        "ratio_mean": float(np.mean(ratios)) if ratios else math.nan,
        "ratio_max": float(np.max(ratios)) if ratios else math.nan,
        "sim_s": sim_t, "wall_s": wall, "rtf": sim_t / wall if wall > 0 else math.nan,
        "min_gap": float(min((m.min_clearance_moving for m in res.values()), default=math.nan)),
    }  # fmt: skip


# -- warehouse tasks ------------------------------------------------------------------------------------
def run_tasks(task: tuple) -> dict:
    """One warehouse task run (``(n, seed, duration)``), in process; with the trajectories of
    the first robots kept for the figure."""
    from services.global_planner import load_map
    from services.runner import InProcessStack
    from sim.core import RobotSpec
    from sim.tasks import TaskStream, stations_from_map

    n, seed, duration = task
    grid = load_map("warehouse")
    stations = stations_from_map(grid, 0.3)
    ids = [f"agv{k + 1}" for k in range(n)]
    robots = [RobotSpec(r, x, y, 0.0) for r, (x, y) in zip(ids, stations.parking, strict=False)]
    stream = TaskStream(stations, ids, seed=seed)
    t0 = time.perf_counter()
    stack = InProcessStack(
        grid, robots, traffic=True, tasks=stream, duration=duration, max_time=300.0, seed=seed
    )
    stall = Stall()
    paths: dict[str, list[tuple[float, float]]] = {r: [] for r in ids[:4]}

    def on_step(core) -> None:
        stall(core)
        if core.k % 10 == 0:
            for r in paths:
                st = core.sim.state(r)
                paths[r].append((round(st.x, 2), round(st.y, 2)))

    stack.drive(on_step)
    wall = time.perf_counter() - t0
    rep = stack.sim.fleet_report()
    replans = sum(r.metrics.replans for r in stack.sim.results)
    return {
        "suite": "tasks", "robots": n, "seed": seed, "duration": duration,
        "tasks": rep["tasks"], "failed": rep["failed"], "throughput": rep["throughput_per_h"],
        "mean_task_s": rep["mean_task_s"],
        **_fleet_counts(stack, stall), "stalled": sorted({r for r, _ in stall.events}),
        "replans": int(replans),
        "sim_s": rep["sim_time_s"], "wall_s": wall,
        "rtf": rep["sim_time_s"] / wall if wall > 0 else math.nan,
        "paths": paths,
    }  # fmt: skip


def run_stack(n: int, seed: int, duration: float, folder: Path, dwa_processes: int) -> dict:
    """One warehouse fleet through ``agv-nav fleet``: its report and real-time factor."""
    from services.cli import build_parser
    from services.fleet import run_fleet

    # with the warm-up: the kernels compile before the fleet is ready, not inside the measured run
    argv = ["fleet", "--robots", str(n), "--duration", str(duration), "--seed", str(seed),
            "--dwa-processes", str(min(dwa_processes, n))]  # fmt: skip
    args = build_parser(argv).parse_args(argv)
    logdir = folder / f"fleet-{n}"
    logdir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    code, rep = run_fleet(args, logdir, out=sys.stderr)
    wall = time.perf_counter() - t0
    if code != 0 or rep is None:
        return {"robots": n, "error": f"agv-nav fleet exited {code}; logs in {logdir}"}
    return {"robots": n, "tasks": rep["tasks"], "collisions": rep["collisions"],
            "sim_s": rep["sim_time_s"], "rtf": rep["realtime_factor"], "wall_s": wall,
            "processes": len(rep.get("processes", []))}  # fmt: skip


# -- report -------------------------------------------------------------------------------------------
def _f(v, fmt: str = ".2f") -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)


def report(swaps: list[dict], tasks: list[dict], stack: list[dict], command: str) -> list[str]:
    L = ["# Fleet benchmark (`agv-nav bench fleet`)", "",
         f"Made {_dt.date.today().isoformat()} with `{command}` on this 2-core machine. Every run is in",
         "process (the stack's cores on the in-memory bus, the traffic layer included); the last table",
         "is the multi-process stack. docs/fleet.md describes the traffic layer.", ""]  # fmt: skip
    if swaps:
        L += ["## paper25: robots swapping across the map", "",
              "| robots | sets | missions reached | collisions robot-robot / obstacle | deadlocks (60 s "
              "without progress) | waits | cycles lasting 1 s / directives (bays, detours) | "
              "idle robots moved | replans | time over solo: mean / worst | min gap [m] | real-time factor |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
        for n in sorted({r["robots"] for r in swaps}):
            rs = [r for r in swaps if r["robots"] == n]
            miss = sum(r["missions"] for r in rs)
            L.append(
                f"| {n} | {len(rs)} | {sum(r['reached'] for r in rs)}/{miss} | "
                f"{sum(r['robot_collisions'] for r in rs)} / {sum(r['obstacle_collisions'] for r in rs)} | "
                f"{sum(r['deadlocks'] for r in rs)} | {sum(r['waits'] for r in rs)} | "
                f"{sum(r['cycles'] for r in rs)} / {sum(r['broken'] for r in rs)} "
                f"({sum(r['bays'] for r in rs)}, {sum(r['detours'] for r in rs)}) | "
                f"{sum(r['moves'] for r in rs)} | {sum(r['replans'] for r in rs)} | "
                f"{_f(float(np.nanmean([r['ratio_mean'] for r in rs])))} / "
                f"{_f(float(np.nanmax([r['ratio_max'] for r in rs])))} | "
                f"{_f(min(r['min_gap'] for r in rs), '.3f')} | "
                f"{_f(float(np.median([r['rtf'] for r in rs])), '.1f')} |"
            )
        fails = [(r["robots"], r["seed"], r["fails"]) for r in swaps if r["fails"]]
        L.append("")
        for n, seed, f in fails:
            L.append(f"- {n} robots, seed {seed}: not reached: {f}")
        L.append("")
    if tasks:
        solo = next((r for r in tasks if r["robots"] == 1), None)
        L += ["## Warehouse: a stream of pick-and-drop tasks", "",
              f"Map warehouse-10-20-10-2-1 (Moving AI), {_f(tasks[0]['duration'], '.0f')} s simulated "
              "per run, "
              "tasks from `sim/tasks.py` (a pick in an aisle, then a drop in an open area).", "",
              "| robots | tasks | throughput [tasks/h] | over n x solo | mean task [s] | over solo | "
              "collisions "
              "robot-robot / obstacle | deadlocks | waits | cycles lasting 1 s / directives (bays, detours) "
              "| replans | real-time factor |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
        for r in sorted(tasks, key=lambda r: r["robots"]):
            share = (
                r["throughput"] / (r["robots"] * solo["throughput"])
                if solo and solo["throughput"]
                else math.nan
            )
            tr = (
                r["mean_task_s"] / solo["mean_task_s"]
                if solo and solo["mean_task_s"] and r["mean_task_s"]
                else math.nan
            )
            L.append(
                f"| {r['robots']} | {r['tasks']} ({r['failed']} failed) | {_f(r['throughput'], '.1f')} | "
                f"{_f(share)} | {_f(r['mean_task_s'], '.1f')} | {_f(tr)} | {r['robot_collisions']} / "
                f"{r['obstacle_collisions']} | {r['deadlocks']} | {r['waits']} | "
                f"{r['cycles']} / {r['broken']} "
                f"({r['bays']}, {r['detours']}) | {r['replans']} | {_f(r['rtf'], '.1f')} |"
            )
        L.append("")
        for r in tasks:
            if r["stalled"]:
                L.append(
                    f"- {r['robots']} robots: robots that stood 60 s on a mission: {', '.join(r['stalled'])}"
                )
        L.append("")
    if stack:
        L += ["## The multi-process stack (`agv-nav fleet`), lockstep", "",
              "| robots | processes | simulated [s] | tasks | collisions | real-time factor |",
              "|---|---|---|---|---|---|"]  # fmt: skip
        for r in stack:
            if "error" in r:
                L.append(f"| {r['robots']} | - | - | - | - | {r['error']} |")
            else:
                L.append(f"| {r['robots']} | {r['processes']} | {_f(r['sim_s'], '.0f')} | {r['tasks']} | "
                         f"{r['collisions']} | {_f(r['rtf'], '.1f')} |")  # fmt: skip
        L.append("")
    return L


def figure(path: Path, tasks: list[dict]) -> Path:
    """Trajectories of the first robots of the largest warehouse run, and throughput against
    fleet size (against n x solo)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from services.global_planner import load_map

    grid = load_map("warehouse")
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(15, 4.6), gridspec_kw={"width_ratios": [2.6, 1]})
    big = max(tasks, key=lambda r: r["robots"])
    ext = (grid.origin_x, grid.origin_x + grid.width * grid.resolution, grid.origin_y,
           grid.origin_y + grid.height * grid.resolution)  # fmt: skip
    ax.imshow(np.where(grid.blocked, 0.0, 1.0), cmap="gray", origin="lower", extent=ext, vmin=0, vmax=1)
    for r, pts in big["paths"].items():
        p = np.asarray(pts, dtype=float).reshape(-1, 2)
        if len(p):
            ax.plot(p[:, 0], p[:, 1], lw=0.8, alpha=0.8, label=r)
    ax.set_title(
        f"{big['robots']} robots, {big['duration']:.0f} s: trajectories of four of them", fontsize=10
    )
    ax.legend(fontsize=7, loc="upper right")
    ax.set_aspect("equal")
    rs = sorted(tasks, key=lambda r: r["robots"])
    n = [r["robots"] for r in rs]
    thr = [r["throughput"] for r in rs]
    solo = next((r["throughput"] for r in rs if r["robots"] == 1), None)
    bx.plot(n, thr, "o-", label="measured")
    if solo:
        bx.plot(n, [k * solo for k in n], "--", color="gray", label="n x solo")
        bx.plot(n, [0.7 * k * solo for k in n], ":", color="gray", label="0.7 x n x solo")
    bx.set_xlabel("robots")
    bx.set_ylabel("tasks per hour")
    bx.legend(fontsize=8)
    bx.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# -- command line -----------------------------------------------------------------------------------------
def _sizes(text: str) -> list[int]:
    try:
        out = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated robot counts, got {text!r}") from None
    if any(n < 1 for n in out):
        raise argparse.ArgumentTypeError(f"robot counts must be >= 1, got {text!r}")
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--swap-robots", type=_sizes, default=[2, 4, 6], help="paper25 fleet sizes (default 2,4,6)"
    )
    parser.add_argument("--swap-seeds", type=int, default=20, help="swap sets per fleet size (default 20)")
    parser.add_argument("--swap-seed-start", type=int, default=0,
                        help="the first swap set's seed (default 0): --swap-seed-start 20 --swap-seeds 20 "
                             "runs sets 20-39")  # fmt: skip
    parser.add_argument("--warehouse-robots", type=_sizes, default=[1, 5, 10, 20],
                        help="warehouse fleet sizes (default 1,5,10,20; 1: the solo reference)")  # fmt: skip
    parser.add_argument("--duration", type=float, default=3600.0, help="[s] simulated per warehouse run")
    parser.add_argument("--seed", type=int, default=1, help="the warehouse task stream's seed")
    parser.add_argument("--workers", type=int, default=1, help="runs in parallel processes (default 1)")
    parser.add_argument("--stack", choices=["zenoh"], default=None,
                        help="also run warehouse fleets through agv-nav fleet (real processes)")  # fmt: skip
    parser.add_argument("--stack-duration", type=float, default=300.0, help="[s] simulated per stack run")
    parser.add_argument("--stack-robots", type=_sizes, default=None,
                        help="fleet sizes through the stack (default: --warehouse-robots)")  # fmt: skip
    parser.add_argument(
        "--dwa-processes", type=int, default=2, help="DWA processes of a stack run (default 2)"
    )
    parser.add_argument("--out", metavar="DIR", default=None, help="write bench-fleet.md and its figure here")


def main(args: argparse.Namespace) -> int:
    import tempfile

    from services.bench.progress import Progress

    start = args.swap_seed_start
    bad = args.swap_seeds < 0 or start < 0 or not args.duration > 0
    if bad or args.workers < 1 or args.dwa_processes < 1:
        print("agv-nav bench fleet: --swap-seeds >= 0, --swap-seed-start >= 0, --duration > 0, "
              "--workers >= 1, --dwa-processes >= 1", file=sys.stderr)  # fmt: skip
        return 2
    jobs: list[tuple] = [
        ("tasks", (n, args.seed, args.duration)) for n in sorted(args.warehouse_robots, reverse=True)
    ]
    jobs += [("swap", (n, s)) for n in args.swap_robots for s in range(start, start + args.swap_seeds)]
    swaps, tasks = [], []
    t0 = time.perf_counter()
    with Progress(total=len(jobs), label="fleet") as bar:
        if args.workers == 1:
            outs = ((kind, (run_tasks if kind == "tasks" else run_swap)(job)) for kind, job in jobs)
        else:
            pool = mp.get_context("spawn").Pool(args.workers)
            outs = pool.imap_unordered(_job, jobs)
        partial = Path(args.out) / "bench-fleet.jsonl" if args.out else None
        if partial is not None:
            partial.parent.mkdir(parents=True, exist_ok=True)
            partial.write_text("")
        for kind, rec in outs:
            (tasks if kind == "tasks" else swaps).append(rec)
            if partial is not None:  # every run as it ends: a long suite cut short keeps what it made
                with partial.open("a") as f:
                    f.write(json.dumps(rec, default=float) + "\n")
            note = f"{rec['robots']} robots" + (f" seed {rec['seed']}" if kind == "swap" else "")
            bar.advance(note=note)
        if args.workers > 1:
            pool.close()
            pool.join()
    swaps.sort(key=lambda r: (r["robots"], r["seed"]))
    stack: list[dict] = []
    if args.stack:
        with tempfile.TemporaryDirectory(prefix="agv-bench-fleet-") as tmp:
            for n in args.stack_robots or args.warehouse_robots:
                stack.append(run_stack(n, args.seed, args.stack_duration, Path(tmp), args.dwa_processes))
    command = (
        "agv-nav bench fleet " + " ".join(sys.argv[3:])
        if sys.argv[1:3] == ["bench", "fleet"]
        else "agv-nav bench fleet"
    )
    lines = report(swaps, tasks, stack, command.strip())
    lines.append(f"Wall time: {time.perf_counter() - t0:.0f} s.")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        if tasks:
            fig = figure(out / "figures" / "fleet.png", tasks)
            text = text.replace(
                "## Warehouse: a stream", f"![fleet](figures/{fig.name})\n\n## Warehouse: a stream", 1
            )
        (out / "bench-fleet.md").write_text(text)
        print(f"wrote {out / 'bench-fleet.md'}", file=sys.stderr)
    return 0


def _job(job: tuple) -> tuple:
    kind, task = job
    return kind, (run_tasks if kind == "tasks" else run_swap)(task)
