"""``refine_centres`` (cells mode's local shortening) against a plain reading of its rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.core.geometry import path_free, segment_free
from services.global_planner._kp import path as kp_path
from services.global_planner.astar import astar, compress_path, path_length


def refine_reference(b: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Every sweep looks at every interior point: shortcuts first, then slides to the free
    centre within two cells that makes the path shortest (ties: scan order); until no change."""
    p = [tuple(map(float, q)) for q in pts]
    h, w = b.shape

    def blocked(x: float, y: float) -> bool:
        i, j = math.floor(x), math.floor(y)
        return not (0 <= i < w and 0 <= j < h) or bool(b[j, i])

    for _ in range(16):
        changed = False
        k = 1
        while k < len(p) - 1:
            if segment_free(b, p[k - 1], p[k + 1]):
                del p[k]
                changed = True
            else:
                k += 1
        for k in range(1, len(p) - 1):
            a, c, q0 = p[k - 1], p[k + 1], p[k]
            best = math.hypot(q0[0] - a[0], q0[1] - a[1]) + math.hypot(c[0] - q0[0], c[1] - q0[1])
            shorter = []
            for di in range(-2, 3):
                for dj in range(-2, 3):
                    q = (q0[0] + di, q0[1] + dj)
                    if (di, dj) == (0, 0) or blocked(*q):
                        continue
                    cost = math.hypot(q[0] - a[0], q[1] - a[1]) + math.hypot(c[0] - q[0], c[1] - q[1])
                    if cost < best - 1e-12:
                        shorter.append((cost, len(shorter), q))
            for _, _, q in sorted(shorter):
                if segment_free(b, a, q) and segment_free(b, q, c):
                    p[k] = q
                    changed = True
                    break
        if not changed:
            break
    return np.array(p)


def centre_path(b: np.ndarray, rng: np.random.Generator) -> np.ndarray | None:
    free = np.argwhere(~b)
    (sj, si), (gj, gi) = free[rng.choice(len(free), 2, replace=False)]
    try:
        cells, _ = astar(b, (int(si), int(sj)), (int(gi), int(gj)), "manhattan")
    except Exception:
        return None
    return compress_path(np.asarray(cells, dtype=float) + 0.5)


@pytest.mark.parametrize("seed", range(6))
def test_refine_matches_the_plain_reading(seed: int) -> None:
    rng = np.random.default_rng(seed)
    b = rng.random((40, 48)) < 0.12 + 0.03 * seed
    checked = 0
    for _ in range(30):
        pts = centre_path(b, rng)
        if pts is None or len(pts) < 3:
            continue
        got = kp_path.refine_centres(b, np.ascontiguousarray(pts))
        want = refine_reference(b, pts)
        np.testing.assert_array_equal(got, want)
        assert path_free(b, got)
        assert np.array_equal(got[0], pts[0]) and np.array_equal(got[-1], pts[-1])
        assert path_length(got) <= path_length(pts) + 1e-9
        checked += 1
    assert checked >= 10
