"""Moving obstacles in the rollouts: clearance to where each one *will be* at each step.

A mover is a disc ``(x, y, vx, vy, r)`` [m, m, m/s, m/s, m] moving at constant velocity: a
tracked walker, or another robot announcing its state. Column ``k - 1`` of a rollout is the
AGV's pose after ``k`` steps of ``dt`` (``motion.rollout``), so it is checked against each mover
at ``t = k dt``, not against where the mover was last seen: a walker crossing ahead is an
obstacle where it will be when the AGV gets there, and nowhere else. The DWA takes the minimum
of this and the static clearance (``rollout.ObstacleModel``); eq. 7's braking admissibility
then uses the distance to the first predicted contact.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["MOVER_FIELDS", "as_movers", "moving_clearance", "moving_clearance_numpy", "clearance_now"]

MOVER_FIELDS = ("x", "y", "vx", "vy", "r")
_NONE = np.zeros((0, 5))


def as_movers(movers) -> np.ndarray:
    """``(N, 5)`` float array of movers (x, y, vx, vy, r); ``None`` or empty -> ``(0, 5)``.

    Raises ``ValueError`` for the wrong shape or non-finite values (a bad track must not turn
    into a NaN clearance that no comparison rejects).
    """
    if movers is None:
        return _NONE
    a = np.asarray(movers, dtype=float)
    if a.size == 0:
        return _NONE
    if a.ndim != 2 or a.shape[1] != 5:
        raise ValueError(f"movers must be an (N, 5) array of x, y, vx, vy, r, got shape {a.shape}")
    if not np.isfinite(a).all() or (a[:, 4] < 0).any():
        raise ValueError("movers must be finite with radius >= 0")
    return np.ascontiguousarray(a)


def moving_clearance(xs: np.ndarray, ys: np.ndarray, dt: float, movers: np.ndarray, cap: float) -> np.ndarray:
    """``(M, T)`` [m]: from each rollout point to the nearest mover's surface at that point's time
    (``cap`` where none is nearer), for rollouts ``xs, ys`` of shape ``(M, T)``."""
    xs = np.ascontiguousarray(xs, dtype=np.float64)
    ys = np.ascontiguousarray(ys, dtype=np.float64)
    return _moving_clearance(xs, ys, float(dt), as_movers(movers), float(cap))


@numba.njit(cache=True)
def _moving_clearance(xs, ys, dt, movers, cap):  # pragma: no cover - compiled
    m_count, t_count = xs.shape
    out = np.full((m_count, t_count), cap)
    for i in range(movers.shape[0]):
        mx, my, vx, vy, r = movers[i, 0], movers[i, 1], movers[i, 2], movers[i, 3], movers[i, 4]
        for k in range(t_count):
            t = (k + 1) * dt
            px = mx + vx * t
            py = my + vy * t
            for m in range(m_count):
                dx = xs[m, k] - px
                dy = ys[m, k] - py
                d = np.sqrt(dx * dx + dy * dy) - r
                if d < out[m, k]:
                    out[m, k] = d
    return out


def moving_clearance_numpy(xs: np.ndarray, ys: np.ndarray, dt: float, movers, cap: float) -> np.ndarray:
    """``moving_clearance`` in plain numpy (the reference the tests hold the kernel to)."""
    mv = as_movers(movers)
    xs, ys = np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)
    if len(mv) == 0:
        return np.full(xs.shape, float(cap))
    t = (np.arange(xs.shape[1]) + 1.0) * dt  # (T,)
    px = mv[:, 0, None] + mv[:, 2, None] * t  # (N, T)
    py = mv[:, 1, None] + mv[:, 3, None] * t
    d = np.hypot(xs[None] - px[:, None, :], ys[None] - py[:, None, :]) - mv[:, 4, None, None]
    return np.minimum(d.min(axis=0), cap)


def clearance_now(x: float, y: float, movers, cap: float) -> float:
    """[m] from the point ``(x, y)`` to the nearest mover's surface now (``cap`` if none nearer)."""
    mv = as_movers(movers)
    if len(mv) == 0:
        return float(cap)
    return float(min(cap, np.min(np.hypot(mv[:, 0] - x, mv[:, 1] - y) - mv[:, 4])))
