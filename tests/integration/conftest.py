"""Multi-process fixtures: a real ``agv-nav router`` on a free loopback port, and a launcher.

Every process is started in its own process group and the launcher kills every group at
teardown (SIGTERM, then SIGKILL after a grace period), pass or fail, then checks that no
process of the test is left running.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["NO_COLOR"] = "1"  # zenoh logs go to stdout, coloured unless told otherwise
    env.setdefault("RUST_LOG", "error")
    env["PYTHONUNBUFFERED"] = "1"
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.pop("ZENOH_CONFIG", None)
    env.pop("RERUN", None)  # RERUN=off would silently disable the recordings under test
    return env


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class Proc:
    """One started ``agv-nav`` process, its log file and its process group."""

    def __init__(self, name: str, popen: subprocess.Popen, log: Path) -> None:
        self.name = name
        self.popen = popen
        self.log = log
        self.pgid = popen.pid  # start_new_session: the child leads its own group

    def output(self) -> str:
        return self.log.read_text(errors="replace") if self.log.exists() else ""

    def locator(self, timeout: float = 20.0) -> str:
        """A router's real endpoint, from the JSON line it prints on stdout when ready (zenoh's
        own logs may share stdout); the process must have been started with ``stdout_pipe``."""
        assert self.popen.stdout is not None
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            line = self.popen.stdout.readline()
            if not line:
                if not self.alive():
                    raise RuntimeError(f"router exited early:\n{self.output()}")
                continue
            try:
                info = json.loads(line)
            except ValueError:
                continue
            locs = info.get("locators") if isinstance(info, dict) else None
            if locs:
                return str(locs[0])
        raise RuntimeError("router printed no locator line")

    def alive(self) -> bool:
        return self.popen.poll() is None

    def signal(self, sig: int) -> None:
        if _group_alive(self.pgid):
            try:
                os.killpg(self.pgid, sig)
            except ProcessLookupError:
                pass

    def kill9(self) -> None:
        """SIGKILL the whole group and reap it (a crash)."""
        self.signal(signal.SIGKILL)
        self.popen.wait(10)

    def stop(self, grace: float = 3.0) -> int | None:
        """SIGTERM, wait ``grace`` seconds, then SIGKILL; returns the exit code."""
        if self.alive():
            self.signal(signal.SIGTERM)
            try:
                self.popen.wait(grace)
            except subprocess.TimeoutExpired:
                pass
        self.signal(signal.SIGKILL)
        try:
            return self.popen.wait(5)
        except subprocess.TimeoutExpired:
            return None

    def wait(self, timeout: float) -> int:
        return self.popen.wait(timeout)


class Launcher:
    """Starts ``agv-nav`` sub-commands as separate OS processes; ``stop_all`` kills them all."""

    def __init__(self, logdir: Path) -> None:
        self.logdir = logdir
        self.procs: list[Proc] = []

    def start(self, name: str, *args: str, stdout_pipe: bool = False) -> Proc:
        log = self.logdir / f"{name}-{len(self.procs)}.log"
        cmd = [sys.executable, "-m", "services.cli", *args]
        fh = open(log, "wb")  # noqa: SIM115 - kept open for the child's lifetime
        popen = subprocess.Popen(
            cmd,
            cwd=ROOT,
            env=_env(),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE if stdout_pipe else fh,
            stderr=fh,
            start_new_session=True,
        )
        fh.close()
        p = Proc(name, popen, log)
        self.procs.append(p)
        return p

    def stop_all(self) -> None:
        for p in reversed(self.procs):
            if p.alive():
                p.signal(signal.SIGTERM)
        deadline = time.monotonic() + 3.0
        for p in self.procs:
            try:
                p.popen.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
        for p in self.procs:
            p.signal(signal.SIGKILL)
            try:
                p.popen.wait(5)
            except subprocess.TimeoutExpired:
                pass
            if p.popen.stdout is not None:
                p.popen.stdout.close()

    def leftovers(self) -> list[str]:
        return [p.name for p in self.procs if _group_alive(p.pgid)]

    def dump(self) -> str:
        return "\n".join(
            f"----- {p.name} (rc={p.popen.poll()}) -----\n{p.output()[-4000:]}" for p in self.procs
        )


@pytest.fixture
def launcher(tmp_path: Path, request: pytest.FixtureRequest) -> Iterator[Launcher]:
    """Process launcher; at teardown every process group is killed and checked gone."""
    lau = Launcher(tmp_path)
    try:
        yield lau
    finally:
        failed = getattr(request.node, "rep_call", None)
        lau.stop_all()
        if failed is not None and failed.failed:
            sys.stderr.write(lau.dump() + "\n")
        left = lau.leftovers()
        assert not left, f"processes left running: {left}"


@pytest.hookimpl(tryfirst=True, hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo):  # noqa: ARG001
    outcome = yield
    rep = outcome.get_result()
    setattr(item, "rep_" + rep.when, rep)


def start_router(lau: Launcher, listen: str = "tcp/127.0.0.1:0", name: str = "router") -> tuple[Proc, str]:
    """Start ``agv-nav router`` and return it with its real endpoint (read from its JSON line)."""
    p = lau.start(name, "router", "--listen", listen, stdout_pipe=True)
    return p, p.locator()


@pytest.fixture
def router_proc(launcher: Launcher) -> tuple[Proc, str]:
    """A fresh router for this test: its process and its endpoint."""
    return start_router(launcher)


@pytest.fixture
def router(router_proc: tuple[Proc, str]) -> str:
    """Endpoint (``tcp/127.0.0.1:PORT``) of a fresh router for this test."""
    return router_proc[1]


@pytest.fixture
def client(router: str) -> Iterator[object]:
    """A zenoh client session of the test itself, closed at teardown."""
    import zenoh

    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"client"')
    cfg.insert_json5("connect/endpoints", json.dumps([router]))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("scouting/gossip/enabled", "false")
    s = zenoh.open(cfg)
    try:
        yield s
    finally:
        s.close()


class Stack:
    """The test's view of a running stack: start services, wait for them, drive missions.

    Uses the project's own messages (only the plain-client test avoids them, in a subprocess).
    """

    def __init__(self, lau: Launcher, endpoint: str, session: object) -> None:
        from messages.keys import Keys
        from services.common.health import HealthMonitor
        from services.common.rejections import Rejections

        self.lau = lau
        self.endpoint = endpoint
        self.session = session
        self.keys = Keys()
        self.health = HealthMonitor(session, self.keys)
        self.rej = Rejections("test")
        self.statuses: list = []
        self.summaries: list = []
        self.odoms: dict[str, object] = {}
        self._subs: list = []
        self._watched: set[str] = set()

    def start(self, name: str, *args: str) -> Proc:
        return self.lau.start(name, *args, "--connect", self.endpoint)

    def wait_ready(self, *services: str, timeout: float = 90.0) -> None:
        if not self.health.wait_for(services, timeout=timeout):
            missing = sorted(set(services) - self.health.alive())
            raise AssertionError(f"services not ready within {timeout} s: {missing}\n{self.lau.dump()}")

    def watch(self, robot: str = "agv1") -> None:
        """Record status, summary and latest odometry of ``robot``."""
        from messages.motion import Odometry
        from messages.navigation import MissionSummary, NavStatus
        from services.common.pubsub import subscribe, subscribe_latched

        if robot in self._watched:
            return
        self._watched.add(robot)
        s, k = self.session, self.keys
        self._subs.append(subscribe(s, k.status(robot), NavStatus, self.statuses.append, self.rej))
        self._subs.append(
            subscribe_latched(s, k.summary(robot), MissionSummary, self.summaries.append, self.rej)
        )
        self._subs.append(
            subscribe(s, k.odom(robot), Odometry, lambda m: self.odoms.__setitem__(m.robot_id, m), self.rej)
        )
        time.sleep(0.2)

    def goal(self, x: float, y: float, robot: str = "agv1") -> str:
        import uuid

        from messages.navigation import Goal
        from services.common.pubsub import declare_publisher

        self.watch(robot)
        mission = uuid.uuid4().hex[:12]
        pub = declare_publisher(self.session, self.keys.goal(robot), Goal)
        pub.put(Goal(stamp_ns=time.time_ns(), robot_id=robot, x=x, y=y, mission_id=mission))
        return mission

    def summary(self, mission: str, timeout: float = 90.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for s in list(self.summaries):
                if s.mission_id == mission:
                    return s
            time.sleep(0.05)
        raise AssertionError(
            f"no mission summary within {timeout} s; statuses: "
            f"{[(s.source, s.state, s.reason) for s in self.statuses[-10:]]}\n{self.lau.dump()}"
        )

    def wait_status(self, pred, timeout: float = 30.0):
        deadline = time.monotonic() + timeout
        seen = 0
        while time.monotonic() < deadline:
            for st in self.statuses[seen:]:
                if pred(st):
                    return st
            time.sleep(0.02)
        raise AssertionError(
            f"no matching status within {timeout} s: "
            f"{[(s.source, s.state, s.reason) for s in self.statuses[-10:]]}"
        )


@pytest.fixture
def stack(launcher: Launcher, router: str, client: object) -> Stack:
    return Stack(launcher, router, client)


SIM_ARGS = ("sim", "--random-obstacles", "5", "--seed", "3")
