"""Moving obstacles in the rollouts: clearance to where each one *will be* at each step.

A mover is a disc ``(x, y, vx, vy, r)`` [m, m, m/s, m/s, m]: a tracked walker, or another
robot announcing its state. Column ``k - 1`` of a rollout is the AGV's pose after ``k`` steps of
``dt`` (``motion.rollout``), so it is checked against where each mover may be at ``t = k dt``:
anywhere on the segment from where it is now to where its velocity takes it by then, the
mover's disc swept along it. Constant velocity alone (the far end) let the AGV tailgate a
walker 0.2 m behind, and a walker that stopped was then hit; the swept form also covers
stopping, slowing, and a crossing walker is an obstacle where it will be when the AGV gets
there. The DWA takes the minimum
of this and the static clearance (``rollout.ObstacleModel``); eq. 7's braking admissibility
then uses the distance to the first predicted contact.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = [
    "MOVER_FIELDS",
    "as_movers",
    "moving_clearance",
    "moving_clearance_numpy",
    "braking_rollout",
    "braking_rollout_numpy",
    "brakes_clear_of_movers",
]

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
            ex = vx * t  # the mover is somewhere on the segment from where it is to (mx, my) + v t
            ey = vy * t
            ee = ex * ex + ey * ey
            for m in range(m_count):
                qx = xs[m, k] - mx
                qy = ys[m, k] - my
                u = 0.0
                if ee > 0.0:
                    u = min(max((qx * ex + qy * ey) / ee, 0.0), 1.0)
                dx = qx - u * ex
                dy = qy - u * ey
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
    ex, ey = mv[:, 2, None] * t, mv[:, 3, None] * t  # (N, T): from where it is to where it may be
    qx = xs[None] - mv[:, 0, None, None]  # (N, M, T)
    qy = ys[None] - mv[:, 1, None, None]
    ee = (ex * ex + ey * ey)[:, None, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(ee > 0, np.clip((qx * ex[:, None] + qy * ey[:, None]) / ee, 0.0, 1.0), 0.0)
    d = np.hypot(qx - u * ex[:, None], qy - u * ey[:, None]) - mv[:, 4, None, None]
    return np.minimum(d.min(axis=0), cap)


def braking_rollout(
    x: float,
    y: float,
    theta: float,
    v: np.ndarray,
    w: np.ndarray,
    dt: float,
    dec_v: float,
    dec_w: float,
    vy: np.ndarray | float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each candidate held for one cycle, then braked at the maximum decelerations to a stop.

    Returns ``xs, ys`` ``(M, K)`` [m] and ``moving`` ``(M, K)`` bool (the AGV still moves during
    step ``k``), with ``K`` the steps of the longest stop. Column ``k - 1`` is the pose after ``k``
    steps, as in ``motion.rollout``, so ``moving_clearance`` checks it at ``t = k dt``. Compiled:
    the operations of ``braking_rollout_numpy`` in the same order (cos/sin are the C library's).
    """
    v = np.ascontiguousarray(v, dtype=np.float64).reshape(-1)
    w = np.ascontiguousarray(w, dtype=np.float64).reshape(-1)
    vy = np.asarray(vy, dtype=np.float64).reshape(-1)
    if vy.shape != v.shape or not vy.flags.c_contiguous:  # a scalar (or one value) for all
        vy = np.ascontiguousarray(np.broadcast_to(vy, v.shape))
    return _braking_rollout(float(x), float(y), float(theta), v, w, vy, float(dt), float(dec_v), float(dec_w))


@numba.njit(cache=True)
def _brake(a, dec, t):  # pragma: no cover - compiled
    """``sign(a) * maximum(|a| - dec t, 0)``, numpy's way (``maximum`` keeps its first argument on a tie)."""
    r = abs(a) - dec * t
    return np.sign(a) * (r if r >= 0.0 else 0.0)


@numba.njit(cache=True)
def _braking_rollout(x, y, theta, v, w, vy, dt, dec_v, dec_w):  # pragma: no cover - compiled
    m = v.shape[0]
    av = aw = ay = 0.0  # np.max(np.abs(.), initial=0.0)
    for i in range(m):
        av = max(av, abs(v[i]))
        aw = max(aw, abs(w[i]))
        ay = max(ay, abs(vy[i]))
    stop = max(av / dec_v, aw / dec_w, ay / dec_v)
    k = max(int(math.ceil(stop / dt - 1e-9)) + 1, 1)
    xs = np.empty((m, k))
    ys = np.empty((m, k))
    moving = np.empty((m, k), dtype=np.bool_)
    for i in range(m):
        cw = 0.0  # cumsum(ww dt) of the steps before
        cx = 0.0
        cy = 0.0
        for j in range(k):
            after = j * dt
            vv = _brake(v[i], dec_v, after)
            ww = _brake(w[i], dec_w, after)
            vyy = _brake(vy[i], dec_v, after)
            tb = theta + cw
            c = math.cos(tb)
            s_ = math.sin(tb)
            dx = (vv * c - vyy * s_) * dt
            dy = (vv * s_ + vyy * c) * dt
            cx = dx if j == 0 else cx + dx
            cy = dy if j == 0 else cy + dy
            xs[i, j] = x + cx
            ys[i, j] = y + cy
            moving[i, j] = abs(vv) > 0 or abs(vyy) > 0
            cw = ww * dt if j == 0 else cw + ww * dt
    return xs, ys, moving


def braking_rollout_numpy(
    x: float,
    y: float,
    theta: float,
    v: np.ndarray,
    w: np.ndarray,
    dt: float,
    dec_v: float,
    dec_w: float,
    vy: np.ndarray | float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``braking_rollout`` in plain numpy (the reference the tests hold the kernel to)."""
    v = np.asarray(v, dtype=float).reshape(-1)
    w = np.asarray(w, dtype=float).reshape(-1)
    vy = np.broadcast_to(np.asarray(vy, dtype=float).reshape(-1), v.shape)
    stop = max(
        float(np.max(np.abs(v), initial=0.0)) / dec_v,
        float(np.max(np.abs(w), initial=0.0)) / dec_w,
        float(np.max(np.abs(vy), initial=0.0)) / dec_v,
    )
    k = max(int(np.ceil(stop / dt - 1e-9)) + 1, 1)
    after = np.arange(k, dtype=float)[None, :] * dt  # time braked at the start of each step
    vv = np.sign(v)[:, None] * np.maximum(np.abs(v)[:, None] - dec_v * after, 0.0)
    ww = np.sign(w)[:, None] * np.maximum(np.abs(w)[:, None] - dec_w * after, 0.0)
    vyy = np.sign(vy)[:, None] * np.maximum(np.abs(vy)[:, None] - dec_v * after, 0.0)
    th_before = theta + np.concatenate([np.zeros((len(v), 1)), np.cumsum(ww * dt, axis=1)[:, :-1]], axis=1)
    c, s_ = np.cos(th_before), np.sin(th_before)
    xs = x + np.cumsum((vv * c - vyy * s_) * dt, axis=1)
    ys = y + np.cumsum((vv * s_ + vyy * c) * dt, axis=1)
    moving = (np.abs(vv) > 0) | (np.abs(vyy) > 0)
    return xs, ys, moving


def brakes_clear_of_movers(
    x: float,
    y: float,
    theta: float,
    v: np.ndarray,
    w: np.ndarray,
    dt: float,
    dec_v: float,
    dec_w: float,
    movers,
    limit: float,
    cap: float,
    vy: np.ndarray | float = 0.0,
) -> np.ndarray:
    """Eq. 7 against movers: ``(M,)`` bool, the AGV can hold each candidate for one cycle and then
    brake to a stop without coming closer than ``limit`` to where a mover may be meanwhile.

    Once the AGV stands, what reaches it is the mover's doing (people and robots stop for a
    standing AGV), so only the steps in which it still moves count.
    """
    return _brakes_clear(x, y, theta, v, w, dt, dec_v, dec_w, as_movers(movers), limit, cap, vy)


def _brakes_clear(x, y, theta, v, w, dt, dec_v, dec_w, mv: np.ndarray, limit, cap, vy) -> np.ndarray:
    """``brakes_clear_of_movers`` for movers ``mv`` already checked by ``as_movers``."""
    v = np.asarray(v, dtype=float).reshape(-1)
    if len(mv) == 0:
        return np.ones(len(v), dtype=bool)
    xs, ys, moving = braking_rollout(x, y, theta, v, w, dt, dec_v, dec_w, vy)
    cm = _moving_clearance(xs, ys, float(dt), mv, float(cap))
    return ~((cm < limit) & moving).any(axis=1)
