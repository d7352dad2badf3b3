"""The compiled hit classification against its numpy reading (the module docstring)."""

import numpy as np
import pytest

from services.core.grid import Grid
from services.local_dwa.sensing import classify_hits


def _reference(xy, sx, sy, rmax, g: Grid):
    """The numpy version the controller used before the kernel (kept here as the spec)."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    idx = np.flatnonzero(np.isfinite(xy).all(axis=1))
    rel = xy[idx] - (sx, sy)
    r = np.hypot(rel[:, 0], rel[:, 1])
    keep = (r <= rmax) & (r > 1e-9)
    idx, rel, r = idx[keep], rel[keep], r[keep]
    pts = xy[idx]
    eps = 1e-2 * g.resolution
    static = np.zeros(len(pts), dtype=bool)
    for ex, ey in ((0.0, 0.0), (eps, eps), (eps, -eps), (-eps, eps), (-eps, -eps)):
        cij = g.world_to_cells(pts + (ex, ey))
        inside = (cij[:, 0] >= 0) & (cij[:, 0] < g.width) & (cij[:, 1] >= 0) & (cij[:, 1] < g.height)
        static[inside] |= g.blocked[cij[inside, 1], cij[inside, 0]]
    ij = g.world_to_cells(pts + rel / r[:, None] * (1e-7 * g.resolution))
    on = (ij[:, 0] >= 0) & (ij[:, 0] < g.width) & (ij[:, 1] >= 0) & (ij[:, 1] < g.height)
    mask = np.zeros(len(xy), dtype=bool)
    mask[idx[on & ~static]] = True
    return mask, ij[on & ~static]


@pytest.mark.parametrize("seed", range(6))
def test_matches_the_numpy_reading(seed):
    rng = np.random.default_rng(seed)
    res = (0.05, 0.5, 1.0)[seed % 3]
    blocked = rng.random((30, 40)) < 0.2
    g = Grid(blocked, resolution=res, origin_x=-1.3, origin_y=0.7)
    sx, sy = g.origin_x + 20 * res, g.origin_y + 15 * res
    # random points, points exactly on cell faces and corners, off-map and non-finite ones
    pts = np.column_stack([rng.uniform(-2, 45, 400), rng.uniform(-2, 35, 400)]) * res
    pts = pts + (g.origin_x, g.origin_y)
    lattice = np.column_stack([rng.integers(-1, 41, 200), rng.integers(-1, 31, 200)]) * res
    lattice = lattice + (g.origin_x, g.origin_y) + rng.choice([0.0, 0.5 * res], size=(200, 2))
    bad = np.array([[np.nan, 1.0], [np.inf, 2.0], [sx, sy]])
    xy = np.vstack([pts, lattice, bad])
    mask, ij = classify_hits(xy, sx, sy, 12.0 * res, g.blocked, g.origin_x, g.origin_y, g.resolution)
    ref_mask, ref_ij = _reference(xy, sx, sy, 12.0 * res, g)
    assert mask.any() and (~mask).any()  # the grid has both outcomes
    np.testing.assert_array_equal(mask, ref_mask)
    np.testing.assert_array_equal(ij, ref_ij)


def test_a_hit_on_a_face_lands_in_the_blocked_cell():
    blocked = np.zeros((5, 5), dtype=bool)
    g = Grid(blocked, resolution=1.0)
    # the sensor at (0.5, 2.5) looking along +x sees a hit exactly on the face x = 3
    mask, ij = classify_hits(np.array([[3.0, 2.5]]), 0.5, 2.5, 10.0, g.blocked, 0.0, 0.0, 1.0)
    assert mask.tolist() == [True] and ij.tolist() == [[3, 2]]
    # from the other side the same point belongs to the cell before it
    mask, ij = classify_hits(np.array([[3.0, 2.5]]), 4.5, 2.5, 10.0, g.blocked, 0.0, 0.0, 1.0)
    assert ij.tolist() == [[2, 2]]
    # a hit next to a static blocked cell is the static map: nothing new
    blocked[2, 3] = True
    mask, ij = classify_hits(np.array([[3.0, 2.5]]), 0.5, 2.5, 10.0, g.blocked, 0.0, 0.0, 1.0)
    assert not mask.any() and len(ij) == 0
