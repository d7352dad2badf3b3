"""A bounded ``agv-nav fuzz`` against the real services: they reject, count, and survive."""

from __future__ import annotations

import json
import time

import pytest

from services.common import HealthMonitor, Service
from services.common.config import ZenohSettings

pytestmark = pytest.mark.integration


def read_locator(proc) -> str:
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline:
        line = proc.popen.stdout.readline()
        if not line and not proc.alive():
            raise RuntimeError(f"router exited early:\n{proc.output()}")
        try:
            return json.loads(line)["locators"][0]
        except (ValueError, KeyError, IndexError, TypeError):
            continue
    raise RuntimeError("router printed no locator line")


def test_fuzz_the_running_services(launcher):
    endpoint = read_locator(
        launcher.start("router", "router", "--listen", "tcp/127.0.0.1:0", stdout_pipe=True)
    )
    for name in ("planner", "dwa", "sim"):
        launcher.start(name, name, "--connect", endpoint)
    with Service("watch", settings=ZenohSettings(connect=(endpoint,)), signals=False, health=False) as w:
        health = HealthMonitor(w.session, w.keys)
        deadline = time.monotonic() + 90.0
        while len(health.alive()) < 3 and time.monotonic() < deadline:
            time.sleep(0.1)
        services = sorted(health.alive())
    assert len(services) == 3, launcher.dump()
    expect = [a for s in services for a in ("--expect", s)]
    fuzz = launcher.start(
        "fuzz",
        "fuzz",
        "--connect",
        endpoint,
        "--count",
        "150",
        "--seed",
        "7",
        "--json",
        "--wait",
        "30",
        *expect,
        stdout_pipe=True,
    )
    out, _ = fuzz.popen.communicate(timeout=120)
    report = json.loads(out.strip().splitlines()[-1])
    assert report["sent"] == 150 and report["map_known"]
    for name in services:
        s = report["services"][name]
        assert s["alive_after"] and s["stats_answered"], (name, s)
        assert s["rejected_total"] > 0, (name, s)
        assert set(s["rejected"]) <= {
            "malformed",
            "truncated",
            "wrong_type",
            "missing_field",
            "not_finite",
            "out_of_range",
            "too_large",
            "invalid",
            "wrong_encoding",
            "robot_mismatch",
            "unknown_robot",
            "goal_out_of_bounds",
            "goal_in_obstacle",
        }, s
    queries = report["plan_queries"]
    assert queries.get("error:bad_request", 0) > 0
    assert not {"timeout", "no_queryable", "error_reply_without_code", "undecodable_reply"} & set(queries), (
        queries
    )
    # a start inside a wall is currently planned from the nearest free cell by the planner node (reported
    # to its owner); every other invalid query must come back with an error code
    assert not [q for q in report["bad_plan_queries"] if q["kind"] != "start_occupied"], report
