"""The search's result as a path: the node list with its end points, refined and compressed.

Separate from the search: these kernels run once per query, on a few points.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from services.core._line_kernels import cell_blocked, segment_free


@numba.njit(cache=True)
def refine_centres(b, pts):
    """Shorten a cell-centre path locally: drop a turning point when its neighbours see each
    other, or slide it to the free cell centre at most two cells away that makes the path
    shortest with both its segments free (ties: the first in the scan order of ``di``, then
    ``dj``, from -2 to 2); repeat until nothing changes. End points stay put.

    A point's shortcut depends only on its two neighbours and its slide on itself and them,
    so a sweep re-tests only what a change since the last test can have altered (``cut``,
    ``slide``), and the candidates of a slide are line-checked shortest first, stopping at
    the first free one: the result is the same as re-testing every point and checking every
    shorter candidate.
    """
    p = pts.copy()
    n = p.shape[0]
    cut = np.ones(n, dtype=np.bool_)
    slide = np.ones(n, dtype=np.bool_)
    cand = np.empty((24, 2), dtype=np.float64)
    cost = np.empty(24, dtype=np.float64)
    order = np.empty(24, dtype=np.int64)
    for _ in range(16):
        changed = False
        k = 1
        while k < n - 1:  # shortcuts
            if cut[k] and segment_free(b, p[k - 1, 0], p[k - 1, 1], p[k + 1, 0], p[k + 1, 1]):
                for m in range(k, n - 1):
                    p[m, 0] = p[m + 1, 0]
                    p[m, 1] = p[m + 1, 1]
                    cut[m] = cut[m + 1]
                    slide[m] = slide[m + 1]
                n -= 1
                cut[k - 1] = True  # both now have a new neighbour
                cut[k] = True
                slide[k - 1] = True
                slide[k] = True
                changed = True
            else:
                cut[k] = False
                k += 1
        for k in range(1, n - 1):  # slides
            if not slide[k]:
                continue
            slide[k] = False
            ax, ay = p[k - 1, 0], p[k - 1, 1]
            cx, cy = p[k + 1, 0], p[k + 1, 1]
            bx, by = p[k, 0], p[k, 1]
            best = math.hypot(bx - ax, by - ay) + math.hypot(cx - bx, cy - by)
            nc = 0
            for di in range(-2, 3):
                for dj in range(-2, 3):
                    if di == 0 and dj == 0:
                        continue
                    qx = bx + di
                    qy = by + dj
                    if cell_blocked(b, int(math.floor(qx)), int(math.floor(qy))):
                        continue
                    c = math.hypot(qx - ax, qy - ay) + math.hypot(cx - qx, cy - qy)
                    if c < best - 1e-12:
                        cand[nc, 0] = qx
                        cand[nc, 1] = qy
                        cost[nc] = c
                        # insertion by cost, stable: equal costs keep the scan order
                        m = nc
                        while m > 0 and cost[order[m - 1]] > c:
                            order[m] = order[m - 1]
                            m -= 1
                        order[m] = nc
                        nc += 1
            for t in range(nc):
                q = order[t]
                qx = cand[q, 0]
                qy = cand[q, 1]
                # both walks start at the candidate: what blocks a slide lies near the corner
                # it would cut, so they stop within a cell or two (segment_free is symmetric)
                if segment_free(b, qx, qy, ax, ay) and segment_free(b, qx, qy, cx, cy):
                    p[k, 0] = qx
                    p[k, 1] = qy
                    cut[k - 1] = True
                    cut[k + 1] = True
                    slide[k - 1] = True
                    slide[k] = True
                    slide[k + 1] = True
                    changed = True
                    break
        if not changed:
            break
    return p[:n].copy()


@numba.njit(cache=True)
def drop_collinear(pts):
    """Remove repeated points and interior points where the heading does not change."""
    n = pts.shape[0]
    out = np.empty_like(pts)
    m = 0
    for k in range(n):
        if m > 0 and math.hypot(pts[k, 0] - out[m - 1, 0], pts[k, 1] - out[m - 1, 1]) <= 1e-12:
            continue
        if m >= 2:
            ax = out[m - 1, 0] - out[m - 2, 0]
            ay = out[m - 1, 1] - out[m - 2, 1]
            cx = pts[k, 0] - out[m - 1, 0]
            cy = pts[k, 1] - out[m - 1, 1]
            cr = ax * cy - ay * cx
            if abs(cr) <= 1e-9 * math.hypot(ax, ay) * math.hypot(cx, cy) and ax * cx + ay * cy > 0.0:
                m -= 1  # the previous point lies on the straight line: drop it
        out[m, 0] = pts[k, 0]
        out[m, 1] = pts[k, 1]
        m += 1
    return out[:m].copy()


@numba.njit(cache=True)
def assemble_path(b, path, n, nxy, sx, sy, svia, scx, scy, gvia, gcx, gcy, gx, gy, refine):
    """The search's result as points: start, [start cell centre], the ``n`` key points of
    ``path`` (stored goal first), [goal cell centre], goal; then ``refine_centres`` (cells
    mode) and ``drop_collinear``, with the exact end points kept (two points at least)."""
    pts = np.empty((n + 4, 2), dtype=np.float64)
    pts[0, 0] = sx
    pts[0, 1] = sy
    m = 1
    if svia:
        pts[m, 0] = scx
        pts[m, 1] = scy
        m += 1
    for k in range(n - 1, -1, -1):
        pts[m, 0] = nxy[path[k], 0]
        pts[m, 1] = nxy[path[k], 1]
        m += 1
    if gvia:
        pts[m, 0] = gcx
        pts[m, 1] = gcy
        m += 1
    pts[m, 0] = gx
    pts[m, 1] = gy
    m += 1
    p = pts[:m]
    if refine:
        p = refine_centres(b, p.copy())
    p = drop_collinear(p.copy())
    if p.shape[0] == 1:
        q = np.empty((2, 2), dtype=np.float64)
        q[0] = p[0]
        q[1] = p[0]
        p = q
    p[0, 0] = sx
    p[0, 1] = sy
    p[p.shape[0] - 1, 0] = gx
    p[p.shape[0] - 1, 1] = gy
    return p
