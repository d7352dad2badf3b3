import math

import numpy as np
import pytest

from services.global_planner.astar import astar, astar_python, compress_path, path_length
from services.global_planner.errors import BadRequest, GoalOccupied, NoPath, OutOfBounds, StartOccupied
from services.global_planner.maps import load_map, load_scen

SQ2 = math.sqrt(2.0)


def _valid_8_connected(blocked, cells):
    """Each step is to a free 8-neighbour and a diagonal never cuts a blocked corner."""
    for (i0, j0), (i1, j1) in zip(cells[:-1], cells[1:], strict=True):
        di, dj = i1 - i0, j1 - j0
        assert max(abs(di), abs(dj)) == 1
        assert not blocked[j1, i1]
        if di and dj:
            assert not blocked[j0, i1] and not blocked[j1, i0]


def test_open_grid_octile_is_the_diagonal_then_straight_optimum():
    b = np.zeros((5, 8), bool)
    cells, expanded = astar(b, (0, 0), (7, 3), "octile")
    assert path_length(cells) == pytest.approx(3 * SQ2 + 4)
    assert cells[0].tolist() == [0, 0] and cells[-1].tolist() == [7, 3]
    assert expanded >= len(cells)


def test_no_corner_cutting_through_a_diagonal_gap():
    # two blocked cells touching at a vertex: the diagonal between them is forbidden
    b = np.zeros((2, 2), bool)
    b[0, 1] = b[1, 0] = True
    with pytest.raises(NoPath, match=r"no path from cell \(0, 0\) to cell \(1, 1\)"):
        astar(b, (0, 0), (1, 1), "octile")
    # one blocked orthogonal neighbour also forbids the diagonal: go around (2 steps)
    b = np.zeros((3, 3), bool)
    b[0, 1] = True
    cells, _ = astar(b, (0, 0), (1, 1), "octile")
    assert path_length(cells) == pytest.approx(2.0)
    _valid_8_connected(b, cells)


def test_wall_with_a_gap_forces_the_detour():
    b = np.zeros((7, 7), bool)
    b[:, 3] = True
    b[6, 3] = False  # gap at the top row
    cells, _ = astar(b, (0, 0), (6, 0), "octile")
    _valid_8_connected(b, cells)
    assert (3, 6) in {tuple(c) for c in cells.tolist()}
    # (0,0) -> (2,6): 2 diagonal + 4 up; through (3,6) straight (no corner cutting); mirror down
    assert path_length(cells) == pytest.approx(10 + 4 * SQ2)


@pytest.mark.parametrize("heuristic", ["manhattan", "euclidean", "octile"])
def test_numba_kernel_equals_the_python_reference(heuristic):
    rng = np.random.default_rng(7)
    for _ in range(25):
        b = rng.random((14, 17)) < 0.3
        free = np.argwhere(~b)
        s, g = free[rng.choice(len(free), 2, replace=False)]
        s, g = (int(s[1]), int(s[0])), (int(g[1]), int(g[0]))
        try:
            ref = astar_python(b, s, g, heuristic)
        except NoPath:
            with pytest.raises(NoPath):
                astar(b, s, g, heuristic)
            continue
        got = astar(b, s, g, heuristic)
        np.testing.assert_array_equal(got[0], ref[0])
        assert got[1] == ref[1]
        _valid_8_connected(b, got[0])


def test_octile_equals_the_scen_optimum_and_manhattan_is_never_shorter():
    grid = load_map("warehouse")
    scen = load_scen("warehouse")[::15]
    for s in scen:
        opt, e_oct = astar(grid.blocked, s.start, s.goal, "octile")
        assert path_length(opt) == pytest.approx(s.optimal, rel=1e-6)
        man, e_man = astar(grid.blocked, s.start, s.goal, "manhattan")
        assert path_length(man) >= path_length(opt) - 1e-9
        _valid_8_connected(grid.blocked, man)


def test_errors():
    b = np.zeros((3, 3), bool)
    b[1, 1] = True
    with pytest.raises(OutOfBounds, match=r"start cell \(3, 0\) is outside the 3 x 3 grid"):
        astar(b, (3, 0), (0, 0))
    with pytest.raises(StartOccupied, match=r"start cell \(1, 1\) is blocked"):
        astar(b, (1, 1), (0, 0))
    with pytest.raises(GoalOccupied, match=r"goal cell \(1, 1\) is blocked"):
        astar(b, (0, 0), (1, 1))
    with pytest.raises(BadRequest, match="unknown heuristic 'chebyshev'"):
        astar(b, (0, 0), (2, 2), "chebyshev")


def test_start_equals_goal():
    cells, expanded = astar(np.zeros((2, 2), bool), (1, 0), (1, 0))
    assert cells.tolist() == [[1, 0]] and expanded == 1


def test_compress_path_keeps_only_turning_points():
    pts = np.array([[0, 0], [1, 0], [2, 0], [3, 1], [4, 2], [4, 3], [4, 3], [4, 4]], float)
    np.testing.assert_array_equal(compress_path(pts), [[0, 0], [2, 0], [4, 2], [4, 4]])
    # a reversal is a turning point, not a collinear step
    np.testing.assert_array_equal(compress_path([[0, 0], [2, 0], [1, 0]]), [[0, 0], [2, 0], [1, 0]])
    assert path_length([[0, 0], [3, 4]]) == 5.0


def test_compress_path_edge_cases():
    same = compress_path([[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]])
    np.testing.assert_array_equal(same, [[1, 1], [1, 1]])  # start == goal keeps both ends
    np.testing.assert_array_equal(compress_path([[0, 0], [1, 1], [1, 1]]), [[0, 0], [1, 1]])
    # a tiny heading change (1e-6 rad) is a turn; float noise (1e-15) is not
    np.testing.assert_array_equal(compress_path([[0, 0], [1, 0], [2, 1e-6]]), [[0, 0], [1, 0], [2, 1e-6]])
    np.testing.assert_array_equal(compress_path([[0, 0], [1, 1e-16], [2, 0]]), [[0, 0], [2, 0]])
