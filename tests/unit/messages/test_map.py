from __future__ import annotations

import numpy as np
import pytest

from messages import MapUpdate, OccupancyGrid, decode, encode
from services.core.grid import Grid


def test_grid_round_trip_keeps_rows_growing_with_y():
    blocked = np.zeros((3, 4), dtype=bool)
    blocked[2, 1] = True  # row j=2 (top), column i=1
    grid = Grid(blocked, resolution=0.5, origin_x=1.0, origin_y=-2.0, name="t")
    msg = OccupancyGrid.from_grid(grid, stamp_ns=5)
    assert (msg.width, msg.height) == (4, 3)
    assert msg.data[2 * 4 + 1] == 100 and msg.data.count(100) == 1
    back = decode(encode(msg), OccupancyGrid).to_grid()
    assert np.array_equal(back.blocked, blocked)
    assert (back.resolution, back.origin_x, back.origin_y, back.name) == (0.5, 1.0, -2.0, "t")
    assert back.is_blocked_at(1.0 + 0.75, -2.0 + 1.25) and not back.is_blocked_at(1.0 + 1.25, -2.0 + 1.25)


def test_unknown_and_probable_cells_count_as_blocked():
    msg = OccupancyGrid(
        stamp_ns=0, resolution=1.0, origin_x=0, origin_y=0, width=4, height=1, data=bytes([0, 49, 50, 255])
    )
    assert msg.blocked().tolist() == [[False, False, True, True]]
    with pytest.raises(ValueError):
        msg.to_numpy()[0, 0] = 1  # a read-only view of the message's bytes


def test_map_update_arrays():
    u = MapUpdate(stamp_ns=0, blocked=[(1, 2), (3, 4)])
    assert u.blocked_array().tolist() == [[1, 2], [3, 4]]
    assert u.freed_array().shape == (0, 2)
