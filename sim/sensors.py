"""A planar range sensor ray-cast against the true world.

Cells are traversed exactly with the grid DDA of Amanatides and Woo (1987): a beam moves to
the next cell boundary it crosses (the nearer of the next vertical and horizontal one) and
stops when it enters a blocked cell or leaves the map. ``cast_grid_numpy`` does this for all
beams at once with numpy; ``cast_grid`` (used) is the same loop compiled with numba, 40x to
100x faster (0.008 vs 0.32 ms for 360 beams on paper25, 0.04 vs 4.4 ms on a 0.05 m grid).
Discs (random obstacles, other robots) are intersected in closed form. The ranges are exact
up to floating point; the hit points are what the DWA sees.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from sim.params import SensorParams
from sim.world import World

__all__ = ["Scan", "RangeSensor", "cast_grid", "cast_grid_numpy", "cast_discs", "cast_discs_numpy"]


HIT_DEPTH = 1e-6  # [cells] hit points lie this far inside the surface they hit


class Scan(NamedTuple):
    """One sweep. ``ranges[k]`` along world angle ``angles[k]``; misses read ``max_range``."""

    ranges: np.ndarray  # (B,) [m]
    angles: np.ndarray  # (B,) [rad] world frame
    hit: np.ndarray  # (B,) bool: the beam hit something within max_range
    points_xy: np.ndarray  # (K, 2) [m] world coordinates of the hits (K = hit.sum()), just inside
    # the surface hit: on the map edge that is just outside the map


def cast_grid_numpy(
    blocked: np.ndarray,
    res: float,
    origin: tuple[float, float],
    x: float,
    y: float,
    angles: np.ndarray,
    max_range: float,
) -> np.ndarray:
    """Range [m] along each angle to the first blocked cell or the map edge (``inf`` if none in range).

    The numpy form, all beams advanced together (one iteration per cell crossed by the longest
    beam); ``cast_grid`` computes the same numbers with a compiled per-beam loop.

    Plain reading, per beam: start in the cell containing ``(x, y)``; ``t_x`` is the distance
    along the beam to the next vertical cell boundary, ``t_y`` to the next horizontal one;
    repeatedly step into the neighbour across the nearer boundary, ``t = min(t_x, t_y)``, until
    the cell is blocked or off the map (range ``t``), or ``t > max_range``.
    """
    h, w = blocked.shape
    dx, dy = np.cos(angles), np.sin(angles)
    fx, fy = (x - origin[0]) / res, (y - origin[1]) / res  # position in cell units
    i = np.full(angles.shape, math.floor(fx), dtype=np.int64)
    j = np.full(angles.shape, math.floor(fy), dtype=np.int64)
    si, sj = np.where(dx > 0, 1, -1), np.where(dy > 0, 1, -1)
    with np.errstate(divide="ignore", invalid="ignore"):
        tdx = np.where(dx != 0, 1.0 / np.abs(dx), np.inf)  # cell units of t per cell in x
        tdy = np.where(dy != 0, 1.0 / np.abs(dy), np.inf)
        tx = np.where(dx != 0, (np.where(dx > 0, i + 1 - fx, fx - i)) * tdx, np.inf)
        ty = np.where(dy != 0, (np.where(dy > 0, j + 1 - fy, fy - j)) * tdy, np.inf)
    rng = np.full(angles.shape, np.inf)
    t = np.zeros(angles.shape)
    live = np.ones(angles.shape, dtype=bool)
    limit = max_range / res
    while live.any():
        inside = (i >= 0) & (i < w) & (j >= 0) & (j < h)
        stop = live & (~inside | blocked[np.clip(j, 0, h - 1), np.clip(i, 0, w - 1)])
        rng[stop] = t[stop]
        live &= ~stop & (t <= limit)
        if not live.any():
            break
        step_x = live & (tx < ty)
        step_y = live & ~step_x
        t = np.where(step_x, tx, np.where(step_y, ty, t))
        i = np.where(step_x, i + si, i)
        tx = np.where(step_x, tx + tdx, tx)
        j = np.where(step_y, j + sj, j)
        ty = np.where(step_y, ty + tdy, ty)
    r = rng * res
    r[r > max_range] = np.inf
    return r


@numba.njit(cache=True)
def _dda(blocked, res, ox, oy, x, y, angles, max_range):  # pragma: no cover - compiled
    h, w = blocked.shape
    out = np.empty(angles.shape[0])
    fx, fy = (x - ox) / res, (y - oy) / res
    limit = max_range / res
    for b in range(angles.shape[0]):
        dx, dy = np.cos(angles[b]), np.sin(angles[b])
        i, j = int(np.floor(fx)), int(np.floor(fy))
        si = 1 if dx > 0 else -1
        sj = 1 if dy > 0 else -1
        tdx = 1.0 / abs(dx) if dx != 0 else np.inf
        tdy = 1.0 / abs(dy) if dy != 0 else np.inf
        tx = ((i + 1 - fx) if dx > 0 else (fx - i)) * tdx if dx != 0 else np.inf
        ty = ((j + 1 - fy) if dy > 0 else (fy - j)) * tdy if dy != 0 else np.inf
        t = 0.0
        r = np.inf
        while t <= limit:
            if i < 0 or i >= w or j < 0 or j >= h or blocked[j, i]:
                r = t
                break
            if tx < ty:
                t = tx
                i += si
                tx += tdx
            else:
                t = ty
                j += sj
                ty += tdy
        r *= res
        out[b] = r if r <= max_range else np.inf
    return out


def cast_grid(
    blocked: np.ndarray,
    res: float,
    origin: tuple[float, float],
    x: float,
    y: float,
    angles: np.ndarray,
    max_range: float,
) -> np.ndarray:
    """``cast_grid_numpy`` compiled: the same DDA, one beam at a time (numba)."""
    return _dda(
        np.ascontiguousarray(blocked, dtype=np.bool_),
        float(res),
        float(origin[0]),
        float(origin[1]),
        float(x),
        float(y),
        np.ascontiguousarray(angles, dtype=np.float64),
        float(max_range),
    )


def cast_discs(discs: np.ndarray, x: float, y: float, angles: np.ndarray) -> np.ndarray:
    """Range [m] along each angle to the nearest disc (K, 3) surface; ``inf`` if none; 0 inside.

    ``cast_discs_numpy`` compiled: the same float operations, beam by beam, without the
    (B, D) temporaries (every robot's scan meets every other robot's disc, every step). The
    beam directions come from numpy's cos and sin, as there.
    """
    angles = np.asarray(angles, dtype=np.float64)
    if len(discs) == 0:
        return np.full(angles.shape, np.inf)
    a = angles.reshape(-1)
    out = _cast_discs(
        np.ascontiguousarray(discs, dtype=np.float64).reshape(-1, 3), float(x), float(y), np.cos(a), np.sin(a)
    )
    return out.reshape(angles.shape)


@numba.njit(cache=True)
def _cast_discs(discs, x, y, dx, dy):  # pragma: no cover - compiled
    n = dx.shape[0]
    out = np.full(n, np.inf)
    for k in range(discs.shape[0]):
        mx = discs[k, 0] - x
        my = discs[k, 1] - y
        c = (mx * mx + my * my) - discs[k, 2] * discs[k, 2]
        for b in range(n):
            if c < 0:
                out[b] = 0.0  # inside the disc
                continue
            p = dx[b] * mx + dy[b] * my
            disc = p * p - c
            if disc >= 0:
                t = p - math.sqrt(disc)
                if t >= 0 and t < out[b]:
                    out[b] = t
    return out


def cast_discs_numpy(discs: np.ndarray, x: float, y: float, angles: np.ndarray) -> np.ndarray:
    """``cast_discs`` in plain numpy, all beams and discs at once (the reference of the tests)."""
    if len(discs) == 0:
        return np.full(angles.shape, np.inf)
    d = np.stack([np.cos(angles), np.sin(angles)], axis=1)  # (B, 2)
    m = discs[None, :, :2] - np.array([x, y])[None, None, :]  # (1, D, 2)
    b = (d[:, None, :] * m).sum(axis=2)  # (B, D) projection of the centre on the beam
    c = (m**2).sum(axis=2) - discs[None, :, 2] ** 2  # (1, D) < 0 when inside the disc
    disc = b**2 - c
    with np.errstate(invalid="ignore"):
        t = b - np.sqrt(disc)
    t = np.where((disc >= 0) & (t >= 0), t, np.inf)
    t = np.where(np.broadcast_to(c < 0, t.shape), 0.0, t)
    return t.min(axis=1)


class RangeSensor:
    """Ray-casts ``params.beams`` beams over ``params.fov`` centred on the heading."""

    def __init__(self, params: SensorParams | None = None) -> None:
        self.params = params or SensorParams()
        p = self.params
        full = p.fov >= 2 * math.pi - 1e-9
        n = p.beams
        # a full circle: B beams evenly spaced, no duplicate at +-pi; otherwise both ends included
        self.offsets = (
            np.arange(n) * (2 * math.pi / n) - math.pi
            if full
            else np.linspace(-p.fov / 2, p.fov / 2, n)
            if n > 1
            else np.zeros(1)
        )

    def scan(
        self,
        world: World,
        x: float,
        y: float,
        theta: float,
        extra_discs: np.ndarray | None = None,
        rng: np.random.Generator | None = None,
    ) -> Scan:
        """One sweep from the pose against static cells, obstacles, the map edge and ``extra_discs``."""
        p = self.params
        ang = theta + self.offsets
        g = world.grid
        r = cast_grid(world.truth, g.resolution, (g.origin_x, g.origin_y), x, y, ang, p.max_range)
        discs = (
            world.discs if extra_discs is None else np.vstack([world.discs, np.reshape(extra_discs, (-1, 3))])
        )
        r = np.minimum(r, cast_discs(discs, x, y, ang))
        hit = r <= p.max_range
        if p.range_noise > 0 and rng is not None:
            r = np.where(hit, np.maximum(r + rng.normal(0.0, p.range_noise, r.shape), 0.0), r)
        r = np.where(hit, r, p.max_range)
        # a hit lies on the obstacle's surface, often exactly on a cell edge: place the point
        # HIT_DEPTH inside, so that floor() maps it to the obstacle's cell, not the free one
        rh = r[hit] + HIT_DEPTH * world.grid.resolution
        pts = np.stack([x + rh * np.cos(ang[hit]), y + rh * np.sin(ang[hit])], axis=1)
        return Scan(r, ang, hit, pts)
