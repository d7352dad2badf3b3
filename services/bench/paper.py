"""``agv-nav bench paper``: the paper's Tables 4 and 5 (and Figs. 11, 12) reproduced.

{obstacle-free, random obstacles} x {traditional A* + DWA, Theta* + DWA (standing in for the
paper's unnamed Reference [18]), improved A* + DWA} on paper25 from (1.5, 1.5) to
(23.5, 23.5). The obstacle-free runs are deterministic, so each hybrid runs once there. With
random obstacles every seed draws 5 to 20 cell obstacles (``--obstacles``) near the routes of
all three planners (the same obstacles for the three, unknown to their planners); seeds whose
goal is unreachable in the true world are reported apart. Statistics are mean and standard
deviation over the reachable seeds, printed next to the paper's own numbers.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import math
import multiprocessing as mp
import sys
import time
from pathlib import Path

import msgspec
import numpy as np

__all__ = ["PAPER_TABLE4", "PAPER_TABLE5", "PLANNERS", "add_arguments", "main", "run_suite"]

PLANNERS = {
    "astar": "Traditional A* + DWA",
    "theta": "Theta* + DWA (for Ref. [18])",
    "improved": "Improved A* + DWA (this paper)",
}
PAPER_ROW = {"astar": "Traditional", "theta": "Reference [18]", "improved": "This paper"}
ENVS = ("obstacle-free", "random obstacles")
# Table 4: planning time [s] (MATLAB wall time of the whole run), path length [m]
PAPER_TABLE4 = {
    "obstacle-free": {"astar": (14.65, 33.19), "theta": (12.70, 31.92), "improved": (11.90, 33.07)},
    "random obstacles": {"astar": (20.21, 33.92), "theta": (18.92, 32.70), "improved": (12.76, 33.70)},
}
# Table 5: variances of heading angle, linear velocity, angular velocity
PAPER_TABLE5 = {
    "obstacle-free": {
        "astar": (0.3147, 0.0165, 0.0135),
        "theta": (0.2463, 0.0146, 0.0103),
        "improved": (0.3110, 0.0119, 0.0149),
    },
    "random obstacles": {
        "astar": (0.3999, 0.0290, 0.0176),
        "theta": (0.3494, 0.0300, 0.0156),
        "improved": (0.3502, 0.0118, 0.0176),
    },
}
START, GOAL = (1.5, 1.5), (23.5, 23.5)
# the paper's H for every hybrid (eq. 3); the library's own default for improved/theta is euclidean
HEURISTIC = "manhattan"
# the improved planner's key-point mode in this suite, named (the service default may differ):
# key points at cell centres diagonally off the inflated corners, as in every earlier report
KEYPOINTS = "cells"
READING = """## How the paper is read here

- **Reference [18]** is not named in the paper; Theta* (any-angle A*) stands in for it, as a
  published improvement of A* with fewer turning points.
- **"Planning time"** in Table 4 (11.9-20.2 s) is shorter than the 33 s an AGV needs to drive
  33 m at 1 m/s: it is MATLAB computation time of the whole run, not simulated time. Our run
  wall time (Python, a shared 2-core machine) is the counterpart but not comparable across
  machines; the simulated **time to goal** is the physical quantity, and the global planning
  time is given separately.
- **"Path length"** in Table 4 is taken as the length of the driven trajectory; the turning
  points (the abstract's -40 %) are those of the global key-point path.
- **Table 5 variances** are population variances over the run, one sample per 0.1 s step, of
  the unwrapped heading [rad], v [m/s] and w [rad/s]; the paper's units are not stated, but
  radians match the magnitudes of its numbers. With random obstacles a detour can turn the AGV
  through more than a full circle (Fig. 12, seed 0: from +90 to -380 degrees), which is why our
  heading variances there exceed the paper's 0.35-0.40 rad²; the paper's obstacles evidently
  never forced such detours.
- **Random obstacles**: the paper shows grey cells (Fig. 1) but not their number or rule. Here
  5 to 20 single cells per seed, placed near the obstacle-free routes of the three planners,
  at least 2 m from start and goal, never enclosing the start; the same cells for the three
  hybrids. A seed whose goal they wall off is reported as unreachable, not as a failure.
- **AGV footprint**: a 0.3 m disc (the paper inflates by the circumscribed radius without giving
  it); paper25's one-cell passages stay open for any radius below 0.5 m.
- **The DWA**: Table 2 limits and Table 3 weights; horizon, footprint margin, sub-target
  switching, the speed profile before corners and the recovery behaviour are agv-nav's own
  (see docs/dwa.md), as the paper gives none of them.
"""
STAT_FIELDS = (
    "time_to_goal",
    "driven_length",
    "wall_time_s",
    "planning_time_ms",
    "turning_points",
    "var_heading",
    "var_v",
    "var_w",
    "min_clearance",
    "replans",
    "dwa_cycle_median_ms",
    "dwa_cycle_p95_ms",
    "path_length",
)

PLAN_FIELDS = ("planning_time_ms", "turning_points", "path_length")

_GRIDS: dict = {}


def _grid(name: str):
    if name not in _GRIDS:
        from services.global_planner import load_map

        _GRIDS[name] = load_map(name)
    return _GRIDS[name]


_MOVING = [False]  # --moving-world: this process's missions run the DWA's moving-world perception


def _warm_up(map_name: str = "paper25", moving: bool = False) -> None:
    """Compile the numba kernels of every planner, the DWA and the sensor once per process, so
    that no mission's planning time includes a JIT compilation."""
    from services.global_planner.improved import WARM_PARTS, warm_up
    from services.runner import run_mission

    _MOVING[0] = bool(moving)

    warm_up(WARM_PARTS)  # the map-update kernels too: the random-obstacle missions replan
    for p in PLANNERS:
        try:
            run_mission(
                _grid(map_name),
                START,
                GOAL,
                planner=p,
                heuristic=HEURISTIC,
                keypoints=KEYPOINTS,
                max_time=0.3,
                check_reachable=False,
            )
        except Exception:  # noqa: BLE001 - a broken planner is reported by its missions, not here
            continue


def _run_task(task: tuple) -> tuple:
    """Worker: one mission. ``task = (key, map, planner, obstacles_json, seed, max_time, keep_trace)``."""
    from services.runner import run_mission
    from sim.metrics import Trace
    from sim.obstacles import Obstacle

    key, map_name, planner, obs_json, seed, max_time, keep = task
    obstacles = msgspec.json.decode(obs_json, type=list[Obstacle])
    tr = Trace()
    dwa = None
    if _MOVING[0]:
        from services.local_dwa import DWAParams

        dwa = DWAParams(moving_world=True)
    try:
        m = run_mission(
            _grid(map_name),
            START,
            GOAL,
            dwa_params=dwa,
            obstacles=obstacles,
            planner=planner,
            heuristic=HEURISTIC,
            keypoints=KEYPOINTS,
            seed=seed,
            max_time=max_time,
            trace=tr,
        )
        out = msgspec.to_builtins(m)
    except Exception as exc:  # a broken planner or controller must not stop the suite: report it
        from services.bench.stack import error_record

        why = f"{type(exc).__name__}: {exc}"
        out = error_record(why, planner=planner, seed=seed, obstacles=len(obstacles))
    return key, out, tr, keep


def _run_task_stack(task: tuple, folder: Path) -> tuple:
    """One mission through the multi-process stack (``agv-nav demo --scenario``, lockstep):
    router, planner, DWA and simulator as four processes over Zenoh."""
    from services.bench.stack import error_record, run_scenario
    from sim.obstacles import Obstacle, Scenario

    key, map_name, planner, obs_json, seed, max_time, keep = task
    obstacles = msgspec.json.decode(obs_json, type=list[Obstacle])
    env, _, sd = key
    name = f"{'free' if sd is None else f'seed{sd}'}-{planner}"
    sc = Scenario(map=map_name, start=START, goal=GOAL, seed=seed, obstacles=obstacles)
    opts = ["--planner", planner, "--heuristic", HEURISTIC, "--keypoints", KEYPOINTS,
            "--max-time", str(max_time)]  # fmt: skip
    out_m, tr, why = run_scenario(sc, folder, name, opts)
    if out_m is None:
        return key, error_record(why, planner=planner, seed=seed, obstacles=len(obstacles)), None, keep
    return key, out_m, tr, keep


def _scenarios(grid, seeds: int, lo: int, hi: int, kind: str, size: float) -> list[tuple[int, list]]:
    """Per seed: the random obstacles near the three planners' obstacle-free routes."""
    from services.global_planner import GlobalPlanner, PlanningError
    from sim.obstacles import random_obstacles
    from sim.params import SimParams

    r = SimParams().robot_radius
    routes = []
    for name in PLANNERS:
        try:
            routes.append(
                np.asarray(
                    GlobalPlanner(grid, algorithm=name, keypoints=KEYPOINTS, robot_radius=r)
                    .plan(START, GOAL)
                    .waypoints
                )
            )
        except (PlanningError, ImportError):
            continue
    if not routes:
        raise RuntimeError("no planner could plan the obstacle-free route to place obstacles on")
    out = []
    for seed in range(seeds):
        n = int(np.random.default_rng(seed).integers(lo, hi + 1))
        out.append(
            (
                seed,
                random_obstacles(
                    grid,
                    routes,
                    n,
                    seed=seed,
                    start_xy=START,
                    goal_xy=GOAL,
                    kind=kind,
                    size=size,
                    robot_radius=r,
                ),
            )
        )
    return out


def run_suite(
    map_name: str,
    seeds: int,
    lo: int,
    hi: int,
    *,
    kind: str = "cell",
    size: float = 1.0,
    workers: int = 2,
    max_time: float = 200.0,
    figure_seed: int = 0,
    progress: bool = True,
    stack: str = "process",
    moving_world: bool = False,
):
    """Run every mission; returns ``(records, traces, scenarios)``.

    ``records``: list of dicts (metrics + ``env``); ``traces[(env, planner)]``: the traces of
    the figure seed (and of the obstacle-free runs); ``scenarios``: ``[(seed, obstacles)]``.
    """
    grid = _grid(map_name)
    scen = _scenarios(grid, seeds, lo, hi, kind, size)
    tasks = [(("obstacle-free", p, None), map_name, p, b"[]", 0, max_time, True) for p in PLANNERS]
    for seed, obs in scen:
        enc = msgspec.json.encode(obs)
        tasks += [
            (("random obstacles", p, seed), map_name, p, enc, seed, max_time, seed == figure_seed)
            for p in PLANNERS
        ]
    records, traces = [], {}
    bar = _progress(len(tasks), progress)
    if stack == "zenoh":
        import tempfile
        from concurrent.futures import ThreadPoolExecutor

        with tempfile.TemporaryDirectory(prefix="agv-nav-bench-paper-") as tmp:
            with ThreadPoolExecutor(max_workers=workers) as pool:
                for res in pool.map(lambda t: _run_task_stack(t, Path(tmp)), tasks):
                    _collect(res, records, traces, bar)
    elif workers > 1:
        ctx = mp.get_context("spawn")
        with ctx.Pool(workers, initializer=_warm_up, initargs=(map_name, moving_world)) as pool:
            results = pool.imap_unordered(_run_task, tasks, chunksize=1)
            for res in results:
                _collect(res, records, traces, bar)
    else:
        _warm_up(map_name, moving_world)
        for t in tasks:
            _collect(_run_task(t), records, traces, bar)
    bar.close()
    records.sort(key=lambda r: (r["env"], r["planner"], -1 if r["seed"] is None else r["seed"]))
    return records, traces, scen


def _collect(res, records, traces, bar) -> None:
    (env, planner, seed), out, tr, keep = res
    out = dict(out, env=env, planner=planner, seed=seed)
    if tr is not None:  # the poses, to compare the two transports mission by mission
        out["_pose"] = (tuple(tr.x), tuple(tr.y), tuple(tr.theta))
    records.append(out)
    if tr is not None and keep:
        traces[(env, planner)] = tr
    bar.advance(note=f"{env} {planner} seed {seed}: {out['status']}")


def _progress(total: int, enabled: bool):
    try:
        from services.bench.progress import Progress
    except ImportError:  # pragma: no cover - the shared bar is part of the repo
        Progress = None
    if Progress is not None:
        return Progress(total=total, label="bench paper", enabled=enabled)

    class _Plain:  # minimal fallback
        def advance(self, note: str = "") -> None: ...
        def close(self) -> None: ...

    return _Plain()


# -- statistics and the report ---------------------------------------------------------------------
def _stats(rows: list[dict], field: str) -> tuple[float, float, int]:
    vals = [r[field] for r in rows if isinstance(r.get(field), int | float) and r.get(field) is not None]
    vals = [float(v) for v in vals if math.isfinite(float(v))]
    if not vals:
        return math.nan, math.nan, 0
    return float(np.mean(vals)), float(np.std(vals)), len(vals)


def summarise(records: list[dict]) -> dict:
    """Per (env, planner): counts, outcome shares and mean/std of each metric."""
    out: dict = {}
    for env in ENVS:
        for p in PLANNERS:
            rows = [r for r in records if r["env"] == env and r["planner"] == p]
            solvable = [r for r in rows if r.get("goal_reachable") is not False]
            unreach = [r for r in rows if r.get("goal_reachable") is False]
            reached = [r for r in solvable if r["reached"]]
            s = {
                "runs": len(rows),
                "solvable": len(solvable),
                "unreachable": len(unreach),
                "reached": len(reached),
                "collisions": int(sum(r.get("collisions", 0) for r in rows)),
                "failures": [
                    (r["seed"], r["status"], r.get("reason", "")) for r in solvable if not r["reached"]
                ],
                "unreachable_outcomes": [(r["seed"], r["status"], r.get("reason", "")) for r in unreach],
            }
            clear = [
                r["min_clearance"]
                for r in rows
                if isinstance(r.get("min_clearance"), float) and math.isfinite(r["min_clearance"])
            ]
            s["min_clearance_min"] = min(clear) if clear else math.nan
            for f in STAT_FIELDS:
                # global-plan figures over every solvable run, the rest over the reached ones
                s[f] = _stats(solvable if f in PLAN_FIELDS else reached, f)
            out[(env, p)] = s
    return out


def _ms(st: tuple[float, float, int], fmt: str = ".2f") -> str:
    m, sd, n = st
    if n == 0 or math.isnan(m):
        return "-"
    return f"{m:{fmt}}" if n == 1 else f"{m:{fmt}} ± {sd:{fmt}}"


def _rel(new: float, old: float) -> str:
    if not (math.isfinite(new) and math.isfinite(old)) or old == 0:
        return "-"
    return f"{100.0 * (new - old) / old:+.1f}%"


def report(
    summary: dict,
    scen: list,
    command: str,
    seeds: int,
    lo: int,
    hi: int,
    bound: float,
    figures: list[str],
    elapsed: float,
) -> str:
    """The Markdown report (docs/bench-paper.md)."""
    today = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    L = [
        f"# Tables 4 and 5 of the paper, reproduced ({today})",
        "",
        f"Command: `{command}`  ",
        f"Code: {_revision()}  ",
        f"Suite wall time: {elapsed:.0f} s.",
        "",
        "Map paper25 (25 x 25 cells of 1 m), start (1.5, 1.5), goal (23.5, 23.5), AGV of Table 2, "
        "DWA weights of Table 3, disc footprint 0.3 m, dt 0.1 s. Obstacle-free runs are deterministic "
        f"(one run each). Random obstacles: {seeds} seeds, {lo} to {hi} single-cell obstacles per seed "
        "near the "
        "three planners' routes, unknown to the planners; the same obstacles for all three hybrids. "
        "Means ± standard deviations are over the reached runs of seeds whose goal is reachable.",
        "",
        "The paper's numbers are printed next to ours; how its tables are read is explained at the end.",
        "",
    ]
    L += _verdict(summary, bound)
    L += [
        "## Table 4: time and path length",
        "",
        "| environment | hybrid | reached | time to goal [s] | driven length [m] | run wall time [s] | "
        "global planning [ms] | turning points | paper: planning time [s] | paper: path length [m] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for env in ENVS:
        for p, label in PLANNERS.items():
            s = summary[(env, p)]
            pt, pl = PAPER_TABLE4[env][p]
            L.append(
                f"| {env} | {label} | {s['reached']}/{s['solvable']} | {_ms(s['time_to_goal'])} | "
                f"{_ms(s['driven_length'])} | {_ms(s['wall_time_s'])} | "
                f"{_ms(s['planning_time_ms'], '.3f')} | "
                f"{_ms(s['turning_points'], '.1f')} | {pt:.2f} | {pl:.2f} |"
            )
    L += [
        "",
        "## Table 5: variances of the motion",
        "",
        "| environment | hybrid | heading [rad²] | v [(m/s)²] | w [(rad/s)²] | "
        "paper: heading | paper: v | paper: w |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for env in ENVS:
        for p, label in PLANNERS.items():
            s = summary[(env, p)]
            h, v, w = PAPER_TABLE5[env][p]
            L.append(
                f"| {env} | {label} | {_ms(s['var_heading'], '.4f')} | {_ms(s['var_v'], '.4f')} | "
                f"{_ms(s['var_w'], '.4f')} | {h:.4f} | {v:.4f} | {w:.4f} |"
            )
    L += [
        "",
        "## Safety and robustness",
        "",
        "| environment | hybrid | solvable seeds reached | collisions | min clearance [m] | replans (mean) | "
        "DWA cycle median / p95 [ms] |",
        "|---|---|---|---|---|---|---|",
    ]
    for env in ENVS:
        for p, label in PLANNERS.items():
            s = summary[(env, p)]
            L.append(
                f"| {env} | {label} | {s['reached']}/{s['solvable']} | {s['collisions']} | "
                f"{s['min_clearance_min']:.3f} | {_ms(s['replans'], '.1f')} | "
                f"{_ms(s['dwa_cycle_median_ms'])} / {_ms(s['dwa_cycle_p95_ms'])} |"
            )
    unreach = sorted(
        {r[0] for p in PLANNERS for r in summary[("random obstacles", p)]["unreachable_outcomes"]}
    )
    L += [
        "",
        f"Unreachable seeds (goal walled off by the random obstacles in the true world): "
        f"{len(unreach)} of {seeds}" + (f": {unreach}." if unreach else "."),
    ]
    for p, label in PLANNERS.items():
        outs = summary[("random obstacles", p)]["unreachable_outcomes"]
        if outs:
            L.append(f"- {label}: " + ", ".join(f"seed {sd} -> {st} ({why})" for sd, st, why in outs))
    fails = [(label, summary[(env, p)]["failures"]) for env in ENVS for p, label in PLANNERS.items()]
    if any(f for _, f in fails):
        L += ["", "Failures on solvable seeds:"]
        for label, f in fails:
            if f:
                L.append(f"- {label}: " + ", ".join(f"seed {sd}: {st} ({why})" for sd, st, why in f))
        L.append(
            "\nEach failed seed's scenario is in `bench-paper-scenarios/seed<S>.json` next to this report; "
            "replay one with `agv-nav run --scenario bench-paper-scenarios/seed<S>.json --planner P`."
        )
    L += [
        "",
        "## Improved A* + DWA against traditional A* + DWA",
        "",
        "| environment | quantity | paper | measured |",
        "|---|---|---|---|",
    ]
    for env in ENVS:
        a, b = summary[(env, "astar")], summary[(env, "improved")]
        pa, pb = PAPER_TABLE4[env]["astar"], PAPER_TABLE4[env]["improved"]
        va, vb = PAPER_TABLE5[env]["astar"], PAPER_TABLE5[env]["improved"]
        L.append(
            f"| {env} | turning points (global path) | -40.0% (abstract) | "
            f"{_rel(b['turning_points'][0], a['turning_points'][0])} |"
        )
        L.append(
            f"| {env} | driven path length | {_rel(pb[1], pa[1])} (abstract: -1.49%) | "
            f"{_rel(b['driven_length'][0], a['driven_length'][0])} |"
        )
        L.append(
            f"| {env} | linear-velocity variance | {_rel(vb[1], va[1])} | "
            f"{_rel(b['var_v'][0], a['var_v'][0])} |"
        )
        L.append(
            f"| {env} | time (paper: planning wall time; ours: time to goal) | {_rel(pb[0], pa[0])} | "
            f"{_rel(b['time_to_goal'][0], a['time_to_goal'][0])} |"
        )
    L += [
        "",
        f"Kinematic bound on obstacle-free paper25 (shortest any-angle path / v_max + v_max / a): "
        f"{bound:.1f} s. Time to goal / bound: "
        + ", ".join(
            f"{label} {summary[('obstacle-free', p)]['time_to_goal'][0] / bound:.2f}"
            for p, label in PLANNERS.items()
        )
        + ".",
    ]
    if figures:
        L += ["", "## Figures", ""] + [f"![{Path(f).stem}](figures/{Path(f).name})" for f in figures]
    L += ["", READING]
    return "\n".join(L) + "\n"


def compare_stacks(process: list[dict], stack: list[dict]) -> dict:
    """Mission by mission: the Zenoh stack's pose trace against the in-process runner's."""
    by = {(r["env"], r["planner"], r["seed"]): r for r in process}
    out = {"missions": 0, "identical": 0, "same_outcome": 0, "worst": 0.0, "differ": []}
    for r in stack:
        p = by.get((r["env"], r["planner"], r["seed"]))
        if p is None:
            continue
        out["missions"] += 1
        outcome = ("reached", "status", "collisions")
        if all(r.get(k) == p.get(k) for k in outcome):
            out["same_outcome"] += 1
        a, b = r.get("_pose"), p.get("_pose")
        if a is not None and b is not None and len(a[0]) == len(b[0]):
            d = max(
                (float(np.max(np.abs(np.subtract(u, v)))) for u, v in zip(a, b, strict=True) if u),
                default=0.0,
            )
            out["worst"] = max(out["worst"], d)
            if d <= 1e-9:
                out["identical"] += 1
                continue
        out["differ"].append((r["env"], r["planner"], r["seed"], r["status"], p["status"]))
        out.setdefault("warnings", []).extend(r.get("_stack_warnings") or [])
    return out


def agreement(cmp: dict, process_s: float, stack_s: float) -> str:
    """The report section: how the stack and the in-process runner agree."""
    L = [
        "## The Zenoh stack against the in-process runner",
        "",
        f"Every mission above ran twice: in process (the cores over the in-memory bus, {process_s:.0f} s "
        f"for the suite) and through the multi-process Zenoh stack in lockstep (router, planner, DWA and "
        f"simulator as four processes, {stack_s:.0f} s).",
        "",
        "| missions | identical pose traces (every step within 1e-9 m) | same outcome | "
        "largest pose difference |",
        "|---|---|---|---|",
        f"| {cmp['missions']} | {cmp['identical']} | {cmp['same_outcome']} | {cmp['worst']:.3g} |",
        "",
    ]
    if cmp["differ"]:
        L.append(
            "Missions whose traces differ: "
            + ", ".join(f"{e} {p} seed {sd} (stack {a}, in process {b})" for e, p, sd, a, b in cmp["differ"])
            + "."
        )
        warn = cmp.get("warnings") or []
        L += ["", "A wall-clock limit decided in those runs (a node waited too long for another on the "
              "loaded machine):", "", *[f"    {w}" for w in warn[:10]]] if warn else [
              "", "None of their nodes logged a wall-clock fallback (a dead-node timeout, a failed query, "
              "a late scan)."]  # fmt: skip
    else:
        L.append("They agree: the two transports gave the same trace for every mission.")
    return "\n".join(L) + "\n"


def stack_tables(summary: dict, records: list[dict]) -> str:
    """Tables 4 and 5 and the safety figures, as measured through the Zenoh stack."""
    speeds = [float(r["sim_speed"]) for r in records if isinstance(r.get("sim_speed"), float)]
    L = ["### Through the Zenoh stack: Tables 4 and 5", "",
         "| environment | hybrid | reached | collisions | time to goal [s] | driven length [m] | "
         "heading [rad²] | v [(m/s)²] | w [(rad/s)²] | replans (mean) |",
         "|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for env in ENVS:
        for p, label in PLANNERS.items():
            st = summary[(env, p)]
            L.append(
                f"| {env} | {label} | {st['reached']}/{st['solvable']} | {st['collisions']} | "
                f"{_ms(st['time_to_goal'])} | {_ms(st['driven_length'])} | {_ms(st['var_heading'], '.4f')} | "
                f"{_ms(st['var_v'], '.4f')} | {_ms(st['var_w'], '.4f')} | {_ms(st['replans'], '.1f')} |"
            )
    if speeds:
        L += ["", f"Lockstep speed through the stack: median {np.median(speeds):.0f}x real time "
              f"(missions {min(speeds):.0f}-{max(speeds):.0f}x, {len(speeds)} missions, two stacks at a time "
              "on this 2-core machine)."]  # fmt: skip
    L += ["", "The in-process tables follow; they are the same numbers wherever the traces are identical.",
          ""]  # fmt: skip
    return "\n".join(L) + "\n"


def _revision() -> str:
    """The git commit the suite ran on, and whether the code had uncommitted changes."""
    import subprocess

    root = Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--", "services", "sim", "messages"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown (not a git checkout)"
    return f"commit {head}" + (" plus uncommitted changes in the working tree" if dirty else "")


def _verdict(summary: dict, bound: float) -> list[str]:
    """The issue's targets, each with what was measured and whether it is met."""
    rows = []
    solvable = sum(summary[(e, p)]["solvable"] for e in ENVS for p in PLANNERS)
    reached = sum(summary[(e, p)]["reached"] for e in ENVS for p in PLANNERS)
    coll = sum(summary[(e, p)]["collisions"] for e in ENVS for p in PLANNERS)
    clear = min(summary[(e, p)]["min_clearance_min"] for e in ENVS for p in PLANNERS)
    free = summary[("obstacle-free", "improved")]["time_to_goal"][0]
    a = {e: summary[(e, "astar")] for e in ENVS}
    b = {e: summary[(e, "improved")] for e in ENVS}

    def yes(ok: bool) -> str:
        return "met" if ok else "**not met**"

    rows.append(
        (
            "reached wherever a path exists (all runs)",
            f"{reached}/{solvable}",
            yes(reached == solvable),
        )
    )
    rows.append(("collisions (all runs)", str(coll), yes(coll == 0)))
    rows.append(("minimum clearance never below 0", f"{clear:.3f} m", yes(clear >= 0)))
    rows.append(
        (
            "obstacle-free time to goal (improved) <= 1.3 x bound",
            f"{free:.1f} s = {free / bound:.2f} x {bound:.1f} s",
            yes(free <= 1.3 * bound),
        )
    )
    for label, field in (
        ("fewer turning points", "turning_points"),
        ("shorter driven path", "driven_length"),
        ("lower linear-velocity variance", "var_v"),
    ):
        parts = [
            f"{e}: {b[e][field][0]:.4g} vs {a[e][field][0]:.4g} ({_rel(b[e][field][0], a[e][field][0])})"
            for e in ENVS
        ]
        rows.append(
            (
                f"improved vs traditional: {label}",
                "; ".join(parts),
                yes(all(b[e][field][0] < a[e][field][0] for e in ENVS)),
            )
        )
    out = ["## Targets", "", "| target | measured | |", "|---|---|---|"]
    out += [f"| {t} | {m} | {v} |" for t, m, v in rows]
    return out + [""]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seeds", type=int, default=100, help="random-obstacle seeds (default 100)")
    parser.add_argument("--obstacles", default="5-20", help="obstacles per seed, LO-HI (default 5-20)")
    parser.add_argument("--obstacle-kind", choices=("cell", "disc"), default="cell")
    parser.add_argument("--obstacle-size", type=float, default=1.0, help="cells per side or disc radius [m]")
    parser.add_argument("--map", default="paper25")
    parser.add_argument("--workers", type=int, default=2, help="processes (spawn); 1 = in this process")
    parser.add_argument("--max-time", type=float, default=200.0, help="simulated time limit per mission [s]")
    parser.add_argument("--figure-seed", type=int, default=0, help="seed drawn in the figures")
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="write bench-paper.md and figures/*.png into this directory (e.g. docs)",
    )
    parser.add_argument(
        "--stack",
        choices=("process", "zenoh"),
        default="process",
        help="process: the cores over the in-memory bus (default); zenoh: also every mission through the "
        "multi-process stack in lockstep (agv-nav demo), with the tables of both and their agreement",
    )
    parser.add_argument(
        "--moving-world",
        action="store_true",
        help="in process: run the DWA with its moving-world perception (clearing, tracking, prediction) "
        "in this static suite too, as a DWA started with --moving-world would (does it cost missions?)",
    )
    parser.add_argument("--json", action="store_true", help="print every mission's metrics as JSON lines")
    parser.add_argument("--no-progress", action="store_true")


def _save_failed_scenarios(folder: Path, map_name: str, records: list[dict], scen: dict) -> None:
    """One replayable scenario file per random-obstacle seed that some hybrid did not finish."""
    from sim.obstacles import Scenario, save_scenario

    seeds = sorted({r["seed"] for r in records if r["env"] == "random obstacles" and not r["reached"]})
    if not seeds:
        return
    folder.mkdir(parents=True, exist_ok=True)
    for seed in seeds:
        reach = next((r.get("goal_reachable") for r in records if r["seed"] == seed), None)
        save_scenario(
            folder / f"seed{seed}.json",
            Scenario(
                map=map_name, start=START, goal=GOAL, seed=seed, reachable=reach, obstacles=list(scen[seed])
            ),
        )


def _shortest_length(map_name: str) -> float:
    """Length [m] of the shortest any-angle path (key points at the obstacle corners), for the
    kinematic bound on the time to goal; NaN when that planner mode is unavailable."""
    from services.global_planner import GlobalPlanner, PlanningError

    try:
        gp = GlobalPlanner(_grid(map_name), algorithm="improved", keypoints="corners", heuristic="euclidean")
        return float(gp.plan(START, GOAL).length)
    except (PlanningError, ImportError, ValueError):
        return math.nan


def _range(text: str) -> tuple[int, int]:
    try:
        lo, _, hi = text.partition("-")
        lo_i, hi_i = int(lo), int(hi or lo)
    except ValueError:
        raise ValueError(f"--obstacles expects LO-HI, e.g. 5-20, got {text!r}") from None
    if lo_i < 0 or hi_i < lo_i:
        raise ValueError(f"--obstacles expects 0 <= LO <= HI, got {text!r}")
    return lo_i, hi_i


def main(args: argparse.Namespace) -> int:
    from services.bench.figures import plot_fig11, plot_fig12
    from sim.params import SimParams

    try:
        lo, hi = _range(args.obstacles)
    except ValueError as exc:
        print(f"agv-nav bench paper: {exc}", file=sys.stderr)
        return 2
    if args.seeds < 0 or args.workers < 1:
        print("agv-nav bench paper: --seeds must be >= 0 and --workers >= 1", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    records, traces, scen = run_suite(
        args.map,
        args.seeds,
        lo,
        hi,
        kind=args.obstacle_kind,
        size=args.obstacle_size,
        workers=args.workers,
        max_time=args.max_time,
        figure_seed=args.figure_seed,
        progress=not args.no_progress,
        moving_world=args.moving_world,
    )
    elapsed = time.perf_counter() - t0
    stack_part = ""
    if args.stack == "zenoh":
        t1 = time.perf_counter()
        s_records, _, _ = run_suite(
            args.map, args.seeds, lo, hi, kind=args.obstacle_kind, size=args.obstacle_size,
            workers=args.workers, max_time=args.max_time, figure_seed=args.figure_seed,
            progress=not args.no_progress, stack="zenoh",
        )  # fmt: skip
        s_elapsed = time.perf_counter() - t1
        cmp = compare_stacks(records, s_records)
        stack_part = agreement(cmp, elapsed, s_elapsed) + "\n" + stack_tables(summarise(s_records), s_records)
    summary = summarise(records)
    sp = SimParams()
    lengths = [
        r["path_length"]
        for r in records
        if r["env"] == "obstacle-free"
        and isinstance(r.get("path_length"), float)
        and math.isfinite(r["path_length"])
    ]
    shortest = _shortest_length(args.map)
    if math.isfinite(shortest):
        lengths.append(shortest)
    bound = (min(lengths) / sp.v_max + sp.v_max / sp.a_v) if lengths else math.nan
    figures: list[str] = []
    if args.out is not None:
        fig_dir = args.out / "figures"
        fig_dir.mkdir(parents=True, exist_ok=True)
        grid = _grid(args.map)
        obs = dict(scen).get(args.figure_seed, [])
        free = {p: traces[("obstacle-free", p)] for p in PLANNERS if ("obstacle-free", p) in traces}
        rand = {p: traces[("random obstacles", p)] for p in PLANNERS if ("random obstacles", p) in traces}
        envs11 = {"obstacle-free": ([], free), f"random obstacles (seed {args.figure_seed})": (obs, rand)}
        figures.append(str(plot_fig11(fig_dir / "paper_fig11.png", grid, envs11, PLANNERS, START, GOAL)))
        envs12 = {"obstacle-free": free, f"random obstacles (seed {args.figure_seed})": rand}
        figures.append(str(plot_fig12(fig_dir / "paper_fig12.png", envs12, PLANNERS)))
    command = (
        "agv-nav bench paper " + " ".join(a for a in sys.argv[3:])
        if sys.argv[1:3] == ["bench", "paper"]
        else f"agv-nav bench paper --seeds {args.seeds} --obstacles {args.obstacles}"
    )
    text = report(summary, scen, command.strip(), args.seeds, lo, hi, bound, figures, elapsed)
    if args.moving_world:
        head, sep, tail = text.partition("## Targets")
        text = (
            head
            + (
                "The DWA ran with its moving-world perception on (`--moving-world`: clearing, tracking "
                "and prediction of the sensed points), in this world with no moving obstacle.\n\n"
            )
            + sep
            + tail
        )
    if stack_part:
        head, sep, tail = text.partition("## Table 4")
        text = head + stack_part + "\n" + sep + tail
    if args.out is not None:
        (args.out / "bench-paper.md").write_text(text)
        _save_failed_scenarios(args.out / "bench-paper-scenarios", args.map, records, dict(scen))
    if args.json:
        for r in records:
            print(msgspec.json.encode({k: v for k, v in r.items() if not k.startswith("_")}).decode())
    else:
        print(text)
    return 0
