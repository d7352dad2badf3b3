import numpy as np
import pytest

from services.core.grid import Grid
from sim import CellObstacle, DiscObstacle, World


def test_distance_to_cells_discs_extra_discs_and_the_edge():
    b = np.zeros((10, 10), bool)
    b[2, 4] = True  # cell (4, 2) at 0.5 m: the square [2.0, 2.5) x [1.0, 1.5)
    g = Grid(b, resolution=0.5)
    w = World(g, [CellObstacle(i=0, j=8, size=2), DiscObstacle(x=4.0, y=4.0, r=0.25)])
    pts = np.array([[2.25, 2.0], [0.6, 4.2], [3.0, 4.0], [2.0, 2.5], [2.5, 2.2]])
    d = w.distance(pts, extra_discs=np.array([[2.0, 3.4, 0.1]]), reach=10.0)
    assert d[0] == pytest.approx(0.5)  # straight above the cell's top face y = 1.5
    assert d[1] == 0.0  # inside the 2x2 cell block [0, 1) x [4, 5)
    assert d[2] == pytest.approx(0.75)  # disc at (4, 4) r 0.25
    assert d[3] == pytest.approx(0.8)  # the extra disc at (2, 3.4): 0.9 - 0.1
    assert d[4] == pytest.approx(0.7)  # x = 2.5 is the cell's right edge: its top face is 0.7 below
    assert w.distance([[4.9, 0.2]], reach=10.0)[0] == pytest.approx(0.1)  # map edge
    assert w.distance([[6.0, 2.0]], reach=10.0)[0] == 0.0  # off the map
    assert w.distance([[4.5, 2.5]], reach=0.3)[0] == pytest.approx(0.3)  # capped at reach
