"""Pure helpers of the simulator node: robot specs and the summary's metrics."""

from __future__ import annotations

import argparse
import math

import pytest

from sim.metrics import Metrics
from sim.node import RobotSpec, metrics_dict, parse_robot


def test_parse_robot_with_and_without_heading() -> None:
    assert parse_robot("agv1:1.5,2.5,0.785") == RobotSpec("agv1", 1.5, 2.5, 0.785)
    assert parse_robot("r-2:3,4") == RobotSpec("r-2", 3.0, 4.0, None)


@pytest.mark.parametrize(
    "text", ["agv1", "agv1:1", "agv1:a,b", "agv/1:1,2", "agv1:1,2,3,4", "map:1,2", "x:nan,1"]
)
def test_parse_robot_rejects_bad_specs(text: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError, match="ID:X,Y"):
        parse_robot(text)


def test_metrics_dict_keeps_finite_numbers_only() -> None:
    m = Metrics(reached=True, status="reached", time_to_goal=12.5, collisions=0, steps=125)
    d = metrics_dict(m, {"sim_speed": 40.0, "bad": float("inf")})
    assert d["reached"] == 1.0 and d["time_to_goal"] == 12.5
    assert d["steps"] == 125.0 and d["sim_speed"] == 40.0
    assert "path_length" not in d and "bad" not in d and "status" not in d  # NaN, inf and text dropped
    assert all(isinstance(v, float) and math.isfinite(v) for v in d.values())
