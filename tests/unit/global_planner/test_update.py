"""Local map updates of the key-point graph: same answers as a graph built from scratch."""

from __future__ import annotations

import numpy as np
import pytest

from services.global_planner.errors import NoPath
from services.global_planner.improved import KeyPointGraph
from services.global_planner.los import path_free


def grid(rows: list[str]) -> np.ndarray:
    return np.array([[c == "#" for c in r] for r in reversed(rows)], dtype=bool)


def length(pts: np.ndarray) -> float:
    return float(np.hypot(*np.diff(pts, axis=0).T).sum())


def edges(g: KeyPointGraph) -> dict[int, set[int]]:
    """The live adjacency of a graph: key node -> key neighbours."""
    roles = g._roles.ravel()
    out = {}
    for u in np.flatnonzero(roles):
        p, c = g._ptr[u], g._cnt[u]
        out[int(u)] = {int(v) for v in g._pool_nb[p : p + c] if roles[v]}
    return out


def apply(b: np.ndarray, cells: list[tuple[int, int]], value: bool) -> np.ndarray:
    b = b.copy()
    for i, j in cells:
        b[j, i] = value
    return b


MAP = grid([
    "...........",
    ".....#.....",
    ".....#.....",
    "...........",
])


@pytest.mark.parametrize("mode", ["cells", "corners"])
def test_block_a_corridor_then_free_it(mode: str) -> None:
    g = KeyPointGraph(MAP, mode)
    s, t = (0.5, 0.5), (10.5, 0.5)
    short, _ = g.search(s, t, "euclidean")
    gate = [(5, 0)]  # closes the way under the wall
    b1 = apply(MAP, gate, True)
    g.update(np.array(gate), b1)
    around, _ = g.search(s, t, "euclidean")
    assert path_free(b1, around) and length(around) > length(short) + 1
    assert not path_free(b1, short)
    wall = [(5, 3)]  # and the way over it: the goal is cut off
    b2 = apply(b1, wall, True)
    g.update(np.array(wall), b2)
    with pytest.raises(NoPath):
        g.search(s, t, "euclidean")
    g.update(np.array(gate + wall), MAP)
    back, _ = g.search(s, t, "euclidean")
    assert length(back) == pytest.approx(length(short), rel=1e-12)


@pytest.mark.parametrize("mode", ["cells", "corners", "paper"])
def test_updates_equal_a_fresh_build(mode: str) -> None:
    rng = np.random.default_rng(7)
    b = rng.random((30, 34)) < 0.15
    g = KeyPointGraph(b, mode)
    for step in range(12):
        k = int(rng.integers(1, 5))
        ch = np.unique(np.stack([rng.integers(0, 34, k), rng.integers(0, 30, k)], axis=1), axis=0)
        b = b.copy()
        b[ch[:, 1], ch[:, 0]] ^= True
        g.update(ch, b)
        fresh = KeyPointGraph(b, mode)
        assert edges(g) == edges(fresh), step
        free = np.argwhere(~b)
        for _ in range(3):
            (sj, si), (tj, ti) = free[rng.choice(len(free), 2)]
            s, t = (si + 0.5, sj + 0.5), (ti + 0.5, tj + 0.5)
            try:
                want = length(fresh.search(s, t, "euclidean")[0])
            except NoPath:
                with pytest.raises(NoPath):
                    g.search(s, t, "euclidean")
                continue
            assert length(g.search(s, t, "euclidean")[0]) == pytest.approx(want, rel=1e-12)


def test_update_validates_input() -> None:
    g = KeyPointGraph(MAP, "cells")
    with pytest.raises(ValueError, match="shape"):
        g.update(np.array([[0, 0]]), MAP[:-1])
    with pytest.raises(ValueError, match="must lie in the 11 x 4 grid"):
        g.update(np.array([[11, 0]]), MAP)
    g.update(np.empty((0, 2), dtype=int), MAP)  # nothing changed
