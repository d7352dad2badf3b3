"""Velocity space of the DWA (paper 3.2): limits (eq. 5), dynamic window (eq. 6), braking (eq. 7)."""

from __future__ import annotations

import math

import numpy as np

from .params import DWAParams

__all__ = ["Window", "braking_admissible", "dynamic_window", "sample_axis", "sample_window"]


class Window(tuple):
    """``(v_lo, v_hi, w_lo, w_hi)`` [m/s, rad/s]: the velocities reachable within one period."""

    __slots__ = ()

    def __new__(cls, v_lo: float, v_hi: float, w_lo: float, w_hi: float) -> Window:
        return super().__new__(cls, (v_lo, v_hi, w_lo, w_hi))

    v_lo = property(lambda self: self[0])
    v_hi = property(lambda self: self[1])
    w_lo = property(lambda self: self[2])
    w_hi = property(lambda self: self[3])


def dynamic_window(v: float, w: float, p: DWAParams, v_cap: float | None = None) -> Window:
    """Eq. 5 intersected with eq. 6 for the current ``(v, w)``.

    ``V_m = [v_min, v_max] x [-w_max, w_max]`` (eq. 5); ``V_d = [v - v_b dt, v + v_a dt] x
    [w - w_b dt, w + w_a dt]`` (eq. 6). The braking side of eq. 6 uses the deceleration for
    ``|v|`` decreasing (toward 0) and the acceleration for ``|v|`` increasing. If the current
    velocity lies so far outside eq. 5 that no limit-respecting velocity is reachable in one
    period, the window collapses to the nearest hard limit (the limits win). ``v_cap`` [m/s]
    optionally lowers the top of the window (the corner/goal speed profile), never below what
    braking can reach.
    """
    dv_up = (p.acc_v if v >= 0 else p.dec_v) * p.dt
    dv_dn = (p.dec_v if v > 0 else p.acc_v) * p.dt
    dw_up = (p.acc_w if w >= 0 else p.dec_w) * p.dt
    dw_dn = (p.dec_w if w > 0 else p.acc_w) * p.dt
    v_lo, v_hi = max(p.v_min, v - dv_dn), min(p.v_max, v + dv_up)
    w_lo, w_hi = max(-p.w_max, w - dw_dn), min(p.w_max, w + dw_up)
    if v_lo > v_hi:  # odometry far outside eq. 5: the hard limit wins over the window
        v_lo = v_hi = p.v_max if v > p.v_max else p.v_min
    if w_lo > w_hi:
        w_lo = w_hi = p.w_max if w > p.w_max else -p.w_max
    if v_cap is not None:
        v_hi = max(v_lo, min(v_hi, v_cap))
    return Window(v_lo, v_hi, w_lo, w_hi)


def sample_axis(lo: float, hi: float, res: float, centre: float) -> np.ndarray:
    """Samples of ``[lo, hi]`` on the lattice ``centre + k res``, with both ends (and 0 if inside)."""
    if hi - lo < 1e-12:
        return np.array([lo])
    k_lo = math.ceil((lo - centre) / res - 1e-9)
    k_hi = math.floor((hi - centre) / res + 1e-9)
    # a few tens of samples: plain floats are faster here than numpy's per-call overhead
    pts = {centre + res * float(k) for k in range(k_lo, k_hi + 1)}
    keep = {p for p in pts if lo + 1e-9 < p < hi - 1e-9 and abs(p) > 1e-9}  # 0 is added exactly
    keep.update((lo, hi))
    if lo < 0.0 < hi:
        keep.add(0.0)
    return np.array(sorted(keep), dtype=float)


def sample_window(win: Window, v: float, w: float, p: DWAParams, vy: float = 0.0
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All ``(v, w[, v_y])`` candidates of the window at the Table 2 resolutions, flattened to ``(M,)``.

    The lattice is anchored at the current velocity, so holding the current command is always
    a candidate, and the window's edges (full acceleration, full braking) are always sampled.
    ``v_y`` is sampled only when ``p.vy_max > 0`` (holonomic option of eq. 4).
    """
    vs = sample_axis(win.v_lo, win.v_hi, p.v_res, v)
    ws = sample_axis(win.w_lo, win.w_hi, p.w_res, w)
    if p.vy_max > 0.0:
        dvy = p.acc_v * p.dt
        vys = sample_axis(max(-p.vy_max, vy - dvy), min(p.vy_max, vy + dvy), p.v_res, vy)
        vv, ww, yy = np.meshgrid(vs, ws, vys, indexing="ij")
        return vv.ravel(), ww.ravel(), yy.ravel()
    return np.repeat(vs, len(ws)), np.tile(ws, len(vs)), np.zeros(len(vs) * len(ws))  # meshgrid "ij", raveled


def braking_admissible(v: np.ndarray, w: np.ndarray, dist: np.ndarray, ang: np.ndarray, p: DWAParams
                       ) -> np.ndarray:
    """Eq. 7: the AGV can stop before the nearest obstacle on the trajectory.

    ``|v| <= sqrt(2 dist v_b)`` with ``dist`` [m] the path length travelled before the first
    collision on the rollout (``inf`` when it is collision-free). The paper writes the same
    ``dist`` under the angular condition, which mixes metres and radians; we read it as the
    angle turned before that collision, ``ang`` [rad], so that ``|w| <= sqrt(2 ang w_b)``
    says the rotation can also be stopped in time.
    """
    v = np.abs(np.asarray(v, dtype=float))
    w = np.abs(np.asarray(w, dtype=float))
    return (v <= np.sqrt(2.0 * np.asarray(dist) * p.dec_v) + 1e-12) & (
        w <= np.sqrt(2.0 * np.asarray(ang) * p.dec_w) + 1e-12
    )
