"""``agv-nav plan``: plan one path, or every query of a Moving AI ``.scen`` file.

Exit codes: 0 all plans found, 1 a planning failure (no path, occupied or off-map start or
goal), 2 bad arguments or unreadable files.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from services.core.args import xy_arg

from . import registry
from .registry import add_tolerance_argument

# the choices, from the planner registry
ALGORITHMS = registry.algorithms()
HEURISTICS = registry.HEURISTICS
KEYPOINTS = registry.KEYPOINT_MODES


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--map",
        required=True,
        metavar="FILE",
        help="a .map, ROS .yaml, .png/.pgm (with --resolution) or a bundled name (paper25, warehouse)",
    )
    parser.add_argument("--start", type=xy_arg, metavar="X,Y", help="start in metres")
    parser.add_argument("--goal", type=xy_arg, metavar="X,Y", help="goal in metres")
    parser.add_argument(
        "--scen",
        metavar="FILE",
        help="plan every query of a Moving AI .scen file (cell centres) instead of --start/--goal",
    )
    parser.add_argument("--limit", type=int, metavar="N", help="only the first N queries of --scen")
    parser.add_argument(
        "--algorithm", choices=ALGORITHMS, default=registry.DEFAULT_ALGORITHM, help="default: %(default)s"
    )
    defaults = ", ".join(f"{s.heuristic} for {s.name}" for s in registry.PLANNERS.values())
    parser.add_argument(
        "--heuristic",
        choices=HEURISTICS,
        default=None,
        help=f"default: {defaults} (manhattan: the paper's eq. 3)",
    )
    registry.add_keypoints_argument(parser)
    parser.add_argument(
        "--radius",
        type=float,
        default=0.0,
        metavar="R",
        help="robot circumscribed radius [m] for obstacle inflation (default: 0)",
    )
    add_tolerance_argument(parser, float)  # a bad value: a bad_request result, like any bad input
    parser.add_argument("--resolution", type=float, metavar="R", help="[m/cell] for plain images")
    parser.add_argument("--json", action="store_true", help="one JSON object per plan on stdout")


def _fail(args: argparse.Namespace, code: str, message: str, exit_code: int) -> int:
    if args.json:
        print(json.dumps({"ok": False, "error": code, "message": message}))
    else:
        print(f"agv-nav plan: {message}", file=sys.stderr)
    return exit_code


def _human(res: Any, label: str) -> str:
    lines = [
        f"{label}: {res.length:.3f} m, {res.turning_points} turning points, "
        f"{res.expanded} nodes expanded, {res.planning_time_ms:.2f} ms",
        "waypoints [m]:",
    ]
    lines += [f"  {x:10.3f} {y:10.3f}" for x, y in res.waypoints]
    return "\n".join(lines)


def main(args: argparse.Namespace) -> int:
    from .errors import PlanningError
    from .maps import MapFormatError, load_map, load_scen
    from .planner import GlobalPlanner

    if args.scen is None and (args.start is None or args.goal is None):
        return _fail(args, "bad_request", "give --start and --goal, or --scen", 2)
    if args.scen is not None and (args.start is not None or args.goal is not None):
        return _fail(args, "bad_request", "--scen and --start/--goal are exclusive", 2)
    if args.limit is not None and args.limit < 0:
        return _fail(args, "bad_request", f"--limit must be >= 0, got {args.limit}", 2)
    try:
        grid = load_map(args.map, resolution=args.resolution)
        scen = load_scen(args.scen) if args.scen is not None else None
        planner = GlobalPlanner(
            grid,
            algorithm=args.algorithm,
            heuristic=args.heuristic,
            keypoints=args.keypoints,
            robot_radius=args.radius,
            tolerance=args.tolerance,
        )
    except (MapFormatError, OSError) as exc:
        return _fail(args, "bad_request", str(exc), 2)
    except PlanningError as exc:
        return _fail(args, exc.code, str(exc), 2)
    label = f"{args.algorithm} (heuristic {planner.heuristic}"
    label += f", keypoints {args.keypoints})" if args.algorithm == "improved" else ")"

    queries: list[tuple[Any, Any, Any]]
    if scen is None:
        queries = [(None, args.start, args.goal)]
    else:
        if scen and (scen[0].width, scen[0].height) != (grid.width, grid.height):
            return _fail(
                args,
                "bad_request",
                f"{args.scen} is for a {scen[0].width} x {scen[0].height} map, "
                f"{args.map} is {grid.width} x {grid.height}",
                2,
            )
        if args.limit is not None:
            scen = scen[: args.limit]
        queries = [(s, grid.cell_center(*s.start), grid.cell_center(*s.goal)) for s in scen]
    failures = 0
    for k, (s, start, goal) in enumerate(queries):
        extra: dict[str, Any] = {} if s is None else {"query": k, "optimal": s.optimal}
        try:
            res = planner.plan(start, goal)
        except PlanningError as exc:
            failures += 1
            if args.json:
                print(json.dumps({"ok": False, "algorithm": args.algorithm, **exc.to_dict(), **extra}))
            else:
                where = "" if s is None else f"query {k}: "
                print(f"agv-nav plan: {where}{exc.code}: {exc}", file=sys.stderr)
            continue
        if args.json:
            print(json.dumps(res.to_dict() | extra))
        elif s is None:
            print(_human(res, label))
        else:
            print(
                f"query {k}: {res.length:.3f} m (optimal octile {s.optimal:.3f}), "
                f"{res.turning_points} turning points, {res.expanded} expanded, {res.planning_time_ms:.2f} ms"
            )
    return 1 if failures else 0
