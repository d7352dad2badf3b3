"""The improved key-point A*: exact optimum (corners), completeness, validity, typed errors."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from services.core.geometry import path_free, segment_free
from services.global_planner import load_map
from services.global_planner.errors import NoPath
from services.global_planner.improved import KeyPointGraph
from services.global_planner.keypoints import keypoint_coords, keypoint_roles


def grid(rows: list[str]) -> np.ndarray:
    return np.array([[c == "#" for c in r] for r in reversed(rows)], dtype=bool)


def length(pts: np.ndarray) -> float:
    return float(np.hypot(*np.diff(pts, axis=0).T).sum())


def exact_any_angle(b: np.ndarray, s: tuple, g: tuple) -> float:
    """Brute force: full visibility graph over every convex corner (O(K^2) line checks)."""
    nodes = [s, g] + [tuple(p) for p in keypoint_coords(keypoint_roles(b, "corners"), "corners")]
    n = len(nodes)
    w = np.zeros((n, n))
    for a, c in itertools.combinations(range(n), 2):
        if segment_free(b, nodes[a], nodes[c]):
            w[a, c] = w[c, a] = max(np.hypot(nodes[a][0] - nodes[c][0], nodes[a][1] - nodes[c][1]), 1e-300)
    return float(dijkstra(csr_matrix(w), indices=0)[1])


def random_free_pairs(b: np.ndarray, rng: np.random.Generator, k: int) -> list[tuple]:
    free = np.argwhere(~b)
    idx = rng.choice(len(free), size=(k, 2))
    return [((free[a][1] + 0.5, free[a][0] + 0.5), (free[c][1] + 0.5, free[c][0] + 0.5)) for a, c in idx]


@pytest.fixture(scope="module")
def paper25() -> np.ndarray:
    return load_map("paper25").blocked


def test_paper25_corners_is_the_exact_any_angle_optimum(paper25: np.ndarray) -> None:
    g = KeyPointGraph(paper25, "corners")
    pts, expanded = g.search((1.5, 1.5), (23.5, 23.5), "euclidean")
    ref = exact_any_angle(paper25, (1.5, 1.5), (23.5, 23.5))
    assert length(pts) == pytest.approx(ref, rel=1e-9)
    assert abs(ref - 33.66) < 0.01  # the figure
    assert expanded > 0 and path_free(paper25, pts)
    assert tuple(pts[0]) == (1.5, 1.5) and tuple(pts[-1]) == (23.5, 23.5)


def test_paper25_modes_are_valid_and_ordered(paper25: np.ndarray) -> None:
    opt = exact_any_angle(paper25, (1.5, 1.5), (23.5, 23.5))
    for mode in ("cells", "corners", "paper"):
        g = KeyPointGraph(paper25, mode)
        for h in ("manhattan", "euclidean", "octile"):
            pts, _ = g.search((1.5, 1.5), (23.5, 23.5), h)
            assert path_free(paper25, pts)
            assert length(pts) >= opt - 1e-9
    cells, _ = KeyPointGraph(paper25, "cells").search((1.5, 1.5), (23.5, 23.5), "euclidean")
    assert length(cells) <= 1.1 * opt


@pytest.mark.parametrize("seed", range(3))
def test_corners_exact_on_random_grids(seed: int) -> None:
    rng = np.random.default_rng(seed)
    b = rng.random((12, 14)) < 0.25
    g = KeyPointGraph(b, "corners")
    labels, _ = ndimage.label(~b)
    for s, t in random_free_pairs(b, rng, 12):
        ref = exact_any_angle(b, s, t)
        connected = labels[int(s[1]), int(s[0])] == labels[int(t[1]), int(t[0])]
        assert np.isfinite(ref) == connected
        if not connected:
            with pytest.raises(NoPath, match="no path"):
                g.search(s, t, "euclidean")
            continue
        pts, _ = g.search(s, t, "euclidean")
        assert length(pts) == pytest.approx(ref, rel=1e-9), (s, t)
        assert path_free(b, pts)


@pytest.mark.parametrize("seed", range(3))
def test_cells_complete_on_random_grids(seed: int) -> None:
    """Whenever two free cells are 4-connected, cells and corners modes both find a path."""
    rng = np.random.default_rng(10 + seed)
    b = rng.random((16, 16)) < 0.35
    labels, _ = ndimage.label(~b)
    graphs = {m: KeyPointGraph(b, m) for m in ("cells", "corners")}
    for s, t in random_free_pairs(b, rng, 25):
        connected = labels[int(s[1]), int(s[0])] == labels[int(t[1]), int(t[0])]
        for m, g in graphs.items():
            if connected:
                pts, _ = g.search(s, t, "manhattan")
                assert path_free(b, pts), m
            else:
                with pytest.raises(NoPath):
                    g.search(s, t)


def test_off_centre_queries_in_cells_mode() -> None:
    b = grid(["#####.", "#...#.", "#.#.#.", "#.#...", "#.####", "#....."])
    g = KeyPointGraph(b, "cells")
    pts, _ = g.search((1.1, 0.2), (5.9, 5.8), "euclidean")
    assert path_free(b, pts)
    assert tuple(pts[0]) == (1.1, 0.2) and tuple(pts[-1]) == (5.9, 5.8)


def test_one_and_two_cell_passages_defeat_only_the_paper_reading() -> None:
    b = grid([
        "##########",
        "#........#",
        "#.########",
        "#.#......#",
        "#.#.####.#",
        "#...#..#.#",
        "######.#.#",
        "#........#",
        "##########",
    ])
    s, t = (1.5, 7.5), (1.5, 1.5)
    for mode in ("cells", "corners"):
        pts, _ = KeyPointGraph(b, mode).search(s, t, "euclidean")
        assert path_free(b, pts)
    with pytest.raises(NoPath):
        KeyPointGraph(b, "paper").search(s, t)
    two = grid(["########", "#......#", "#......#", "###..###",
                "###..###", "#......#", "#......#", "########"])
    for mode in ("cells", "corners"):
        pts, _ = KeyPointGraph(two, mode).search((1.5, 1.5), (1.5, 6.5), "euclidean")
        assert path_free(two, pts) and len(pts) >= 3


def test_straight_line_and_same_point() -> None:
    b = grid(["....", "....", "...."])
    g = KeyPointGraph(b, "cells")
    pts, expanded = g.search((0.5, 0.5), (3.5, 2.5))
    assert pts.tolist() == [[0.5, 0.5], [3.5, 2.5]] and expanded == 0
    pts, _ = g.search((1.5, 1.5), (1.5, 1.5))
    assert pts.shape == (2, 2)


def test_bad_input() -> None:
    b = grid(["..#", "...", "..."])
    with pytest.raises(ValueError, match="unknown key-point mode"):
        KeyPointGraph(b, "diagonal")
    g = KeyPointGraph(b, "corners")
    with pytest.raises(ValueError, match="unknown heuristic 'zigzag'"):
        g.search((0.5, 0.5), (1.5, 1.5), "zigzag")
    with pytest.raises(ValueError, match="goal .* lies in a blocked cell"):
        g.search((0.5, 0.5), (2.5, 2.5))
    with pytest.raises(ValueError, match="start .* outside"):
        g.search((-0.5, 0.5), (1.5, 1.5))


def test_keypoints_exposed(paper25: np.ndarray) -> None:
    g = KeyPointGraph(paper25, "corners")
    kp = g.keypoints
    assert kp.ndim == 2 and kp.shape[1] == 2 and len(kp) > 0
    assert np.all(kp == np.round(kp))  # lattice points
    c = KeyPointGraph(paper25, "cells").keypoints
    assert np.all(c % 1 == 0.5)


def test_landmark_heuristic_keeps_the_optimum_and_saves_expansions() -> None:
    rng = np.random.default_rng(5)
    b = rng.random((40, 40)) < 0.3
    plain, lm = KeyPointGraph(b, "corners", landmarks=0), KeyPointGraph(b, "corners", landmarks=4)
    labels, _ = ndimage.label(~b)
    saved = 0
    for s, t in random_free_pairs(b, rng, 30):
        if labels[int(s[1]), int(s[0])] != labels[int(t[1]), int(t[0])]:
            with pytest.raises(NoPath):
                lm.search(s, t, "euclidean")
            continue
        (p0, e0), (p1, e1) = plain.search(s, t, "euclidean"), lm.search(s, t, "euclidean")
        assert length(p1) == pytest.approx(length(p0), rel=1e-9)
        saved += e0 - e1
    assert saved > 0


@pytest.mark.parametrize("mode", ["cells", "corners"])
def test_threaded_build_equals_one_thread(mode: str, monkeypatch: pytest.MonkeyPatch) -> None:
    import services.global_planner.improved as improved

    monkeypatch.setattr(improved, "_PAR_MIN", 0)  # thread even this small graph
    b = np.random.default_rng(11).random((48, 40)) < 0.2
    one = KeyPointGraph(b, mode, landmarks=0, workers=1)
    two = KeyPointGraph(b, mode, landmarks=0, workers=3)
    for u in np.flatnonzero(one._roles.ravel()):
        a = slice(one._ptr[u], one._ptr[u] + one._cnt[u])
        c = slice(two._ptr[u], two._ptr[u] + two._cnt[u])
        assert list(one._pool_nb[a]) == list(two._pool_nb[c]), u
        assert np.array_equal(one._pool_len[a], two._pool_len[c])
        assert np.array_equal(one._pool_d[a], two._pool_d[c])
    assert np.array_equal(one._reach, two._reach) and one.n_edges == two.n_edges > 0
    s, t = (0.5, 0.5), (39.5, 47.5)
    if not b[0, 0] and not b[47, 39]:
        try:
            p1, e1 = one.search(s, t, "euclidean")
        except NoPath:
            return
        p2, e2 = two.search(s, t, "euclidean")
        assert np.array_equal(p1, p2) and e1 == e2


def test_landmarks_skipped_where_the_free_space_forces_no_detour() -> None:
    open_map = np.zeros((30, 30), dtype=bool)
    open_map[10:12, 10:12] = True
    assert KeyPointGraph(open_map, "corners")._lm.shape[1] == 0
    maze = grid([
        "..........",
        "########..",
        "..........",
        "..########",
        "..........",
        "########..",
        "..........",
    ])
    # a small maze: a search expands a few dozen nodes, landmarks would only cost time
    assert KeyPointGraph(maze, "corners")._lm.shape[1] == 0
    # a serpentine of 3-row corridors with pillars: a large detour and over 1000 key points
    big = np.zeros((4 * 10 + 3, 121), dtype=bool)
    for k in range(10):
        row = 4 * k + 3
        big[row, :] = True
        big[row, (0 if k % 2 else 120)] = False  # the gap alternates ends
        big[row - 2, 2:119:3] = True  # pillars in the corridor's middle row
    g = KeyPointGraph(big, "corners")
    assert int((g._roles > 0).sum()) >= 1000
    assert g._lm.shape[1] > 0


@pytest.mark.parametrize("mode", ["cells", "corners", "paper"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_half_scan_build_equals_full_scans(mode: str, seed: int) -> None:
    """The build scans half the directions and mirrors; updates scan every direction of a
    node: both must give the same lists (same order), lengths and scan reaches."""
    from services.global_planner._kp import build as kp_build

    rng = np.random.default_rng(seed)
    b = rng.random((30 + 5 * seed, 41 - 4 * seed)) < 0.1 + 0.08 * seed
    g = KeyPointGraph(b, mode, landmarks=0, workers=1)
    n = g._roles.size
    nodes = np.flatnonzero(g._roles.ravel()).astype(np.int64)
    ptr, cnt, reach = np.zeros(n, np.int64), np.zeros(n, np.int64), np.full(n, -1, np.int64)
    cap = 16 * len(nodes) + 1024
    nb, ln, d, _, _ = kp_build.scan_nodes(
        g._b, g._roles, g._lattice, nodes, np.zeros(n, np.int32), 0, np.empty(cap, np.int32),
        np.empty(cap), np.empty((cap, 2), g._ddt), 0, ptr, cnt, reach,
    )
    assert cnt.sum() == g.n_edges > 0
    for u in nodes:
        a, c = slice(g._ptr[u], g._ptr[u] + g._cnt[u]), slice(ptr[u], ptr[u] + cnt[u])
        assert list(g._pool_nb[a]) == list(nb[c]), u
        assert np.array_equal(g._pool_d[a], d[c]) and np.array_equal(g._pool_len[a], ln[c])
    assert np.array_equal(g._reach[nodes], reach[nodes])


@pytest.mark.parametrize("mode", ["cells", "corners"])
def test_goal_scan_after_a_long_lazy_search_changes_nothing(mode: str, monkeypatch) -> None:
    """A lazy search (no landmarks) switches to a scan of the goal after ``_LAZY_CAP``
    expansions; the goal costs are the same, so paths and expansion counts must be too."""
    from services.global_planner import improved

    rng = np.random.default_rng(7)
    b = rng.random((60, 70)) < 0.15
    g = KeyPointGraph(b, mode, landmarks=0)
    free = np.argwhere(~b)
    results = {}
    for cap in (0, 3, 10**9):
        monkeypatch.setattr(improved, "_LAZY_CAP", cap)
        out = []
        for k in range(25):
            (sj, si), (gj, gi) = free[np.random.default_rng(k).choice(len(free), 2, replace=False)]
            s, t = (si + 0.5, sj + 0.5), (gi + 0.3, gj + 0.6)  # an off-centre goal: both goal costs
            try:
                out.append(g.search(s, t, "euclidean"))
            except NoPath:
                out.append(None)
        results[cap] = out
    assert sum(r is not None and r[1] > 3 for r in results[0]) >= 5  # the switch really happens
    for cap in (0, 3):
        for a, c in zip(results[cap], results[10**9], strict=True):
            assert (a is None) == (c is None)
            if a is not None:
                np.testing.assert_array_equal(a[0], c[0])
                assert a[1] == c[1]
