import math

import numpy as np
import pytest

from sim.kinematics import State
from sim.metrics import Trace, compute_metrics, count_turning_points, path_length


def test_metrics_of_a_handmade_trajectory():
    tr = Trace()
    # an L: 3 m east at 1 m/s, then 4 m north; heading crosses nothing, w spikes once
    pts = [
        (0, 0, 0.0, 0.0, 0.0),
        (3, 0, 0.0, 1.0, 0.0),
        (3, 0, math.pi / 2, 0.0, 0.5),
        (3, 4, math.pi / 2, 1.0, 0.0),
    ]
    for k, (x, y, th, v, w) in enumerate(pts):
        tr.add(0.1 * k, State(x, y, th, v, w), clearance=1.0 - 0.2 * k)
    tr.cycle_ms.extend([1.0, 2.0, 3.0, 10.0])
    m = compute_metrics(tr, reached=True, status="reached", time_to_goal=0.3)
    assert m.driven_length == pytest.approx(7.0)
    assert m.var_v == pytest.approx(np.var([0, 1, 0, 1]))
    assert m.var_w == pytest.approx(np.var([0, 0, 0.5, 0]))
    assert m.var_heading == pytest.approx(np.var([0, 0, math.pi / 2, math.pi / 2]))
    assert m.min_clearance == pytest.approx(0.4)
    assert m.dwa_cycle_median_ms == pytest.approx(2.5)
    assert 3.0 < m.dwa_cycle_p95_ms <= 10.0
    assert m.steps == 3 and m.reached and m.time_to_goal == 0.3


def test_heading_variance_is_unwrapped_across_pi():
    tr = Trace()
    for k, th in enumerate([3.1, -3.1, 3.1, -3.1]):  # wiggling around pi: tiny true variance
        tr.add(0.1 * k, State(0.0, 0.0, th, 0.0, 0.0), 1.0)
    assert compute_metrics(tr, reached=False, status="timeout").var_heading < 0.01


def test_polyline_helpers():
    assert path_length(np.array([[0, 0], [3, 4], [3, 4], [3, 5]])) == pytest.approx(6.0)
    assert count_turning_points(np.array([[0, 0], [1, 0], [2, 0], [2, 1], [2, 1], [3, 2]])) == 2
    assert count_turning_points(np.array([[0, 0]])) == 0
