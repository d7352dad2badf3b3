"""``agv-nav bench planners``: our planners and the peers on the same queries, in one run.

Maps: the bundled ``paper25`` (the paper's query (1.5, 1.5) -> (23.5, 23.5) plus random free
pairs) and every ``.map`` with a ``.scen`` in ``--maps DIR`` (default
``../shared/benchmarks/movingai`` next to the repository if it exists, else the bundled
warehouse map). Queries of a ``.scen``: half from the hardest buckets, half from the middle
bucket, at cell centres, 1 m/cell, no inflation (the ``.scen`` optimum is for the raw map).

Per map and planner: preprocessing, query median / p95 wall time (the same stopwatch around
every planner and peer), success share, length / octile optimum, collision-free share (the
conservative ``los.path_free`` on the returned polyline, un-inflated map), turning points.
The figures are printed, never asserted.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from services.global_planner import registry
from services.global_planner.registry import tolerance_arg

DEFAULT_PLANNERS = (
    "astar:manhattan",
    "astar:octile",
    "improved-cells",
    "improved-corners",
    "improved-corners@0",
    "improved-corners@0.005",
    "improved-cells:manhattan",
    "improved-paper:manhattan",
    "theta",
    "pyastar2d",
    "pathfinding",
)
PEERS = ("pyastar2d", "pathfinding")
REPO = Path(__file__).resolve().parents[2]
DEFAULT_MAPS = REPO.parent / "shared" / "benchmarks" / "movingai"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--maps",
        metavar="DIR",
        help="folder of Moving AI .map + .scen files (default: "
        "../shared/benchmarks/movingai next to the repo if present, else bundled maps only)",
    )
    parser.add_argument(
        "--queries", type=int, default=10, metavar="N", help="queries per map (default: %(default)s)"
    )
    parser.add_argument(
        "--planners",
        default=",".join(DEFAULT_PLANNERS),
        metavar="LIST",
        help="comma-separated: astar[:heuristic], improved-cells|corners|paper[:heuristic][@tolerance], "
        "theta[:heuristic], pyastar2d, pathfinding (default: %(default)s)",
    )
    parser.add_argument(
        "--heuristic",
        default=None,
        metavar="H",
        help="heuristic of improved/theta entries without ':H' (default: the planner's default)",
    )
    parser.add_argument(
        "--peer-limit",
        type=int,
        default=5,
        metavar="N",
        help="at most N queries per map for the slow pure-Python pathfinding peer (default: %(default)s)",
    )
    parser.add_argument(
        "--only", metavar="NAMES", help="comma-separated map names (stems) to run, e.g. paper25,arena2"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the random paper25 queries")
    parser.add_argument("--json", action="store_true", help="print the results as JSON instead of Markdown")
    parser.add_argument("--markdown-out", metavar="FILE", help="also write the Markdown report to FILE")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


# -- queries ----------------------------------------------------------------------------------
@dataclass
class MapCase:
    name: str
    grid: Any
    queries: list[tuple[tuple[float, float], tuple[float, float], float]]  # start, goal [cells], optimum
    optimum_source: str


def pick_scenarios(scen: list, n: int) -> list:
    """``n // 2`` from the hardest buckets down, the rest from the middle bucket (evenly spread)."""
    if not scen or n <= 0:
        return []
    by_bucket: dict[int, list] = {}
    for s in scen:
        by_bucket.setdefault(s.bucket, []).append(s)
    buckets = sorted(by_bucket)
    top: list = []
    for b in reversed(buckets):
        top.extend(by_bucket[b])
        if len(top) >= n - n // 2:
            break
    top = top[: n - n // 2]
    mid_pool = by_bucket[buckets[len(buckets) // 2]]
    taken = {id(s) for s in top}
    mid_pool = [s for s in mid_pool if id(s) not in taken]
    k = min(n // 2, len(mid_pool))
    idx = np.linspace(0, len(mid_pool) - 1, k).round().astype(int) if k else np.zeros(0, dtype=int)
    return top + [mid_pool[int(i)] for i in idx]


def _scen_for(maps_dir: Path) -> list[tuple[Path, Path]]:
    """``(map, scen)`` pairs: each ``.scen``'s map column names its map file."""
    pairs = []
    for scen in sorted(maps_dir.glob("*.scen")):
        for line in scen.read_text(encoding="ascii").splitlines():
            cols = line.split("\t")
            if len(cols) == 9:
                m = maps_dir / Path(cols[1]).name
                if m.exists():
                    pairs.append((m, scen))
                break
    return pairs


def paper25_case(n: int, seed: int) -> MapCase:
    from services.global_planner.astar import astar, path_length
    from services.global_planner.maps import load_map

    grid = load_map("paper25")
    rng = np.random.default_rng(seed)
    free = np.argwhere(~grid.blocked)  # (j, i)
    pairs = [((1, 1), (23, 23))]
    while len(pairs) < max(n, 1):
        a, b = free[rng.choice(len(free), 2, replace=False)]
        pairs.append(((int(a[1]), int(a[0])), (int(b[1]), int(b[0]))))
    queries = []
    for s, g in pairs[: max(n, 1)]:
        opt = path_length(astar(grid.blocked, s, g, "octile")[0])
        queries.append(((s[0] + 0.5, s[1] + 0.5), (g[0] + 0.5, g[1] + 0.5), opt))
    return MapCase("paper25", grid, queries, "octile A* (ours)")


def movingai_case(map_path: Path, scen_path: Path, n: int) -> MapCase:
    from services.global_planner.maps import load_map, load_scen

    grid = load_map(map_path)
    picked = pick_scenarios(load_scen(scen_path), n)
    return MapCase(map_path.stem, grid, [(s.start_xy, s.goal_xy, s.optimal) for s in picked], scen_path.name)


# -- runners ----------------------------------------------------------------------------------
class Runner:
    """Prepare once per map, then answer queries in cell units: ``(points | None, expanded)``."""

    label = ""
    limit: int | None = None

    def prepare(self, grid: Any) -> None:
        raise NotImplementedError

    def query(
        self, start: tuple[float, float], goal: tuple[float, float]
    ) -> tuple[np.ndarray | None, int | None]:
        raise NotImplementedError

    def time_updates(self, rng: np.random.Generator, rounds: int = 3) -> float:
        """Median [ms] of a map update of 3 random cells (blocked, then freed again); NaN if none."""
        return math.nan


class OursRunner(Runner):
    def __init__(
        self, label: str, algorithm: str, keypoints: str, heuristic: str, tolerance: float | None = None
    ) -> None:
        self.label, self.algorithm, self.keypoints, self.heuristic = label, algorithm, keypoints, heuristic
        self.tolerance = tolerance
        if algorithm == "improved":  # every key-point kernel (updates, landmarks): none compiles when timed
            from services.global_planner.improved import WARM_PARTS, warm_up

            warm_up(WARM_PARTS)

    def prepare(self, grid: Any) -> None:
        from services.global_planner.planner import GlobalPlanner

        self.planner = GlobalPlanner(
            grid,
            algorithm=self.algorithm,
            keypoints=self.keypoints,
            heuristic=self.heuristic,
            tolerance=self.tolerance,
        )

    def query(self, start, goal):
        from services.global_planner.errors import PlanningError

        try:
            res = self.planner.plan(start, goal)
        except PlanningError:
            return None, None
        return np.asarray(res.waypoints), res.expanded

    def time_updates(self, rng: np.random.Generator, rounds: int = 3) -> float:
        free = np.argwhere(~self.planner.grid.blocked)[:, ::-1]
        times = []
        for _ in range(rounds):
            cells = free[rng.choice(len(free), 3, replace=False)]
            for kw in ({"blocked": cells}, {"freed": cells}):
                t0 = time.perf_counter()
                self.planner.update(**kw)
                times.append((time.perf_counter() - t0) * 1e3)
        return float(np.median(times))


class PyAstar2dRunner(Runner):
    label = "pyastar2d"

    def prepare(self, grid: Any) -> None:
        import pyastar2d

        self._astar = pyastar2d.astar_path
        self.weights = np.where(grid.blocked, np.inf, 1.0).astype(np.float32)

    def query(self, start, goal):
        s = (int(start[1]), int(start[0]))  # (row, col)
        g = (int(goal[1]), int(goal[0]))
        path = self._astar(self.weights, s, g, allow_diagonal=True)
        if path is None:
            return None, None
        return path[:, ::-1].astype(float) + 0.5, None


class PathfindingRunner(Runner):
    label = "pathfinding"

    def __init__(self, limit: int) -> None:
        self.limit = limit

    def prepare(self, grid: Any) -> None:
        from pathfinding.core.diagonal_movement import DiagonalMovement
        from pathfinding.core.grid import Grid as PfGrid
        from pathfinding.finder.a_star import AStarFinder

        self.pf_grid = PfGrid(matrix=(~grid.blocked).astype(int).tolist())
        self.finder = AStarFinder(diagonal_movement=DiagonalMovement.only_when_no_obstacle)

    def query(self, start, goal):
        self.pf_grid.cleanup()  # required between searches: part of a query's cost
        path, runs = self.finder.find_path(
            self.pf_grid.node(int(start[0]), int(start[1])),
            self.pf_grid.node(int(goal[0]), int(goal[1])),
            self.pf_grid,
        )
        if not path:
            return None, None
        return np.array([(n.x + 0.5, n.y + 0.5) for n in path], dtype=float), int(runs)


def make_runners(spec: str, heuristic: str | None, peer_limit: int) -> tuple[list[Runner], list[str]]:
    """Parse ``--planners``; peers that are not installed are skipped with a note."""
    import importlib.util

    runners: list[Runner] = []
    notes: list[str] = []
    for item in [s.strip() for s in spec.split(",") if s.strip()]:
        head, at, tol_text = item.partition("@")  # NAME[:HEURISTIC][@TOLERANCE]
        name, _, heur = head.partition(":")
        tol: float | None = None
        if at:
            weighted = registry.PLANNERS.get(name.partition("-")[0])
            if weighted is None or not weighted.weighted:
                raise SystemExit(f"agv-nav bench planners: bad planner {item!r} (@T: improved planners only)")
            try:
                tol = tolerance_arg(tol_text)
            except argparse.ArgumentTypeError as exc:
                raise SystemExit(f"agv-nav bench planners: bad planner {item!r} (@T: {exc})") from None
        if name in PEERS:
            if importlib.util.find_spec(name) is None:
                notes.append(f"peer {name} is not installed (pip install 'agv-nav[bench]'): skipped")
                continue
            runners.append(PyAstar2dRunner() if name == "pyastar2d" else PathfindingRunner(peer_limit))
            continue
        algo, _, mode = name.partition("-")
        entry = registry.PLANNERS.get(algo)
        if entry is None or (mode and not entry.keypoints):
            raise SystemExit(f"agv-nav bench planners: unknown planner {item!r}")
        if entry.keypoints and not mode:
            mode = registry.DEFAULT_KEYPOINTS
        h = heur or heuristic or entry.heuristic
        label = f"{algo}{'-' + mode if mode else ''}:{h}" + (f"@{tol:g}" if tol is not None else "")
        runners.append(OursRunner(label, algo, mode or registry.DEFAULT_KEYPOINTS, h, tol))
    return runners, notes


# -- measuring --------------------------------------------------------------------------------
@dataclass
class Stats:
    prep_ms: float = math.nan
    times_ms: list[float] = field(default_factory=list)
    ok: int = 0
    ratios: list[float] = field(default_factory=list)
    collision_free: list[bool] = field(default_factory=list)
    turning: list[int] = field(default_factory=list)
    expanded: list[int] = field(default_factory=list)
    update_ms: float = math.nan
    lengths: list[float] = field(default_factory=list)  # per query, NaN when it failed
    error: str = ""

    def summary(self) -> dict[str, Any]:
        n = len(self.times_ms)
        t = np.asarray(self.times_ms) if n else np.array([math.nan])

        def mean(v: list) -> float:
            return float(np.mean(v)) if v else math.nan

        return {
            "preprocessing_ms": self.prep_ms,
            "queries": n,
            "median_ms": float(np.median(t)),
            "p95_ms": float(np.percentile(t, 95)),
            "success": self.ok / n if n else math.nan,
            "length_ratio_mean": mean(self.ratios),
            "length_ratio_max": float(max(self.ratios)) if self.ratios else math.nan,
            "collision_free": mean(self.collision_free),
            "turning_points_mean": mean(self.turning),
            "expanded_mean": mean(self.expanded),
            "update_ms": self.update_ms,
            "lengths": self.lengths,
            "error": self.error,
        }


def run_case(case: MapCase, runners: list[Runner], bar: Any, path_free: Any) -> dict[str, dict[str, Any]]:
    from services.global_planner.planner import count_turning_points

    out: dict[str, dict[str, Any]] = {}
    for r in runners:
        st = Stats()
        queries = case.queries[: r.limit] if r.limit is not None else case.queries
        try:
            t0 = time.perf_counter()
            r.prepare(case.grid)
            st.prep_ms = (time.perf_counter() - t0) * 1e3
        except Exception as exc:  # a broken planner must not stop the others: report it
            st.error = f"prepare: {type(exc).__name__}: {exc}"
            bar.advance(len(case.queries), note=f"{case.name} {r.label}")
            out[r.label] = st.summary()
            continue
        for start, goal, opt in queries:
            try:
                t0 = time.perf_counter()
                pts, expanded = r.query(start, goal)
                st.times_ms.append((time.perf_counter() - t0) * 1e3)
            except Exception as exc:  # recorded, not fatal (see above)
                st.error = f"query: {type(exc).__name__}: {exc}"
                st.times_ms.append(math.nan)
                pts, expanded = None, None
            bar.advance(note=f"{case.name} {r.label}")
            if pts is None:
                st.lengths.append(math.nan)
                continue
            st.ok += 1
            length = float(np.hypot(*np.diff(pts, axis=0).T).sum()) if len(pts) > 1 else 0.0
            st.lengths.append(length)
            if opt > 0:
                st.ratios.append(length / opt)
            if path_free is not None:
                st.collision_free.append(bool(path_free(case.grid.blocked, pts / case.grid.resolution)))
            st.turning.append(count_turning_points(pts))
            if expanded is not None:
                st.expanded.append(int(expanded))
        bar.advance(len(case.queries) - len(queries))
        try:  # after the queries: an update changes the map the next runner would see
            st.update_ms = r.time_updates(np.random.default_rng(0))
        except Exception as exc:  # recorded, not fatal
            st.error = f"update: {type(exc).__name__}: {exc}"
        out[r.label] = st.summary()
    return out


EXACT = "improved-corners:euclidean@0"  # the exact any-angle (Euclidean) shortest path
TRADITIONAL = "astar:manhattan"  # the paper's traditional A*


def _ratios(res: dict[str, dict[str, Any]]) -> dict[str, dict[str, float]]:
    """Same-run ratios per any-angle planner: median time / pyastar2d and / traditional A*
    (only when it answered every query), turning points relative to traditional A*, and mean
    and maximum length / the exact Euclidean optimum (``EXACT``) on the same queries."""
    out: dict[str, dict[str, float]] = {}
    trad, peer, exact = res.get(TRADITIONAL), res.get("pyastar2d"), res.get(EXACT)
    for k, v in res.items():
        if not k.startswith(("improved", "theta")):
            continue
        row: dict[str, float] = {}
        complete = v["success"] == 1.0  # a planner that fails fast is not faster
        if peer:
            row["time / pyastar2d"] = v["median_ms"] / peer["median_ms"] if complete else math.nan
        if trad:
            row["time / traditional A*"] = v["median_ms"] / trad["median_ms"] if complete else math.nan
            if trad["turning_points_mean"]:
                row["turning points vs traditional A*"] = (
                    v["turning_points_mean"] / trad["turning_points_mean"] - 1.0
                )
        if exact and k != EXACT:
            n = min(len(v["lengths"]), len(exact["lengths"]))
            r = np.array(v["lengths"][:n]) / np.array(exact["lengths"][:n])
            ok = np.isfinite(r).any()
            row["length / exact Euclidean"] = float(np.nanmean(r)) if ok else math.nan
            row["length / exact Euclidean, max"] = float(np.nanmax(r)) if ok else math.nan
        out[k] = row
    return out


# -- report (services/bench/planners_report.py) ------------------------------------------------
def _command(args: argparse.Namespace) -> str:
    """The command line that reproduces this run (non-default options only)."""
    parts = ["agv-nav bench planners"]
    if args.maps:
        parts.append(f"--maps {args.maps}")
    parts.append(f"--queries {args.queries}")
    if args.planners != ",".join(DEFAULT_PLANNERS):
        parts.append(f"--planners {args.planners}")
    for opt in ("heuristic", "only"):
        if getattr(args, opt):
            parts.append(f"--{opt} {getattr(args, opt)}")
    if args.peer_limit != 5:
        parts.append(f"--peer-limit {args.peer_limit}")
    if args.seed:
        parts.append(f"--seed {args.seed}")
    return " ".join(parts)


def main(args: argparse.Namespace) -> int:
    from services.bench.planners_report import document, jsonable, markdown, targets
    from services.bench.progress import Progress
    from services.global_planner.maps import bundled_path

    if args.queries < 1 or args.peer_limit < 0:
        print("agv-nav bench planners: --queries must be >= 1 and --peer-limit >= 0", file=sys.stderr)
        return 2
    runners, notes = make_runners(args.planners, args.heuristic, args.peer_limit)
    from services.core.geometry import path_free

    maps_dir = Path(args.maps) if args.maps else (DEFAULT_MAPS if DEFAULT_MAPS.is_dir() else None)
    if args.maps and not Path(args.maps).is_dir():
        print(f"agv-nav bench planners: --maps {args.maps} is not a folder", file=sys.stderr)
        return 2
    if maps_dir is None:
        notes.append(
            "no --maps DIR and no ../shared/benchmarks/movingai next to the repo: bundled maps only "
            "(pass --maps DIR with Moving AI .map + .scen files for the full benchmark)"
        )
        pairs = [(bundled_path("warehouse"), bundled_path("warehouse", "scen"))]
    else:
        pairs = _scen_for(maps_dir)
    only = set(args.only.split(",")) if args.only else None
    cases = [paper25_case(args.queries, args.seed)] if not only or "paper25" in only else []
    cases += [movingai_case(m, s, args.queries) for m, s in pairs if not only or m.stem in only]
    if any(isinstance(r, PathfindingRunner) for r in runners):
        notes.append(f"pathfinding (pure Python) runs at most --peer-limit {args.peer_limit} queries per map")
    notes.append(
        "times are wall-clock per query around each call, the same stopwatch for all; "
        "paths at cell centres, 1 m cells, no inflation"
    )
    # load compiled kernels once, outside the timings
    warm = paper25_case(1, 0)
    for r in runners:
        try:
            r.prepare(warm.grid)
            r.query(*warm.queries[0][:2])
        except Exception:  # reported by the timed run below
            pass
    total = sum(len(c.queries) for c in cases) * len(runners)
    report: dict[str, Any] = {
        "date": dt.date.today().isoformat(),
        "command": _command(args),
        "maps": [],
        "notes": notes,
    }
    with Progress(total, label="bench planners", enabled=not args.no_progress) as bar:
        for case in cases:
            res = run_case(case, runners, bar, path_free)
            report["maps"].append(
                {
                    "map": case.name,
                    "size": [case.grid.width, case.grid.height],
                    "queries": len(case.queries),
                    "optimum": case.optimum_source,
                    "planners": res,
                    "ratios": _ratios(res),
                }
            )
    text = markdown(report)
    if args.markdown_out:
        Path(args.markdown_out).write_text(document(report, text), encoding="utf-8")
    if args.json:
        print(json.dumps(jsonable(report), indent=1, allow_nan=False))
    else:
        print(text + "\nTargets\n\n" + targets(report))
    return 0
