"""``agv-nav sim``: build the world (``services.scenario``), then serve it (``sim.node``).

The world builder plans the route random obstacles are placed near, so it lives above the
simulator: the simulator package imports no planner. The options are those of the world
(shared with ``agv-nav run`` and ``demo``), the robots, and the node's clock and transport.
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
        world = world_from_args(args, robots)
    except (WorldError, ValueError) as exc:
        raise SystemExit(f"agv-nav sim: {exc}") from exc
    return serve(args, world)
