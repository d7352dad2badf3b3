"""No-progress detection and recovery (beyond the paper: plain DWA gets trapped in front of obstacles).

* ``ProgressMonitor``: the remaining path length must shrink by ``progress_distance`` within
  ``progress_time`` (Nav2's progress checker, measured along the path rather than as raw
  displacement, so orbiting a corner counts as no progress).
* ``rotate_command``: the recovery manoeuvre, turning in place toward a bearing within the
  dynamic window (decelerate to a stop, accelerate the turn, brake the turn to land on the
  bearing). A disc footprint cannot collide by rotating in place.
* ``escape_bearing``: where to go when stuck: of 72 headings, those whose straight 0.6 m
  keeps the collision clearance, the one that leaves the least path to go (measured like the
  ``progress`` term); if none is free, the one that gains the most clearance.
* ``brake_command``: decelerate within the limits, keeping the path's curvature, so the AGV
  stops on the arc that was checked free one cycle earlier.
"""

from __future__ import annotations

import math

import numpy as np

from services.core.motion import wrap_angle

from .critics import Leg, _on_path, leg_polyline
from .params import DWAParams
from .rollout import ObstacleModel
from .window import Window

__all__ = ["ProgressMonitor", "brake_command", "escape_bearing", "rotate_command"]


class ProgressMonitor:
    """Flags lack of progress along the path."""

    def __init__(self, p: DWAParams) -> None:
        self.p = p
        self.ref = math.inf  # [m] remaining path length at the last progress
        self.t_ref = 0.0  # [s] when that was

    def reset(self, t: float, remaining: float = math.inf) -> None:
        self.ref = remaining
        self.t_ref = t

    def update(self, t: float, remaining: float) -> bool:
        """Record the remaining length at time ``t`` [s]; True when stuck (and re-arms)."""
        if remaining <= self.ref - self.p.progress_distance or not math.isfinite(self.ref):
            self.ref = remaining
            self.t_ref = t
            return False
        if t - self.t_ref > self.p.progress_time:
            self.reset(t, remaining)
            return True
        return False


def _toward(value: float, goal: float, lo: float, hi: float) -> float:
    return min(max(goal, lo), hi)


def brake_command(v: float, w: float, win: Window) -> tuple[float, float]:
    """Decelerate as hard as the window allows, scaling ``w`` to keep the curvature ``w / v``."""
    v_new = _toward(v, 0.0, win.v_lo, win.v_hi)
    if abs(v) > 1e-6:
        w_goal = w * (v_new / v)
    else:
        w_goal = 0.0
    return v_new, _toward(w, w_goal, win.w_lo, win.w_hi)


def rotate_command(theta: float, w: float, bearing: float, win: Window, p: DWAParams
                   ) -> tuple[float, float, float]:
    """Stop and turn in place toward ``bearing`` [rad]: ``(v, w, remaining heading error)``.

    The turn rate follows ``sign(e) min(w_max, sqrt(2 w_b |e|))`` (the fastest turn that can
    still be stopped at the bearing), clipped to the window.
    """
    err = float(wrap_angle(bearing - theta))
    w_goal = math.copysign(min(p.w_max, math.sqrt(2.0 * p.dec_w * abs(err))), err)
    v_new = _toward(0.0, 0.0, win.v_lo, win.v_hi)
    return v_new, _toward(w, w_goal, win.w_lo, win.w_hi), err


def escape_bearing(model: ObstacleModel, x: float, y: float, limit: float, leg: Leg, p: DWAParams,
                   length: float = 0.6, headings: int = 72, movers: np.ndarray | None = None) -> float:
    """Bearing [rad] of the best straight escape of ``length`` [m] from ``(x, y)``.

    Candidates: ``headings`` directions, each checked every 5 cm for clearance >= ``limit``
    [m] (the controller's collision limit) to the obstacles and to the ``movers`` ``(N, 5)``
    (x, y, vx, vy, r) where they are now: another robot standing in front is no way out.
    Among the free ones, the one whose end leaves the least path to go (distance to the leg's
    polyline plus the path length from there); if none is free, the one whose worst point is
    farthest from obstacles (and movers).
    """
    ang = np.linspace(-math.pi, math.pi, headings, endpoint=False)
    r = np.arange(1, int(round(length / 0.05)) + 1) * 0.05
    px = x + np.cos(ang)[:, None] * r
    py = y + np.sin(ang)[:, None] * r
    c = model.clearance(px, py, limit + 1.0)
    if movers is not None and len(movers):
        mv = np.asarray(movers, dtype=float).reshape(-1, 5)
        # a mover this close now is left alone: away from it, not through it, is the point
        for mx, my, _, _, mr in mv:
            d = np.hypot(px - mx, py - my) - mr
            c = np.minimum(c, np.where(d < np.hypot(x - mx, y - my) - mr, d, np.inf))
    free = (c >= limit).all(axis=1)
    if not free.any():
        return float(ang[int(np.argmax(c.min(axis=1)))])
    poly, cum, s_target, rem_last = leg_polyline(leg, p)
    s_end = float(cum[-1]) if leg.after is not None else s_target
    s_e, d_e = _on_path(px[:, -1], py[:, -1], poly, cum)
    rem = d_e + np.abs(s_end - s_e) + rem_last
    rem = np.where(free, rem, np.inf)
    return float(ang[int(np.argmin(rem))])
