"""The AGV motion model of the paper's eq. 4: the one used by the DWA and the simulator."""

from __future__ import annotations

import numpy as np

__all__ = ["propagate", "rollout", "wrap_angle"]


def wrap_angle(a):
    """Angle(s) wrapped to ``[-pi, pi)`` [rad]."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def propagate(x, y, theta, v, w, dt, vy=0.0):
    """One step of eq. 4: constant ``(v_x, v_y, w)`` over ``dt`` from pose ``(x, y, theta)``.

    ``x' = x + (v_x cos th - v_y sin th) dt``, ``y' = y + (v_x sin th + v_y cos th) dt``,
    ``th' = th + w dt``. Positions [m], angles [rad], velocities [m/s] and [rad/s], ``dt`` [s].
    Works on scalars or on broadcasting numpy arrays; returns ``(x', y', theta')`` (theta is
    not wrapped, so that headings integrate continuously).
    """
    c = np.cos(theta)
    s = np.sin(theta)
    return x + (v * c - vy * s) * dt, y + (v * s + vy * c) * dt, theta + w * dt


def rollout(x: float, y: float, theta: float, v: np.ndarray, w: np.ndarray, dt: float, steps: int,
            vy: np.ndarray | float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. 4 iterated ``steps`` times for every candidate at once: poses ``(M, steps)`` each.

    Reading: for each candidate ``m`` and ``k = 1..steps``, ``pose[m, k] = propagate(pose[m, k-1],
    v[m], w[m], dt)``. With constant velocities the heading before step ``k`` is
    ``theta + (k - 1) w dt``, so the positions are cumulative sums of the per-step
    displacements: the same numbers as the loop, without a Python loop over the horizon.
    Column ``k - 1`` holds the pose after ``k`` steps (the start pose is not included).
    """
    v = np.asarray(v, dtype=float).reshape(-1, 1)
    w = np.asarray(w, dtype=float).reshape(-1, 1)
    vy_arr = np.broadcast_to(np.asarray(vy, dtype=float).reshape(-1, 1), v.shape)
    k = np.arange(steps, dtype=float).reshape(1, -1)
    th_before = theta + w * (k * dt)  # heading at the start of each step
    c = np.cos(th_before)
    s = np.sin(th_before)
    xs = x + np.cumsum((v * c - vy_arr * s) * dt, axis=1)
    ys = y + np.cumsum((v * s + vy_arr * c) * dt, axis=1)
    ths = th_before + w * dt
    return xs, ys, ths
