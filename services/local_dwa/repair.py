"""Clearance repair of a key-point path before the DWA follows it.

Grid planners on 1 m cells return key-point paths whose segments may graze obstacle corners
(an inflation radius below half a cell inflates nothing, and any-angle segments pass corner
points exactly). Heading straight at a sub-target behind such a corner, the DWA creeps:
every fast rollout collides and every slow one scores well (the classic DWA stall). So,
where the path comes closer than ``need`` to an obstacle, its points are pushed out along
the clearance gradient and the result is reduced to key points again by line of sight.
A path that already keeps ``need`` everywhere is returned unchanged: the planner's turning
points stay the sub-targets, as in the paper.
"""

from __future__ import annotations

import numpy as np

from .rollout import ObstacleModel

__all__ = ["densify", "repair_path"]


def densify(wp: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Points every <= ``step`` metres along the polyline, and the index of the original points."""
    pts = [wp[:1]]
    idx = [0]
    for a, b in zip(wp[:-1], wp[1:], strict=True):
        n = max(1, int(np.ceil(np.hypot(*(b - a)) / step)))
        t = (np.arange(1, n + 1) / n)[:, None]
        pts.append(a + t * (b - a))
        idx.append(idx[-1] + n)
    return np.vstack(pts), np.array(idx)


def _clear(model: ObstacleModel, p: np.ndarray) -> np.ndarray:
    return model.clearance(p[:, 0], p[:, 1])


def _visible(model: ObstacleModel, a: np.ndarray, b: np.ndarray, need: float, step: float) -> bool:
    """The segment keeps ``need``, or the clearance of its worse end when that is lower."""
    seg, _ = densify(np.vstack([a, b]), step)
    c = _clear(model, seg)
    return bool((c >= min(need, c[0] - 0.01, c[-1] - 0.01)).all())


def _visible_from(
    model: ObstacleModel, a: np.ndarray, ends: np.ndarray, need: float, step: float
) -> np.ndarray:
    """``_visible(model, a, b, need, step)`` for every row ``b`` of ``ends`` (``(M, 2)``), with one
    clearance query: the same points (``densify``'s arithmetic), the same test, the same answers."""
    d = ends - a
    n = np.maximum(1, np.ceil(np.hypot(d[:, 0], d[:, 1]) / step).astype(np.int64))
    seg = np.repeat(np.arange(len(ends)), n)  # the segment of every densified point
    first = np.concatenate(([0], np.cumsum(n)[:-1]))
    i = np.arange(int(n.sum())) - np.repeat(first, n) + 1  # 1..n within each segment
    t = (i / n[seg])[:, None]
    c = _clear(model, np.vstack([a[None], a + t * d[seg]]))
    c0, c = c[0], c[1:]
    last = c[first + n - 1]  # the clearance of each segment's end point
    lim = np.minimum(np.minimum(need, c0 - 0.01), last - 0.01)
    ok = np.ones(len(ends), dtype=bool)
    ok[seg[c < lim[seg]]] = False
    return ok & (c0 >= lim)


def repair_path(wp: np.ndarray, model: ObstacleModel, need: float, step: float = 0.1,
                max_shift: float = 0.8, iterations: int = 8, overshoot: float = 0.1) -> np.ndarray:
    """Waypoints ``(N, 2)`` [m] whose segments keep ``need`` [m] of clearance where possible.

    The first point (the AGV) and the last (the goal) never move. Points are pushed along the
    clearance gradient (central differences, 2 cm) by the missing clearance plus ``overshoot``
    (so that straight lines between pushed points stay clear), at most ``max_shift`` in
    total; then greedy line of sight keeps the farthest visible point.
    """
    wp = np.asarray(wp, dtype=float)
    if len(wp) < 2:
        return wp.copy()
    dense, _ = densify(wp, step)
    c = _clear(model, dense)
    if (c >= need).all():
        return wp.copy()
    h = 0.02
    moved = dense.copy()
    for _ in range(iterations):
        c = _clear(model, moved)
        low = c < need
        low[0] = low[-1] = False
        if not low.any():
            break
        q = moved[low]
        gx = (_clear(model, q + (h, 0)) - _clear(model, q - (h, 0))) / (2 * h)
        gy = (_clear(model, q + (0, h)) - _clear(model, q - (0, h))) / (2 * h)
        g = np.stack([gx, gy], axis=1)
        n = np.linalg.norm(g, axis=1, keepdims=True)
        g = np.where(n > 1e-9, g / np.maximum(n, 1e-9), 0.0)
        q = q + g * (need + overshoot - c[low])[:, None]
        shift = q - dense[low]
        s = np.linalg.norm(shift, axis=1, keepdims=True)
        q = np.where(s > max_shift, dense[low] + shift * (max_shift / np.maximum(s, 1e-9)), q)
        moved[low] = q
    # back to key points: from each kept point, extend the segment while it stays visible
    out = [moved[0]]
    k = 0
    last = len(moved) - 1
    while k < last:
        j = k + 1
        batch = 8  # the next candidates' segments are checked together, in growing batches
        while j < last:
            ends = moved[j + 1 : min(last, j + batch) + 1]
            hidden = np.flatnonzero(~_visible_from(model, moved[k], ends, need - 0.02, step))
            if len(hidden):
                j += int(hidden[0])  # the last point before the first hidden one
                break
            j += len(ends)
            batch *= 2
        out.append(moved[j])
        k = j
    return np.array(out)
