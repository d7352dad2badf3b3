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
    env["RERUN"] = "off" if "RERUN" not in env else env["RERUN"]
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
        return "\n".join(f"----- {p.name} (rc={p.popen.poll()}) -----\n{p.output()[-4000:]}" for p in self.procs)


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
    assert p.popen.stdout is not None
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline:
        line = p.popen.stdout.readline()
        if not line:
            if not p.alive():
                raise RuntimeError(f"router exited early:\n{p.output()}")
            continue
        try:
            info = json.loads(line)
        except ValueError:
            continue
        locs = info.get("locators") if isinstance(info, dict) else None
        if locs:
            return p, str(locs[0])
    raise RuntimeError("router printed no locator line")


@pytest.fixture
def router(launcher: Launcher) -> str:
    """Endpoint (``tcp/127.0.0.1:PORT``) of a fresh router for this test."""
    _, endpoint = start_router(launcher)
    return endpoint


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
