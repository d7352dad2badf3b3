"""Key-point extraction (paper Fig. 4) in its three readings."""

from __future__ import annotations

import numpy as np
import pytest

from services.global_planner.keypoints import keypoint_coords, keypoint_roles, update_roles


def grid(rows: list[str]) -> np.ndarray:
    """Rows top to bottom as drawn ('#' blocked); row j of the array grows with y."""
    return np.array([[c == "#" for c in r] for r in reversed(rows)], dtype=bool)


def test_single_obstacle_corners_and_cells() -> None:
    b = grid([".....", ".....", "..#..", ".....", "....."])  # cell (2, 2)
    corners = {tuple(p) for p in keypoint_coords(keypoint_roles(b, "corners"), "corners")}
    assert corners == {(2.0, 2.0), (3.0, 2.0), (2.0, 3.0), (3.0, 3.0)}
    cells = {tuple(p) for p in keypoint_coords(keypoint_roles(b, "cells"), "cells")}
    assert cells == {(1.5, 1.5), (3.5, 1.5), (1.5, 3.5), (3.5, 3.5)}  # Fig. 4(d): the diagonals
    paper = {tuple(p) for p in keypoint_coords(keypoint_roles(b, "paper"), "paper")}
    assert paper == cells
    r = keypoint_roles(b, "corners")
    assert r[2, 2] == 1 and r[3, 3] == 4  # obstacle NE of (2, 2), SW of (3, 3)


def test_passages_keep_cells_but_not_paper() -> None:
    # a one-cell-wide L corridor: the paper reading leaves no key point in it
    b = grid(["#####", "#...#", "#.###", "#.###", "#####"])
    cells = {tuple(p) for p in keypoint_coords(keypoint_roles(b, "cells"), "cells")}
    assert (1.5, 3.5) in cells  # the corridor's bend (diagonal to the corner at (2, 3))
    assert keypoint_roles(b, "paper").sum() == 0
    corners = {tuple(p) for p in keypoint_coords(keypoint_roles(b, "corners"), "corners")}
    assert corners == {(2.0, 3.0)}


def test_map_boundary_is_a_wall_not_a_corner() -> None:
    b = np.zeros((4, 4), dtype=bool)
    for mode in ("cells", "corners", "paper"):
        assert keypoint_roles(b, mode).sum() == 0


def test_squeeze_vertex_is_not_a_corner() -> None:
    b = grid(["....", ".#..", "..#.", "...."])
    r = keypoint_roles(b, "corners")
    assert r[2, 2] == 0  # two diagonal blocked cells meet there
    assert r[1, 2] != 0 and r[3, 1] != 0


@pytest.mark.parametrize("mode", ["cells", "corners", "paper"])
def test_local_update_equals_full_recompute(mode: str) -> None:
    rng = np.random.default_rng(3)
    b = rng.random((20, 24)) < 0.2
    roles = keypoint_roles(b, mode)
    for _ in range(15):
        ch = np.stack([rng.integers(0, 24, 3), rng.integers(0, 20, 3)], axis=1)
        ch = np.unique(ch, axis=0)
        b[ch[:, 1], ch[:, 0]] ^= True
        update_roles(roles, b, mode, ch)
        np.testing.assert_array_equal(roles, keypoint_roles(b, mode))


def test_unknown_mode() -> None:
    with pytest.raises(ValueError, match="unknown key-point mode 'x'"):
        keypoint_roles(np.zeros((2, 2), dtype=bool), "x")
