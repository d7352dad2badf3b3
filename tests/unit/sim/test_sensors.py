import math

import numpy as np
import pytest

from services.core.grid import Grid
from sim import DiscObstacle, RangeSensor, SensorParams, World
from sim.sensors import cast_grid


def test_ranges_to_walls_of_a_handmade_room_at_half_metre_cells():
    b = np.zeros((12, 16), bool)  # 8 m x 6 m at 0.5 m
    b[:, 10] = True  # wall face at x = 1.0 + 10 * 0.5 = 6.0
    world = World(Grid(b, resolution=0.5, origin_x=1.0, origin_y=-2.0))
    sensor = RangeSensor(SensorParams(beams=4, max_range=20.0))  # angles -pi, -pi/2, 0, pi/2 from heading
    s = sensor.scan(world, 2.0, 0.5, 0.0)
    np.testing.assert_allclose(s.angles, [-math.pi, -math.pi / 2, 0.0, math.pi / 2])
    # -x: map edge at x = 1.0; -y: edge at y = -2.0; +x: wall at 6.0; +y: edge at 4.0
    np.testing.assert_allclose(s.ranges, [1.0, 2.5, 4.0, 3.5], atol=1e-9)
    assert s.hit.all()
    np.testing.assert_allclose(s.points_xy, [[1.0, 0.5], [2.0, -2.0], [6.0, 0.5], [2.0, 4.0]], atol=1e-6)


def test_oblique_beam_hits_the_cell_corner_region_exactly():
    b = np.zeros((10, 10), bool)
    b[5, 5] = True  # square [5, 6) x [5, 6)
    r = cast_grid(b, 1.0, (0.0, 0.0), 0.5, 0.5, np.array([math.atan2(5.0, 5.2), math.pi / 4]), 20.0)
    # the first beam passes x = 5 at y = 4.83 (below the square) and enters through its bottom
    # face y = 5 at x = 0.5 + 4.5 * 5.2 / 5 = 5.18
    assert r[0] == pytest.approx(math.hypot(4.5 * 5.2 / 5.0, 4.5))
    assert r[1] == pytest.approx(math.hypot(4.5, 4.5))  # exactly through the corner (5, 5)


def test_discs_misses_max_range_and_fov():
    world = World(Grid(np.zeros((20, 20), bool)), [DiscObstacle(x=10.0, y=5.0, r=1.0)])
    sensor = RangeSensor(SensorParams(beams=3, fov=math.pi / 2, max_range=6.0))
    s = sensor.scan(world, 5.0, 5.0, 0.0, extra_discs=np.array([[5.0, 8.0, 0.5]]))
    np.testing.assert_allclose(s.angles, [-math.pi / 4, 0.0, math.pi / 4])
    # -45 deg: map edge y = 0 at 5 sqrt(2) = 7.07 > 6 -> miss; ahead: the disc at 4.0
    assert not s.hit[0] and s.ranges[0] == 6.0
    assert s.hit[1] and s.ranges[1] == pytest.approx(4.0)
    assert s.points_xy.shape == (int(s.hit.sum()), 2)
    # +45 deg passes the robot disc at (5, 8)? closest approach 3/sqrt(2) = 2.1 > 0.5: misses it
    assert not s.hit[2]
    s = sensor.scan(world, 5.0, 5.0, math.pi / 2, extra_discs=np.array([[5.0, 8.0, 0.5]]))
    assert s.ranges[1] == pytest.approx(2.5)  # the other robot straight ahead


def test_range_noise_is_seeded():
    world = World(Grid(np.zeros((10, 10), bool)))
    sensor = RangeSensor(SensorParams(beams=8, range_noise=0.02))
    a = sensor.scan(world, 5.0, 5.0, 0.0, rng=np.random.default_rng(3)).ranges
    b = sensor.scan(world, 5.0, 5.0, 0.0, rng=np.random.default_rng(3)).ranges
    exact = sensor.scan(world, 5.0, 5.0, 0.0).ranges
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, exact) and np.abs(a - exact).max() < 0.2


def test_compiled_and_numpy_ray_casts_agree_on_a_random_world():
    from sim.sensors import cast_grid_numpy

    rng = np.random.default_rng(5)
    b = rng.random((40, 30)) < 0.15
    ang = np.linspace(-math.pi, math.pi, 97)
    for _ in range(20):
        x, y = rng.uniform(0.0, 6.0), rng.uniform(0.0, 8.0)
        a = cast_grid(b, 0.2, (0.0, 0.0), x, y, ang, 3.0)
        c = cast_grid_numpy(b, 0.2, (0.0, 0.0), x, y, ang, 3.0)
        np.testing.assert_allclose(a, c)


def test_compiled_and_numpy_disc_casts_give_the_same_ranges():
    # the compiled cast must be the numpy one bit for bit: lockstep runs replay exactly
    from sim.sensors import cast_discs, cast_discs_numpy

    rng = np.random.default_rng(11)
    for _ in range(300):
        n = int(rng.integers(1, 20))
        discs = np.column_stack([rng.uniform(0, 10, n), rng.uniform(0, 10, n), rng.uniform(0.05, 1.0, n)])
        x, y = rng.uniform(0.0, 10.0, 2)
        ang = rng.uniform(-4.0, 10.0, int(rng.integers(1, 200)))
        a, b = cast_discs(discs, x, y, ang), cast_discs_numpy(discs, x, y, ang)
        assert np.array_equal(a, b)
    inside = np.array([[3.0, 3.0, 2.0], [1.0, 0.0, 0.1]])  # the sensor inside the first disc
    assert (cast_discs(inside, 3.5, 3.0, np.linspace(0, 6, 7)) == 0.0).all()
    assert np.isinf(cast_discs(np.zeros((0, 3)), 0.0, 0.0, np.zeros(4))).all()


def test_hit_points_fall_in_the_cell_that_was_hit():
    b = np.zeros((10, 10), bool)
    b[5, 2] = True  # the beam going west hits this cell's east face x = 3 exactly
    grid = Grid(b)
    s = RangeSensor(SensorParams(beams=4, max_range=20.0)).scan(World(grid), 6.5, 5.5, 0.0)
    cells = grid.world_to_cells(s.points_xy)
    # west: the blocked cell (2, 5), not the free (3, 5); south and east: the map edge, outside
    assert [2, 5] in cells.tolist() and [3, 5] not in cells.tolist()
    assert [6, -1] in cells.tolist() and [10, 5] in cells.tolist()
    np.testing.assert_allclose(s.ranges, [3.5, 5.5, 3.5, 4.5])
