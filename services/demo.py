"""``agv-nav demo``: the whole stack as separate processes, one mission, its summary.

First compiles the mission's numba kernels once, in one process (``agv-nav warm-up``: on a
fresh clone this is most of the first run, shown as ``compiling kernels, first run only:
k/N``; later runs load them from numba's cache and print nothing). Then starts ``agv-nav
router`` on a free loopback port, the planner, the DWA and the simulator as separate OS
processes (``subprocess``, each in its own process group; nothing is forked after
``zenoh.open``), waits for their liveliness tokens, sends the goal, waits for the simulator's
mission summary (``reached``, ``failed`` or ``timeout``), stops every process (SIGTERM,
SIGKILL after a grace period), prints the metrics of ``agv-nav run`` and exits 0 when the goal
was reached. The services' logs go to ``--logs DIR`` or a temporary folder, which is removed
after a successful run and kept (its path printed) after a failure.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from services.core.args import xy_arg
from services.global_planner import registry

__all__ = ["Stack", "add_arguments", "main", "format_summary"]

SERVICES = ("planner", "dwa", "sim")
READY_TIMEOUT = 60.0  # [s] from launch to the liveliness tokens (a loaded machine is slow to import)
# [s] instead, when the warm-up failed or was skipped: the services may compile their kernels
READY_TIMEOUT_COMPILING = 600.0


@dataclass
class _Proc:
    name: str
    popen: subprocess.Popen
    log: Path
    started: float  # time.monotonic() at launch

    def alive(self) -> bool:
        return self.popen.poll() is None

    def signal(self, sig: int) -> None:
        try:
            os.killpg(self.popen.pid, sig)  # its own group: the child and anything it spawned
        except (ProcessLookupError, PermissionError):
            pass


@dataclass
class Stack:
    """Router + services as child processes in their own process groups; always cleaned up.

    ``start_router()`` first, then ``start(name, *args)`` (``agv-nav`` sub-commands, given the
    router endpoint). ``stop()`` sends SIGTERM, waits ``grace`` seconds, then SIGKILLs every
    group. Use as a context manager so that an exception still stops everything.
    """

    logdir: Path
    grace: float = 3.0
    verbose: bool = False
    procs: list[_Proc] = field(default_factory=list)
    endpoint: str = ""

    def _env(self) -> dict[str, str]:
        env = dict(os.environ)
        env["NO_COLOR"] = "1"
        env["PYTHONUNBUFFERED"] = "1"
        env.setdefault("RUST_LOG", "error")
        env.pop("ZENOH_CONFIG", None)  # the demo wires its own loopback router
        return env

    def _popen(self, name: str, args: list[str], stdout: Any) -> _Proc:
        log = self.logdir / f"{name}.log"
        with open(log, "ab") as fh:
            p = subprocess.Popen(
                [sys.executable, "-m", "services.cli", *args],
                stdin=subprocess.DEVNULL,
                stdout=stdout if stdout is not None else fh,
                stderr=fh,
                env=self._env(),
                start_new_session=True,
            )
        proc = _Proc(name, p, log, time.monotonic())
        self.procs.append(proc)
        return proc

    def start_router(self, listen: str = "tcp/127.0.0.1:0", timeout: float = 20.0) -> str:
        """Start ``agv-nav router`` and return its real endpoint (it prints its locators as JSON)."""
        proc = self._popen("router", ["router", "--listen", listen], subprocess.PIPE)
        assert proc.popen.stdout is not None
        found: list[str] = []
        done = threading.Event()

        def read() -> None:
            for raw in proc.popen.stdout:  # type: ignore[union-attr]
                line = raw.decode(errors="replace").strip()
                if not found:
                    try:
                        info = json.loads(line)
                        if isinstance(info, dict) and info.get("locators"):
                            found.append(str(info["locators"][0]))
                            done.set()
                    except ValueError:
                        pass
            done.set()

        threading.Thread(target=read, daemon=True, name="router-stdout").start()
        if not done.wait(timeout) or not found:
            raise RuntimeError(f"the router did not report its endpoint; see {proc.log}")
        self.endpoint = found[0]
        return self.endpoint

    def start(self, name: str, *args: str) -> _Proc:
        """Start ``agv-nav <args>`` connected to the router."""
        return self._popen(name, [*args, "--connect", self.endpoint], None)

    def stop(self, names: list[str] | None = None) -> dict[str, float]:
        """SIGTERM (services before the router), SIGKILL after ``grace``; returns exit times [s]."""
        chosen = [p for p in self.procs if names is None or p.name in names]
        order = [p for p in chosen if p.name != "router"] + [p for p in chosen if p.name == "router"]
        took: dict[str, float] = {}
        for group in ([p for p in order if p.name != "router"], [p for p in order if p.name == "router"]):
            t0 = time.monotonic()
            for p in group:
                if p.alive():
                    p.signal(signal.SIGTERM)
            for p in group:
                try:
                    p.popen.wait(max(0.0, self.grace - (time.monotonic() - t0)))
                except subprocess.TimeoutExpired:
                    pass
                took[p.name] = time.monotonic() - t0
        for p in chosen:
            p.signal(signal.SIGKILL)
            try:
                p.popen.wait(5)
            except subprocess.TimeoutExpired:
                pass
            if p.popen.stdout is not None:
                p.popen.stdout.close()
        return took

    def __enter__(self) -> Stack:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def warm_up(args: argparse.Namespace, logdir: Path, out: TextIO) -> int:
    """Run ``agv-nav warm-up`` for this mission as a child process (it imports every kernel:
    the demo itself stays light), its lines copied to ``out`` and to ``logdir/warm-up.log``;
    returns its exit code. Stopped with the demo (its own process group)."""
    cmd = [sys.executable, "-m", "services.cli", "warm-up", "--planner", args.planner]
    if args.random_obstacles > 0:  # obstacles unknown to the planner: it will apply map updates
        cmd.append("--updates")
    env = dict(os.environ, PYTHONUNBUFFERED="1", NO_COLOR="1")
    with open(logdir / "warm-up.log", "w") as log:
        p = subprocess.Popen(
            cmd,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            env=env,
            start_new_session=True,
        )
        try:
            assert p.stdout is not None
            for raw in p.stdout:
                line = raw.decode(errors="replace")
                log.write(line)
                log.flush()
                _say(out, line.rstrip("\n"))
            return p.wait()
        finally:
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except (ProcessLookupError, PermissionError):
                    pass
                p.wait()
            if p.stdout is not None:
                p.stdout.close()


def client_session(endpoint: str) -> Any:
    """A zenoh client session to ``endpoint`` (the caller closes it)."""
    from services.common.config import ZenohSettings, build_config
    from services.common.session import open_session

    return open_session(build_config(ZenohSettings(mode="client", connect=(endpoint,))), timeout=20.0)


# ---------------------------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--map", default="paper25", help="bundled map name or map file (default: paper25)")
    parser.add_argument(
        "--random-obstacles",
        type=int,
        default=0,
        metavar="N",
        help="N random obstacles near the route, unknown to the planner (default 0)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the random obstacles (default 0)")
    parser.add_argument(
        "--start", type=xy_arg, default=(1.5, 1.5), metavar="X,Y", help="start [m] (default 1.5,1.5)"
    )
    parser.add_argument(
        "--goal",
        type=xy_arg,
        default=(23.5, 23.5),
        metavar="X,Y",
        help="goal [m] (default 23.5,23.5, the far corner of paper25)",
    )
    registry.add_planner_argument(parser)
    parser.add_argument(
        "--heuristic",
        choices=registry.HEURISTICS,
        default=registry.HYBRID_HEURISTIC,
        help="planner heuristic (default: %(default)s, the paper's eq. 3, as agv-nav run)",
    )
    registry.add_keypoints_argument(parser)
    parser.add_argument(
        "--scenario",
        metavar="FILE",
        default=None,
        help="replay a scenario JSON (map, start, heading, goal, obstacles: agv-nav run/sim --save-scenario)",
    )
    parser.add_argument(
        "--record", metavar="FILE.rrd", default=None, help="save the simulator's Rerun recording"
    )
    parser.add_argument("--realtime", action="store_true", help="real-time clock instead of lockstep")
    parser.add_argument("--timeout", type=float, default=180.0, help="wall-clock limit of the mission [s]")
    parser.add_argument(
        "--max-time", type=float, default=300.0, help="simulated-time limit of the mission [s] (default 300)"
    )
    parser.add_argument(
        "--trace", metavar="FILE.json", default=None, help="write the mission's per-step trace (JSON)"
    )
    parser.add_argument(
        "--logs",
        metavar="DIR",
        default=None,
        help="keep the services' logs in DIR (default: a temporary folder, kept only if the demo fails)",
    )
    parser.add_argument(
        "--no-warm-up",
        dest="warm_up",
        action="store_false",
        help="skip the kernel warm-up (the services then compile what numba's cache lacks themselves, "
        f"and get {READY_TIMEOUT_COMPILING:g} s to start instead of {READY_TIMEOUT:g})",
    )
    parser.add_argument("--json", action="store_true", help="print the summary as one JSON object")


def format_summary(summary: Any, ready: dict[str, float]) -> str:
    """The human-readable summary: outcome, then the metrics table."""
    m = summary.metrics
    lines = [
        f"mission {summary.reason or ('reached' if summary.reached else 'not reached')}"
        f" - {'REACHED' if summary.reached else 'NOT REACHED'}"
    ]
    rows = [
        ("reached", "yes" if summary.reached else "no"),
        ("collisions", f"{summary.collisions}"),
        ("time to goal [s, simulated]", _f(m.get("time_to_goal"), ".1f")),
        ("driven length [m]", _f(m.get("driven_length"), ".2f")),
        ("global path length [m]", _f(m.get("path_length"), ".2f")),
        ("turning points", _f(m.get("turning_points"), ".0f")),
        ("planning time [ms]", _f(m.get("planning_time_ms"), ".2f")),
        ("replans", _f(m.get("replans"), ".0f")),
        (
            "DWA cycle median / p95 [ms]",
            f"{_f(m.get('dwa_cycle_median_ms'), '.2f')} / {_f(m.get('dwa_cycle_p95_ms'), '.2f')}",
        ),
        (
            "odom->cmd (transport + DWA cycle) median / p99 [ms]",
            f"{_f(m.get('cmd_latency_median_ms'), '.2f')} / {_f(m.get('cmd_latency_p99_ms'), '.2f')}",
        ),
        (
            "variance heading [rad^2] / v [(m/s)^2] / w [(rad/s)^2]",
            f"{_f(m.get('var_heading'), '.4f')} / {_f(m.get('var_v'), '.4f')} / {_f(m.get('var_w'), '.4f')}",
        ),
        ("min clearance [m]", _f(m.get("min_clearance"), ".3f")),
        ("goal error [m]", _f(m.get("goal_error"), ".3f")),
        ("simulation speed [x real time]", _f(m.get("sim_speed"), ".1f")),
        ("steps", f"{summary.steps}"),
        ("services ready [s]", ", ".join(f"{k} {v:.2f}" for k, v in ready.items())),
    ]
    w = max(len(k) for k, _ in rows)
    lines += [f"  {k:<{w}}  {v}" for k, v in rows]
    return "\n".join(lines)


def _f(v: Any, fmt: str) -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)


def _say(out: TextIO, text: str) -> None:
    out.write(text + "\n")
    out.flush()


def _dwa_options(args: argparse.Namespace) -> list[str]:
    """``--moving-world`` for a scenario with moving obstacles (the DWA clears, tracks, predicts)."""
    if not getattr(args, "scenario", None):
        return []
    from services.scenario import moving_world
    from sim.obstacles import load_scenario

    return ["--moving-world"] if moving_world(load_scenario(args.scenario).obstacles) else []


def simulator_args(args: argparse.Namespace, robot: str) -> list[str]:
    """The ``agv-nav sim`` command line of the demo's mission (negative coordinates included:
    ``--goal -3.0,-4.0`` parses, see ``services.cli.ArgumentParser``)."""
    sx, sy = args.start
    common = ["--seed", str(args.seed), "--planner", args.planner, "--heuristic", args.heuristic,
              "--keypoints", args.keypoints]
    if getattr(args, "scenario", None):
        from sim.obstacles import load_scenario

        sc = load_scenario(args.scenario)  # the world, its start and its goal come from the file
        args.goal = tuple(sc.goal)
        sim_args = ["sim", "--scenario", str(Path(args.scenario).resolve()), *common]
    else:
        sim_args = [
            "sim",
            "--map",
            args.map,
            f"--robot={robot}:{sx},{sy}",
            f"--goal={args.goal[0]},{args.goal[1]}",
            "--random-obstacles",
            str(args.random_obstacles),
            *common,
        ]
    sim_args += ["--max-time", str(getattr(args, "max_time", 300.0))]
    if args.record:
        sim_args += ["--record", str(Path(args.record).resolve())]
    if getattr(args, "trace", None):
        sim_args += ["--trace", str(Path(args.trace).resolve())]
    if args.realtime:
        sim_args.append("--realtime")
    return sim_args


def run_demo(args: argparse.Namespace, logdir: Path, out: TextIO = sys.stderr) -> tuple[int, Any, dict]:
    """Run the stack and one mission; returns (exit code, MissionSummary or None, readiness)."""
    import msgspec

    from messages.keys import Keys
    from messages.navigation import Goal, MissionSummary, NavStatus
    from services.common.health import HealthMonitor
    from services.common.pubsub import RELIABLE, declare_publisher, subscribe, subscribe_latched
    from services.common.rejections import Rejections
    from services.common.slots import LatestSlot

    robot = "agv1"
    keys = Keys()
    sim_args = simulator_args(args, robot)
    ready_timeout = READY_TIMEOUT
    if getattr(args, "warm_up", True):
        code = warm_up(args, logdir, out)
        if code != 0:
            ready_timeout = READY_TIMEOUT_COMPILING
            _say(
                out,
                f"kernel warm-up failed (exit {code}; {logdir / 'warm-up.log'}): the services compile "
                f"their own kernels, allowing them {ready_timeout:g} s to start",
            )
    else:  # whatever numba's cache lacks, the services compile at start-up
        ready_timeout = READY_TIMEOUT_COMPILING
    with Stack(logdir) as stack:
        t0 = time.monotonic()
        endpoint = stack.start_router()
        _say(out, f"router up on {endpoint} ({time.monotonic() - t0:.2f} s)")
        started = {
            "planner": stack.start(
                "planner", "planner", "--algorithm", args.planner, "--heuristic", args.heuristic,
                *(["--keypoints", args.keypoints] if getattr(args, "keypoints", None) else []),
            ),
            f"dwa.{robot}": stack.start("dwa", "dwa", "--robot", robot, *_dwa_options(args)),
            "simulator": stack.start("sim", *sim_args),
        }
        session = client_session(endpoint)
        try:
            health = HealthMonitor(session, keys)
            ready: dict[str, float] = {}
            deadline = time.monotonic() + ready_timeout
            while len(ready) < len(started) and time.monotonic() < deadline:
                for name, proc in started.items():
                    if name not in ready and health.is_alive(name):
                        ready[name] = time.monotonic() - proc.started
                        _say(out, f"{name} ready ({ready[name]:.2f} s)")
                    if not proc.alive():
                        _say(out, f"{name} exited early (code {proc.popen.returncode}); log: {proc.log}")
                        _say(out, proc.log.read_text(errors="replace")[-2000:])
                        return 2, None, ready
                time.sleep(0.02)
            if len(ready) < len(started):
                missing = sorted(set(started) - set(ready))
                _say(
                    out,
                    f"services not ready after {ready_timeout:g} s: {', '.join(missing)}; logs in {logdir}",
                )
                return 2, None, ready
            rej = Rejections("demo")
            summary: LatestSlot = LatestSlot()
            mission = uuid.uuid4().hex[:12]
            last: list[str] = [""]

            def on_status(st: NavStatus) -> None:
                if st.mission_id == mission and st.state != last[0]:
                    last[0] = st.state
                    _say(
                        out, f"{robot}: {st.state}{' (' + st.reason + ')' if st.reason else ''} [{st.source}]"
                    )

            def on_summary(s: MissionSummary) -> None:
                if s.mission_id == mission:
                    summary.put(s)

            subscribe(session, keys.status(robot), NavStatus, on_status, rej)
            subscribe_latched(session, keys.summary(robot), MissionSummary, on_summary, rej)
            time.sleep(0.1)  # let the subscriptions reach the router before the goal goes out
            goal = Goal(
                stamp_ns=time.time_ns(),
                robot_id=robot,
                x=args.goal[0],
                y=args.goal[1],
                algorithm=args.planner,
                mission_id=mission,
            )
            declare_publisher(session, keys.goal(robot), Goal, RELIABLE).put(goal)
            _say(out, f"goal sent: {robot} -> ({goal.x:g}, {goal.y:g}), mission {mission}")
            result = summary.wait_for(lambda s: True, timeout=args.timeout)
            if result is None:
                _say(out, f"no mission summary within {args.timeout:g} s; logs in {logdir}")
                return 1, None, ready
            health.undeclare()
        finally:
            session.close()
        took = stack.stop()
        slow = {k: v for k, v in took.items() if v > 1.0}
        if slow:
            _say(out, "slow to stop: " + ", ".join(f"{k} {v:.2f} s" for k, v in slow.items()))
        if args.record:
            _say(out, f"recording: {args.record} (open with: rerun {args.record})")
        del msgspec
        return (0 if result.reached else 1), result, ready


def main(args: argparse.Namespace) -> int:
    # Ctrl-C stops the demo also when it was started with SIGINT ignored (a background job of a
    # non-interactive shell): Python then installs no handler of its own (as agv-nav fleet)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return _main(args)
    finally:
        signal.signal(signal.SIGINT, previous)


def _main(args: argparse.Namespace) -> int:
    import msgspec

    if args.logs:
        logdir = Path(args.logs)
        logdir.mkdir(parents=True, exist_ok=True)
        code, summary, ready = run_demo(args, logdir)
    else:
        logdir = Path(tempfile.mkdtemp(prefix="agv-nav-demo-"))
        code = 1
        try:
            code, summary, ready = run_demo(args, logdir)
        finally:
            if code == 0:
                shutil.rmtree(logdir, ignore_errors=True)
            else:  # a failed (or interrupted) demo keeps the logs it names
                _say(sys.stderr, f"logs kept in {logdir}")
    if summary is not None:
        if args.json:
            print(msgspec.json.encode({"summary": summary, "ready_s": ready}).decode())
        else:
            print(format_summary(summary, ready))
    return code
