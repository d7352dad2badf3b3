"""Hybrid sub-targets (paper 3.4, Fig. 9): the key-point path's turning points, in order.

The paper switches to the next sub-target once the AGV is within the distance threshold.
With Table 2's limits the minimum turning radius at v_max is 1.0 / 0.349 = 2.86 m, so an AGV
that keeps its speed cannot enter a 0.5 m circle around a sharp corner and orbits it
(measured on a public Python DWA). Two additions, both documented in docs/dwa.md:

* **passed rule**: the sub-target also counts as reached once the AGV has crossed the line
  through it perpendicular to the incoming segment (it is 'behind' along the path);
* **speed profile**: the approach speed of each corner is chosen so that the turn, flown at
  w_max, overshoots the corner by at most ``corner_tolerance``; the goal is approached to a
  stop. The profile caps the top of the dynamic window (``window.dynamic_window(v_cap=...)``).
"""

from __future__ import annotations

import math

import numpy as np

from .critics import Leg
from .params import DWAParams

__all__ = ["SubTargets", "corner_speed", "turn_angles"]


def turn_angles(wp: np.ndarray) -> np.ndarray:
    """Heading change [rad] at every waypoint (0 at the start and the goal), in ``[0, pi]``."""
    out = np.zeros(len(wp))
    if len(wp) < 3:
        return out
    a = wp[1:-1] - wp[:-2]
    b = wp[2:] - wp[1:-1]
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    dot = (a * b).sum(axis=1)
    out[1:-1] = np.abs(np.arctan2(cross, dot))
    return out


def corner_speed(phi: float, p: DWAParams) -> float:
    """Speed [m/s] at which a turn of ``phi`` [rad] at ``w_max`` overshoots by ``corner_tolerance``.

    Turning on a circle of radius ``R = v / w_max`` after passing the corner, the AGV drifts
    ``R (1 - cos phi)`` beyond the outgoing segment (``R`` for 90 degrees or more), so
    ``v = w_max * tol / (1 - cos min(phi, pi / 2))``, clipped to ``[turn_speed_min, v_max]``.
    """
    k = 1.0 - math.cos(min(phi, math.pi / 2))
    if k < 1e-9:
        return p.v_max
    return float(min(p.v_max, max(p.turn_speed_min, p.w_max * p.corner_tolerance / k)))


class SubTargets:
    """The sequence of sub-targets of one key-point path and the AGV's place in it."""

    def __init__(self, waypoints: np.ndarray, p: DWAParams) -> None:
        wp = np.asarray(waypoints, dtype=float)
        if wp.ndim != 2 or wp.shape[1] != 2 or len(wp) < 1:
            raise ValueError(f"waypoints must be an (N, 2) array of metres with N >= 1, got shape {wp.shape}")
        if not np.isfinite(wp).all():
            raise ValueError("waypoints must be finite")
        keep = np.ones(len(wp), dtype=bool)  # drop repeated points: they have no direction
        keep[1:] = np.hypot(*(wp[1:] - wp[:-1]).T) > 1e-9
        self.wp = wp[keep]
        self.p = p
        self.n = len(self.wp)
        self.index = min(1, self.n - 1)
        seg = np.hypot(*(self.wp[1:] - self.wp[:-1]).T) if self.n > 1 else np.zeros(0)
        # tail[k]: path length from waypoint k to the goal [m]
        self.tail = np.concatenate([np.cumsum(seg[::-1])[::-1], [0.0]]) if self.n > 1 else np.zeros(1)
        self.v_corner = np.array([corner_speed(a, p) for a in turn_angles(self.wp)])
        self.v_corner[-1] = 0.0

    @property
    def is_last(self) -> bool:
        return self.index == self.n - 1

    @property
    def target(self) -> tuple[float, float]:
        return float(self.wp[self.index, 0]), float(self.wp[self.index, 1])

    @property
    def seg_from(self) -> tuple[float, float]:
        k = max(self.index - 1, 0)
        return float(self.wp[k, 0]), float(self.wp[k, 1])

    @property
    def goal(self) -> tuple[float, float]:
        return float(self.wp[-1, 0]), float(self.wp[-1, 1])

    def leg(self) -> Leg:
        """The current segment and the next sub-target, for the evaluation (``critics.Leg``)."""
        k = self.index
        after = None if self.is_last else (float(self.wp[k + 1, 0]), float(self.wp[k + 1, 1]))
        rem_after = float(self.tail[k + 1]) if after is not None else 0.0
        return Leg(self.seg_from, self.target, after, float(self.tail[k]), rem_after)

    def passed(self, x: float, y: float, k: int) -> bool:
        """True when ``(x, y)`` lies beyond waypoint ``k`` along its incoming segment."""
        if k == 0:
            return True
        d = self.wp[k] - self.wp[k - 1]
        return float((x - self.wp[k, 0]) * d[0] + (y - self.wp[k, 1]) * d[1]) >= 0.0

    def update(self, x: float, y: float) -> bool:
        """Advance past every sub-target reached (threshold) or passed; True if the index moved."""
        start = self.index
        while self.index < self.n - 1:
            tx, ty = self.target
            if math.hypot(tx - x, ty - y) <= self.p.goal_tolerance:
                self.index += 1
            elif self.p.pass_switch and self.passed(x, y, self.index):
                self.index += 1
            else:
                break
        return self.index != start

    def remaining(self, x: float, y: float) -> float:
        """Path length [m] left: to the current sub-target, then along the path to the goal."""
        tx, ty = self.target
        return math.hypot(tx - x, ty - y) + float(self.tail[self.index])

    def distance_ahead(self, x: float, y: float, points: np.ndarray) -> np.ndarray:
        """``(K,)`` [m] from each of ``points`` (K, 2) to the path still ahead of ``(x, y)``: the
        segment to the current sub-target, then the path on to the goal."""
        pts = np.vstack([[x, y], self.wp[self.index :]])
        q = np.asarray(points, dtype=float).reshape(-1, 2)
        out = np.full(len(q), np.inf)
        for a, b in zip(pts[:-1], pts[1:], strict=True):
            d = b - a
            l2 = float(d @ d)
            t = np.clip(((q - a) @ d) / l2, 0.0, 1.0) if l2 > 1e-12 else np.zeros(len(q))
            out = np.minimum(out, np.hypot(*(q - (a + t[:, None] * d)).T))
        return out

    def speed_cap(self, x: float, y: float) -> float:
        """Highest speed [m/s] from which every corner ahead (and the goal) can be met by the profile.

        For each waypoint ``k >= index`` at path distance ``s_k`` ahead with corner speed
        ``v_k``: ``v <= sqrt(v_k^2 + 2 b s_k)``, ``b = profile_decel``. The goal is met at rest
        half the distance threshold before it, so the AGV stops inside the goal circle.
        """
        tx, ty = self.target
        d0 = math.hypot(tx - x, ty - y)
        s = d0 + (self.tail[self.index] - self.tail[self.index:])
        caps = np.sqrt(self.v_corner[self.index:] ** 2 + 2.0 * self.p.profile_decel * s)
        return float(min(self.p.v_max, caps.min()))
