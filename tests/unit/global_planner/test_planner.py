import math

import numpy as np
import pytest

from services.core.grid import Grid, inflate
from services.global_planner import (
    BadRequest,
    GlobalPlanner,
    GoalOccupied,
    NoPath,
    OutOfBounds,
    StartOccupied,
    load_map,
)
from services.global_planner.planner import DEFAULT_HEURISTIC, count_turning_points

SQ2 = math.sqrt(2.0)


def _corridor() -> Grid:
    """10 x 6 m at 0.5 m/cell, origin (-1, 2): a wall at column 9 with a gap at row 10."""
    b = np.zeros((12, 20), bool)
    b[:, 9] = True
    b[10, 9] = False
    return Grid(b, resolution=0.5, origin_x=-1.0, origin_y=2.0)


def test_astar_plan_in_metres_starts_and_ends_at_the_exact_points():
    g = _corridor()
    p = GlobalPlanner(g, algorithm="astar", heuristic="octile")
    res = p.plan((-0.8, 2.1), (8.7, 2.3))
    wp = res.waypoints
    assert wp.shape[1] == 2 and tuple(wp[0]) == (-0.8, 2.1) and tuple(wp[-1]) == (8.7, 2.3)
    assert not wp.flags.writeable
    # every interior waypoint is a cell centre of the grid and a real turning point
    inner = (wp[1:-1] - (g.origin_x, g.origin_y)) / g.resolution - 0.5
    np.testing.assert_allclose(inner, np.round(inner), atol=1e-9)
    assert res.turning_points == count_turning_points(wp) == len(wp) - 2
    assert res.length == pytest.approx(np.hypot(*np.diff(wp, axis=0).T).sum())
    # it went through the gap: some waypoint lies in the gap cell's row band at the wall
    assert any(abs(y - (2.0 + 10.5 * 0.5)) < 1e-9 for _, y in wp)
    assert res.algorithm == "astar" and res.expanded > 0 and res.planning_time_ms >= 0
    d = res.to_dict()
    assert d["ok"] is True and d["waypoints"][0] == [-0.8, 2.1] and isinstance(d["length"], float)


def test_collinear_steps_are_compressed():
    p = GlobalPlanner(Grid(np.zeros((5, 9), bool)), algorithm="astar", heuristic="octile")
    res = p.plan((0.5, 2.5), (8.5, 2.5))
    np.testing.assert_array_equal(res.waypoints, [[0.5, 2.5], [8.5, 2.5]])
    assert res.turning_points == 0 and res.length == 8.0


def test_paper25_manhattan_vs_octile():
    grid = load_map("paper25")
    man = GlobalPlanner(grid, algorithm="astar", heuristic="manhattan").plan((1.5, 1.5), (23.5, 23.5))
    octi = GlobalPlanner(grid, algorithm="astar", heuristic="octile").plan((1.5, 1.5), (23.5, 23.5))
    assert octi.length <= man.length + 1e-9
    assert man.expanded < octi.expanded  # the inadmissible heuristic is greedier


def test_typed_errors():
    g = _corridor()
    p = GlobalPlanner(g, algorithm="astar", robot_radius=0.3)
    with pytest.raises(OutOfBounds, match=r"start \(-1\.5, 3\) m is outside the map \[-1, 9\) x \[2, 8\) m"):
        p.plan((-1.5, 3.0), (0.0, 3.0))
    with pytest.raises(OutOfBounds, match="goal"):
        p.plan((0.0, 3.0), (0.0, 8.0))
    with pytest.raises(StartOccupied, match=r"start \(3.7, 3\) m is in an obstacle"):
        p.plan((3.7, 3.0), (0.0, 3.0))
    # next to the wall: free in the raw map, blocked after inflation by 0.3 m
    with pytest.raises(GoalOccupied, match="closer than the robot radius 0.3 m"):
        p.plan((0.0, 3.0), (3.3, 3.0))
    with pytest.raises(BadRequest, match="finite"):
        p.plan((math.nan, 3.0), (0.0, 3.0))
    with pytest.raises(BadRequest, match=r"two numbers \(x, y\) in metres, got \(1.0, 2.0, 3.0\)"):
        p.plan((1.0, 2.0, 3.0), (0.0, 3.0))
    with pytest.raises(BadRequest, match="two numbers"):
        p.plan("here", (0.0, 3.0))
    b = np.zeros((3, 5), bool)
    b[:, 2] = True
    with pytest.raises(NoPath):
        GlobalPlanner(Grid(b), algorithm="astar").plan((0.5, 0.5), (4.5, 0.5))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"algorithm": "dijkstra"}, "unknown algorithm 'dijkstra'"),
        ({"heuristic": "zero"}, "unknown heuristic 'zero'"),
        ({"keypoints": "all"}, "unknown keypoints mode 'all'"),
        ({"robot_radius": -0.1}, "robot_radius"),
        ({"robot_radius": "wide"}, "robot_radius"),
    ],
)
def test_bad_construction(kwargs, match):
    with pytest.raises(BadRequest, match=match):
        GlobalPlanner(_corridor(), **({"algorithm": "astar"} | kwargs))


def test_update_reinflates_locally_and_equals_a_full_inflation():
    rng = np.random.default_rng(11)
    raw = rng.random((40, 50)) < 0.08
    g = Grid(raw.copy(), resolution=0.1)
    p = GlobalPlanner(g, algorithm="astar", robot_radius=0.23)
    np.testing.assert_array_equal(p.inflated.blocked, inflate(raw, 0.23, 0.1))
    for _ in range(15):
        add = np.stack([rng.integers(0, 50, 3), rng.integers(0, 40, 3)], axis=1)
        free_ = np.argwhere(raw)[rng.choice(int(raw.sum()), 2)][:, ::-1]
        before = p.inflated.blocked.copy()
        changed = p.update(blocked=add, freed=free_)
        raw[free_[:, 1], free_[:, 0]] = False
        raw[add[:, 1], add[:, 0]] = True
        expected = inflate(raw, 0.23, 0.1)
        np.testing.assert_array_equal(p.grid.blocked, raw)
        np.testing.assert_array_equal(p.inflated.blocked, expected)
        flipped = np.argwhere(before != expected)[:, ::-1]
        assert sorted(map(tuple, changed.tolist())) == sorted(map(tuple, flipped.tolist()))
    assert not np.shares_memory(g.blocked, p.grid.blocked)  # the caller's grid is untouched


def test_update_changes_the_next_plan_and_validates_cells():
    b = np.zeros((5, 9), bool)
    p = GlobalPlanner(Grid(b), algorithm="astar", heuristic="octile")
    assert p.plan((0.5, 2.5), (8.5, 2.5)).length == 8.0
    p.update(blocked=[[4, 1], [4, 2], [4, 3]])
    detour = p.plan((0.5, 2.5), (8.5, 2.5))
    assert detour.length > 8.0 and detour.turning_points >= 2
    p.update(freed=np.array([[4, 2]]))
    assert p.plan((0.5, 2.5), (8.5, 2.5)).length == 8.0
    assert len(p.update(blocked=[[4, 1]])) == 0  # already blocked: nothing changes
    with pytest.raises(OutOfBounds, match=r"blocked cell \(9, 0\) is outside"):
        p.update(blocked=[[9, 0]])
    with pytest.raises(BadRequest, match=r"\(K, 2\)"):
        p.update(freed=[1, 2, 3])
    with pytest.raises(BadRequest, match="integer"):
        p.update(freed=[[1.5, 2]])


def test_count_turning_points():
    assert count_turning_points([[0, 0], [1, 0], [2, 0]]) == 0
    assert count_turning_points([[0, 0], [1, 0], [1, 1], [2, 2]]) == 2
    assert count_turning_points([[0, 0], [0, 0]]) == 0


def test_default_heuristic_depends_on_the_algorithm():
    g = _corridor()
    assert GlobalPlanner(g, algorithm="astar").heuristic == "manhattan"  # the paper's eq. 3
    assert GlobalPlanner(g, algorithm="astar", heuristic="octile").heuristic == "octile"
    assert DEFAULT_HEURISTIC == {"improved": "euclidean", "astar": "manhattan", "theta": "euclidean"}


def test_improved_through_the_facade():
    pytest.importorskip("services.global_planner.improved")
    from services.core.geometry import path_free

    grid = load_map("paper25")
    ref = GlobalPlanner(grid, algorithm="astar", heuristic="octile").plan((1.5, 1.5), (23.5, 23.5))
    trad = GlobalPlanner(grid, algorithm="astar").plan((1.5, 1.5), (23.5, 23.5))
    for mode in ("cells", "corners"):
        p = GlobalPlanner(grid, keypoints=mode)
        assert p.algorithm == "improved" and p.heuristic == "euclidean" and p.preprocessing_ms >= 0
        res = p.plan((1.5, 1.5), (23.5, 23.5))
        assert tuple(res.waypoints[0]) == (1.5, 1.5) and tuple(res.waypoints[-1]) == (23.5, 23.5)
        assert res.length <= ref.length + 1e-9
        assert res.turning_points < trad.turning_points
        assert res.turning_points == len(res.waypoints) - 2
        assert path_free(grid.blocked, res.waypoints / grid.resolution)
    # the exact Euclidean optimum (centre to centre, touching a corner allowed) on paper25
    corners = GlobalPlanner(grid, keypoints="corners").plan((1.5, 1.5), (23.5, 23.5))
    assert corners.length == pytest.approx(33.66, abs=0.01)


def test_every_keypoint_mode_constructs_and_plans():
    pytest.importorskip("services.global_planner.improved")
    grid = load_map("paper25")
    for mode in ("cells", "corners", "paper"):
        res = GlobalPlanner(grid, keypoints=mode, heuristic="manhattan").plan((1.5, 1.5), (23.5, 23.5))
        assert res.length > 0 and tuple(res.waypoints[-1]) == (23.5, 23.5)


def test_improved_with_radius_and_updates_uses_the_new_map():
    pytest.importorskip("services.global_planner.improved")
    from services.core.geometry import path_free

    b = np.zeros((30, 40), bool)
    b[5:25, 18:22] = True  # a block in the middle, 0.5 m cells
    grid = Grid(b, resolution=0.5, origin_x=10.0, origin_y=-3.0)
    p = GlobalPlanner(grid, robot_radius=0.6)
    start, goal = (11.0, 4.5), (29.0, 4.5)
    first = p.plan(start, goal)
    assert path_free(p.inflated.blocked, (first.waypoints - (10.0, -3.0)) / 0.5)
    # close both ends of the block: wall from the bottom to the top, except a gap at the top
    wall = np.array([[20, j] for j in range(0, 5)] + [[20, j] for j in range(25, 28)])
    changed = p.update(blocked=wall)
    assert len(changed) > len(wall)  # inflation grows the change
    detour = p.plan(start, goal)
    assert detour.length > first.length
    assert path_free(p.inflated.blocked, (detour.waypoints - (10.0, -3.0)) / 0.5)
    p.update(blocked=[[20, 28], [20, 29]])  # now fully closed
    with pytest.raises(NoPath):
        p.plan(start, goal)
    p.update(freed=np.vstack([wall, [[20, 28], [20, 29]]]))
    assert p.plan(start, goal).length == pytest.approx(first.length)


def test_theta_through_the_facade():
    pytest.importorskip("services.global_planner.theta")
    from services.core.geometry import path_free

    grid = load_map("paper25")
    ref = GlobalPlanner(grid, algorithm="astar", heuristic="octile").plan((1.5, 1.5), (23.5, 23.5))
    res = GlobalPlanner(grid, algorithm="theta").plan((1.5, 1.5), (23.5, 23.5))
    assert res.algorithm == "theta"
    assert tuple(res.waypoints[0]) == (1.5, 1.5) and tuple(res.waypoints[-1]) == (23.5, 23.5)
    assert res.length <= ref.length + 1e-9 and res.turning_points < ref.turning_points
    assert path_free(grid.blocked, res.waypoints / grid.resolution)


def _both(ref, p, start, goal):
    """Both planners' results, or ``None`` when the reference finds no path (then the other
    must not find one either)."""
    try:
        want = ref.plan(start, goal)
    except NoPath:
        with pytest.raises(NoPath):
            p.plan(start, goal)
        return None
    return want, p.plan(start, goal)


@pytest.mark.parametrize(
    "algorithm,keypoints", [("improved", "cells"), ("improved", "corners"), ("theta", "cells")]
)
def test_any_angle_planners_agree_with_astar_on_random_grids(algorithm, keypoints):
    """Complete (a path whenever A* finds one), collision-free, never longer than octile A*."""
    pytest.importorskip("services.global_planner.improved")
    pytest.importorskip("services.global_planner.theta")
    from services.core.geometry import path_free

    rng = np.random.default_rng(5)
    for _ in range(12):
        g = Grid(rng.random((18, 22)) < 0.3, resolution=0.5, origin_x=1.0, origin_y=-2.0)
        ref = GlobalPlanner(g, algorithm="astar", heuristic="octile")
        p = GlobalPlanner(g, algorithm=algorithm, keypoints=keypoints, heuristic="euclidean")
        free = np.argwhere(~g.blocked)
        for a, b in free[rng.choice(len(free), (4, 2))]:
            start = g.cell_center(a[1], a[0])
            goal = g.cell_center(b[1], b[0])
            both = _both(ref, p, start, goal)
            if both is None:
                continue
            best, res = both
            assert res.length <= best.length + 1e-9
            assert path_free(g.blocked, (res.waypoints - (1.0, -2.0)) / 0.5)


@pytest.mark.parametrize("algorithm", ["astar", "improved", "theta"])
def test_plan_from_escapes_the_radius_margin_but_not_an_obstacle(algorithm):
    b = np.zeros((7, 9), bool)
    b[3, 4] = True
    g = Grid(b)
    p = GlobalPlanner(g, algorithm=algorithm, robot_radius=0.6)
    start = (3.7, 3.5)  # free cell (3, 3), but 0.3 m from the obstacle cell (4, 3): inside the margin
    with pytest.raises(StartOccupied):
        p.plan(start, (8.5, 6.5))
    res = p.plan_from(start, (8.5, 6.5))
    np.testing.assert_allclose(res.waypoints[0], start)
    np.testing.assert_allclose(res.waypoints[-1], (8.5, 6.5))
    i, j = g.world_to_cell(*res.waypoints[1])
    assert not p.inflated.blocked[j, i]  # the first leg leads out of the margin
    assert math.isclose(res.length, float(np.sum(np.hypot(*np.diff(res.waypoints, axis=0).T))))
    assert res.turning_points == count_turning_points(res.waypoints)
    with pytest.raises(StartOccupied, match="in an obstacle"):
        p.plan_from((4.5, 3.5), (8.5, 6.5))


@pytest.mark.parametrize("keypoints", ["corners", "cells"])
@pytest.mark.parametrize("tolerance", [0.001, 0.02, 0.1])
def test_tolerance_bounds_the_length_over_the_exact_search(keypoints, tolerance):
    """Weighted A*: never more than (1 + tolerance) times the exact search's length, and
    tolerance 0 is the exact search itself (same waypoints)."""
    rng = np.random.default_rng(int(tolerance * 1000) + len(keypoints))
    longer = 0
    for _ in range(4):
        b = rng.random((36, 44)) < 0.18
        grid = Grid(b, resolution=0.5)
        exact = GlobalPlanner(grid, keypoints=keypoints, tolerance=0)
        weighted = GlobalPlanner(grid, keypoints=keypoints, tolerance=tolerance)
        free = np.argwhere(~b)
        for _ in range(12):
            (sj, si), (gj, gi) = free[rng.choice(len(free), 2, replace=False)]
            s, g = grid.cell_center(si, sj), grid.cell_center(gi, gj)
            both = _both(exact, weighted, s, g)
            if both is None:
                continue
            e, w = both
            assert w.length <= (1 + tolerance) * e.length + 1e-9
            longer += w.length > e.length + 1e-9
            again = GlobalPlanner(grid, keypoints=keypoints, tolerance=0.0).plan(s, g)
            np.testing.assert_array_equal(again.waypoints, e.waypoints)
    if tolerance >= 0.1:
        assert longer > 0  # the weight is really applied: some paths are longer


def test_default_tolerance_and_bad_values():
    g = _corridor()
    assert GlobalPlanner(g).tolerance == pytest.approx(0.001)  # improved, Euclidean
    assert GlobalPlanner(g, heuristic="manhattan").tolerance == 0.0  # the paper's search as written
    assert GlobalPlanner(g, algorithm="astar").tolerance == 0.0
    for bad in (-0.1, math.nan, math.inf, "x", [1]):
        with pytest.raises(BadRequest, match="tolerance"):
            GlobalPlanner(g, tolerance=bad)
    with pytest.raises(BadRequest, match="improved planner only"):
        GlobalPlanner(g, algorithm="theta", tolerance=0.01)
