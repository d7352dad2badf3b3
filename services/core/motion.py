"""The AGV motion model of the paper's eq. 4: the one used by the DWA and the simulator."""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["propagate", "rollout", "rollout_numpy", "wrap_angle"]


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
    In numpy (``rollout_numpy``, the reference the tests hold this to)::

        th_before = theta + w[:, None] * (arange(steps) * dt)
        xs = x + cumsum((v c - vy s) dt, axis=1);  ys = y + cumsum((v s + vy c) dt, axis=1)
        ths = th_before + w dt          # c, s = cos, sin(th_before)

    computed here in one compiled pass (the numpy form is a dozen calls on a ~44 x 30 array,
    a sixth of a control cycle). Column ``k - 1`` holds the pose after ``k`` steps (the start
    pose is not included).
    """
    v = np.ascontiguousarray(v, dtype=np.float64).reshape(-1)
    w = np.ascontiguousarray(w, dtype=np.float64).reshape(-1)
    vy_arr = np.ascontiguousarray(np.broadcast_to(np.asarray(vy, dtype=np.float64).reshape(-1), v.shape))
    return _rollout(float(x), float(y), float(theta), v, w, vy_arr, float(dt), int(steps))


@numba.njit(cache=True)
def _rollout(x, y, theta, v, w, vy, dt, steps):  # pragma: no cover - compiled
    m = v.shape[0]
    xs = np.empty((m, steps))
    ys = np.empty((m, steps))
    ths = np.empty((m, steps))
    for i in range(m):
        ax = 0.0
        ay = 0.0
        for k in range(steps):
            tb = theta + w[i] * (k * dt)
            c = math.cos(tb)
            s = math.sin(tb)
            ax += (v[i] * c - vy[i] * s) * dt
            ay += (v[i] * s + vy[i] * c) * dt
            xs[i, k] = x + ax
            ys[i, k] = y + ay
            ths[i, k] = tb + w[i] * dt
    return xs, ys, ths


def rollout_numpy(x: float, y: float, theta: float, v: np.ndarray, w: np.ndarray, dt: float, steps: int,
                  vy: np.ndarray | float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``rollout`` in plain numpy (the reading of its docstring; tests and benchmarks)."""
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
