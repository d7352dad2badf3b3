"""What the rollouts are checked against: the static map's distance field and the sensed points.

Clearance of a point = distance [m] from the point to the nearest obstacle surface, where the
obstacles are the static map's blocked cells (as squares), the map's border (the AGV must stay
on the map) and the sensed points remembered so far. The collision test compares it with the
AGV's disc footprint radius (plus a safety margin).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from scipy import ndimage

from services.core.grid import Grid

__all__ = ["ObstacleModel", "StaticField", "clearance_along"]

# the 3 x 3 neighbourhood searched around a query's cell (see StaticField.distance)
_NB = np.array([(di, dj) for dj in (-1, 0, 1) for di in (-1, 0, 1)], dtype=np.int64)


@numba.njit(cache=True)
def _clearance_kernel(xs, ys, near_i, near_j, any_blocked, ox, oy, res, w, h, pts, cap):  # pragma: no cover
    """Compiled ``StaticField.distance`` + nearest sensed point, for flat ``xs, ys``.

    Same arithmetic as the numpy code of ``StaticField.distance`` (3 x 3 neighbourhood of the
    nearest-blocked-cell arrays, point-to-square distance in cell units, then metres), and a
    scan over the sensed points ``pts`` (``(K, 2)``, already restricted to the neighbourhood of
    the query), skipping any point farther than ``cap`` or than the best so far on one axis.
    """
    n = xs.shape[0]
    out = np.empty(n)
    for q in range(n):
        u = (xs[q] - ox) / res
        t = (ys[q] - oy) / res
        border = min(min(u, w - u), min(t, h - t))
        best = border
        if any_blocked:
            ci = min(max(int(math.floor(u)), 0), w - 1)
            cj = min(max(int(math.floor(t)), 0), h - 1)
            b2 = math.inf
            for dj in range(-1, 2):
                nj = min(max(cj + dj, 0), h - 1)
                for di in range(-1, 2):
                    ni = min(max(ci + di, 0), w - 1)
                    bi = near_i[nj, ni]
                    bj = near_j[nj, ni]
                    dx = max(max(bi - u, u - (bi + 1)), 0.0)
                    dy = max(max(bj - t, t - (bj + 1)), 0.0)
                    d2 = dx * dx + dy * dy
                    if d2 < b2:
                        b2 = d2
            best = min(math.sqrt(b2), border)
        d = best * res
        lim = min(d, cap)
        for k in range(pts.shape[0]):
            ex = abs(pts[k, 0] - xs[q])
            if ex >= lim:
                continue
            ey = abs(pts[k, 1] - ys[q])
            if ey >= lim:
                continue
            e = math.sqrt(ex * ex + ey * ey)
            if e < lim:
                lim = e
                d = e
        out[q] = d
    return out


class StaticField:
    """Distance [m] from any point to the static map's blocked cells and border.

    Built once per map with ``scipy.ndimage.distance_transform_edt``: for every cell, the
    index of the nearest blocked cell (centre to centre). A query point in cell ``c`` takes the
    exact point-to-square distance to the nearest blocked cells of ``c`` and of its 8
    neighbours, and the minimum of those: exact wherever a neighbour's nearest cell is the
    point's nearest one, and within a small fraction of a cell otherwise (the tests bound the
    error against brute force). Everything is computed in cell units and converted to metres
    once, at the end (a distance field in metres multiplied by the resolution again
    under-reads clearance 10x at 0.1 m cells: a known trap of public DWA code).
    """

    def __init__(self, grid: Grid) -> None:
        self.grid = grid
        self.res = float(grid.resolution)
        self.ox = float(grid.origin_x)
        self.oy = float(grid.origin_y)
        self.h, self.w = grid.height, grid.width
        blocked = grid.blocked
        self.any_blocked = bool(blocked.any())
        if self.any_blocked:
            _, (jj, ii) = ndimage.distance_transform_edt(~blocked, return_indices=True)
            self.near_i = np.ascontiguousarray(ii, dtype=np.int64)
            self.near_j = np.ascontiguousarray(jj, dtype=np.int64)
        else:
            self.near_i = self.near_j = np.zeros((1, 1), dtype=np.int64)

    def distance(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Clearance [m] of points ``(x, y)`` (any equal shapes) from the static map and its border."""
        u = (np.asarray(x, dtype=float) - self.ox) / self.res  # [cells]
        t = (np.asarray(y, dtype=float) - self.oy) / self.res
        border = np.minimum(np.minimum(u, self.w - u), np.minimum(t, self.h - t))  # < 0 off the map
        if not self.any_blocked:
            return border * self.res
        ci = np.clip(np.floor(u).astype(np.int64), 0, self.w - 1)
        cj = np.clip(np.floor(t).astype(np.int64), 0, self.h - 1)
        ni = np.clip(ci[..., None] + _NB[:, 0], 0, self.w - 1)
        nj = np.clip(cj[..., None] + _NB[:, 1], 0, self.h - 1)
        bi = self.near_i[nj, ni]
        bj = self.near_j[nj, ni]
        uu = u[..., None]
        tt = t[..., None]
        dx = np.maximum(np.maximum(bi - uu, uu - (bi + 1)), 0.0)
        dy = np.maximum(np.maximum(bj - tt, tt - (bj + 1)), 0.0)
        d = np.sqrt((dx * dx + dy * dy).min(axis=-1))
        return np.minimum(d, border) * self.res


class ObstacleModel:
    """The static field plus a memory of sensed points (merged on a ``spacing`` lattice)."""

    def __init__(self, grid: Grid, spacing: float = 0.05, static: StaticField | None = None) -> None:
        self.static = static if static is not None else StaticField(grid)
        self.spacing = float(spacing)  # [m]
        self._keys: set[tuple[int, int]] | None = set()
        self._points = np.zeros((0, 2))

    @property
    def grid(self) -> Grid:
        return self.static.grid

    @property
    def points(self) -> np.ndarray:
        """``(K, 2)`` remembered sensed points [m]."""
        return self._points

    def add_points(self, xy: np.ndarray) -> np.ndarray:
        """Remember sensed points; returns the ``(k, 2)`` points that were new (after merging)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        xy = xy[np.isfinite(xy).all(axis=1)]
        if xy.size == 0:
            return np.zeros((0, 2))
        if self._keys is None:
            self._keys = set(map(tuple, np.round(self._points / self.spacing).astype(np.int64).tolist()))
        keys = np.round(xy / self.spacing).astype(np.int64)
        keys, first = np.unique(keys, axis=0, return_index=True)
        new = [n for n, k in enumerate(map(tuple, keys.tolist())) if k not in self._keys]
        if not new:
            return np.zeros((0, 2))
        fresh = xy[first[new]]
        self._keys.update(map(tuple, keys[new].tolist()))
        self._points = np.vstack([self._points, fresh])
        return fresh

    def set_points(self, xy: np.ndarray) -> None:
        """Replace the remembered points by ``xy`` (K, 2) [m] (a memory that also forgets)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        self._points = np.ascontiguousarray(xy[np.isfinite(xy).all(axis=1)])
        self._keys = None  # the lattice keys are derived when add_points needs them (not every cycle)

    def clear_points(self) -> None:
        """Forget every sensed point."""
        self._keys = set()
        self._points = np.zeros((0, 2))

    def clearance(self, x: np.ndarray, y: np.ndarray, cap: float = np.inf) -> np.ndarray:
        """Clearance [m] of points ``(x, y)``: min of the static field and the nearest sensed point.

        Sensed points farther than ``cap`` from a query are not looked at, so values above
        ``cap`` may be any value ``>= cap`` (the static field's). Runs the compiled kernel.
        """
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        if x.shape == y.shape:  # the rollouts' case: no broadcasting to do
            shape = x.shape
            xf, yf = np.ascontiguousarray(x).ravel(), np.ascontiguousarray(y).ravel()
        else:
            shape = np.broadcast_shapes(x.shape, y.shape)
            xf = np.ascontiguousarray(np.broadcast_to(x, shape)).ravel()
            yf = np.ascontiguousarray(np.broadcast_to(y, shape)).ravel()
        pts = self._points
        if len(pts) and xf.size:
            reach = min(cap, 1e6)
            box = ((pts[:, 0] >= xf.min() - reach) & (pts[:, 0] <= xf.max() + reach)
                   & (pts[:, 1] >= yf.min() - reach) & (pts[:, 1] <= yf.max() + reach))
            pts = np.ascontiguousarray(pts[box])
        f = self.static
        out = _clearance_kernel(xf, yf, f.near_i, f.near_j, f.any_blocked, f.ox, f.oy, f.res, f.w, f.h,
                                pts, float(cap))
        return out.reshape(shape)


def clearance_along(clear: np.ndarray, limit: float) -> tuple[np.ndarray, np.ndarray]:
    """Per rollout: the minimum clearance and the index of the first step closer than ``limit``.

    ``clear`` is ``(M, T)`` [m]; returns ``(min_clear (M,), first_hit (M,))`` where
    ``first_hit`` is ``T`` for a rollout that never comes closer than ``limit``.
    """
    hit = clear < limit
    first = np.where(hit.any(axis=1), hit.argmax(axis=1), clear.shape[1])
    return clear.min(axis=1), first
