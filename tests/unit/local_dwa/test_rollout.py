import numpy as np
import pytest

from services.core.grid import Grid
from services.local_dwa.rollout import ObstacleModel, StaticField, clearance_along


def _brute(grid: Grid, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    jj, ii = np.nonzero(grid.blocked)
    r = grid.resolution
    x0 = grid.origin_x + ii * r
    y0 = grid.origin_y + jj * r
    dx = np.maximum(np.maximum(x0[None] - x[:, None], x[:, None] - (x0[None] + r)), 0)
    dy = np.maximum(np.maximum(y0[None] - y[:, None], y[:, None] - (y0[None] + r)), 0)
    d = np.sqrt(dx**2 + dy**2).min(axis=1)
    w, h = grid.size_m
    u, t = x - grid.origin_x, y - grid.origin_y
    return np.minimum(d, np.minimum(np.minimum(u, w - u), np.minimum(t, h - t)))


@pytest.mark.parametrize("res", [0.1, 0.25])
def test_clearance_in_metres_on_a_handmade_world(res):
    # a 10 m x 10 m room with one 1 m x 1 m block whose lower-left corner is at (4, 4)
    n = int(round(10 / res))
    b = np.zeros((n, n), dtype=bool)
    k0, k1 = int(round(4 / res)), int(round(5 / res))
    b[k0:k1, k0:k1] = True
    f = StaticField(Grid(b, res, -1.0, 2.0))
    # 1.5 m left of the block's left face, level with its middle; 2 m right of its right face
    d = f.distance(np.array([-1.0 + 2.5, -1.0 + 7.0]), np.array([2.0 + 4.5, 2.0 + 4.5]))
    assert d == pytest.approx([1.5, 2.0], abs=1e-9)
    # diagonal from the corner: (3, 3) relative is sqrt(2) from (4, 4)
    d = f.distance(np.array([-1.0 + 3.0]), np.array([2.0 + 3.0]))
    assert d[0] == pytest.approx(np.sqrt(2.0), abs=1e-9)
    # the border counts: 0.3 m from the left wall
    assert f.distance(np.array([-0.7]), np.array([2.0 + 9.0]))[0] == pytest.approx(0.3)


def test_clearance_matches_brute_force_on_random_worlds():
    rng = np.random.default_rng(3)
    for res in (0.05, 0.5, 1.0):
        g = Grid(rng.random((30, 40)) < 0.1, res, 0.3, -0.7)
        f = StaticField(g)
        x = g.origin_x + rng.random(3000) * 40 * res
        y = g.origin_y + rng.random(3000) * 30 * res
        err = (f.distance(x, y) - _brute(g, x, y)) / res
        assert err.min() > -1e-9  # never under-reads
        assert err.max() < 0.05  # over-reads by less than 5 % of a cell


def test_empty_map_is_the_border_only():
    f = StaticField(Grid(np.zeros((5, 5), dtype=bool), 0.5))
    assert f.distance(np.array([1.0]), np.array([1.25]))[0] == pytest.approx(1.0)
    assert f.distance(np.array([-0.1]), np.array([1.0]))[0] < 0  # off the map


def test_sensed_points_merge_and_count():
    m = ObstacleModel(Grid(np.zeros((20, 20), dtype=bool), 1.0), spacing=0.05)
    new = m.add_points(np.array([[5.0, 5.0], [5.01, 5.0], [7.0, 5.0], [np.nan, 1.0]]))
    assert len(new) == 2 and len(m.points) == 2
    assert len(m.add_points(np.array([[5.0, 5.01]]))) == 0
    d = m.clearance(np.array([5.0, 10.0]), np.array([6.0, 10.0]))
    assert d[0] == pytest.approx(1.0) and d[1] == pytest.approx(np.hypot(3.0, 5.0))
    m.clear_points()
    assert m.clearance(np.array([5.0]), np.array([6.0]))[0] == pytest.approx(5.0)  # the border, x = 0


def test_clearance_along_finds_the_first_hit():
    c = np.array([[1.0, 0.5, 0.2, 0.1], [1.0, 0.9, 0.8, 0.7]])
    mn, first = clearance_along(c, 0.35)
    assert mn.tolist() == [0.1, 0.7] and first.tolist() == [2, 4]
