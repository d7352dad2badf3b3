"""Theta*: valid any-angle paths between the exact optimum and the 8-connected optimum."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from services.core.geometry import path_free
from services.global_planner import load_map
from services.global_planner.errors import NoPath
from services.global_planner.improved import KeyPointGraph
from services.global_planner.theta import theta_star


def length(pts: np.ndarray) -> float:
    return float(np.hypot(*np.diff(pts, axis=0).T).sum())


def octile_optimum(b: np.ndarray, s: tuple[int, int], t: tuple[int, int]) -> float:
    """8-connected shortest path without corner cutting (Dijkstra on the cell graph)."""
    h, w = b.shape
    rows, cols, vals = [], [], []
    for j in range(h):
        for i in range(w):
            if b[j, i]:
                continue
            for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
                a, c = i + di, j + dj
                if not (0 <= a < w and 0 <= c < h) or b[c, a]:
                    continue
                if di and dj and (b[j, a] or b[c, i]):
                    continue
                rows.append(j * w + i)
                cols.append(c * w + a)
                vals.append(np.hypot(di, dj))
    m = coo_matrix((vals, (rows, cols)), shape=(h * w, h * w)).tocsr()
    return float(dijkstra(m, directed=False, indices=s[1] * w + s[0])[t[1] * w + t[0]])


def test_paper25() -> None:
    b = load_map("paper25").blocked
    pts, expanded = theta_star(b, (1, 1), (23, 23))
    assert path_free(b, pts) and expanded > 0
    assert tuple(pts[0]) == (1.5, 1.5) and tuple(pts[-1]) == (23.5, 23.5)
    exact = length(KeyPointGraph(b, "corners").search((1.5, 1.5), (23.5, 23.5), "euclidean")[0])
    assert exact - 1e-9 <= length(pts) <= octile_optimum(b, (1, 1), (23, 23)) + 1e-9


@pytest.mark.parametrize("seed", range(3))
def test_random_grids(seed: int) -> None:
    rng = np.random.default_rng(seed)
    b = rng.random((14, 14)) < 0.2
    free = np.argwhere(~b)
    for _ in range(10):
        (sj, si), (tj, ti) = free[rng.choice(len(free), 2)]
        opt = octile_optimum(b, (si, sj), (ti, tj))
        if not np.isfinite(opt):
            with pytest.raises(NoPath, match="no path from cell"):
                theta_star(b, (si, sj), (ti, tj))
            continue
        for h in ("euclidean", "octile", "manhattan"):
            pts, _ = theta_star(b, (si, sj), (ti, tj), h)
            assert path_free(b, pts)
            if h == "euclidean":  # admissible: near the grid optimum or below it
                assert length(pts) <= opt * 1.02 + 1e-9


def test_no_corner_cutting_through_a_squeeze() -> None:
    b = np.array([[0, 1], [1, 0]], dtype=bool)  # free cells touch only at a squeeze vertex
    with pytest.raises(NoPath):
        theta_star(b, (0, 0), (1, 1))


def test_bad_input() -> None:
    b = np.zeros((3, 3), dtype=bool)
    b[2, 2] = True
    with pytest.raises(ValueError, match="goal cell \\(2, 2\\) is blocked"):
        theta_star(b, (0, 0), (2, 2))
    with pytest.raises(ValueError, match="start cell \\(5, 0\\) lies outside"):
        theta_star(b, (5, 0), (1, 1))
    with pytest.raises(ValueError, match="unknown heuristic"):
        theta_star(b, (0, 0), (1, 1), "zigzag")
