"""``agv-nav goal --robot ID X Y [--wait]``: publish a Goal; with ``--wait`` follow the status.

With ``--wait`` the command subscribes to ``agv/<robot>/status`` *before* publishing, prints
each state change, and exits 0 on ``reached``, 1 on ``failed``, 3 on ``--timeout``.
"""

from __future__ import annotations

import argparse
import math
import os
import queue
import sys
import time


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from .config import add_zenoh_arguments

    parser.add_argument("--robot", "-r", default="agv1", metavar="ID", help="robot id (default agv1)")
    parser.add_argument("x", type=float, help="goal x [m]")
    parser.add_argument("y", type=float, help="goal y [m]")
    parser.add_argument("--algorithm", default="", help="planner algorithm (default: the planner's)")
    parser.add_argument("--wait", action="store_true", help="follow the status until reached or failed")
    parser.add_argument(
        "--subscriber-timeout",
        type=float,
        default=5.0,
        metavar="SECONDS",
        help="wait this long for a goal subscriber (the planner) before sending (default 5)",
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=None,
        metavar="SECONDS",
        help="with --wait: give up after SECONDS (exit 3)",
    )
    add_zenoh_arguments(parser)


def main(args: argparse.Namespace) -> int:
    from messages import Goal, NavStatus, valid_robot_id

    from .pubsub import RELIABLE, declare_publisher, subscribe
    from .session import Service

    if not valid_robot_id(args.robot):
        print(
            f"agv-nav goal: invalid robot id {args.robot!r} (letters, digits, '_', '.', '-')", file=sys.stderr
        )
        return 2
    if not (math.isfinite(args.x) and math.isfinite(args.y)):
        print("agv-nav goal: X and Y must be finite numbers of metres", file=sys.stderr)
        return 2
    with Service("goal", args, health=False) as svc:
        statuses: queue.Queue[NavStatus] = queue.Queue()  # every status, in order (not just the latest)
        sub = (
            subscribe(
                svc.session,
                svc.keys.status(args.robot),
                NavStatus,
                statuses.put,
                svc.rejections,
                keys=svc.keys,
            )
            if args.wait
            else None
        )
        pub = declare_publisher(svc.session, svc.keys.goal(args.robot), Goal, RELIABLE)
        mission = f"goal-{os.getpid()}-{time.time_ns()}"
        goal = Goal(
            stamp_ns=time.time_ns(),
            robot_id=args.robot,
            x=args.x,
            y=args.y,
            algorithm=args.algorithm,
            mission_id=mission,
        )
        # a plain put reaches only current subscribers: wait (bounded) for the planner's
        if not pub.wait_for_subscribers(args.subscriber_timeout, svc.stop):
            print(
                f"agv-nav goal: nobody subscribes to {svc.keys.goal(args.robot)} yet (is the planner up?);"
                " sending anyway",
                file=sys.stderr,
            )
        time.sleep(0.05)  # and let the status subscription above propagate too
        pub.put(goal)
        print(
            f"goal sent: {args.robot} -> ({args.x:g}, {args.y:g}) on {svc.keys.goal(args.robot)}", flush=True
        )
        if sub is None:
            return 0
        deadline = None if args.timeout is None else time.monotonic() + args.timeout
        last_state, started, tagged = None, False, False
        while svc.running:
            remaining = None if deadline is None else deadline - time.monotonic()
            if remaining is not None and remaining <= 0:
                print(f"agv-nav goal: no result within {args.timeout:g} s", file=sys.stderr)
                return 3
            try:
                status = statuses.get(timeout=0.2 if remaining is None else max(0.0, min(0.2, remaining)))
            except queue.Empty:
                continue
            if status.mission_id == mission:
                tagged = True  # the services echo mission ids: from now on only ours count
            elif status.mission_id or tagged:
                continue  # another mission's status (or an untagged one once ours are tagged)
            terminal = status.state in ("reached", "failed")
            if not terminal:
                started = True
            elif not status.mission_id and not started:
                continue  # an untagged result seen before our mission started: a stale one
            if (status.state, status.reason) != last_state:
                last_state = (status.state, status.reason)
                why = f" ({status.reason})" if status.reason else ""
                print(f"{status.robot_id}: {status.state}{why}", flush=True)
            if status.state == "reached":
                return 0
            if status.state == "failed":
                return 1
    return 130
