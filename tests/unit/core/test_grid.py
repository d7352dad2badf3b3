import numpy as np
import pytest

from services.core.grid import Grid, inflate, inflation_kernel


def test_cell_centre_and_lookup_follow_the_map_convention():
    g = Grid(np.zeros((3, 4), bool), resolution=0.5, origin_x=-1.0, origin_y=2.0)
    assert (g.width, g.height) == (4, 3)
    assert g.cell_center(0, 0) == (-0.75, 2.25)
    assert g.world_to_cell(-0.75, 2.25) == (0, 0)
    assert g.world_to_cell(0.99, 3.49) == (3, 2)
    assert not g.contains(1.0, 2.0)  # x = 1.0 is the right edge, outside [-1, 1)
    np.testing.assert_allclose(g.cells_to_world([[3, 2]]), [[0.75, 3.25]])


def test_bad_geometry_is_rejected():
    with pytest.raises(ValueError, match="resolution"):
        Grid(np.zeros((2, 2), bool), resolution=0.0)
    with pytest.raises(ValueError, match="non-empty 2-D"):
        Grid(np.zeros((0, 2), bool))


def test_inflation_uses_distance_to_the_cell_square_not_a_square_kernel():
    b = np.zeros((9, 9), bool)
    b[4, 4] = True
    # radius 1.2 cells: orthogonal neighbours at 0.5, diagonal at hypot(.5, .5)=0.707,
    # (2,0) at 1.5 -> free, (2,1) at hypot(1.5, .5) -> free
    out = inflate(b, 1.2, 1.0)
    assert out[4, 3] and out[3, 3] and not out[4, 2] and not out[2, 3]
    # a 0.1 m grid: radius 0.12 m is the same shape as 1.2 cells
    np.testing.assert_array_equal(inflate(b, 0.12, 0.1), out)
    # radius 1.6: (2,0) at 1.5 is inside, (2,2) at hypot(1.5,1.5)=2.12 is outside
    out = inflate(b, 1.6, 1.0)
    assert out[4, 2] and out[3, 2] and not out[2, 2]


def test_zero_radius_inflation_is_identity_and_negative_is_an_error():
    b = np.eye(4, dtype=bool)
    np.testing.assert_array_equal(inflate(b, 0.0), b)
    assert inflation_kernel(0.0).sum() == 0
    with pytest.raises(ValueError, match=">= 0"):
        inflate(b, -1.0)
