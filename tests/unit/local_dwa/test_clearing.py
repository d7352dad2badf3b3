"""Clearing of sensed points along the beams, expiry by age, and the blocked / freed cells."""

import math

import numpy as np
import pytest

from services.core.grid import Grid
from services.local_dwa.clearing import (
    Beams,
    ClearingParams,
    SensedMemory,
    cleared_by_scan,
    cleared_by_scan_numpy,
)
from services.local_dwa.rollout import ObstacleModel
from services.local_dwa.sensing import classify_hits
from sim.obstacles import CellObstacle, MovingDisc
from sim.params import SensorParams
from sim.sensors import RangeSensor
from sim.world import World

RES = 0.5


def _open_grid(n: int = 40) -> Grid:
    b = np.zeros((n, n), dtype=bool)
    b[0, :] = b[-1, :] = b[:, 0] = b[:, -1] = True
    return Grid(b, resolution=RES)


def _beams(ranges, hit, n=8, x=0.0, y=0.0, max_range=5.0, a0=-math.pi):
    ang = a0 + np.arange(n) * (2 * math.pi / n)
    return Beams(x, y, ang, np.asarray(ranges, dtype=float), np.asarray(hit, dtype=bool), max_range)


def test_a_point_both_beams_pass_is_cleared_a_point_behind_the_hit_is_kept():
    # 8 beams; the point at 22.5 deg lies between the beams at 0 and 45 deg
    ranges = np.full(8, 5.0)
    hit = np.zeros(8, dtype=bool)
    ranges[4], ranges[5], hit[4], hit[5] = 3.0, 3.0, True, True  # beams at 0 and 45 deg hit at 3 m
    phi = math.radians(22.5)
    pts = np.array([[r * math.cos(phi), r * math.sin(phi)] for r in (1.0, 2.95, 3.5)])
    got = cleared_by_scan(pts, _beams(ranges, hit), tolerance=0.1)
    # before the hits: cleared; within the tolerance of the hit: kept; behind it: kept
    assert got.tolist() == [True, False, False]


def test_one_bracketing_beam_that_stops_short_vetoes_the_clearing():
    ranges = np.full(8, 5.0)
    hit = np.zeros(8, dtype=bool)
    ranges[4], hit[4] = 1.0, True  # the 0 deg beam hits at 1 m, the 45 deg one sees nothing
    phi = math.radians(22.5)
    pt = np.array([[2.0 * math.cos(phi), 2.0 * math.sin(phi)]])
    assert not cleared_by_scan(pt, _beams(ranges, hit), tolerance=0.1)[0]
    ranges[4], hit[4] = 5.0, False  # both miss: free up to max_range
    assert cleared_by_scan(pt, _beams(ranges, hit), tolerance=0.1)[0]


def test_points_outside_the_field_of_view_or_beyond_max_range_are_kept():
    ang = np.linspace(-0.5, 0.5, 11)  # a 1 rad wedge ahead
    beams = Beams(0.0, 0.0, ang, np.full(11, 4.0), np.zeros(11, dtype=bool), 4.0)
    pts = np.array([[2.0, 0.05], [-2.0, 0.0], [0.0, 2.0], [4.5, 0.0]])
    assert cleared_by_scan(pts, beams, 0.1).tolist() == [True, False, False, False]


def test_a_full_circle_wraps_around_at_plus_minus_pi():
    ranges = np.full(8, 5.0)
    pt = np.array([[-2.0, 0.3]])  # bearing just under +pi: between the last beam and the first
    assert cleared_by_scan(pt, _beams(ranges, np.zeros(8, dtype=bool)), 0.1)[0]
    ranges[0] = 1.0  # the beam at -pi stops short
    assert not cleared_by_scan(pt, _beams(ranges, np.r_[True, np.zeros(7, dtype=bool)]), 0.1)[0]


def test_observe_reports_added_then_freed_cells():
    mem = SensedMemory(_open_grid())
    nothing = _beams(np.full(8, 5.0), np.zeros(8, dtype=bool), x=10.0, y=10.0)
    block = np.array([[12.1, 10.2], [12.12, 10.21], [12.3, 10.4]])
    far = Beams(10.0, 10.0, nothing.angles, np.full(8, 0.5), np.ones(8, dtype=bool), 5.0)
    # (every beam stops at 0.5 m: nothing is cleared)
    added, freed = mem.observe(far, 0.0, points=block)
    assert sorted(map(tuple, added.tolist())) == [(24, 20)] and len(freed) == 0
    assert len(mem) == 2  # the two points 0.02 m apart share a lattice node (0.05 m)
    added, freed = mem.observe(nothing, 0.1)  # every beam now passes through the block
    assert len(added) == 0 and freed.tolist() == [[24, 20]]
    assert len(mem) == 0


def test_lattice_merge_is_that_of_the_obstacle_model():
    rng = np.random.default_rng(3)
    xy = rng.uniform(2.0, 4.0, (300, 2))
    mem = SensedMemory(_open_grid())
    far = _beams(np.full(8, 0.01), np.ones(8, dtype=bool), x=10.0, y=10.0)
    mem.observe(far, 0.0, points=xy)
    model = ObstacleModel(_open_grid())
    model.add_points(xy)
    key = lambda p: np.lexsort((p[:, 1], p[:, 0]))  # noqa: E731
    assert np.array_equal(mem.points[key(mem.points)], model.points[key(model.points)])


def test_expiry_by_age_and_refresh_by_a_new_hit():
    mem = SensedMemory(_open_grid(), ClearingParams(decay=2.0))
    blind = _beams(np.full(8, 0.01), np.ones(8, dtype=bool), x=10.0, y=10.0)  # clears nothing
    a, b = np.array([[12.0, 12.0]]), np.array([[14.0, 12.0]])
    mem.observe(blind, 0.0, points=np.vstack([a, b]))
    mem.observe(blind, 1.5, points=a + 0.001)  # a is hit again (same lattice node)
    _, freed = mem.observe(blind, 2.5)
    assert freed.tolist() == [[28, 24]]  # b, unseen for 2.5 s > 2 s
    assert np.allclose(mem.points, a) and mem.last_seen.tolist() == [1.5]
    _, freed = mem.observe(blind, 3.6)
    assert freed.tolist() == [[24, 24]] and len(mem) == 0


def test_moving_discs_flag_their_points_and_keep_their_cells_off_the_map():
    mem = SensedMemory(_open_grid())
    blind = _beams(np.full(8, 0.01), np.ones(8, dtype=bool), x=10.0, y=10.0)
    pts = np.array([[12.2, 12.2], [15.2, 15.2]])
    added, _ = mem.observe(blind, 0.0, points=pts, moving_discs=np.array([[12.0, 12.0, 0.3]]))
    assert added.tolist() == [[30, 30]] and mem.moving.tolist() == [True, False]
    assert np.allclose(mem.static_points, [[15.2, 15.2]])
    assert np.allclose(mem.points, pts)  # still remembered (the rollouts may want them)


def test_a_walker_that_leaves_is_cleared_and_a_wall_seen_while_driving_stays():
    """The simulator's truth: a disc walks away from where it was sensed; a wall the map does
    not know is seen at grazing angles from a moving sensor, and none of its cells is freed."""
    grid = _open_grid()
    wall = [CellObstacle(i=i, j=14, size=1) for i in range(14, 30)]  # y in [7, 7.5), x in [7, 15)
    world = World(grid, [*wall, MovingDisc(x=11.0, y=11.0, r=0.3, vx=0.0, vy=1.0)])
    sensor = RangeSensor(SensorParams(max_range=6.0))
    mem = SensedMemory(grid, ClearingParams(decay=100.0))
    wall_cells = {(i, 14) for i in range(14, 30)}
    ever_freed: set[tuple[int, int]] = set()
    for k in range(30):
        t = 0.1 * k
        x, y = 8.0 + 0.2 * k, 9.0  # driving along the wall, 1.5 m from it
        scan = sensor.scan(world, x, y, 0.0)
        keep, ij = classify_hits(scan.points_xy, x, y, 6.0, grid.blocked, 0.0, 0.0, RES)  # as the DWA
        _, freed = mem.observe(Beams.from_scan(scan, x, y, 6.0), t, points=scan.points_xy[keep], cells=ij)
        ever_freed |= set(map(tuple, freed.tolist()))
        world.move_obstacles(0.1, np.zeros((0, 3)))
    held = set(map(tuple, mem.cells.tolist()))
    seen_wall = wall_cells & held
    assert len(seen_wall) >= 10 and not (ever_freed & wall_cells)
    # the walker's old outlines (it started at y = 11 and walked away) are gone: what is left
    # off the wall is its latest outline
    wx, wy = world.movers[0, :2]
    off_wall = mem.points[mem.points[:, 1] > 7.6]
    assert len(off_wall) and (np.hypot(off_wall[:, 0] - wx, off_wall[:, 1] - wy) < 0.8).all()
    assert any(c[1] * RES < wy - 1.0 for c in ever_freed)


@pytest.mark.parametrize("bad", [{"spacing": 0.0}, {"decay": -1.0}])
def test_params_are_checked(bad):
    import msgspec

    with pytest.raises(msgspec.ValidationError):
        msgspec.convert(bad, ClearingParams)


def test_cells_a_beam_proved_empty_are_told_apart_from_cells_that_aged_out():
    mem = SensedMemory(_open_grid(), ClearingParams(decay=2.0))
    blind = _beams(np.full(8, 0.01), np.ones(8, dtype=bool), x=10.0, y=10.0)  # clears nothing
    through = _beams(np.full(8, 5.0), np.zeros(8, dtype=bool), x=10.0, y=10.0)  # passes everything
    mem.observe(blind, 0.0, points=np.array([[12.1, 10.2], [14.0, 12.0]]))
    _, freed = mem.observe(blind, 2.5)  # unseen for 2.5 s: both age out, no beam proved anything
    assert len(freed) == 2 and len(mem.freed_by_beams) == 0
    mem.observe(blind, 3.0, points=np.array([[12.1, 10.2]]))
    _, freed = mem.observe(through, 3.1)  # every beam passes through it now
    assert freed.tolist() == mem.freed_by_beams.tolist() == [[24, 20]]


@pytest.mark.parametrize("seed", range(40))
def test_cleared_by_scan_matches_the_reference(seed):
    rng = np.random.default_rng(seed)
    b = int(rng.choice([1, 2, 5, 12, 180]))
    kind = seed % 3
    if kind == 0:  # a full circle, evenly spaced, starting anywhere
        ang = rng.uniform(-4, 4) + np.arange(b) * (2 * math.pi / b)
    elif kind == 1:  # a wedge
        ang = np.linspace(-0.7, 0.7, b) + rng.uniform(-3, 3)
    else:  # uneven, unsorted
        ang = rng.uniform(-math.pi, math.pi, b)
    if seed % 5 == 4 and b > 1:
        ang[1] = ang[0]  # two beams on one bearing
    ranges = rng.uniform(0.2, 6.0, b)  # some beyond max_range
    ranges[rng.random(b) < 0.1] = np.inf
    hit = rng.random(b) < 0.6
    beams = Beams(float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)), ang, ranges, hit, 5.0)
    pts = rng.uniform(-6, 6, (int(rng.integers(0, 300)), 2))
    if len(pts) > 20:  # points on the beams' own bearings, the sensor's position, a NaN
        k = rng.integers(0, b, 10)
        d = rng.uniform(0.5, 5.5, 10)
        pts[:10] = np.column_stack([beams.x + d * np.cos(ang[k]), beams.y + d * np.sin(ang[k])])
        pts[10] = beams.x, beams.y
        pts[11] = np.nan, 1.0
    for tol in (0.1, 0.375):  # twice per beams: the second call reuses the beams' brackets
        got = cleared_by_scan(pts, beams, tol)
        assert np.array_equal(got, cleared_by_scan_numpy(pts, beams, tol))


@pytest.mark.parametrize("seed", range(20))
def test_merge_kernel_matches_the_reference(seed):
    from services.local_dwa.clearing import _merge_kernel, _merge_numpy, _pack

    rng = np.random.default_rng(seed)
    n, k = int(rng.integers(0, 60)), int(rng.integers(1, 80))
    codes = np.unique(rng.integers(0, 120, n)).astype(np.int64)
    n = len(codes)
    state = (
        codes,
        rng.uniform(0, 9, (n, 2)),
        rng.integers(-3, 40, (n, 2)),
        rng.integers(0, 9, n),
        rng.uniform(0, 5, n),
        rng.random(n) < 0.5,
    )
    state = (*state[:3], _pack(state[2]), *state[4:])
    new = (rng.integers(0, 140, k).astype(np.int64), rng.uniform(0, 9, (k, 2)), rng.integers(-3, 40, (k, 2)))
    a = _merge_kernel(*(x.copy() for x in state), *new, 7.5)
    b = _merge_numpy(*(x.copy() for x in state), *new, 7.5)
    for x, y in zip(a, b, strict=True):
        assert x.dtype == y.dtype and np.array_equal(x, y)


@pytest.mark.parametrize("seed", range(10))
def test_flag_and_take_kernels_match_numpy(seed):
    from services.local_dwa.clearing import _flag_kernel, _flag_numpy, _take_kernel

    rng = np.random.default_rng(seed)
    n = int(rng.integers(0, 200))
    pts = rng.uniform(0, 10, (n, 2))
    discs = np.column_stack([rng.uniform(0, 10, (6, 2)), rng.uniform(0.1, 0.8, 6)])
    discs[0, :2] = pts[0] + [0.4, 0.0] if n else discs[0, :2]  # on the edge: 0.4 = r + margin
    discs[0, 2] = 0.3
    m0 = rng.random(n) < 0.2
    a, b = m0.copy(), m0.copy()
    _flag_kernel(pts, discs, 0.1, a)
    _flag_numpy(pts, discs, 0.1, b)
    assert np.array_equal(a, b)
    state = (
        rng.integers(0, 99, n),
        pts,
        rng.integers(0, 9, (n, 2)),
        rng.integers(0, 99, n),
        rng.random(n),
        m0,
    )
    keep = rng.random(n) < 0.6
    for x, y in zip(_take_kernel(*state, keep), (s[keep] for s in state), strict=True):
        assert x.dtype == y.dtype and np.array_equal(x, y)
