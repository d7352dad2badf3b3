"""A bounded ``agv-nav fuzz`` against the real services: they reject, count and survive; and a
mission running meanwhile still reaches its goal."""

from __future__ import annotations

import json
import time

import pytest

from services.common import HealthMonitor, Service
from services.common.config import ZenohSettings

pytestmark = pytest.mark.integration

ACCEPTED_KINDS = {"malformed", "truncated", "wrong_type", "missing_field", "not_finite", "out_of_range",
                  "too_large", "invalid", "wrong_encoding", "robot_mismatch", "unknown_robot",
                  "goal_out_of_bounds", "goal_in_obstacle"}  # fmt: skip
BAD_OUTCOMES = {"timeout", "no_queryable", "error_reply_without_code", "undecodable_reply"}


def start_services(launcher) -> tuple[str, list[str]]:
    router = launcher.start("router", "router", "--listen", "tcp/127.0.0.1:0", stdout_pipe=True)
    endpoint = router.locator()
    for name in ("planner", "dwa", "sim"):
        launcher.start(name, name, "--connect", endpoint)
    with Service("watch", settings=ZenohSettings(connect=(endpoint,)), signals=False, health=False) as w:
        health = HealthMonitor(w.session, w.keys)
        deadline = time.monotonic() + 90.0
        while len(health.alive()) < 3 and time.monotonic() < deadline:
            time.sleep(0.1)
        services = sorted(health.alive())
    assert len(services) == 3, launcher.dump()
    return endpoint, services


def fuzz(launcher, endpoint: str, services: list[str], count: int, seed: int) -> dict:
    expect = [a for s in services for a in ("--expect", s)]
    args = [
        "--connect",
        endpoint,
        "--count",
        str(count),
        "--seed",
        str(seed),
        "--rate",
        "100",
        "--wait",
        "30",
    ]
    proc = launcher.start("fuzz", "fuzz", *args, "--json", *expect, stdout_pipe=True)
    out, _ = proc.popen.communicate(timeout=120)
    report = json.loads(out.strip().splitlines()[-1])
    assert report["sent"] == count and report["map_known"]
    return report


def test_fuzz_the_running_services(launcher):
    endpoint, services = start_services(launcher)
    report = fuzz(launcher, endpoint, services, 150, 7)
    for name in services:
        s = report["services"][name]
        assert s["alive_after"] and s["stats_answered"], (name, s)
        assert s["rejected_total"] > 0 and set(s["rejected"]) <= ACCEPTED_KINDS, (name, s)
    queries = report["plan_queries"]
    assert queries.get("error:bad_request", 0) > 0
    assert not BAD_OUTCOMES & set(queries), queries
    # every invalid query, a start inside a wall included, comes back with an error code
    assert not report["bad_plan_queries"], report


def test_a_mission_reaches_its_goal_while_being_fuzzed(launcher):
    endpoint, services = start_services(launcher)
    mission = launcher.start(
        "goal", "goal", "--connect", endpoint, "23.5", "23.5", "--wait", "--timeout", "90"
    )
    deadline = time.monotonic() + 30.0
    while "goal sent" not in mission.output() and time.monotonic() < deadline:
        time.sleep(0.05)
    report = fuzz(launcher, endpoint, services, 150, 11)
    assert all(report["services"][n]["alive_after"] for n in services), report
    assert mission.wait(timeout=120) == 0, mission.output()
    assert "agv1: reached" in mission.output()
