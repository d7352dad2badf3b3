import math

import numpy as np
import pytest

from services.local_dwa import DWAParams, paper_params
from services.local_dwa.subtargets import SubTargets, corner_speed, turn_angles

P = DWAParams()
L_PATH = np.array([[0.0, 0.0], [5.0, 0.0], [5.0, 5.0]])


def test_turn_angles():
    a = turn_angles(np.array([[0, 0], [1, 0], [2, 1], [2, 3]], dtype=float))
    assert a == pytest.approx([0.0, math.pi / 4, math.pi / 4, 0.0])


def test_switch_within_the_distance_threshold():
    s = SubTargets(L_PATH, paper_params())
    assert s.index == 1 and s.target == (5.0, 0.0)
    assert not s.update(4.4, 0.3)  # 0.67 m away
    assert s.update(4.6, 0.2)  # 0.45 m away
    assert s.index == 2 and s.is_last and s.seg_from == (5.0, 0.0)
    assert not s.update(5.0, 5.0)  # the goal is never switched past


def test_passed_rule_switches_beyond_the_perpendicular():
    paper = SubTargets(L_PATH, paper_params())
    ours = SubTargets(L_PATH, P)
    # 1.2 m to the side but 0.1 m beyond the corner along the incoming segment: an orbit
    assert not paper.update(5.1, 1.2)
    assert ours.update(5.1, 1.2) and ours.index == 2


def test_update_skips_several_passed_points():
    s = SubTargets(np.array([[0, 0], [1, 0], [2, 0.1], [3, 0], [9, 0]], dtype=float), P)
    s.update(3.2, 0.0)
    assert s.index == 4


def test_remaining_path_length():
    s = SubTargets(L_PATH, P)
    assert s.remaining(1.0, 0.0) == pytest.approx(4.0 + 5.0)


def test_corner_speed_slows_for_sharp_turns():
    assert corner_speed(0.0, P) == P.v_max
    v90 = corner_speed(math.pi / 2, P)
    assert v90 == pytest.approx(P.w_max * P.corner_tolerance)  # radius = tolerance
    assert v90 < corner_speed(math.pi / 4, P) < corner_speed(math.pi / 8, P) <= P.v_max
    assert corner_speed(math.pi, P) == v90


def test_speed_cap_brakes_for_the_corner_and_stops_at_the_goal():
    s = SubTargets(L_PATH, P)
    v90 = corner_speed(math.pi / 2, P)
    assert s.speed_cap(5.0 - 1.0, 0.0) == pytest.approx(math.sqrt(v90**2 + 2 * P.profile_decel * 1.0))
    assert s.speed_cap(0.0, 0.0) == P.v_max
    s.update(5.0, 0.1)
    # the goal is met at rest
    assert s.speed_cap(5.0, 5.0) == pytest.approx(0.0)
    assert s.speed_cap(5.0, 3.0) == pytest.approx(math.sqrt(2 * P.profile_decel * 2.0))


def test_bad_waypoints():
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        SubTargets(np.zeros((3, 3)), P)
    with pytest.raises(ValueError, match="finite"):
        SubTargets(np.array([[0.0, np.nan]]), P)
    s = SubTargets(np.array([[1.0, 1.0], [1.0, 1.0], [2.0, 1.0]]), P)  # repeated points dropped
    assert s.n == 2
