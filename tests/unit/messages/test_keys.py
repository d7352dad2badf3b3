from __future__ import annotations

import pytest

from messages import KEYS, Keys, valid_robot_id


def test_default_keys_match_the_issue_table():
    k = KEYS
    assert (k.map(), k.map_updates(), k.planner_plan()) == ("agv/map", "agv/map/updates", "agv/planner/plan")
    assert [
        k.goal("agv1"),
        k.plan("agv1"),
        k.odom("agv1"),
        k.scan("agv1"),
        k.cmd_vel("agv1"),
        k.status("agv1"),
        k.dwa_debug("agv1"),
        k.tracks("agv1"),
    ] == [
        "agv/agv1/goal",
        "agv/agv1/plan",
        "agv/agv1/odom",
        "agv/agv1/scan",
        "agv/agv1/cmd_vel",
        "agv/agv1/status",
        "agv/agv1/dwa/debug",
        "agv/agv1/tracks",
    ]
    assert k.health("planner") == "agv/health/planner"
    assert k.odom("*") == "agv/*/odom"
    assert Keys.latest(k.map()) == "agv/map/latest"


def test_prefix_is_configurable(monkeypatch):
    assert Keys("fleet/a").odom("r2") == "fleet/a/r2/odom"
    monkeypatch.setenv("AGV_NAV_PREFIX", "site7")
    assert Keys.from_env().map() == "site7/map"
    assert Keys.from_env("x").map() == "x/map"
    with pytest.raises(ValueError, match="prefix"):
        Keys("agv/*")


def test_robot_ids_that_would_break_keys_are_refused():
    for bad in ["a/b", "*", "**", "", "map", "planner", "health", "a$b"]:
        assert not valid_robot_id(bad)
    assert valid_robot_id("agv-1.b_2")
    with pytest.raises(ValueError, match="invalid robot id"):
        KEYS.odom("a/b")


def test_robot_of_a_key():
    assert KEYS.robot_of("agv/agv7/odom") == "agv7"
    assert KEYS.robot_of("agv/agv7/dwa/debug") == "agv7"
    assert KEYS.robot_of("agv/map/updates") is None
    assert KEYS.robot_of("other/agv7/odom") is None
