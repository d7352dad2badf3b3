import math

import numpy as np
import pytest

from services.local_dwa import DWAParams
from services.local_dwa.critics import (
    Leg,
    clearance_term,
    heading_term,
    make_context,
    normalise,
    path_term,
    progress_term,
    score,
    velocity_term,
)

P = DWAParams()


def _ctx(ends, headings, v=None, min_clear=None, leg=None, x0=0.0, y0=0.0):
    """Rollouts of one step each ending at ``ends`` with ``headings``."""
    ends = np.asarray(ends, dtype=float)
    m = len(ends)
    xs, ys = ends[:, :1], ends[:, 1:]
    ths = np.asarray(headings, dtype=float).reshape(m, 1)
    v = np.full(m, 0.5) if v is None else np.asarray(v, dtype=float)
    mc = np.full(m, 1.0) if min_clear is None else np.asarray(min_clear, dtype=float)
    leg = leg or Leg((0.0, 0.0), (10.0, 0.0), None, 0.0, 0.0)
    return make_context(v, np.zeros(m), xs, ys, ths, mc, x0, y0, leg, P)


def test_heading_is_pi_minus_the_angle_to_the_sub_target():
    c = _ctx([[1.0, 0.0], [1.0, 0.0], [1.0, 0.0]], [0.0, math.pi / 2, math.pi])
    assert heading_term(c, P) == pytest.approx([math.pi, math.pi / 2, 0.0])


def test_heading_aim_slides_around_the_corner_within_lookahead():
    leg = Leg((0.0, 0.0), (5.0, 0.0), (5.0, 5.0), 5.0, 0.0)
    # 0.2 m before the corner, heading +x: the aim is lookahead - 0.2 m up the next segment
    c = _ctx([[4.8, 0.0]], [0.0], leg=leg)
    assert (c.aim_x[0], c.aim_y[0]) == pytest.approx((5.0, P.lookahead - 0.2))
    # far from it the aim is the sub-target itself (the paper)
    c = _ctx([[1.0, 0.0]], [0.0], leg=leg)
    assert (c.aim_x[0], c.aim_y[0]) == pytest.approx((5.0, 0.0))


def test_clearance_is_capped():
    c = _ctx([[1.0, 0.0]] * 3, [0.0] * 3, min_clear=[0.05, 0.5, -0.1])
    assert clearance_term(c, P) == pytest.approx([0.05, P.clearance_cap, 0.0])


def test_velocity_prefers_fast_forward():
    c = _ctx([[1.0, 0.0]] * 3, [0.0] * 3, v=[0.0, 0.7, -0.1])
    assert velocity_term(c, P) == pytest.approx([0.0, 0.7, 0.0])


def test_progress_is_path_length_eaten():
    c = _ctx([[1.0, 0.0], [2.0, 0.0], [1.0, 1.0]], [0.0] * 3)
    base = P.v_max * P.horizon
    assert progress_term(c, P) == pytest.approx([base + 1.0, base + 2.0, base + 0.0])


def test_path_term_prefers_ending_on_the_path():
    c = _ctx([[1.0, 0.0], [1.0, 0.4], [1.0, 3.0]], [0.0] * 3)
    assert path_term(c, P) == pytest.approx([P.path_cap, P.path_cap - 0.4, 0.0])


def test_normalise_over_the_admissible_set():
    raw = np.array([1.0, 3.0, 100.0])
    mask = np.array([True, True, False])
    assert normalise(raw, mask).tolist() == [0.25, 0.75, 0.0]
    assert normalise(np.zeros(3), mask).tolist() == [0.0, 0.0, 0.0]


def test_score_is_eq8_and_weight_zero_disables():
    c = _ctx([[1.0, 0.0], [1.0, 0.0]], [0.0, math.pi / 2], v=[0.2, 0.6], min_clear=[0.1, 0.05])
    adm = np.array([True, True])
    p = DWAParams(progress_weight=0.0, path_weight=0.0)
    total, terms = score(c, adm, p)
    assert set(terms) == {"heading", "clearance", "velocity"}
    h = np.array([math.pi, math.pi / 2])
    clear, vel = np.array([0.1, 0.05]), np.array([0.2, 0.6])
    expected = 3.0 * (0.05 * h / h.sum() + 0.2 * clear / clear.sum() + 0.1 * vel / vel.sum())
    assert total == pytest.approx(expected)
    assert sum(terms.values()) == pytest.approx(total)
    total, _ = score(c, np.array([True, False]), p)
    assert total[1] == -np.inf
    _, terms = score(c, adm, DWAParams(alpha=0.0))
    assert "heading" not in terms


def _on_path_numpy(px, py, pts, cum):
    """The numpy reading of ``critics._on_path`` (its docstring)."""
    best_d, best_s = np.full(px.shape, np.inf), np.zeros(px.shape)
    for k in range(len(pts) - 1):
        (ax, ay), (bx, by) = pts[k], pts[k + 1]
        dx, dy = bx - ax, by - ay
        t = np.clip(((px - ax) * dx + (py - ay) * dy) / (dx * dx + dy * dy), 0.0, 1.0)
        d = np.hypot(px - (ax + t * dx), py - (ay + t * dy))
        better = d <= best_d + 1e-9
        s_here = cum[k] + t * (cum[k + 1] - cum[k])
        best_d, best_s = np.where(better, d, best_d), np.where(better, s_here, best_s)
    return best_s, best_d


@pytest.mark.parametrize("seed", range(4))
def test_nearest_point_on_path_matches_the_numpy_reading(seed):
    from services.local_dwa.critics import _on_path

    rng = np.random.default_rng(seed)
    pts = np.cumsum(rng.uniform(-2, 2, (4, 2)), axis=0)
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    px, py = rng.uniform(-4, 4, 50), rng.uniform(-4, 4, 50)
    px[:3], py[:3] = pts[1, 0], pts[1, 1]  # on a vertex: the tie goes to the later segment
    s, d = _on_path(px, py, pts, cum)
    s_ref, d_ref = _on_path_numpy(px, py, pts, cum)
    np.testing.assert_allclose(s, s_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(d, d_ref, rtol=0, atol=1e-12)
    assert s[0] == pytest.approx(cum[1])
