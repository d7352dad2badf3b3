"""The compiled ``World.distance`` against its numpy reading, on random worlds."""

import numpy as np
import pytest

from services.core.grid import Grid
from sim.obstacles import DiscObstacle, MovingDisc
from sim.world import World


@pytest.mark.parametrize("seed", range(4))
def test_distance_equals_the_numpy_reading(seed):
    rng = np.random.default_rng(seed)
    res = (1.0, 0.05, 0.25, 0.5)[seed]
    grid = Grid(rng.random((30, 40)) < 0.15, resolution=res, origin_x=-2.0, origin_y=1.5)
    size = np.array([40, 30]) * res
    lo = np.array([grid.origin_x, grid.origin_y])
    centres = lo + rng.random((3, 2)) * size
    obstacles = [DiscObstacle(x=float(x), y=float(y), r=0.3 * res) for x, y in centres]
    mid = lo + size / 2
    obstacles.append(MovingDisc(x=float(mid[0]), y=float(mid[1]), r=0.4 * res, vx=0.1, vy=0.0))
    world = World(grid, obstacles)
    for _ in range(300):
        pts = lo - res + rng.random((int(rng.integers(0, 7)), 2)) * (size + 2 * res)  # some off the map
        reach = float(rng.uniform(0.1, 4.0) * res)
        k = int(rng.integers(0, 3))  # other robots as discs (x, y, r)
        extra = np.column_stack([lo + rng.random((k, 2)) * size, np.full(k, 0.3 * res)]) if k else None
        for movers in (True, False):
            np.testing.assert_array_equal(world.distance(pts, extra, reach, movers),
                                          world.distance_numpy(pts, extra, reach, movers))


def test_distance_is_zero_inside_an_obstacle_and_capped_by_the_reach():
    blocked = np.zeros((10, 10), dtype=bool)
    blocked[4, 4] = True
    world = World(Grid(blocked), [DiscObstacle(x=8.0, y=8.0, r=0.5)])
    d = world.distance([[4.5, 4.5], [4.5, 6.0], [8.0, 8.2], [2.0, 8.0], [-1.0, 3.0]], reach=1.5)
    np.testing.assert_allclose(d, [0.0, 1.0, 0.0, 1.5, 0.0])
