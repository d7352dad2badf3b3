"""``agv-nav sim``: build the world (``services.scenario``), then serve it (``sim.node``).

The world builder plans the route random obstacles are placed near, so it lives above the
simulator: the simulator package imports no planner. The options are those of the world
(shared with ``agv-nav run`` and ``demo``), the robots, and the node's clock and transport.
``--robots N`` places agv1..agvN at the parking cells of the task stations (``--tasks``, or
the map's own).
"""

from __future__ import annotations

import argparse

from services.core.args import xy_arg
from services.scenario import WorldError, add_world_arguments, world_from_args
from sim.node import add_node_arguments, parse_robot, serve

__all__ = ["add_arguments", "main"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_world_arguments(parser)
    parser.add_argument(
        "--robot",
        type=parse_robot,
        action="append",
        default=None,
        metavar="ID:X,Y[,THETA]",
        help="a robot and its start pose, repeatable (default: agv1 at the scenario's start or 1.5,1.5)",
    )
    parser.add_argument(
        "--robots",
        type=int,
        default=None,
        metavar="N",
        help="instead of --robot: agv1..agvN, one on each of the first N parking cells of the stations",
    )
    parser.add_argument(
        "--goal",
        type=xy_arg,
        default=None,
        metavar="X,Y",
        help="route end used to place random obstacles and to orient robots "
        "(default: 23.5,23.5 on paper25; other maps need it for --random-obstacles)",
    )
    add_node_arguments(parser)


def main(args: argparse.Namespace) -> int:
    robots = [(r.robot_id, r.x, r.y, r.theta) for r in args.robot or []]
    try:
        if args.robots is not None:
            if robots:
                raise WorldError("give either --robot or --robots, not both")
            robots = parked_robots(args, args.robots)
        world = world_from_args(args, robots)
    except (WorldError, ValueError) as exc:
        raise SystemExit(f"agv-nav sim: {exc}") from exc
    return serve(args, world)


def robot_ids(n: int) -> list[str]:
    """The ids of a fleet of ``n``: agv1..agvN."""
    return [f"agv{k + 1}" for k in range(n)]


def parked_robots(args: argparse.Namespace, n: int) -> list[tuple[str, float, float, float]]:
    """``n`` robots on the first ``n`` parking cells of the stations (``--tasks`` or the map's),
    facing +x. Raises ``WorldError`` when there are fewer parking cells."""
    from services.global_planner import load_map
    from sim.params import SimParams
    from sim.tasks import StationError, stations_for

    if n < 1:
        raise WorldError(f"--robots must be at least 1, got {n}")
    radius = args.radius if args.radius is not None else SimParams().robot_radius
    try:
        grid = load_map(args.map, resolution=args.resolution)
        parking = stations_for(args.tasks or "auto", grid, radius).parking
    except (StationError, OSError, ValueError) as exc:
        raise WorldError(str(exc)) from exc
    if len(parking) < n:
        raise WorldError(f"{n} robots, but the stations have only {len(parking)} parking cells")
    return [(rid, x, y, 0.0) for rid, (x, y) in zip(robot_ids(n), parking, strict=False)]
