import math

import numpy as np
import pytest

from services.local_dwa import DWAParams
from services.local_dwa.window import braking_admissible, dynamic_window, sample_axis, sample_window

P = DWAParams()
W5 = math.radians(5.0)  # angular window half-width: 50 deg/s^2 * 0.1 s


def test_window_is_eq6_inside_eq5():
    win = dynamic_window(0.5, 0.0, P)
    assert win == pytest.approx((0.48, 0.52, -W5, W5))


def test_window_clips_to_the_limits():
    win = dynamic_window(1.0, math.radians(20.0), P)
    assert win.v_hi == pytest.approx(1.0) and win.v_lo == pytest.approx(0.98)
    assert win.w_hi == pytest.approx(math.radians(20.0)) and win.w_lo == pytest.approx(math.radians(15.0))
    rest = dynamic_window(0.0, 0.0, P)
    assert rest.v_lo == 0.0 and rest.v_hi == pytest.approx(0.02)


def test_window_far_outside_the_limits_collapses_to_the_limit():
    win = dynamic_window(1.5, 1.0, P)
    assert win.v_lo == win.v_hi == 1.0
    assert win.w_lo == win.w_hi == pytest.approx(P.w_max)


def test_speed_cap_lowers_the_top_but_never_below_braking():
    assert dynamic_window(0.5, 0.0, P, v_cap=0.49).v_hi == pytest.approx(0.49)
    win = dynamic_window(0.5, 0.0, P, v_cap=0.1)
    assert win.v_hi == pytest.approx(win.v_lo) == pytest.approx(0.48)


def test_table2_resolutions_give_5_by_11_candidates_with_the_edges():
    win = dynamic_window(0.5, 0.1, P)
    v, w, vy = sample_window(win, 0.5, 0.1, P)
    assert v.size == 55 and np.all(vy == 0.0)
    assert v.max() == pytest.approx(0.52) and v.min() == pytest.approx(0.48)
    assert w.max() == pytest.approx(0.1 + W5) and w.min() == pytest.approx(0.1 - W5)
    assert np.any(np.isclose(v, 0.5) & np.isclose(w, 0.1))  # holding the command is a candidate


def test_sample_axis_includes_ends_and_zero():
    s = sample_axis(-0.025, 0.015, 0.01, 0.0)
    assert s[0] == pytest.approx(-0.025) and s[-1] == pytest.approx(0.015)
    assert 0.0 in s
    assert sample_axis(0.3, 0.3, 0.01, 0.3).tolist() == [0.3]


def test_holonomic_option_samples_vy():
    p = DWAParams(vy_max=0.5)
    win = dynamic_window(0.0, 0.0, p)
    v, w, vy = sample_window(win, 0.0, 0.0, p)
    assert vy.min() == pytest.approx(-0.02) and vy.max() == pytest.approx(0.02)
    assert v.size == 3 * 11 * 5


def test_eq7_braking_constraint_on_handmade_distances():
    # 1 m/s needs 2.5 m to stop at 0.2 m/s^2
    assert braking_admissible(np.array([1.0]), np.array([0.0]), np.array([2.6]), np.array([1.0]), P)[0]
    assert not braking_admissible(np.array([1.0]), np.array([0.0]), np.array([2.4]), np.array([1.0]), P)[0]
    # 0.5 m/s needs 0.625 m
    ok = braking_admissible(np.array([0.5, 0.5]), np.zeros(2), np.array([0.63, 0.62]), np.ones(2), P)
    assert ok.tolist() == [True, False]
    # angular: 0.3 rad/s needs 0.3^2 / (2 * 0.873) = 0.0516 rad
    ok = braking_admissible(np.zeros(2), np.array([0.3, -0.3]), np.full(2, np.inf), np.array([0.06, 0.04]), P)
    assert ok.tolist() == [True, False]
    assert braking_admissible(np.array([1.0]), np.array([0.3]), np.array([np.inf]), np.array([np.inf]), P)[0]
