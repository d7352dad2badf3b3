"""``agv-nav fleet``: a fleet of AGVs working a stream of pick-and-drop tasks, as separate processes.

Starts ``agv-nav router`` on a free loopback port (or uses ``--connect``), the planner, the
traffic layer (``agv-nav traffic``; ``--no-traffic`` leaves it out), the DWA process(es)
(``--dwa-processes K`` split the robots over K processes; by default one per CPU core,
at most one per robot) and the simulator with the task stream (``agv-nav sim --robots N --tasks
... --duration ...``: the simulator places the robots on parking cells and gives every robot its
next goal when its last one ends, so that the run is a function of map, robots and seed). Waits
until the simulator's run ends at the duration, prints the fleet report (per robot and in total:
tasks finished, throughput, mean task time, collisions, real-time factor) and exits 0. Every
process is stopped on exit, Ctrl-C, SIGTERM and failure; the logs are kept after a failure.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, TextIO

from services.global_planner import registry

__all__ = [
    "add_arguments", "main", "run_fleet", "split_robots", "default_dwa_processes", "format_report",
    "fleet_commands",
]  # fmt: skip

DEFAULT_MAP = "warehouse-10-20-10-2-1"
_PROGRESS_EVERY = 15.0  # [s] wall clock between two progress lines


def default_dwa_processes(robots: int) -> int:
    """DWA processes when ``--dwa-processes`` is not given: one per CPU core, at most one per
    robot. The robots' cycles of a step share one GIL in one process; on two cores, ten robots
    over two processes ran the lockstep fleet 1.2-2x faster than over one (and three or five
    processes no faster than two)."""
    return max(1, min(robots, os.cpu_count() or 1))


def split_robots(ids: list[str], k: int) -> list[list[str]]:
    """``ids`` dealt round-robin into ``k`` groups of nearly equal size (one DWA process each).

    The simulator publishes a step's robots in id order: dealt out, every process gets its
    first robot of the step at once, instead of the last process waiting for the scans of all
    the robots before its own."""
    return [ids[i::k] for i in range(k)]


def fleet_commands(args: argparse.Namespace, report: Path, traffic: bool) -> dict[str, list[str]]:
    """Process name -> its ``agv-nav`` command line (without the router endpoint)."""
    from services.sim_service import robot_ids

    ids = robot_ids(args.robots)
    cmds: dict[str, list[str]] = {
        "planner": ["planner", "--algorithm", args.planner],
    }
    if traffic:
        cmds["traffic"] = ["traffic"]
    groups = split_robots(ids, args.dwa_processes or default_dwa_processes(len(ids)))
    for n, group in enumerate(groups, 1):
        name = "dwa" if len(groups) == 1 else f"dwa-{n}"
        cmds[name] = ["dwa", *(a for r in group for a in ("--robot", r))]
    sim = ["sim", "--map", args.map, "--robots", str(args.robots), "--tasks", args.tasks,
           "--duration", str(args.duration), "--seed", str(args.seed), "--planner", args.planner,
           "--max-time", str(args.max_time), "--report", str(report)]  # fmt: skip
    if args.tasks != "auto":
        sim[sim.index("--tasks") + 1] = str(Path(args.tasks).resolve())
    if args.record:
        sim += ["--record", str(Path(args.record).resolve())]
    cmds["sim"] = sim
    return cmds


# ---------------------------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--map", default=DEFAULT_MAP, help=f"bundled map name or map file (default: {DEFAULT_MAP})"
    )
    parser.add_argument("--robots", type=int, default=10, metavar="N", help="fleet size (default 10)")
    parser.add_argument(
        "--duration", type=float, default=3600.0, help="simulated time of the run [s] (default 3600)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the task stream (default 0)")
    parser.add_argument(
        "--tasks",
        default="auto",
        metavar="auto|FILE.json",
        help="stations: from the map (auto, default) or a JSON file (docs/fleet.md)",
    )
    parser.add_argument(
        "--dwa-processes",
        type=int,
        default=None,
        metavar="K",
        help="split the robots' controllers over K DWA processes (default: one per CPU core, at most "
        "one per robot)",
    )
    parser.add_argument("--no-traffic", action="store_true", help="do not start agv-nav traffic")
    registry.add_planner_argument(parser)
    parser.add_argument(
        "--max-time", type=float, default=300.0, help="simulated-time limit of one goal [s] (default 300)"
    )
    parser.add_argument("--record", metavar="FILE.rrd", default=None, help="save the simulator's recording")
    parser.add_argument(
        "--listen",
        default="tcp/127.0.0.1:0",
        metavar="ENDPOINT",
        help="where the embedded router listens (default: a free loopback port)",
    )
    parser.add_argument(
        "--connect",
        default=None,
        metavar="ENDPOINT",
        help="use the router at ENDPOINT instead of starting one",
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=None,
        help="wall-clock limit of the whole run [s] (default: none); the run then fails",
    )
    parser.add_argument(
        "--logs",
        metavar="DIR",
        default=None,
        help="keep the services' logs in DIR (default: a temporary folder, kept only if the run fails)",
    )
    parser.add_argument("--no-warm-up", dest="warm_up", action="store_false", help="skip the kernel warm-up")
    parser.add_argument("--json", action="store_true", help="print the report as one JSON object")


def _say(out: TextIO, text: str) -> None:
    out.write(text + "\n")
    out.flush()


def _check(args: argparse.Namespace) -> str | None:
    if args.robots < 1:
        return f"--robots must be at least 1, got {args.robots}"
    if args.dwa_processes is not None and not 1 <= args.dwa_processes <= args.robots:
        return f"--dwa-processes must be between 1 and the number of robots ({args.robots})"
    if not args.duration > 0:
        return f"--duration must be positive, got {args.duration:g}"
    if args.tasks != "auto" and not Path(args.tasks).is_file():
        return f"--tasks {args.tasks}: no such file"
    return None


def run_fleet(args: argparse.Namespace, logdir: Path, out: TextIO = sys.stderr) -> tuple[int, dict | None]:
    """Run the fleet; returns (exit code, the simulator's fleet report or None)."""
    from messages.keys import Keys
    from messages.navigation import MissionSummary
    from services.common.health import HealthMonitor
    from services.common.pubsub import subscribe
    from services.common.rejections import Rejections
    from services.demo import READY_TIMEOUT, READY_TIMEOUT_COMPILING, Stack, client_session, warm_up
    from services.sim_service import robot_ids

    traffic = not args.no_traffic
    report = logdir / "fleet-report.json"
    cmds = fleet_commands(args, report, traffic)
    ready_timeout = READY_TIMEOUT
    if args.warm_up:
        if warm_up(argparse.Namespace(planner=args.planner, random_obstacles=0), logdir, out) != 0:
            ready_timeout = READY_TIMEOUT_COMPILING
    else:
        ready_timeout = READY_TIMEOUT_COMPILING
    ids = robot_ids(args.robots)
    with Stack(logdir) as stack:
        t0 = time.monotonic()
        if args.connect:
            stack.endpoint = args.connect
        else:
            stack.start_router(args.listen)
            _say(out, f"router up on {stack.endpoint} ({time.monotonic() - t0:.2f} s)")
        procs = {name: stack.start(name, *cmd) for name, cmd in cmds.items()}
        sim = procs["sim"]
        wanted = ["planner", *(["traffic"] if traffic else []), *(f"dwa.{r}" for r in ids), "simulator"]
        session = client_session(stack.endpoint)
        try:
            health = HealthMonitor(session, keys := Keys())
            done: list[MissionSummary] = []

            def on_summary(s: MissionSummary) -> None:
                if s.reached and s.mission_id.endswith("-drop"):
                    done.append(s)

            subscribe(session, keys.summary("*"), MissionSummary, on_summary, Rejections("fleet"))
            ready_by = time.monotonic() + ready_timeout
            while not health.wait_for(wanted, timeout=0.5):
                dead = [n for n, p in procs.items() if not p.alive()]
                if dead or time.monotonic() > ready_by:
                    missing = [w for w in wanted if not health.is_alive(w)]
                    why = f"exited: {', '.join(dead)}" if dead else f"not ready after {ready_timeout:g} s"
                    _say(out, f"{why} (waiting for {', '.join(missing)}); logs in {logdir}")
                    for n in dead:
                        _say(out, f"----- {n} -----\n" + procs[n].log.read_text(errors="replace")[-2000:])
                    return 2, None
            _say(
                out, f"{len(ids)} robots ready ({time.monotonic() - t0:.1f} s): tasks for {args.duration:g} s"
            )
            last = time.monotonic()
            deadline = None if args.timeout is None else time.monotonic() + args.timeout
            while sim.alive():
                dead = [n for n, p in procs.items() if n != "sim" and not p.alive()]
                if dead:
                    p = procs[dead[0]]
                    _say(out, f"{dead[0]} exited (code {p.popen.returncode}); log: {p.log}")
                    _say(out, p.log.read_text(errors="replace")[-2000:])
                    return 1, None
                if deadline is not None and time.monotonic() > deadline:
                    _say(out, f"the run took longer than --timeout {args.timeout:g} s")
                    return 1, None
                if time.monotonic() - last >= _PROGRESS_EVERY:
                    last = time.monotonic()
                    _say(out, f"{len(done)} tasks finished ({last - t0:.0f} s wall)")
                time.sleep(0.1)
            health.undeclare()
        finally:
            session.close()
        code = sim.popen.wait()
        if code != 0 or not report.exists():
            _say(out, f"the simulator exited with code {code}; log: {sim.log}")
            _say(out, sim.log.read_text(errors="replace")[-2000:])
            return 1, None
        rep = json.loads(report.read_text())
        rep["map"] = args.map
        rep["processes"] = sorted(procs)
        stack.stop()
    if args.record:
        _say(out, f"recording: {args.record} (open with: rerun {args.record})")
    return 0, rep


def format_report(rep: dict[str, Any]) -> str:
    """The report as a table: one row per robot, then the totals."""

    def f(v: Any, fmt: str) -> str:
        return "-" if v is None else format(v, fmt)

    head = ("robot", "tasks", "failed", "tasks/h", "mean task [s]", "collisions", "driven [m]")
    rows = [
        (r, str(p["tasks"]), str(p["failed"]), f(p["throughput_per_h"], ".1f"), f(p["mean_task_s"], ".1f"),
         str(p["collisions"]), f(p["driven_m"], ".0f"))
        for r, p in rep["per_robot"].items()
    ]  # fmt: skip
    rows.append(
        ("total", str(rep["tasks"]), str(rep["failed"]), f(rep["throughput_per_h"], ".1f"),
         f(rep["mean_task_s"], ".1f"), str(rep["collisions"]),
         f(sum(p["driven_m"] for p in rep["per_robot"].values()), ".0f"))
    )  # fmt: skip
    w = [max(len(row[c]) for row in [head, *rows]) for c in range(len(head))]
    lines = [
        f"fleet: {rep.get('map', '')}, {rep['robots']} robots, {rep['sim_time_s']:g} s simulated, "
        f"seed {rep['seed']}"
    ]
    lines += [
        "  ".join(c.ljust(w[k]) if k == 0 else c.rjust(w[k]) for k, c in enumerate(row))
        for row in [head, *rows]
    ]
    rtf = rep.get("realtime_factor")
    lines.append(f"real-time factor: {f(rtf, '.1f')}x ({rep['wall_s']:.0f} s wall)")
    return "\n".join(lines)


def main(args: argparse.Namespace) -> int:
    bad = _check(args)
    if bad:
        print(f"agv-nav fleet: {bad}", file=sys.stderr)
        return 2
    previous = signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # the stack is stopped on the way out
    # Ctrl-C raises KeyboardInterrupt (exit 130) also when this process started with SIGINT
    # ignored, as every background job of a non-interactive shell does (a script, a CI run):
    # Python then installs no handler of its own, and the fleet would ignore Ctrl-C for good.
    previous_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    keep = bool(args.logs)
    logdir = Path(args.logs) if keep else Path(tempfile.mkdtemp(prefix="agv-nav-fleet-"))
    logdir.mkdir(parents=True, exist_ok=True)
    code, rep = 1, None
    try:
        code, rep = run_fleet(args, logdir)
    finally:
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_int)
        if not keep:
            if code == 0:
                shutil.rmtree(logdir, ignore_errors=True)
            else:
                _say(sys.stderr, f"logs kept in {logdir}")
    if rep is not None:
        print(json.dumps(rep) if args.json else format_report(rep))
    return code
