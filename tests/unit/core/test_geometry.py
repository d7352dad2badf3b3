"""The conservative line check: handmade cases and an exact brute-force reference."""

from __future__ import annotations

from fractions import Fraction as F

import numpy as np
import pytest

from services.core.geometry import path_free, point_free, segment_free, segments_free


def grid(rows: list[str]) -> np.ndarray:
    """Rows top to bottom as drawn ('#' blocked); row j of the array grows with y."""
    return np.array([[c == "#" for c in r] for r in reversed(rows)], dtype=bool)


# -- an independent exact reference (rational arithmetic, brute force over every feature) --------
def _open_t(a0: F, d: F, lo: int, hi: int) -> tuple[F, F] | None:
    """The open t-interval where lo < a0 + t d < hi (None when empty, (-inf,inf) as None bounds)."""
    if d == 0:
        return (F(-10**9), F(10**9)) if lo < a0 < hi else None
    t1, t2 = (lo - a0) / d, (hi - a0) / d
    return (min(t1, t2), max(t1, t2))


def reference_free(b: np.ndarray, p0: tuple, p1: tuple) -> bool:
    h, w = b.shape
    pad = np.ones((h + 2, w + 2), dtype=bool)
    pad[1:-1, 1:-1] = b

    def blk(i: int, j: int) -> bool:
        return bool(pad[j + 1, i + 1]) if -1 <= i <= w and -1 <= j <= h else True

    x0, y0 = F(p0[0]), F(p0[1])
    dx, dy = F(p1[0]) - x0, F(p1[1]) - y0
    for j in range(-1, h + 1):
        for i in range(-1, w + 1):
            if not blk(i, j):
                continue
            # interior of the cell
            ix, iy = _open_t(x0, dx, i, i + 1), _open_t(y0, dy, j, j + 1)
            if ix and iy:
                lo, hi = max(ix[0], iy[0], F(0)), min(ix[1], iy[1], F(1))
                if lo < hi:
                    return False
            # the open edge to the right neighbour and to the upper neighbour
            for (ni, nj, vertical) in ((i + 1, j, True), (i, j + 1, False)):
                if not blk(ni, nj):
                    continue
                if vertical:  # x = i + 1, j < y < j + 1
                    ts = [] if dx == 0 else [(i + 1 - x0) / dx]
                    if dx == 0 and x0 == i + 1:
                        iy2 = _open_t(y0, dy, j, j + 1)
                        if iy2 and max(iy2[0], F(0)) < min(iy2[1], F(1)):
                            return False
                    for t in ts:
                        if 0 <= t <= 1 and j < y0 + t * dy < j + 1:
                            return False
                else:  # y = j + 1, i < x < i + 1
                    ts = [] if dy == 0 else [(j + 1 - y0) / dy]
                    if dy == 0 and y0 == j + 1:
                        ix2 = _open_t(x0, dx, i, i + 1)
                        if ix2 and max(ix2[0], F(0)) < min(ix2[1], F(1)):
                            return False
                    for t in ts:
                        if 0 <= t <= 1 and i < x0 + t * dx < i + 1:
                            return False
    # squeeze lattice points
    for m in range(0, h + 1):
        for k in range(0, w + 1):
            if not ((blk(k - 1, m - 1) and blk(k, m)) or (blk(k - 1, m) and blk(k, m - 1))):
                continue
            # does the segment pass through (k, m)?
            cx, cy = k - x0, m - y0
            if cx * dy - cy * dx != 0:
                continue
            t = (cx / dx) if dx != 0 else ((cy / dy) if dy != 0 else F(0))
            if dx == 0 and dy == 0 and (cx != 0 or cy != 0):
                continue
            if 0 <= t <= 1:
                return False
    return True


# -- handmade cases -------------------------------------------------------------------------------
def test_free_and_blocked_basic() -> None:
    b = grid(["....", ".#..", "...."])  # blocked cell (1, 1)
    assert segment_free(b, (0.5, 0.5), (3.5, 0.5))
    assert not segment_free(b, (0.5, 1.5), (3.5, 1.5))  # through the cell
    assert not segment_free(b, (0.5, 0.5), (2.5, 2.5))  # diagonal through the cell centre


def test_touching_a_single_corner_is_allowed() -> None:
    b = grid(["...", ".#.", "..."])  # blocked (1, 1): corners (1,1) (2,1) (1,2) (2,2)
    assert segment_free(b, (0.0, 3.0), (3.0, 0.0)) is False  # passes through (1.5, 1.5)
    assert segment_free(b, (0.5, 2.5), (2.5, 0.5)) is False  # through the centre
    assert segment_free(b, (0.0, 2.0), (1.0, 3.0))  # clear of it
    assert segment_free(b, (0.5, 1.5), (1.5, 2.5))  # touches corner (1, 2) exactly
    assert segment_free(b, (0.0, 1.0), (1.0, 0.0)) and segment_free(b, (2.0, 0.0), (3.0, 1.0))
    assert segment_free(b, (0.5, 0.0), (2.5, 3.0 - 0.0)) is False


def test_running_along_an_edge() -> None:
    b = grid(["....", ".##.", "...."])  # blocked (1, 1), (2, 1)
    assert segment_free(b, (0.0, 1.0), (4.0, 1.0))  # along their bottom edges, row 0 free
    assert segment_free(b, (0.0, 2.0), (4.0, 2.0))  # along the top edges
    assert not segment_free(b, (2.0, 0.0), (2.0, 3.0))  # along the edge between the two cells
    b2 = grid(["....", ".##.", ".##."])  # 2x2 block at rows 0-1
    assert not segment_free(b2, (0.0, 1.0), (4.0, 1.0))  # along the edge inside the block
    assert segment_free(b2, (0.0, 2.0), (4.0, 2.0))  # along the block's top
    assert segment_free(b2, (1.0, 0.5), (1.0, 3.0))  # along the block's left side
    # (1, 0) is a squeeze between the block and the (blocked) outside of the map
    assert not segment_free(b2, (1.0, 0.0), (1.0, 3.0))


def test_diagonal_squeeze() -> None:
    b = grid(["....", ".#..", "..#.", "...."])  # (1, 2) and (2, 1) touch at (2, 2)
    assert not segment_free(b, (0.5, 0.5), (3.5, 3.5))  # through the squeeze point
    assert not segment_free(b, (2.0, 2.0), (2.0, 2.0))
    assert not point_free(b, (2.0, 2.0))
    assert point_free(b, (1.0, 1.0)) and point_free(b, (2.0, 1.0))  # single-corner points
    assert segment_free(b, (0.5, 3.5), (1.0, 3.0)) and segment_free(b, (0.5, 0.5), (2.0, 1.0))
    b2 = grid(["....", "..#.", ".#..", "...."])  # the other diagonal, touching at (2, 2)
    assert not segment_free(b2, (0.5, 3.5), (3.5, 0.5))
    assert segment_free(b2, (0.5, 0.5), (3.5, 3.5)) is False  # (1,1) cell itself is blocked


def test_lattice_points_and_grid_lines() -> None:
    b = grid(["#...", "....", "...#"])  # (0, 2) and (3, 0)
    assert segment_free(b, (0.0, 0.5), (4.0, 2.5))  # through no lattice point
    assert not segment_free(b, (0.0, 0.0), (4.0, 3.0))  # map corners: 3 of 4 cells outside
    assert segment_free(b, (1.0, 0.0), (1.0, 2.5))  # along x = 1 next to (0, 2): one side free
    assert segment_free(b, (0.5, 2.0), (4.0, 2.0))  # (0, 2) itself: squeeze with the outside
    assert segment_free(b, (0.5, 0.5), (3.0, 3.0))  # ends on the map top edge at (3, 3): allowed
    assert segment_free(b, (0.5, 0.5), (2.5, 2.5))  # through (1, 1) and (2, 2): all clear
    assert segment_free(b, (1.0, 3.0), (1.0, 0.0)) is False  # (1, 3): top edge, next to (0, 2)
    assert segment_free(b, (1.0, 2.5), (1.0, 0.5))


def test_leaving_the_map_is_not_free() -> None:
    b = grid(["...", "..."])
    assert segment_free(b, (0.5, 0.0), (2.5, 2.0))  # boundary point to boundary point
    assert segment_free(b, (0.5, 0.0), (2.5, 0.0))  # along the boundary, inside free
    assert not segment_free(b, (0.0, 0.0), (1.0, 1.0))  # a map corner is a squeeze
    assert not segment_free(b, (0.5, 0.5), (3.5, 0.5))
    assert not segment_free(b, (0.5, 0.5), (-0.5, 0.5))
    assert not point_free(b, (3.5, 1.0))


def test_path_free_and_vectorised() -> None:
    b = grid(["....", ".##.", "...."])
    assert path_free(b, [(0.5, 0.5), (3.5, 0.5), (3.5, 2.5), (0.5, 2.5)])
    assert not path_free(b, [(0.5, 0.5), (3.5, 2.5)])
    out = segments_free(b, np.array([[0.5, 0.5], [0.5, 0.5]]), np.array([[3.5, 0.5], [3.5, 2.5]]))
    assert out.tolist() == [True, False]
    with pytest.raises(ValueError, match="p0 must be two finite numbers"):
        segment_free(b, (np.nan, 0.0), (1.0, 1.0))


# -- cross-checks on random grids -----------------------------------------------------------------
@pytest.mark.parametrize("seed", range(4))
def test_against_exact_reference_on_lattice_and_centre_points(seed: int) -> None:
    """Endpoints on the half-integer lattice hit every degenerate case: grid lines, vertices."""
    rng = np.random.default_rng(seed)
    b = rng.random((6, 7)) < 0.3
    pts = [(x / 2, y / 2) for x in range(0, 15) for y in range(0, 13)]
    idx = rng.choice(len(pts), size=(120, 2))
    for a, c in idx:
        p0, p1 = pts[a], pts[c]
        assert segment_free(b, p0, p1) == reference_free(b, p0, p1), (p0, p1, b.astype(int))


@pytest.mark.parametrize("seed", range(3))
def test_against_dense_sampling_on_random_points(seed: int) -> None:
    """Random float endpoints: a sampled point inside a blocked cell means "not free"; and
    whatever the check calls blocked the exact reference calls blocked too."""
    rng = np.random.default_rng(100 + seed)
    b = rng.random((8, 8)) < 0.25
    for _ in range(150):
        p0, p1 = rng.uniform(0, 8, 2), rng.uniform(0, 8, 2)
        ts = np.linspace(0, 1, 4001)[:, None]
        s = p0 + ts * (p1 - p0)
        ij = np.floor(s).astype(int)
        hit = bool(b[ij[:, 1].clip(0, 7), ij[:, 0].clip(0, 7)].any())
        free = segment_free(b, p0, p1)
        if hit:
            assert not free, (p0, p1)
        assert free == reference_free(b, tuple(p0), tuple(p1)), (p0, p1)


@pytest.mark.parametrize("seed", range(3))
def test_the_check_does_not_depend_on_the_direction(seed: int) -> None:
    """``refine_centres`` walks its slide checks from the candidate end: the answer must be
    the same both ways, on centres, lattice points and half-lattice points (the near-ties)."""
    rng = np.random.default_rng(200 + seed)
    b = rng.random((30, 30)) < 0.1 + 0.1 * seed
    n = 20000
    p0 = rng.integers(0, 61, (n, 2)) * 0.5
    p1 = np.where(rng.random((n, 1)) < 0.5, rng.integers(0, 30, (n, 2)) + 0.5, rng.integers(0, 31, (n, 2)))
    p1 = p1.astype(float)
    forward = segments_free(b, p0, p1)
    assert forward.any() and not forward.all()
    np.testing.assert_array_equal(forward, segments_free(b, p1, p0))
