"""``agv-nav bench e2e``: the multi-process stack's speed, latency and start-up, with references.

Measured, each over ``--runs`` fresh stacks (router + planner + DWA + simulator as separate
processes, exactly as ``agv-nav demo`` starts them):

* lockstep speed: simulated seconds per wall second of a paper25 mission, from the goal's
  arrival at the simulator to the mission's end (process start-up excluded). Reference in
  the same run: the in-process runner (``services.runner.run_mission``, the same cores over an
  in-memory bus, same scenario), whose speed bounds what any transport can reach.
* real-time latency: wall time from the simulator publishing an odometry sample to it
  receiving the command that answers it (transport both ways + one DWA cycle), median and
  p99, over ``--realtime-seconds`` of a real-time mission. Reference: the in-process DWA
  cycle time of the same mission.
* readiness: from process launch to its liveliness token (``agv/health/<service>``), each
  service started alone, and all three at once as the demo does (they then share the cores);
  the simulator is started with a Rerun recording.

Numbers are printed, never asserted (the machine is shared; see docs/bench-e2e.md).
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
from pathlib import Path
from typing import Any

from services.global_planner import registry

__all__ = ["add_arguments", "main"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--runs", type=int, default=3, help="fresh stacks per mode (default 3)")
    parser.add_argument("--map", default="paper25", help="map (default paper25)")
    parser.add_argument(
        "--random-obstacles", type=int, default=0, metavar="N", help="random obstacles (default 0)"
    )
    parser.add_argument("--seed", type=int, default=0, help="scenario seed (default 0)")
    parser.add_argument("--planner", choices=registry.algorithms(), default=registry.DEFAULT_ALGORITHM)
    parser.add_argument(
        "--realtime-seconds",
        type=float,
        default=30.0,
        help="simulated (= wall) seconds of each real-time mission (default 30: 300 commands, so "
        "that the p99 is not just the worst one or two; 0 skips it)",
    )
    parser.add_argument(
        "--record",
        action="store_true",
        help="lockstep runs also write a Rerun recording (readiness always uses one)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    from .e2e_ros2 import add_ros2_arguments

    add_ros2_arguments(parser)


def _demo_args(ns: argparse.Namespace, *, realtime: bool, record: str | None) -> argparse.Namespace:
    """The options of ``agv-nav demo`` for this run (its own parser: every default as the demo's)."""
    from services import demo

    p = argparse.ArgumentParser()
    demo.add_arguments(p)
    argv = ["--map", ns.map, "--random-obstacles", str(ns.random_obstacles), "--seed", str(ns.seed),
            "--planner", ns.planner, "--timeout", "240",
            "--max-time", str(ns.realtime_seconds if realtime else 300.0)]  # fmt: skip
    if record:
        argv += ["--record", record]
    if realtime:
        argv.append("--realtime")
    return p.parse_args(argv)


def _inprocess(ns: argparse.Namespace) -> Any:
    """The same mission in one process (the reference): the same world builder as the demo's."""
    from services.cli import build_parser
    from services.runner import run_mission
    from services.scenario import world_from_args

    args = build_parser().parse_args(
        ["run", "--map", ns.map, "--random-obstacles", str(ns.random_obstacles), "--seed", str(ns.seed),
         "--planner", ns.planner]
    )  # fmt: skip
    w = world_from_args(args, [("agv1", 1.5, 1.5, None)])
    r0 = w.robots[0]
    return run_mission(
        w.grid, (r0.x, r0.y), w.goal or (23.5, 23.5), obstacles=w.obstacles, planner=ns.planner, seed=w.seed,
        theta0=r0.theta, max_time=300.0,
    )  # fmt: skip


def _readiness(tmp: Path, record: bool) -> dict[str, float]:
    """Each service started alone (nothing else starting): launch -> liveliness token [s]."""
    import time

    from messages.keys import Keys
    from services.common.health import HealthMonitor
    from services.demo import Stack, client_session

    out: dict[str, float] = {}
    with Stack(tmp) as stack:
        endpoint = stack.start_router()
        session = client_session(endpoint)
        try:
            health = HealthMonitor(session, Keys())
            sim = ["sim", "--record", str(tmp / "ready.rrd")] if record else ["sim"]
            for token, args in (("planner", ["planner"]), ("dwa.agv1", ["dwa"]), ("simulator", sim)):
                proc = stack.start(args[0], *args)
                if health.wait_for([token], timeout=60.0):
                    out[token] = time.monotonic() - proc.started
            health.undeclare()
        finally:
            session.close()
    return out


def _stats(xs: list[float]) -> str:
    xs = [x for x in xs if x is not None and math.isfinite(x)]
    if not xs:
        return "-"
    if len(xs) == 1:
        return f"{xs[0]:.2f}"
    return f"{statistics.median(xs):.2f} (min {min(xs):.2f}, max {max(xs):.2f})"


def _stack(
    args: argparse.Namespace, logdir: Path, label: str, realtime: bool, record: str | None, out: Any
) -> tuple[Any, Any]:
    """One fresh stack as ``agv-nav demo`` runs it: ``(summary or None, readiness)``."""
    from services.demo import run_demo

    logdir.mkdir()
    said = _Null()
    code, summ, ready = run_demo(_demo_args(args, realtime=realtime, record=record), logdir, out=said)
    if summ is None:
        out.write(f"{label}: no summary (exit {code}): {said.last()}\n")
    return summ, ready


def main(args: argparse.Namespace) -> int:
    if getattr(args, "ros2", False):
        from .e2e_ros2 import main_ros2

        return main_ros2(args)
    import msgspec

    out = sys.stderr
    res: dict[str, Any] = {"lockstep": [], "realtime": [], "ready": [], "inprocess": []}
    with tempfile.TemporaryDirectory(prefix="agv-nav-bench-e2e-") as tmp:
        for i in range(args.runs):
            m = _inprocess(args)
            sim_t = m.sim_time
            res["inprocess"].append(
                {
                    "speed": sim_t / m.wall_time_s if m.wall_time_s > 0 else float("nan"),
                    "cycle_median_ms": m.dwa_cycle_median_ms,
                    "cycle_p95_ms": m.dwa_cycle_p95_ms,
                    "reached": m.reached,
                }
            )
            record = str(Path(tmp) / f"run{i}.rrd") if args.record else None
            summ, ready = _stack(args, Path(tmp) / f"lock{i}", f"lockstep run {i + 1}", False, record, out)
            if summ is None:
                continue
            res["lockstep"].append(
                {
                    "sim_step_ms": summ.metrics.get("sim_step_ms"),
                    "sim_publish_ms": summ.metrics.get("sim_publish_ms"),
                    "sim_record_ms": summ.metrics.get("sim_record_ms"),
                    "sim_wake_ms": summ.metrics.get("sim_wake_ms"),
                    "speed": summ.metrics.get("sim_speed"),
                    "reached": summ.reached,
                    "sim_time": summ.metrics.get("sim_time"),
                    "collisions": summ.collisions,
                    "latency_median_ms": summ.metrics.get("cmd_latency_median_ms"),
                    "latency_p99_ms": summ.metrics.get("cmd_latency_p99_ms"),
                }
            )
            res["ready_concurrent"] = res.get("ready_concurrent", []) + [ready]
            rdir = Path(tmp) / f"ready{i}"
            rdir.mkdir()
            res["ready"].append(_readiness(rdir, record=True))
            out.write(
                f"lockstep run {i + 1}/{args.runs}: {summ.metrics.get('sim_speed', float('nan')):.1f}x real "
                f"time (in-process {res['inprocess'][-1]['speed']:.1f}x), reached={summ.reached}\n"
            )
        if args.realtime_seconds > 0:
            for i in range(args.runs):
                summ, _ = _stack(args, Path(tmp) / f"rt{i}", f"real-time run {i + 1}", True, None, out)
                if summ is None:
                    continue
                res["realtime"].append(
                    {
                        "latency_median_ms": summ.metrics.get("cmd_latency_median_ms"),
                        "latency_p99_ms": summ.metrics.get("cmd_latency_p99_ms"),
                        "steps": summ.steps,
                    }
                )
                out.write(
                    f"real-time run {i + 1}/{args.runs}: odom->cmd median "
                    f"{summ.metrics.get('cmd_latency_median_ms', float('nan')):.2f} ms, p99 "
                    f"{summ.metrics.get('cmd_latency_p99_ms', float('nan')):.2f} ms\n"
                )
    if args.json:
        print(msgspec.json.encode(res).decode())
        return 0
    lock, inp, rt = res["lockstep"], res["inprocess"], res["realtime"]
    speed = [r["speed"] for r in lock]
    ref = [r["speed"] for r in inp]
    print(
        f"agv-nav bench e2e: {args.map}, {args.random_obstacles} random obstacles, seed {args.seed}, "
        f"planner {args.planner}, {args.runs} run(s) per mode"
    )
    print(f"  lockstep speed, multi-process [x real time]      {_stats(speed)}   (target >= 50)")
    print(f"  lockstep speed, in-process runner [x real time]  {_stats(ref)}")
    if speed and ref:
        ratio = statistics.median(speed) / statistics.median(ref)
        print(f"  multi-process / in-process                       {ratio:.2f}")
    lat_med, lat_p99 = (
        _stats([r["latency_median_ms"] for r in lock]),
        _stats([r["latency_p99_ms"] for r in lock]),
    )
    cyc_med, cyc_p95 = _stats([r["cycle_median_ms"] for r in inp]), _stats([r["cycle_p95_ms"] for r in inp])
    print(f"  lockstep odom->cmd median / p99 [ms]             {lat_med} / {lat_p99}")
    print(f"  in-process DWA cycle median / p95 [ms]           {cyc_med} / {cyc_p95}")
    share = " / ".join(
        _stats([r.get(f"sim_{n}_ms") for r in lock]) for n in ("step", "publish", "record", "wake")
    )
    print(f"  simulator per step: step / sense+publish / record+trace / wake-up [ms]  {share}")
    if rt:
        rt_med = _stats([r["latency_median_ms"] for r in rt])
        print(f"  real-time odom->cmd median [ms]                  {rt_med}")
        print(
            f"  real-time odom->cmd p99 [ms]                     {_stats([r['latency_p99_ms'] for r in rt])}"
            "   (goal < 5)"
        )
    names = sorted({k for r in res["ready"] for k in r})
    for n in names:
        target = "3.0 (with Rerun)" if n == "simulator" else "1.5"
        print(
            f"  ready {n:<10} alone [s]                    {_stats([r.get(n) for r in res['ready']])}"
            f"   (target {target})"
        )
    for n in names:
        print(
            f"  ready {n:<10} all at once [s]              "
            f"{_stats([r.get(n) for r in res.get('ready_concurrent', [])])}"
        )
    print(
        f"  missions reached: lockstep {sum(r['reached'] for r in lock)}/{len(lock)}, "
        f"collisions {sum(r['collisions'] for r in lock)}"
    )
    return 0


class _Null:
    """Swallows the demo's progress lines, keeping the last few for a failure report."""

    def __init__(self) -> None:
        self.lines: list[str] = []

    def last(self) -> str:
        return " | ".join(x.strip() for x in self.lines[-3:])

    def write(self, text: str) -> int:
        self.lines = (self.lines + [text])[-10:]
        return len(text)

    def flush(self) -> None:
        pass
