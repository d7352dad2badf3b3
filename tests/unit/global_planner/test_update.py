"""Local map updates of the key-point graph: same answers as a graph built from scratch."""

from __future__ import annotations

import numpy as np
import pytest

from services.core.geometry import path_free
from services.global_planner.errors import NoPath
from services.global_planner.improved import KeyPointGraph, _probe_blocks


def grid(rows: list[str]) -> np.ndarray:
    return np.array([[c == "#" for c in r] for r in reversed(rows)], dtype=bool)


def length(pts: np.ndarray) -> float:
    return float(np.hypot(*np.diff(pts, axis=0).T).sum())


def edges(g: KeyPointGraph) -> dict[int, list[int]]:
    """The live adjacency of a graph: key node -> key neighbours in list order (the search
    needs each list sorted by direction, so an updated list must equal a fresh one's)."""
    roles = g._roles.ravel()
    out = {}
    for u in np.flatnonzero(roles):
        p, c = g._ptr[u], g._cnt[u]
        out[int(u)] = [int(v) for v in g._pool_nb[p : p + c] if roles[v]]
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


@pytest.mark.parametrize("mode", ["cells", "corners"])
def test_clustered_updates_equal_a_fresh_build(mode: str) -> None:
    """Clusters of changed cells (a moving obstacle) are probed as merged blocks."""
    rng = np.random.default_rng(11)
    b = rng.random((32, 36)) < 0.12
    g = KeyPointGraph(b, mode)
    for step in range(10):
        i0, j0 = int(rng.integers(0, 33)), int(rng.integers(0, 29))
        wi, wj = int(rng.integers(1, 4)), int(rng.integers(1, 4))
        blob = [(i0 + di, j0 + dj) for di in range(wi) for dj in range(wj)]
        far = [(int(rng.integers(0, 36)), int(rng.integers(0, 32)))]
        ch = np.unique(np.array(blob + far), axis=0)
        b = b.copy()
        b[ch[:, 1], ch[:, 0]] ^= True
        g.update(ch, b)
        assert edges(g) == edges(KeyPointGraph(b, mode)), step


def test_probe_blocks_cover_every_grown_cell() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        ch = np.stack([rng.integers(0, 20, 6), rng.integers(0, 15, 6)], axis=1)
        blocks = _probe_blocks(ch, 1, 20, 15)
        assert blocks.shape[1] == 4 and len(blocks) <= len(ch)
        assert blocks.min() >= 0 and blocks[:, [0, 2]].max() <= 19 and blocks[:, [1, 3]].max() <= 14
        for i, j in ch:
            for di in (-1, 0, 1):
                for dj in (-1, 0, 1):
                    x, y = min(max(i + di, 0), 19), min(max(j + dj, 0), 14)
                    in_x = (blocks[:, 0] <= x) & (x <= blocks[:, 2])
                    assert (in_x & (blocks[:, 1] <= y) & (y <= blocks[:, 3])).any()


@pytest.mark.parametrize("mode", ["cells", "corners", "paper"])
def test_blocking_only_updates_equal_a_fresh_build(mode: str) -> None:
    """Updates that only block cells take the edge re-check path instead of a rescan."""
    rng = np.random.default_rng(5)
    b = rng.random((28, 33)) < 0.08
    g = KeyPointGraph(b, mode)
    for step in range(10):
        free = np.argwhere(~b)
        pick = free[rng.choice(len(free), int(rng.integers(1, 5)), replace=False)][:, ::-1]
        b = b.copy()
        b[pick[:, 1], pick[:, 0]] = True
        g.update(pick, b)
        assert edges(g) == edges(KeyPointGraph(b, mode)), step


@pytest.mark.parametrize("mode", ["cells", "corners"])
def test_stamps_restart_before_they_overflow(mode: str) -> None:
    """A long-running planner: queries and updates near the int32 stamp limit restart the
    stamps and give the same paths and graphs as a fresh planner."""
    from services.global_planner import improved

    rng = np.random.default_rng(3)
    b = rng.random((30, 34)) < 0.15
    b[2, 2:4] = b[27, 31] = False
    old = KeyPointGraph(b, mode, landmarks=0)
    old._sv = improved._STAMP_MAX - 10
    old._qsv = improved._STAMP_MAX - 2
    s, t = (2.5, 2.5), (31.5, 27.5)
    old.search(s, (3.5, 2.5), "euclidean")  # a direct line: no search runs, the stamps restart
    assert old._qsv < 100 and old._sv < improved._STAMP_MAX // 2  # else the next search never ends
    old._sv = improved._STAMP_MAX - 10
    old._qsv = improved._STAMP_MAX - 2
    want = KeyPointGraph(b, mode, landmarks=0)
    for _ in range(3):
        try:
            got, ref = old.search(s, t, "euclidean"), want.search(s, t, "euclidean")
        except NoPath:
            with pytest.raises(NoPath):
                want.search(s, t, "euclidean")
            continue
        np.testing.assert_array_equal(got[0], ref[0])
        assert got[1] == ref[1]
    assert old._qsv < 100  # restarted
    old._sv = improved._STAMP_MAX - 10
    b2 = b.copy()
    b2[15, 10:14] = True
    changed = np.argwhere(b2 != b)[:, ::-1]
    old.update(changed, b2)
    want.update(changed, b2)
    assert old._sv < improved._STAMP_MAX // 2
    for u in np.flatnonzero(want._roles.ravel()):
        a, z = old._ptr[u], want._ptr[u]
        assert sorted(old._pool_nb[a : a + old._cnt[u]]) == sorted(want._pool_nb[z : z + want._cnt[u]])
